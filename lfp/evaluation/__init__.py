"""Algorithm 1 on a robot, start by start: the closed loop of one trajectory, an evaluation over every start, resuming it, scene changes, the report."""
