"""Learning: training datasets logged under PD control and the SVR feedforward learner."""
