"""What every check works with: the link to the bridge, what the kit learnt so far, and the
small moves it builds.

A check is a function of the :class:`Kit`; it returns an :class:`Outcome` or raises
:class:`Failed` saying why it failed. The kit speaks the wire protocol through its own
``probe.ProbeLink`` (the client's ``BridgeLink``, keeping all that arrives), one at a time (the
reconnection check replaces it).
"""

from __future__ import annotations

import math
import time
import uuid
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lfp_baxter.core.driver_spec import ZenohSpec
from lfp_baxter.core.errors import DriverError, DriverTimeoutError, NotConnectedError, NotServedError
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived, ZenohErrorReply
from lfp_baxter.drivers.zenoh_remote.conformance.probe import ProbeLink
from lfp_baxter.drivers.grid_arm.motion.limits import shipped_arm_joint_limits
from lfp_baxter.drivers.zenoh_remote.client.bridge_robot import bridge_robot
from lfp_baxter.drivers.zenoh_remote.conformance.settings import STOP_TIMEOUT_S, Settings, motion_joint
from lfp_baxter.drivers.zenoh_remote.wire import protocol
from lfp_baxter.robots.description import RobotDescription, load_robot

if TYPE_CHECKING:
    from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits

STATE_HISTORY = 20_000  # joint states kept for the checks' windows: minutes at 50 Hz


class Failed(Exception):
    """A check failed: ``detail`` says why; ``measured`` is what was measured, if anything;
    ``figures`` the other figures measured, by name (the report's JSON carries them)."""

    def __init__(self, detail: str, measured: float | None = None, figures: dict[str, float] | None = None) -> None:
        super().__init__(detail)
        self.detail, self.measured, self.figures = detail, measured, dict(figures or {})


@dataclass(frozen=True)
class Answered:
    """How long one trajectory or pick_place query took to be answered (None: no reply within
    its timeout), and which check sent it."""

    check: str
    key: str
    took_s: float | None


@dataclass
class Outcome:
    measured: float | None
    detail: str
    passed: bool = True
    figures: dict[str, float] = field(default_factory=dict)  # the other figures measured, by name
    skipped: bool = False  # the check does not apply to this robot (``detail`` says why); not a failure


