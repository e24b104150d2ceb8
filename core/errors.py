"""Typed errors every driver raises, so callers can tell a refusal from a lost robot.

They live in the neutral core so that the learning side can catch them without importing a
backend: a fleet of robots tells a lost connection (``ConnectionLostError``) from a refused command
by class, never by a class's name.

Two kinds matter to whoever runs a task on a robot. A :class:`RobotFaultError` is the robot itself
failing: it went away (``NotConnectedError``), stopped answering in time (``DriverTimeoutError``),
or sent stale frames or states (``StaleFrameError``); whatever it was doing did not happen as
asked, and must be done again (elsewhere: a fleet hands the start to another robot). Any other
driver error (``MotionError``: the arm could not move the puck) is the task going wrong on a robot
that still works; it is a failure of the task once the robot recovers.
"""

__all__ = ["DriverError", "RobotFaultError", "NotConnectedError", "ConnectionLostError", "BridgeLostError",
           "NotServedError", "CommandRefusedError", "DriverTimeoutError", "StaleFrameError", "MotionError", "RoomChangedError"]


class DriverError(RuntimeError):
    """Base class of all driver errors."""


class RobotFaultError(DriverError):
    """The robot itself failed, not the task (see the module's docstring): its subclasses say how."""


class NotConnectedError(RobotFaultError):
    """The driver is not connected (never connected, closed, or deactivated by a fault)."""


class ConnectionLostError(NotConnectedError):
    """The link to the robot went away while connected (a bridge stopped, killed or unreachable)."""


class BridgeLostError(ConnectionLostError):
    """A Zenoh bridge's liveliness token went away."""


class NotServedError(DriverError):
    """The hardware does not offer this at all (a real robot's bridge has no ``sim/*`` queries)."""


class CommandRefusedError(DriverError, ValueError):
    """A command was refused before anything moved (bad input, off the grid, over a limit)."""


class DriverTimeoutError(RobotFaultError, TimeoutError):
    """The robot did not answer or finish in time."""


class StaleFrameError(RobotFaultError):
    """The newest camera frame (or joint state) is older than the caller accepts, or is an old one
    given again as new."""


class MotionError(DriverError):
    """Motion planning or execution failed (IK found no solution, tracking diverged)."""


class RoomChangedError(DriverError):
    """The room changed past what the robot can follow while it works (the camera moved or turned
    too far, the grid hidden, the light beyond what the camera can measure): the message names the
    change and its size; nothing is right until the robot is calibrated again."""
