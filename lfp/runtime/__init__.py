"""Where the work runs: a fleet of robots, the job graph of a reproduction, the executors (local processes or Ray)."""
