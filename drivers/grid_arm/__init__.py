"""The controller: a grid action as arm motion over any Hardware (perception, the closed loop through the camera, IK and trajectories)."""
