"""What the camera's image says: where the puck lies, whether the scene changed, whether the arm hides the puck, the arm removed by the robot model."""
