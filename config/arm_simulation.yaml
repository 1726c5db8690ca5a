# Table 4.1 of the thesis: the arm used in the simulation chapter.
# Applies to every node given this file (plant and controllers read arm.*).
/**:
  ros__parameters:
    arm:
      m1: 0.12        # kg
      m2: 0.05        # kg
      l1: 0.1         # m
      l2: 0.15        # m
      r1: 0.0976      # m, joint 1 to the centre of mass of link 1
      r2: 0.09        # m, joint 2 to the centre of mass of link 2
      I1: 0.005       # kg m^2, about the centre of mass
      I2: 0.0002      # kg m^2
      fv1: 0.0        # N m s, viscous friction
      fv2: 0.006
      fs1: 0.0        # N m, Coulomb friction
      fs2: 0.004
      coulomb_velocity_scale: 0.0    # rad/s; 0: exact stick-slip Coulomb law (default); > 0: tanh(dq / this)
