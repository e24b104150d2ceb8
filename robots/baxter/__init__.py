"""Baxter, from example-robot-data's URDF and meshes."""
