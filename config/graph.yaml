# Defaults of the simulated graph (the values the nodes also use when given no file).
plant_simulator:
  ros__parameters:
    clock_mode: lockstep        # or realtime
    control_rate: 100.0         # Hz, the thesis' simulation sampling (0.01 s)
    physics_rate: 1000.0        # Hz, an integer multiple of control_rate
    duration: 30.0              # s; 0 runs until stopped
    initial_state: [2.0, 0.0, 2.0, 0.0]   # [q1, dq1, q2, dq2], thesis case x3(0)
    torque_limit: 1.41          # N m, stall torque at the gearbox output
    lockstep_subscribers: 2     # readers of joint_states to wait for before sample 0
    lockstep_timeout: 2.0       # s without a command before sample k is sent again
    start_delay: 0.5            # s of discovery settling after the graph matched
controller1:
  ros__parameters:
    kp: 49.0                    # thesis gains: critically damped, wn = 7 rad/s
    kv: 14.0
    ki: 0.0                     # > 0 turns the outer loop into PID
    integral_limit: 0.05        # rad s, anti-windup clamp of the integral (docs/design.md)
    control_rate: 100.0
    desired_state: [0.0, 0.0, 0.0, 0.0]
controller2:
  ros__parameters:
    kp: 225.0                   # wn = 15 rad/s
    kv: 30.0
    ki: 0.0
    integral_limit: 0.05
    control_rate: 100.0
    desired_state: [0.0, 0.0, 0.0, 0.0]
supervisor:
  ros__parameters:
    switching_rule: thesis      # eq. 3.37 (with the brakes below); "improved": docs/friction.md
    hysteresis_ratio: 0.0       # 0, 0, 0: exactly the thesis rule E1 > E2 -> controller 1
    hysteresis_band: 0.0
    min_dwell: 0.0
    desired_state: [0.0, 0.0, 0.0, 0.0]
reference:
  ros__parameters:
    desired_state: [0.0, 0.0, 0.0, 0.0]
