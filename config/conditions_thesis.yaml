# Condition set `thesis` (underact_core/conditions.py; docs/friction.md): chapter IV as stated.
# 0.01 s sampling, Table 4.1 friction (exact stick-slip Coulomb law), no actuator limit.
# Give it after graph.yaml: bringup --conditions thesis does.
plant_simulator:
  ros__parameters:
    control_rate: 100.0
    physics_rate: 1000.0
    torque_limit: 0.0           # N m; 0 = no limit (the thesis states none in simulation)
    motor_in_loop: false
controller1:
  ros__parameters:
    control_rate: 100.0
controller2:
  ros__parameters:
    control_rate: 100.0
