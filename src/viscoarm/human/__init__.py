"""Human arm viscoelasticity: published data, scaling to the robot, hand space, estimation."""
