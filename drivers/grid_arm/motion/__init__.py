"""Motion generation for the arms: jerk-limited joint trajectories."""
