# Condition set `realistic` (underact_core/conditions.py; docs/friction.md): the 1.41 N m stall
# torque limit and the Table 5.2 motor between command and joint (eqs. 5.5-5.6, back-EMF).
plant_simulator:
  ros__parameters:
    control_rate: 100.0
    physics_rate: 1000.0
    torque_limit: 1.41          # N m, stall torque at the gearbox output
    motor_in_loop: true         # motor.* parameters: Table 5.2 defaults
controller1:
  ros__parameters:
    control_rate: 100.0
controller2:
  ros__parameters:
    control_rate: 100.0
