"""Typed errors every driver raises, so callers can tell a refusal from a lost robot."""


class DriverError(RuntimeError):
    """Base class of all driver errors."""


class NotConnectedError(DriverError):
    """The driver is not connected (never connected, closed, or deactivated by a fault)."""


class CommandRefusedError(DriverError, ValueError):
    """A command was refused before anything moved (bad input, off the grid, over a limit)."""


class DriverTimeoutError(DriverError, TimeoutError):
    """The robot did not answer or finish in time."""


class StaleFrameError(DriverError):
    """The newest camera frame is older than the caller accepts."""


class MotionError(DriverError):
    """Motion planning or execution failed (IK found no solution, tracking diverged)."""
