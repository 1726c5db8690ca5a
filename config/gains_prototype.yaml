# Outer-loop gains tuned for the Table 5.1 prototype (beyond the thesis).
# Critically damped PD, wn1 = 14 rad/s, wn2 = 50 rad/s. In the ideal loop (1 kHz, exact
# state) these take x_d1..x_d4 to within 0.014 rad in 20 s; the thesis gains (wn 7 and 15)
# leave 0.035-0.2 rad (ros2 run underact_experiments study prototype-gains).
controller1:
  ros__parameters:
    kp: 196.0
    kv: 28.0
controller2:
  ros__parameters:
    kp: 2500.0
    kv: 100.0
