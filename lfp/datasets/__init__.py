"""Episodes on disk: recording them through the robot interface (the sim's human, or a person watched by the camera), reading them back, LeRobotDataset export and import."""
