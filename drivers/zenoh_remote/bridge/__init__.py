"""The bridge next to the robot: it serves a Hardware over Zenoh, checks every command (wire.safety), executes it, beats the heartbeats."""
