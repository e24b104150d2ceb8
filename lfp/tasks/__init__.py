"""The tasks as data: the grid's goal cells, the expert rule, the human's moves, the episodes to record; task files and their reader."""
