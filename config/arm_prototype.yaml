# Table 5.1 of the thesis: the prototype (r2 and I1 differ from Table 4.1).
# Friction as in Table 4.1 (the thesis gives no separate prototype friction).
/**:
  ros__parameters:
    arm:
      m1: 0.12
      m2: 0.05
      l1: 0.1
      l2: 0.15
      r1: 0.0976
      r2: 0.075
      I1: 0.0003167
      I2: 0.0002
      fv1: 0.0
      fv2: 0.006
      fs1: 0.0
      fs2: 0.004
      coulomb_velocity_scale: 0.0    # rad/s; 0: exact stick-slip Coulomb law (default); > 0: tanh(dq / this)
