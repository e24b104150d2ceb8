"""The overhead camera's geometry: intrinsics, its pose from one image of the grid, the table's plane in the image, the calibration on disk."""