class Kit:
    """The bridge under test and what the checks share about it."""

    def __init__(self, address: ZenohSpec, url: str, settings: Settings, limits: JointLimits | None,
                 frame_size: tuple[int, int] | None, robot: RobotDescription | None = None) -> None:
        """``robot``: the robot of the catalogue the bridge serves; default: the one its status
        names (docs/zenoh_protocol.md §5 ``status.robot``), learnt when the kit first connects.
        ``limits``: the arm's limits the bad commands are built against; default: that robot's
        (its shipped ``arm_limits.toml``, as a bridge plans with them). The kit moves the arm's
        last joint (``settings.motion_joint``)."""
        self.address, self.url, self.settings, self.frame_size = address, url, settings, frame_size
        self.robot: RobotDescription | None = robot
        self.limits: JointLimits | None = None
        self.arm: tuple[str, ...] = ()
        self.motion_joint = ""
        if limits is not None or robot is not None:
            self._use(robot or load_robot(), limits)
        self.keys = protocol.Keys(address.robot_id)
        self.link: ProbeLink | None = None
        self.open_error: str | None = None
        self.start_position: np.ndarray | None = None  # where the kit found the arm
        self.window: tuple[float, float] | None = None  # joint_state_rate's observation window
        self.absent: str | None = None  # set when nothing at all answers: later checks fail at once
        self.current = ""  # the check running now (the runner sets it)
        self.answered: list[Answered] = []  # every trajectory / pick_place query so far (reply_time)
        self.observed = None  # moving.ObservedMotion: the motion clock_realtime and the next ones watch
        self.watched = None  # watched_motion.WatchedMotion: a motion run to its end, frames taken all along
        self.pick_placed = None  # pick_place.ExecutedPickPlace: the pick_place run to its end

    # -- the link ----------------------------------------------------------------------------------
    def new_link(self) -> ProbeLink:
        """A new session to the bridge, heartbeats off; raises what opening it raised."""
        return ProbeLink(ZenohLink.from_spec(self.address).zenoh_config(), self.address.robot_id, where=self.url,
                          heartbeat_period_s=self.settings.heartbeat_period_s,
                          client_id=f"conformance-{uuid.uuid4().hex[:12]}", history=STATE_HISTORY)

    def open(self) -> None:
        """The first link, heartbeats on; a session that cannot open fails every check saying so."""
        if self.open_error is not None:
            raise Failed(self.open_error)
        try:
            self.link = self.new_link()
        except NotConnectedError as error:
            self.open_error = str(error)
            raise Failed(self.open_error) from None
        except Exception as error:
            self.open_error = f"cannot open a Zenoh session to {self.url}: {error}"
            raise Failed(self.open_error) from None
        self.link.heartbeats.on()
        if self.limits is None:
            self._use(self._robot_named_by_bridge(), None)

    def _robot_named_by_bridge(self) -> RobotDescription:
        """The robot the bridge's status names; Baxter if no status comes (the checks then fail
        saying what is missing) or the status names none (a Baxter bridge's, §5). Waits for the
        status at most the connect timeout, and no longer than a status's longest gap once joint
        states flow: a bridge that streams states but no status is not waited for."""
        link, s = self.link, self.settings

        def status_or_given_up():
            first = link.first_state_at
            return link.latest_status() is not None or (first is not None and time.monotonic() - first > s.max_status_gap_s)

        link.wait_until(status_or_given_up, s.connect_timeout_s)
        try:
            return bridge_robot(link, 0.0)
        except NotConnectedError:
            return load_robot()
        except DriverError as error:  # a robot this kit's catalogue lacks: no check can be built for it
            self.open_error = str(error)
            raise Failed(self.open_error) from None

    def _use(self, robot: RobotDescription, limits: JointLimits | None) -> None:
        if limits is None:
            limits = shipped_arm_joint_limits(robot)
        self.robot, self.limits, self.arm = robot, limits, tuple(limits.names)
        self.motion_joint = motion_joint(self.arm)
        if not set(robot.arm_joints) <= set(self.arm):
            raise ValueError(f"the limits' joints {self.arm} are not {robot.name}'s arm {robot.arm_joints}")

    @property
    def gripper_joints(self) -> tuple[str, ...]:
        """Where the joint states show the gripper: the robot's gripper joints (robot.toml)."""
        return self.robot.gripper_joints

    def close(self) -> None:
        if self.link is not None:
            self.link.close()
            self.link = None

    def wait_alive(self) -> float | None:
        """When the bridge's token came up, waiting at most connect_timeout_s; None if it did not."""
        return self.link.wait_alive(self.settings.connect_timeout_s)

    def ask(self, key: str, payload: bytes, timeout_s: float) -> bytes | None:
        """The one reply to a query, or None if none came within ``timeout_s`` (the token is not
        required: a bridge is judged by what it answers)."""
        command = key in (self.keys.trajectory, self.keys.pick_place)
        sent = time.monotonic()
        try:
            data = self.link.query(key, payload, timeout_s, require_alive=False)
        except (DriverTimeoutError, NotServedError):
            data = None
        except ZenohErrorReply as error:  # the bridge must never answer reply_err (§2)
            raise Failed(f"{key}: the bridge answered with a Zenoh error reply: {error.text}") from None
        if command:  # §5: a trajectory_reply / pick_place_reply within 100 ms (reply_time judges them)
            self.answered.append(Answered(self.current, key, None if data is None else time.monotonic() - sent))
        return data

    def accepted(self, data: bytes | None, decode, what: str, timeout_s: float, stop_if_unreadable: bool = False):
        """The decoded answer to a command the kit needs accepted (``data``: ``ask``'s reply);
        Failed for no reply within ``timeout_s``, an unreadable one (the arm stopped first where
        asked: it may have been accepted) or a refusal, each naming ``what`` was asked."""
        if data is None:
            raise Failed(f"no reply within {timeout_s:g} s to {what}")
        try:
            answer = decode(data)
        except protocol.ProtocolError as error:
            if stop_if_unreadable:
                self.stop_quietly("conformance: unreadable reply")
            raise Failed(f"malformed reply to {what}: {error}") from None
        if not answer.ok:
            raise Failed(f"{what} was refused: {answer.error}")
        return answer

    def stop_quietly(self, reason: str) -> None:
        try:
            self.link.query(self.keys.stop, protocol.encode_stop(reason), STOP_TIMEOUT_S, require_alive=False)
        except Exception:
            pass

    # -- the arm -----------------------------------------------------------------------------------
    def fresh_state(self, timeout_s: float = 0.5) -> Arrived:
        """The first joint state to arrive from now on."""
        try:
            return self.link.next_state(timeout_s)
        except DriverTimeoutError:
            raise Failed(f"no joint state from the bridge within {timeout_s:g} s") from None

    def arm_position(self) -> np.ndarray:
        """The arm's measured position (a fresh state); the first one is where the kit found it."""
        _, state = self.fresh_state()
        try:
            q = state.select(self.arm)
        except (KeyError, ValueError) as error:
            raise Failed(f"the joint states lack arm joints: {error}") from None
        if self.start_position is None:
            self.start_position = q.copy()
        return q

    def toward_centre(self, q: np.ndarray, joint: int) -> float:
        """+1 or -1: the direction from ``q`` toward the middle of the joint's range."""
        middle = (self.limits.lower[joint] + self.limits.upper[joint]) / 2
        return 1.0 if q[joint] <= middle else -1.0

    def direction(self, q: np.ndarray, j: int, toward_start: bool) -> float:
        """+1 or -1 for a small move of joint ``j``: toward where the kit found the arm if asked
        and the arm is elsewhere, else toward the middle of the joint's range."""
        if toward_start and self.start_position is not None and abs(q[j] - self.start_position[j]) > 1e-3:
            return math.copysign(1.0, self.start_position[j] - q[j])
        return self.toward_centre(q, j)

    def trajectory(self, q0: np.ndarray, target: np.ndarray, move_s: float, dwell_s: float = 0.0,
                   samples: int | None = None) -> JointTrajectory:
        """Hold ``q0`` for ``dwell_s``, then a rest-to-rest cosine move to ``target`` in ``move_s``."""
        n = samples if samples is not None else max(2, int(math.ceil(move_s / 0.01)))
        u = np.linspace(0.0, 1.0, n + 1)
        phase, d = np.pi * u, np.asarray(target, float) - q0
        times = dwell_s + move_s * u
        positions = q0 + np.outer((1 - np.cos(phase)) / 2, d)
        velocities = np.outer(np.sin(phase) * np.pi / (2 * move_s), d)
        accelerations = np.outer(np.cos(phase) * (np.pi / move_s) ** 2 / 2, d)
        if dwell_s > 0:
            zero = np.zeros((1, len(q0)))
            times = np.concatenate([[0.0], times])
            positions = np.vstack([q0[None], positions])
            velocities, accelerations = np.vstack([zero, velocities]), np.vstack([zero, accelerations])
        velocities[-1] = accelerations[-1] = 0.0  # exactly at rest at the end
        return JointTrajectory(self.arm, times, positions, velocities, accelerations)

    def hold(self, q: np.ndarray, duration_s: float = 0.5) -> JointTrajectory:
        """Stay where the arm is: harmless even if executed."""
        times = np.linspace(0.0, duration_s, 6)
        zeros = np.zeros((len(times), len(q)))
        return JointTrajectory(self.arm, times, np.tile(q, (len(times), 1)), zeros, zeros)

    def first_result(self, request_id: str) -> Arrived | None:
        """The first trajectory_result or pick_place_result for ``request_id`` so far."""
        results = self.link.results_for(request_id)
        return results[0] if results else None

