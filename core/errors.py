"""Typed errors every driver raises, so callers can tell a refusal from a lost robot.

They live in the neutral core so that the learning side can catch them without importing a
backend: a fleet of robots tells a lost connection (``ConnectionLostError``) from a refused command
by class, never by a class's name.
"""

__all__ = ["DriverError", "NotConnectedError", "ConnectionLostError", "BridgeLostError", "NotServedError",
           "CommandRefusedError", "DriverTimeoutError", "StaleFrameError", "MotionError"]


class DriverError(RuntimeError):
    """Base class of all driver errors."""


class NotConnectedError(DriverError):
    """The driver is not connected (never connected, closed, or deactivated by a fault)."""


class ConnectionLostError(NotConnectedError):
    """The link to the robot went away while connected (a bridge stopped, killed or unreachable)."""


class BridgeLostError(ConnectionLostError):
    """A Zenoh bridge's liveliness token went away."""


class NotServedError(DriverError):
    """The hardware does not offer this at all (a real robot's bridge has no ``sim/*`` queries)."""


class CommandRefusedError(DriverError, ValueError):
    """A command was refused before anything moved (bad input, off the grid, over a limit)."""


class DriverTimeoutError(DriverError, TimeoutError):
    """The robot did not answer or finish in time."""


class StaleFrameError(DriverError):
    """The newest camera frame is older than the caller accepts."""


class MotionError(DriverError):
    """Motion planning or execution failed (IK found no solution, tracking diverged)."""
