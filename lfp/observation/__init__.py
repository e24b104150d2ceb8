"""What the networks see: the camera's image rectified to the grid, mapped into the light of the room the networks learnt in, a puck of another shade shown in the training puck's colour."""
