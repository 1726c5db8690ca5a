# The thesis gains, with a breakaway integral on controller 2's elbow error (beyond the
# thesis). When the controllers' model is the other parameter table than the arm's (Table 5.1
# controllers on the Table 4.1 arm), controller 2's PD torque stays below the stuck elbow's
# breakaway torque, and neither switching rule brings x1..x3 home. This integral builds up only
# while the elbow is at rest more than 4 mrad from its target, holds while it moves, and
# starts over when the error changes sign. With the improved rule it meets the three targets
# on x1..x3 under both condition sets, with and without model error; the plain integral
# settles the exact x1 at 6.7-6.9 s against 1.8 s (docs/friction.md section 6,
# bench/study_switching.py --integral). Use it with the thesis gains:
#   bringup --case x1 --controller-arm arm_prototype.yaml --switching-rule improved --gains gains_breakaway.yaml
controller2:
  ros__parameters:
    ki: 225.0                   # 1/s^3, = kp2
    integral_limit: 0.2         # rad s
    integral_stuck_speed: 0.01  # rad/s: at rest below this
    integral_deadband: 0.004    # rad: the improved rule's terminal radius
