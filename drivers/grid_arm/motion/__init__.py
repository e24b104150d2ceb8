"""The controller's motion: inverse kinematics (``ik``), jerk-limited joint trajectories
(``joint_planning``), a grid action as one pick-and-place motion (``pick_place``), the arm's
limits (``limits``) and the retract points kept on disk (``retract_cache``)."""
