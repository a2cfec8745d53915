"""Control: viscoelastic feedback, feedforward, operator-based robust design, control system."""
