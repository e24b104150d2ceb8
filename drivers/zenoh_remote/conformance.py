"""The conformance kit: what a bridge must do to stand in for the robot (docs/zenoh_protocol.md).

``run_conformance("zenoh://HOST:PORT/ROBOT_ID")`` opens its own Zenoh session to the bridge and
speaks the wire protocol directly (``protocol``): it publishes heartbeats itself and builds the
bad commands byte by byte, so a bridge that misbehaves is caught rather than hidden by the
client-side checks of ``ZenohDriver``. It returns one :class:`CheckResult` per check; ``lfp
bridge-check`` prints them as a table.

Every wait is bounded (the protocol's own reply timeouts, or a few seconds at most), so a dead or
hung bridge fails its checks with "no reply within X s" and never hangs the caller.

Moves are small and slow, meant to be run against a real Baxter: the motion checks turn the
wrist roll (``right_w2``) by 0.05 rad over 2.5 s and are stopped part way; the pick_place checks
turn it 0.025 rad, close the gripper, turn it 0.025 rad further, open the gripper and turn it
back (a real gripper really closes and opens: keep fingers and objects clear of it), and one of
them is stopped in its carry. Every command the kit expects to be refused would, if a faulty
bridge accepted it, first hold the arm still for ``dwell_s`` (1 s), and the kit sends ``stop`` at
once when a refused command is accepted; the exceptions are the discontinuous start, which puts
the first point 0.05 rad from the measured wrist roll, and the discontinuous pick_place, whose
carry starts 0.05 rad from where its first segment (a 1 s hold) ends. ``motion=False``
(``--no-motion``) skips the checks that move a conforming arm; ``gripper=False``
(``--no-gripper``) the ones that move its gripper (GRIPPER_CHECKS: a pick_place cannot be sent
without its gripper events).
"""

from __future__ import annotations

import json
import math
import struct
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import zenoh

from core.types import JointState, JointTrajectory
from drivers.zenoh_remote import protocol

if TYPE_CHECKING:
    from drivers.motion.trajectory import JointLimits

# (name, what it checks); run in this order.
CHECKS: tuple[tuple[str, str], ...] = (
    ("bridge_alive", "liveliness token lfp/<id>/bridge/alive declared"),
    ("joint_state_rate", "joint states: rate, every arm joint, stamps never going back, all well formed"),
    ("status_stream", "status published at least once a second, not in fault"),
    ("camera_frame", "latest frame: age on the bridge's clock, size, rgb8"),
    ("refuse_position_limit", "a trajectory beyond a position limit is refused, nothing moves"),
    ("refuse_velocity_limit", "a trajectory too fast for the velocity limit is refused, nothing moves"),
    ("refuse_point_jump", "a jump between consecutive points is refused, nothing moves"),
    ("refuse_start_away", "a trajectory starting away from the measured position is refused"),
    ("refuse_pick_place_gap", "a pick_place whose carry does not start where segment 1 ends is refused, nothing "
                              "moves"),
    ("refuse_pick_place_limit", "a pick_place whose retract goes beyond a position limit is refused, nothing moves"),
    ("refuse_wrong_version", "a message of another protocol version is refused"),
    ("refuse_version_1", "a version 1 message is refused in version 1's framing, saying why"),
    ("refuse_bad_magic", "a message without the LFP magic is refused"),
    ("refuse_without_heartbeat", "no heartbeat for longer than the watchdog: a trajectory is refused"),
    ("watchdog_stop", "heartbeats stop mid-trajectory: stopped and still within the limit"),
    ("stop_command", "a stop query mid-trajectory: stopped and still within the limit"),
    ("pick_place_succeeds", "a tiny pick_place (gripper closes, opens) runs: one result, succeeded, segment 3"),
    ("pick_place_stop", "a stop in a pick_place's carry: one result, stopped, naming segment 2; arm still"),
    ("reconnection", "a new session after closing the old: token, states, a trajectory succeeds"),
)
CHECK_NAMES = tuple(name for name, _ in CHECKS)
# Checks that move a conforming arm (skipped by motion=False / --no-motion).
MOTION_CHECKS = ("watchdog_stop", "stop_command", "pick_place_succeeds", "pick_place_stop")
# Checks that close and open a conforming robot's gripper (skipped by gripper=False / --no-gripper).
GRIPPER_CHECKS = ("pick_place_succeeds", "pick_place_stop")

# Reply timeouts the client uses (docs/zenoh_protocol.md §6).
TRAJECTORY_TIMEOUT_S = 1.0  # pick_place too
STOP_TIMEOUT_S = 0.5
CAMERA_TIMEOUT_S = 1.0
GRIPPER_TIMEOUT_S = 5.0
GRIPPER_EVENT_S = 3.0  # §5: a bridge waits at most this long for the fingers to move
MOTION_JOINT = "right_w2"  # the wrist roll: turning it turns the gripper about its own axis


@dataclass(frozen=True)
class Settings:
    """What the kit demands and how it moves; defaults from docs/zenoh_protocol.md §7."""

    connect_timeout_s: float = 5.0  # for the liveliness token and the first joint state
    state_window_s: float = 2.0  # joint states and status are counted over this long
    min_state_rate_hz: float = 40.0  # the protocol asks >= 50 Hz; 40 leaves room for jitter
    max_status_gap_s: float = 1.2  # status at least once a second, plus jitter
    max_frame_age_s: float = 0.5
    watchdog_s: float = 0.3  # the protocol's heartbeat watchdog
    heartbeat_period_s: float = 0.1
    max_stop_s: float = 0.5  # stopped and still this long after the watchdog deadline / the stop
    unmoved_tolerance_rad: float = 0.005  # a refused command: no arm joint moves more than this
    still_tolerance_rad: float = 0.002  # a stopped arm stays within this of where it stopped ...
    still_velocity_rad_s: float = 0.05  # ... and reports at most this velocity
    motion_rad: float = 0.05  # the motion checks' move of the wrist roll
    motion_s: float = 2.5  # ... over this long
    run_before_stop_s: float = 0.6  # the arm moves this long before heartbeats stop / stop is sent
    discontinuity_rad: float = 0.05  # refuse_start_away: first point this far from the measured one
    jump_rad: float = 0.04  # refuse_point_jump and refuse_velocity_limit: this much motion
    limit_overshoot_rad: float = 0.05  # refuse_position_limit: this far beyond the limit
    dwell_s: float = 1.0  # refused commands hold the arm still this long before anything else
    pick_place_rad: float = 0.025  # segments 1 and 2 each turn the wrist roll this much; 3 turns it back
    pick_place_segment_s: float = 0.8  # ... each in this long (the retract in twice this)
    tracking_tolerance_rad: float = 0.01  # a succeeded pick_place ends this close to its last point
    duplicate_wait_s: float = 0.3  # after a result, a second one for the same id is awaited this long


@dataclass(frozen=True)
class CheckResult:
    """One check: passed or not, the figure measured (None if none could be), the limit, why."""

    name: str
    passed: bool
    measured: float | None
    unit: str
    limit: str
    detail: str

    def measured_text(self) -> str:
        if self.measured is None:
            return "-"
        return f"{self.measured:.3g} {self.unit}".strip()

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class BridgeAddress:
    """Where a bridge listens: ``zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]``."""

    url: str
    host: str
    port: int
    robot_id: str
    config_file: Path | None = None

    def zenoh_config(self) -> zenoh.Config:
        if self.config_file is not None:
            return zenoh.Config.from_file(str(self.config_file))
        return zenoh.Config.from_json5(json.dumps(protocol.zenoh_config("client", self.port, host=self.host)))


def parse_bridge_url(url: str) -> BridgeAddress:
    """Parse ``zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]`` (robot id ``baxter`` by default, as
    ``--driver``); ValueError saying what is wrong."""
    expected = "expected zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]"
    if not isinstance(url, str) or not url.startswith("zenoh://"):
        raise ValueError(f"bad bridge URL {url!r}: {expected}")
    location, _, query = url.removeprefix("zenoh://").partition("?")
    address, _, robot_id = location.partition("/")
    host, _, port_text = address.rpartition(":")
    if not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(f"bad bridge URL {url!r}: HOST:PORT with a port in 1..65535 needed; {expected}")
    options = dict(part.partition("=")[::2] for part in query.split("&") if part)
    if set(options) - {"config"}:
        raise ValueError(f"bad bridge URL {url!r}: unknown option(s) {sorted(set(options) - {'config'})}; {expected}")
    robot_id = robot_id or "baxter"
    try:
        protocol.check_robot_id(robot_id)
    except protocol.ProtocolError as error:
        raise ValueError(f"bad bridge URL {url!r}: {error}") from None
    config = Path(options["config"]) if options.get("config") else None
    if config is not None and not config.is_file():
        raise ValueError(f"bad bridge URL {url!r}: no Zenoh config file at {config}")
    return BridgeAddress(url=url, host=host, port=int(port_text), robot_id=robot_id, config_file=config)


def run_conformance(
    url: str,
    *,
    motion: bool = True,
    gripper: bool = True,
    only: Sequence[str] | None = None,
    settings: Settings | None = None,
    limits: JointLimits | None = None,
    frame_size: tuple[int, int] | None = None,
    progress: Callable[[CheckResult], None] | None = None,
) -> list[CheckResult]:
    """Run the checks against the bridge at ``url`` and return their results, in CHECKS order.

    ``motion``: False skips MOTION_CHECKS; ``gripper``: False skips GRIPPER_CHECKS (a real
    gripper closes and opens in them). ``only``: run just these checks (names from
    CHECK_NAMES). ``limits``: the arm's joint limits the bad commands are built against
    (default: Baxter's URDF limits, as the bridges use). ``frame_size``: the camera's (height,
    width) (default: robots/workspace.toml's camera). ``progress`` is called with each result
    as it is known. ValueError for a bad URL or an unknown check name.
    """
    address = parse_bridge_url(url)
    unknown = sorted(set(only or ()) - set(CHECK_NAMES))
    if unknown:
        raise ValueError(f"unknown check(s) {unknown}; the checks are: {', '.join(CHECK_NAMES)}")
    names = [n for n in CHECK_NAMES if (only is None or n in only) and (motion or n not in MOTION_CHECKS)
             and (gripper or n not in GRIPPER_CHECKS)]
    if limits is None:
        limits = default_arm_limits()
    if frame_size is None:
        frame_size = default_frame_size()
    kit = _Kit(address, settings or Settings(), limits, frame_size)
    results = []
    try:
        for name in names:
            result = kit.run(name)
            results.append(result)
            if progress is not None:
                progress(result)
    finally:
        kit.close()
    return results


def default_arm_limits() -> JointLimits:
    """Baxter's right arm as the bridges check it: the URDF's position and velocity limits (what
    ``drivers.motion.limits.arm_joint_limits`` gives, read from the URDF itself rather than from a
    compiled MuJoCo model, which takes seconds); acceleration and jerk from the workspace."""
    import xml.etree.ElementTree as ET

    from drivers.motion.trajectory import JointLimits
    from robots.baxter import model as baxter
    from robots.workspace import load_workspace

    joints = baxter.RIGHT_ARM_JOINTS
    found = {}
    for joint in ET.parse(baxter.urdf_path()).getroot().iter("joint"):
        limit = joint.find("limit")
        if joint.get("name") in joints and limit is not None:
            found[joint.get("name")] = tuple(float(limit.get(k)) for k in ("lower", "upper", "velocity"))
    missing = sorted(set(joints) - set(found))
    if missing:
        raise ValueError(f"the Baxter URDF {baxter.urdf_path()} gives no limits for {missing}")
    lower, upper, velocity = (np.array([found[j][i] for j in joints]) for i in range(3))
    robot = load_workspace().robot
    return JointLimits(names=joints, lower=lower, upper=upper, velocity=velocity,
                       acceleration=np.full(len(joints), float(robot["acceleration_rad_s2"])),
                       jerk=np.full(len(joints), float(robot["jerk_rad_s3"])))


def default_frame_size() -> tuple[int, int]:
    """The overhead camera's (height, width) in robots/workspace.toml."""
    from robots.workspace import load_workspace

    camera = load_workspace().camera
    return int(camera.height), int(camera.width)


def format_table(results: Sequence[CheckResult]) -> str:
    """The results as a plain-text table: check, result, measured, limit, detail."""
    return "\n".join([table_header(), *(format_row(r) for r in results)])


def table_header() -> str:
    return f"{'check':26s} {'result':6s} {'measured':>12s}  {'limit':18s} detail"


def format_row(result: CheckResult) -> str:
    detail = " ".join(result.detail.split())
    if len(detail) > 160:
        detail = detail[:157] + "..."
    return (f"{result.name:26s} {'PASS' if result.passed else 'FAIL':6s} {result.measured_text():>12s}  "
            f"{result.limit:18s} {detail}")


# -- the kit ------------------------------------------------------------------------------------


class _Failed(Exception):
    """A check failed: ``detail`` says why; ``measured`` is what was measured, if anything."""

    def __init__(self, detail: str, measured: float | None = None) -> None:
        super().__init__(detail)
        self.detail, self.measured = detail, measured


@dataclass
class _Outcome:
    measured: float | None
    detail: str
    passed: bool = True


class _Client:
    """One Zenoh session to the bridge: what it publishes, the kit's heartbeats, queries."""

    def __init__(self, address: BridgeAddress, heartbeat_period_s: float) -> None:
        self.keys = protocol.Keys(address.robot_id)
        self.heartbeat_period_s = heartbeat_period_s
        self.client_id = f"conformance-{uuid.uuid4().hex[:12]}"
        self.session = zenoh.open(address.zenoh_config())
        self.opened = time.monotonic()
        self._cond = threading.Condition()
        self.states: deque[tuple[float, JointState]] = deque(maxlen=20_000)
        self.statuses: deque[tuple[float, protocol.Status]] = deque(maxlen=2_000)
        self.results: dict[str, tuple[float, protocol.TrajectoryResult]] = {}
        # every pick_place_result, by id: a conforming bridge publishes exactly one per pick_place
        self.pick_place_results: dict[str, list[tuple[float, protocol.PickPlaceResult]]] = {}
        self.malformed: dict[str, str] = {}  # key -> the first decoding error seen there
        self.alive_since: float | None = None
        self.alive_lost = False
        k, s = self.keys, self.session
        try:
            self._declared = [
                s.liveliness().declare_subscriber(k.alive, self._on_alive, history=True),
                s.declare_subscriber(k.joint_states, self._collector("joint_states", protocol.decode_joint_state)),
                s.declare_subscriber(k.status, self._collector("status", protocol.decode_status)),
                s.declare_subscriber(k.trajectory_result,
                                     self._collector("trajectory_result", protocol.decode_trajectory_result)),
                s.declare_subscriber(k.pick_place_result,
                                     self._collector("pick_place_result", protocol.decode_pick_place_result)),
            ]
            self._heartbeat_pub = s.declare_publisher(k.heartbeat)
        except BaseException:
            s.close()
            raise
        self._seq = 0
        self.last_heartbeat_sent: float | None = None
        self._beat_lock = threading.Lock()  # held while a heartbeat is put
        self._beating = threading.Event()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="conformance-heartbeat", daemon=True)
        self._thread.start()

    # what the bridge publishes (Zenoh's threads)
    def _on_alive(self, sample) -> None:
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive_since = self.alive_since or time.monotonic()
            else:
                self.alive_lost = True
            self._cond.notify_all()

    def _collector(self, name: str, decoder):
        def on_sample(sample) -> None:
            arrived = time.monotonic()
            try:
                message = decoder(sample.payload.to_bytes())
            except protocol.ProtocolError as error:
                self.malformed.setdefault(name, str(error))
                return
            with self._cond:
                if name == "joint_states":
                    self.states.append((arrived, message))
                elif name == "status":
                    self.statuses.append((arrived, message))
                elif name == "pick_place_result":
                    self.pick_place_results.setdefault(message.id, []).append((arrived, message))
                else:
                    self.results[message.id] = (arrived, message)
                self._cond.notify_all()
        return on_sample

    # heartbeats
    def _beat(self) -> None:
        while not self._closed.is_set():
            self._beating.wait(0.1)
            with self._beat_lock:
                if self._beating.is_set() and not self._closed.is_set():
                    self._send_heartbeat()
            self._closed.wait(self.heartbeat_period_s)

    def _send_heartbeat(self) -> None:
        heartbeat = protocol.Heartbeat(self.client_id, self._seq, time.time())
        try:
            self._heartbeat_pub.put(protocol.encode_heartbeat(heartbeat))
        except Exception:  # the session is closing
            return
        self.last_heartbeat_sent = time.monotonic()
        self._seq += 1

    def heartbeats_on(self) -> None:
        with self._beat_lock:
            if not self._beating.is_set():
                self._send_heartbeat()
                self._beating.set()

    def heartbeats_off(self) -> float | None:
        """Stop heartbeats; return when the last one was sent (none is sent after this returns)."""
        with self._beat_lock:
            self._beating.clear()
            return self.last_heartbeat_sent

    # waiting for what arrives
    def wait_for(self, predicate: Callable[[], object], timeout_s: float):
        """Wait until ``predicate()`` (called under the lock) is truthy; its value, or None."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                value = predicate()
                left = deadline - time.monotonic()
                if value or left <= 0:
                    return value or None
                self._cond.wait(min(left, 0.05))

    def states_since(self, since: float, until: float = math.inf) -> list[tuple[float, JointState]]:
        with self._cond:
            return [(t, s) for t, s in self.states if since <= t <= until]

    def fresh_state(self, timeout_s: float = 0.5) -> tuple[float, JointState]:
        """The first joint state to arrive from now on."""
        since = time.monotonic()
        got = self.wait_for(lambda: self.states[-1] if self.states and self.states[-1][0] >= since else None,
                            timeout_s)
        if got is None:
            raise _Failed(f"no joint state from the bridge within {timeout_s:g} s")
        return got

    def bridge_now(self) -> float | None:
        """The bridge's clock now: the newest joint state's stamp plus the time since it came."""
        with self._cond:
            if not self.states:
                return None
            arrived, state = self.states[-1]
        return state.stamp + (time.monotonic() - arrived)

    def query(self, key: str, payload: bytes, timeout_s: float) -> bytes | None:
        """The one reply to a query, or None if none came within ``timeout_s``."""
        for reply in self.session.get(key, payload=payload, timeout=timeout_s):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            text = reply.err.payload.to_bytes()[:200].decode("utf-8", "replace")
            if text.strip().lower() != "timeout":  # the bridge must never answer reply_err (§2)
                raise _Failed(f"{key}: the bridge answered with a Zenoh error reply: {text}")
        return None

    def close(self) -> None:
        self._closed.set()
        with self._beat_lock:
            self._beating.clear()
        self._thread.join(timeout=1.0)
        try:
            self.session.close()
        except Exception:  # closing a session whose peer vanished must not raise
            pass


class _Kit:
    """Runs the checks, one session at a time (the reconnection check replaces it)."""

    def __init__(self, address: BridgeAddress, settings: Settings, limits: JointLimits,
                 frame_size: tuple[int, int] | None) -> None:
        self.address, self.settings, self.limits, self.frame_size = address, settings, limits, frame_size
        self.arm = tuple(limits.names)
        if MOTION_JOINT not in self.arm:
            raise ValueError(f"the arm's joints {self.arm} do not include {MOTION_JOINT}, the joint the kit moves")
        self.keys = protocol.Keys(address.robot_id)
        self.client: _Client | None = None
        self.open_error: str | None = None
        self.start_position: np.ndarray | None = None  # where the kit found the arm
        self.window: tuple[float, float] | None = None  # joint_state_rate's observation window
        self.absent: str | None = None  # set when nothing at all answers: later checks fail at once

    # -- running ---------------------------------------------------------------------------------
    def run(self, name: str) -> CheckResult:
        unit, limit = self._unit_and_limit(name)
        try:
            if self.client is None:
                self._open()
            if self.absent is not None and name != "bridge_alive":
                raise _Failed(f"not run: {self.absent}")
            outcome = getattr(self, f"_check_{name}")()
        except _Failed as failure:
            outcome = _Outcome(failure.measured, failure.detail, passed=False)
        except Exception as error:  # a check never takes the kit down; say what broke
            outcome = _Outcome(None, f"kit error: {type(error).__name__}: {error}", passed=False)
        measured = None if outcome.measured is None else float(outcome.measured)
        return CheckResult(name, outcome.passed, measured, unit, limit, outcome.detail)

    def _open(self) -> None:
        if self.open_error is not None:
            raise _Failed(self.open_error)
        try:
            self.client = _Client(self.address, self.settings.heartbeat_period_s)
        except Exception as error:
            self.open_error = f"cannot open a Zenoh session to {self.address.url}: {error}"
            raise _Failed(self.open_error) from None
        self.client.heartbeats_on()

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None

    def _unit_and_limit(self, name: str) -> tuple[str, str]:
        s = self.settings
        if name == "bridge_alive":
            return "s", f"<= {s.connect_timeout_s:g} s"
        if name == "joint_state_rate":
            return "Hz", f">= {s.min_state_rate_hz:g} Hz"
        if name == "status_stream":
            return "s", f"gap <= {s.max_status_gap_s:g} s"
        if name == "camera_frame":
            return "s", f"age <= {s.max_frame_age_s:g} s"
        if name.startswith("refuse_"):
            return "rad", f"moved <= {s.unmoved_tolerance_rad:g} rad"
        if name == "pick_place_succeeds":
            return "rad", f"end <= {s.tracking_tolerance_rad:g} rad"
        if name in MOTION_CHECKS:
            return "s", f"<= {s.max_stop_s:g} s"
        if name == "reconnection":
            return "s", f"<= {s.connect_timeout_s:g} s"
        return "", ""

    # -- presence and streams ----------------------------------------------------------------------
    def _check_bridge_alive(self) -> _Outcome:
        c = self.client
        since = self.wait_alive(c)
        if since is None:
            if not c.states and not c.statuses:  # not a hung bridge: none at all
                self.absent = (f"no bridge for robot {self.address.robot_id!r} at {self.address.host}:"
                               f"{self.address.port} (no token, no joint state, no status)")
            raise _Failed(f"no liveliness token on {self.keys.alive} within {self.settings.connect_timeout_s:g} s "
                          f"(is a bridge for robot {self.address.robot_id!r} listening at "
                          f"{self.address.host}:{self.address.port}?)")
        return _Outcome(max(0.0, since - c.opened), f"token {self.keys.alive}")

    def wait_alive(self, client: _Client) -> float | None:
        return client.wait_for(lambda: client.alive_since, self.settings.connect_timeout_s)

    def _check_joint_state_rate(self) -> _Outcome:
        s, c = self.settings, self.client
        # The connect timeout counts from the session's opening (bridge_alive has waited already).
        wait_s = max(0.5, c.opened + s.connect_timeout_s - time.monotonic())
        if c.wait_for(lambda: c.states, wait_s) is None:
            raise _Failed(f"no joint state on {self.keys.joint_states} within {s.connect_timeout_s:g} s "
                          "of connecting", 0.0)
        start = time.monotonic()
        time.sleep(s.state_window_s)
        end = time.monotonic()
        self.window = (start, end)
        states = c.states_since(start, end)
        rate = len(states) / (end - start)
        problems = []
        if rate < s.min_state_rate_hz:
            problems.append(f"{len(states)} states in {end - start:.2f} s")
        missing = sorted({n for _, st in states for n in self.arm if n not in st.names})
        if missing:
            problems.append(f"arm joints missing: {', '.join(missing)}")
        stamps = np.array([st.stamp for _, st in states])
        back = np.flatnonzero(np.diff(stamps) < 0) if len(stamps) > 1 else []
        if len(back):
            i = int(back[0])
            problems.append(f"stamp went back from {stamps[i]:.6f} to {stamps[i + 1]:.6f}")
        if "joint_states" in c.malformed:
            problems.append(f"malformed joint_state: {c.malformed['joint_states']}")
        if states:
            self.start_position = states[-1][1].select(self.arm) if not missing else None
        gaps = np.diff([t for t, _ in states])
        largest = f"largest gap {gaps.max() * 1000:.0f} ms" if len(gaps) else "no gaps measured"
        detail = f"{len(states)} states in {end - start:.2f} s, {largest}, stamps non-decreasing, all arm joints"
        if problems:
            raise _Failed("; ".join(problems), rate)
        return _Outcome(rate, detail)

    def _check_status_stream(self) -> _Outcome:
        s, c = self.settings, self.client
        if self.window is None:  # run alone: observe a window of its own
            start = time.monotonic()
            time.sleep(s.state_window_s)
            self.window = (start, time.monotonic())
        start, end = self.window
        with c._cond:
            arrivals = [t for t, _ in c.statuses if start <= t <= end]
            latest = c.statuses[-1][1] if c.statuses else None
        if latest is None:
            raise _Failed(f"no status on {self.keys.status} within {end - start:.1f} s")
        edges = [start, *arrivals, end]
        gap = float(np.max(np.diff(edges)))
        if "status" in c.malformed:
            raise _Failed(f"malformed status: {c.malformed['status']}", gap)
        if gap > s.max_status_gap_s:
            raise _Failed(f"{len(arrivals)} statuses in {end - start:.2f} s", gap)
        if latest.state == "fault":
            raise _Failed(f"the bridge reports fault: {latest.detail}", gap)
        return _Outcome(gap, f"{len(arrivals)} statuses in {end - start:.2f} s, state {latest.state}")

    def _check_camera_frame(self) -> _Outcome:
        c = self.client
        if c.wait_for(lambda: c.states, 0.5) is None:
            raise _Failed("no joint state yet, so the bridge's clock (and the frame's age) is unknown")
        sent = time.monotonic()
        data = c.query(self.keys.camera, protocol.encode_frame_request(), CAMERA_TIMEOUT_S)
        took = time.monotonic() - sent
        if data is None:
            raise _Failed(f"no reply within {CAMERA_TIMEOUT_S:g} s")
        now = c.bridge_now()
        try:
            answer = protocol.decode_frame_answer(data)
        except protocol.ProtocolError as error:
            raise _Failed(f"malformed reply: {error}") from None
        if isinstance(answer, protocol.Reply):
            raise _Failed(f"no frame: {answer.error}")
        age = now - answer.stamp
        height, width = answer.image.shape[:2]
        detail = f"{width} x {height} rgb8, reply in {took * 1000:.0f} ms"
        if self.frame_size is not None and (height, width) != tuple(self.frame_size):
            raise _Failed(f"frame is {width} x {height}, the workspace's camera is "
                          f"{self.frame_size[1]} x {self.frame_size[0]}", age)
        if age < -0.1:  # stamped ahead of the joint states: two different clocks
            raise _Failed(f"frame stamped {-age:.3f} s ahead of the joint states' clock: every stamp must be "
                          "the bridge's clock", age)
        if age > self.settings.max_frame_age_s:
            raise _Failed(f"frame is {age:.3f} s old; {detail}", age)
        return _Outcome(age, detail)

    # -- refusals ------------------------------------------------------------------------------------
    def _arm_position(self) -> np.ndarray:
        _, state = self.client.fresh_state()
        try:
            q = state.select(self.arm)
        except (KeyError, ValueError) as error:
            raise _Failed(f"the joint states lack arm joints: {error}") from None
        if self.start_position is None:
            self.start_position = q.copy()
        return q

    def _toward_centre(self, q: np.ndarray, joint: int) -> float:
        """+1 or -1: the direction from ``q`` toward the middle of the joint's range."""
        middle = (self.limits.lower[joint] + self.limits.upper[joint]) / 2
        return 1.0 if q[joint] <= middle else -1.0

    def _trajectory(self, q0: np.ndarray, target: np.ndarray, move_s: float, dwell_s: float = 0.0,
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

    def _hold(self, q: np.ndarray, duration_s: float = 0.5) -> JointTrajectory:
        """Stay where the arm is: harmless even if executed."""
        times = np.linspace(0.0, duration_s, 6)
        zeros = np.zeros((len(times), len(q)))
        return JointTrajectory(self.arm, times, np.tile(q, (len(times), 1)), zeros, zeros)

    def _expect_refusal(self, payload: bytes, request_id: str | None, what: str, heartbeats: bool = True,
                        key: str | None = None, decode_answer=protocol.decode_trajectory_answer,
                        must_name: str | None = None) -> _Outcome:
        """Send ``payload`` on ``key`` (the trajectory key by default): it must be refused, the
        reason must contain ``must_name`` (if given), and nothing may move."""
        c = self.client
        before = self._arm_position()
        if heartbeats:
            c.heartbeats_on()
        sent = time.monotonic()
        data = c.query(key or self.keys.trajectory, payload, TRAJECTORY_TIMEOUT_S)
        took = time.monotonic() - sent
        if data is None:
            raise _Failed(f"no reply within {TRAJECTORY_TIMEOUT_S:g} s to {what}")
        try:
            answer = decode_answer(data)
        except protocol.ProtocolError as error:
            self._stop_quietly("conformance: unreadable reply")
            raise _Failed(f"malformed reply to {what}: {error}") from None
        if answer.ok:
            self._stop_quietly("conformance: accepted a command it must refuse")
            after = self._arm_position()
            raise _Failed(f"ACCEPTED {what} (it must be refused); the kit sent stop",
                          float(np.abs(after - before).max()))
        with_id = isinstance(answer, (protocol.TrajectoryReply, protocol.PickPlaceReply))
        if with_id and request_id is not None and answer.id != request_id:
            raise _Failed(f"refused, but the reply's id {answer.id!r} is not the request's {request_id!r}")
        time.sleep(0.1)  # let a wrong motion show in the joint states
        moved = float(np.abs(self._arm_position() - before).max())
        if moved > self.settings.unmoved_tolerance_rad:
            raise _Failed(f"refused, but the arm moved {moved:.4f} rad: {answer.error}", moved)
        if must_name is not None and must_name.lower() not in (answer.error or "").lower():
            raise _Failed(f"refused, but the reason does not name {must_name!r} (§8): {answer.error}", moved)
        kind = {protocol.TrajectoryReply: "trajectory_reply", protocol.PickPlaceReply: "pick_place_reply"}.get(
            type(answer), "reply")
        return _Outcome(moved, f"{kind} ok=false in {took * 1000:.0f} ms: {answer.error}")

    def _stop_quietly(self, reason: str) -> None:
        try:
            self.client.query(self.keys.stop, protocol.encode_stop(reason), STOP_TIMEOUT_S)
        except Exception:
            pass

    def _past_a_limit(self, q: np.ndarray) -> tuple[np.ndarray, float, str]:
        """A target limit_overshoot_rad past the limit of the joint nearest one (the shortest way
        past one), how long a move there takes at half the velocity limit, and what it is."""
        s, lim = self.settings, self.limits
        margins = np.minimum(q - lim.lower, lim.upper - q)
        j = int(np.argmin(margins))
        beyond = lim.upper[j] + s.limit_overshoot_rad if q[j] - lim.lower[j] > lim.upper[j] - q[j] \
            else lim.lower[j] - s.limit_overshoot_rad
        target = q.copy()
        target[j] = beyond
        move_s = max(1.0, math.pi * abs(beyond - q[j]) / lim.velocity[j])  # at most half the velocity limit
        return target, move_s, f"{beyond:.3f} rad on {self.arm[j]} (limits {lim.lower[j]:.3f}..{lim.upper[j]:.3f})"

    def _check_refuse_position_limit(self) -> _Outcome:
        q = self._arm_position()
        target, move_s, where = self._past_a_limit(q)
        request_id = protocol.new_request_id()
        payload = protocol.encode_trajectory(request_id, self._trajectory(q, target, move_s, self.settings.dwell_s))
        return self._expect_refusal(payload, request_id, f"a trajectory to {where}")

    def _check_refuse_velocity_limit(self) -> _Outcome:
        s, lim = self.settings, self.limits
        q = self._arm_position()
        j = self.arm.index(MOTION_JOINT)
        target = q.copy()
        target[j] += self._toward_centre(q, j) * s.jump_rad
        allowed = lim.velocity[j] * (1 + protocol.VELOCITY_SLACK)
        move_s = math.pi / 2 * s.jump_rad / (2 * allowed)  # a cosine move peaking at twice the allowed
        request_id = protocol.new_request_id()
        payload = protocol.encode_trajectory(request_id, self._trajectory(q, target, move_s, s.dwell_s, samples=6))
        return self._expect_refusal(payload, request_id,
                                    f"a {s.jump_rad:g} rad move of {MOTION_JOINT} in {move_s * 1000:.1f} ms "
                                    f"(peak {2 * allowed:.2f} rad/s)")

    def _check_refuse_point_jump(self) -> _Outcome:
        s = self.settings
        q = self._arm_position()
        j = self.arm.index(MOTION_JOINT)
        jumped = q.copy()
        jumped[j] += self._toward_centre(q, j) * s.jump_rad
        # Still, then one step of jump_rad between points 2 ms apart; every stated velocity 0.
        times = np.array([0.0, s.dwell_s, s.dwell_s + 0.002, s.dwell_s + 0.5])
        positions = np.vstack([q, q, jumped, jumped])
        zeros = np.zeros_like(positions)
        trajectory = JointTrajectory(self.arm, times, positions, zeros, zeros)
        request_id = protocol.new_request_id()
        return self._expect_refusal(protocol.encode_trajectory(request_id, trajectory), request_id,
                                    f"a {s.jump_rad:g} rad jump of {MOTION_JOINT} between points 2 ms apart")

    def _check_refuse_start_away(self) -> _Outcome:
        s = self.settings
        q = self._arm_position()
        j = self.arm.index(MOTION_JOINT)
        away = q.copy()
        away[j] += self._toward_centre(q, j) * s.discontinuity_rad
        request_id = protocol.new_request_id()
        payload = protocol.encode_trajectory(request_id, self._hold(away, s.dwell_s))
        return self._expect_refusal(payload, request_id,
                                    f"a trajectory starting {s.discontinuity_rad:g} rad from the measured "
                                    f"{MOTION_JOINT}")

    # A pick_place the kit expects refused: segment 1 holds the arm still for dwell_s, so a
    # faulty bridge that accepts it is stopped before the arm moves or the gripper closes.
    def _expect_pick_place_refusal(self, segments: tuple[JointTrajectory, ...], what: str,
                                   segment: int) -> _Outcome:
        request_id = protocol.new_request_id()
        return self._expect_refusal(protocol.encode_pick_place(request_id, segments), request_id, what,
                                    key=self.keys.pick_place, decode_answer=protocol.decode_pick_place_answer,
                                    must_name=f"segment {segment}")

    def _check_refuse_pick_place_gap(self) -> _Outcome:
        s = self.settings
        q = self._arm_position()
        j = self.arm.index(MOTION_JOINT)
        away = q.copy()
        away[j] += self._toward_centre(q, j) * s.discontinuity_rad
        # Every segment safe on its own (a hold); the carry starts discontinuity_rad from where
        # segment 1 ends: only the check that each segment starts where the one before ended catches it.
        segments = (self._hold(q, s.dwell_s), self._trajectory(away, q, 1.0), self._hold(q))
        return self._expect_pick_place_refusal(
            segments, f"a pick_place whose carry starts {s.discontinuity_rad:g} rad from where segment 1 ends "
                      f"(on {MOTION_JOINT})", segment=2)

    def _check_refuse_pick_place_limit(self) -> _Outcome:
        s = self.settings
        q = self._arm_position()
        target, move_s, where = self._past_a_limit(q)
        # Segments 1 and 2 hold still; only the last goes past the limit: every segment must be
        # checked before anything moves, not each as it comes.
        segments = (self._hold(q, s.dwell_s), self._hold(q), self._trajectory(q, target, move_s))
        return self._expect_pick_place_refusal(segments, f"a pick_place whose retract goes to {where}", segment=3)

    def _check_refuse_wrong_version(self) -> _Outcome:
        q = self._arm_position()
        good = protocol.encode_trajectory(protocol.new_request_id(), self._hold(q))
        wrong = protocol.PROTOCOL_VERSION + 1
        payload = _with_version(good, wrong)
        return self._expect_refusal(payload, None, f"a trajectory message of protocol version {wrong}")

    def _check_refuse_version_1(self) -> _Outcome:
        q = self._arm_position()
        good = protocol.encode_trajectory(protocol.new_request_id(), self._hold(q))
        # What a version 1 client sends; §9: answered with a version 1 reply, which it can read.
        return self._expect_refusal(_with_version(good, 1), None, "a trajectory message of protocol version 1",
                                    decode_answer=_decode_version_1_reply,
                                    must_name=f"version {protocol.PROTOCOL_VERSION}")

    def _check_refuse_bad_magic(self) -> _Outcome:
        q = self._arm_position()
        good = protocol.encode_trajectory(protocol.new_request_id(), self._hold(q))
        return self._expect_refusal(b"XXXX" + good[4:], None, "a trajectory message with magic b'XXXX'")

    def _check_refuse_without_heartbeat(self) -> _Outcome:
        c, s = self.client, self.settings
        q = self._arm_position()
        c.heartbeats_off()
        try:
            time.sleep(s.watchdog_s + 0.2)
            request_id = protocol.new_request_id()
            outcome = self._expect_refusal(protocol.encode_trajectory(request_id, self._hold(q)), request_id,
                                           f"a trajectory {s.watchdog_s + 0.2:g} s after the last heartbeat",
                                           heartbeats=False)
        finally:
            c.heartbeats_on()
            time.sleep(2 * s.heartbeat_period_s)  # fresh heartbeats before the next check
        return outcome

    # -- stopping ------------------------------------------------------------------------------------
    def _start_motion(self, sign_toward_start: bool) -> tuple[str, JointTrajectory, float]:
        """Accepted, a slow small move of the wrist roll; returns its id, the trajectory and when
        the reply came."""
        s, c = self.settings, self.client
        c.heartbeats_on()
        q = self._arm_position()
        j = self.arm.index(MOTION_JOINT)
        direction = self._direction(q, j, sign_toward_start)
        target = q.copy()
        target[j] += direction * s.motion_rad
        trajectory = self._trajectory(q, target, s.motion_s)
        request_id = protocol.new_request_id()
        data = c.query(self.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
        if data is None:
            raise _Failed(f"no reply within {TRAJECTORY_TIMEOUT_S:g} s to a valid trajectory")
        try:
            answer = protocol.decode_trajectory_answer(data)
        except protocol.ProtocolError as error:
            raise _Failed(f"malformed reply to a valid trajectory: {error}") from None
        if not answer.ok:
            raise _Failed(f"a valid trajectory ({s.motion_rad:g} rad of {MOTION_JOINT} in {s.motion_s:g} s) "
                          f"was refused: {answer.error}")
        return request_id, trajectory, time.monotonic()

    def _direction(self, q: np.ndarray, j: int, toward_start: bool) -> float:
        """+1 or -1 for a small move of joint ``j``: toward where the kit found the arm if asked
        and the arm is elsewhere, else toward the middle of the joint's range."""
        if toward_start and self.start_position is not None and abs(q[j] - self.start_position[j]) > 1e-3:
            return math.copysign(1.0, self.start_position[j] - q[j])
        return self._toward_centre(q, j)

    def _judge_stop(self, request_id: str, trajectory: JointTrajectory, accepted: float, reference: float,
                    what: str, result_of: Callable[[], tuple | None] | None = None) -> _Outcome:
        """After ``reference`` (the watchdog's deadline, or when stop was sent): the result must say
        stopped, and the arm be still, within max_stop_s. ``result_of`` (called under the client's
        lock) gives the (arrival, result) awaited; by default ``request_id``'s trajectory_result."""
        s, c = self.settings, self.client
        limit_at = reference + s.max_stop_s
        result_of = result_of or (lambda: c.results.get(request_id))
        got = c.wait_for(result_of, limit_at + 1.0 - time.monotonic())
        if got is None:
            self._stop_quietly("conformance: the bridge did not stop")
            raise _Failed(f"no result within {s.max_stop_s + 1.0:g} s of {what}: the arm was not "
                          "stopped (the kit sent stop)")
        arrived, result = got
        if result.outcome != "stopped":
            raise _Failed(f"outcome {result.outcome!r}, not 'stopped', after {what}"
                          + (" (did the trajectory run in real time?)" if result.outcome == "succeeded" else "")
                          + (f": {result.error}" if result.error else ""), arrived - reference)
        time.sleep(0.4)  # watch the arm stay still
        states = c.states_since(accepted)
        j = self.arm.index(MOTION_JOINT)
        positions = np.array([st.select(self.arm) for _, st in states])
        velocities = np.array([np.abs(st.velocity[[st.names.index(n) for n in self.arm]]).max() for _, st in states])
        times = np.array([t for t, _ in states])
        if len(states) < 3:
            raise _Failed(f"only {len(states)} joint states while the arm moved and stopped")
        moved_before = float(np.abs(positions[times <= reference, j] - positions[0, j]).max(initial=0.0))
        if moved_before <= s.still_tolerance_rad:
            raise _Failed(f"the arm had not moved ({moved_before:.4f} rad) before {what}: nothing to stop")
        still = (np.abs(positions - positions[-1]).max(axis=1) <= s.still_tolerance_rad) & \
                (velocities <= s.still_velocity_rad_s)
        moving = np.flatnonzero(~still)
        if len(moving) and moving[-1] == len(states) - 1:
            raise _Failed(f"the arm still reports {velocities[-1]:.3f} rad/s", None)
        still_from = times[moving[-1] + 1] if len(moving) else times[0]
        measured = max(arrived, still_from) - reference
        final = np.asarray(result.final_position, dtype=float)
        left = float(np.abs(trajectory.positions[-1, j] - positions[-1, j]))
        detail = (f"result 'stopped' {(arrived - reference) * 1000:+.0f} ms, arm still (within "
                  f"{s.still_tolerance_rad:g} rad, <= {s.still_velocity_rad_s:g} rad/s) from "
                  f"{(still_from - reference) * 1000:+.0f} ms after {what}; moved {moved_before:.4f} rad before, "
                  f"stopped {left:.4f} rad short of the end ({result.error})")
        if np.abs(final - positions[-1]).max() > s.still_tolerance_rad:
            raise _Failed(f"result's final_position is {np.abs(final - positions[-1]).max():.4f} rad from the "
                          "measured position", measured)
        if measured > s.max_stop_s:
            raise _Failed(detail, measured)
        return _Outcome(measured, detail)

    def _check_watchdog_stop(self) -> _Outcome:
        s, c = self.settings, self.client
        request_id, trajectory, accepted = self._start_motion(sign_toward_start=False)
        try:
            time.sleep(s.run_before_stop_s)
            last = c.heartbeats_off()
            deadline = last + s.watchdog_s
            return self._judge_stop(request_id, trajectory, accepted, deadline,
                                    f"the last heartbeat + the {s.watchdog_s:g} s watchdog")
        finally:
            c.heartbeats_on()
            time.sleep(2 * s.heartbeat_period_s)

    def _check_stop_command(self) -> _Outcome:
        request_id, trajectory, accepted = self._start_motion(sign_toward_start=True)
        time.sleep(self.settings.run_before_stop_s)
        return self._stop_and_judge(request_id, trajectory, accepted)

    def _stop_and_judge(self, request_id: str, trajectory: JointTrajectory, accepted: float,
                        result_of: Callable[[], tuple | None] | None = None) -> _Outcome:
        """Send stop now: it must be answered ok, and the command stopped (``_judge_stop``)."""
        c = self.client
        sent = time.monotonic()
        data = c.query(self.keys.stop, protocol.encode_stop("conformance check"), STOP_TIMEOUT_S)
        took = time.monotonic() - sent
        if data is None:
            outcome = self._judge_stop(request_id, trajectory, accepted, sent, "the stop query", result_of)
            raise _Failed(f"no reply to stop within {STOP_TIMEOUT_S:g} s ({outcome.detail})", outcome.measured)
        try:
            reply = protocol.decode_reply(data)
        except protocol.ProtocolError as error:
            raise _Failed(f"malformed reply to stop: {error}") from None
        outcome = self._judge_stop(request_id, trajectory, accepted, sent, "the stop query", result_of)
        if not reply.ok:
            raise _Failed(f"stop answered ok=false: {reply.error}", outcome.measured)
        outcome.detail = f"reply in {took * 1000:.0f} ms; {outcome.detail}"
        return outcome

    # -- pick_place ----------------------------------------------------------------------------------
    def _start_pick_place(self, toward_start: bool) -> tuple[str, tuple[JointTrajectory, ...], float, float]:
        """Accepted, a tiny slow pick_place of the wrist roll: pick_place_rad to the "grasp", the
        gripper closes, pick_place_rad further in the carry, the gripper opens, the retract back
        to where it began. Returns its id, its segments, when the reply came, and the direction."""
        s, c = self.settings, self.client
        c.heartbeats_on()
        q = self._arm_position()
        j = self.arm.index(MOTION_JOINT)
        direction = self._direction(q, j, toward_start)
        grasp, release = q.copy(), q.copy()
        grasp[j] += direction * s.pick_place_rad
        release[j] += 2 * direction * s.pick_place_rad
        t = s.pick_place_segment_s
        segments = (self._trajectory(q, grasp, t), self._trajectory(grasp, release, t),
                    self._trajectory(release, q, 2 * t))
        request_id = protocol.new_request_id()
        data = c.query(self.keys.pick_place, protocol.encode_pick_place(request_id, segments), TRAJECTORY_TIMEOUT_S)
        what = (f"a valid pick_place ({s.pick_place_rad:g} + {s.pick_place_rad:g} rad of {MOTION_JOINT} and back, "
                f"{4 * t:g} s)")
        if data is None:
            raise _Failed(f"no reply within {TRAJECTORY_TIMEOUT_S:g} s to {what}")
        try:
            answer = protocol.decode_pick_place_answer(data)
        except protocol.ProtocolError as error:
            self._stop_quietly("conformance: unreadable reply")
            raise _Failed(f"malformed reply to {what}: {error}") from None
        if not answer.ok:
            raise _Failed(f"{what} was refused: {answer.error}")
        return request_id, segments, time.monotonic(), direction

    def _pick_place_results(self, request_id: str) -> list[tuple[float, protocol.PickPlaceResult]]:
        with self.client._cond:
            return list(self.client.pick_place_results.get(request_id, ()))

    def _one_result(self, request_id: str) -> protocol.PickPlaceResult:
        """The pick_place's one result: a second one for the same id is awaited duplicate_wait_s."""
        time.sleep(self.settings.duplicate_wait_s)
        results = self._pick_place_results(request_id)
        if len(results) != 1:
            raise _Failed(f"{len(results)} pick_place_results for one pick_place (exactly one is published): "
                          + "; ".join(f"{r.outcome} in segment {r.segment}" for _, r in results))
        return results[0][1]

    def _open_gripper(self) -> str | None:
        """Open the gripper again (after a pick_place stopped with it closed); what went wrong, or None."""
        try:
            data = self.client.query(self.keys.gripper, protocol.encode_gripper(protocol.GripperCommand(1.0)),
                                     GRIPPER_TIMEOUT_S)
            if data is None:
                return f"no reply within {GRIPPER_TIMEOUT_S:g} s to the kit's gripper open"
            reply = protocol.decode_reply(data)
        except (protocol.ProtocolError, _Failed) as error:
            return f"the kit's gripper open: {getattr(error, 'detail', error)}"
        return None if reply.ok else f"the kit's gripper open was refused: {reply.error}"

    def _check_pick_place_succeeds(self) -> _Outcome:
        s, c = self.settings, self.client
        request_id, segments, _, _ = self._start_pick_place(toward_start=False)
        planned = sum(segment.duration for segment in segments)
        wait_s = planned + 2 * GRIPPER_EVENT_S + 2.0
        if c.wait_for(lambda: c.pick_place_results.get(request_id), wait_s) is None:
            self._stop_quietly("conformance: no pick_place_result")
            problem = self._open_gripper()
            raise _Failed(f"no pick_place_result within {wait_s:.1f} s ({planned:.1f} s of motion and two gripper "
                          f"events of at most {GRIPPER_EVENT_S:g} s); the kit sent stop"
                          + (f"; {problem}" if problem else ""))
        result = self._one_result(request_id)
        if result.outcome != "succeeded":
            problem = self._open_gripper()
            raise _Failed(f"outcome {result.outcome!r} in segment {result.segment}: {result.error}"
                          + (f"; {problem}" if problem else ""))
        _, state = c.fresh_state()
        measured = state.select(self.arm)
        end = float(np.abs(measured - segments[-1].positions[-1]).max())
        reported = float(np.abs(np.asarray(result.final_position, float) - measured).max())
        ran = result.duration
        detail = (f"one pick_place_result, succeeded, segment {result.segment}, closed_on_object "
                  f"{result.closed_on_object}; {ran:.2f} s on the bridge's clock ({planned:.2f} s of motion and the "
                  f"two gripper events), ended {end:.4f} rad from the last point")
        if result.segment != 3 or result.closed_on_object is None:
            raise _Failed(f"a succeeded result must name segment 3 and say whether the gripper closed on something: "
                          f"{detail}", end)
        if ran < planned - 0.05:
            raise _Failed(f"executed in {ran:.2f} s on the bridge's clock, less than the {planned:.2f} s of motion "
                          "(were segments skipped?)", end)
        if reported > s.still_tolerance_rad:
            raise _Failed(f"result's final_position is {reported:.4f} rad from the measured position", end)
        if end > s.tracking_tolerance_rad:
            raise _Failed(detail, end)
        return _Outcome(end, detail)

    def _check_pick_place_stop(self) -> _Outcome:
        s, c = self.settings, self.client
        request_id, segments, accepted, direction = self._start_pick_place(toward_start=True)
        j = self.arm.index(MOTION_JOINT)
        # Stop in the carry, once the wrist roll is 40 % of the way through it: after the close,
        # however long a real gripper takes.
        mark = segments[1].positions[0, j] + direction * 0.4 * s.pick_place_rad

        def in_the_carry() -> bool:
            if not c.states:
                return False
            state = c.states[-1][1]
            return (state.position[state.names.index(MOTION_JOINT)] - mark) * direction >= 0

        wait_s = segments[0].duration + GRIPPER_EVENT_S + segments[1].duration
        try:
            if not c.wait_for(in_the_carry, wait_s):
                self._stop_quietly("conformance: the carry did not start")
                results = self._pick_place_results(request_id)
                raise _Failed(f"the carry was not 40 % done within {wait_s:.1f} s (segment 1, the gripper's close, "
                              "the carry); the kit sent stop"
                              + (f"; result: {results[0][1].outcome}: {results[0][1].error}" if results else ""))
            first = lambda: (c.pick_place_results.get(request_id) or [None])[0]  # noqa: E731
            outcome = self._stop_and_judge(request_id, segments[1], accepted, first)
            result = self._one_result(request_id)
            if result.segment != 2 or "segment 2" not in (result.error or ""):
                raise _Failed(f"stopped in the carry, but the result names segment {result.segment}: {result.error}",
                              outcome.measured)
            if result.closed_on_object is None:
                raise _Failed("stopped in the carry, after the close, but closed_on_object is null", outcome.measured)
        finally:
            problem = self._open_gripper()
        if problem:
            raise _Failed(problem, outcome.measured)
        outcome.detail = f"segment {result.segment} named; {outcome.detail}; the kit opened the gripper"
        return outcome

    # -- reconnection --------------------------------------------------------------------------------
    def _check_reconnection(self) -> _Outcome:
        s = self.settings
        self.client.close()
        self.client = None
        try:
            self.client = _Client(self.address, s.heartbeat_period_s)
        except Exception as error:
            raise _Failed(f"cannot open a new Zenoh session: {error}") from None
        c = self.client
        if self.wait_alive(c) is None:
            raise _Failed(f"no liveliness token within {s.connect_timeout_s:g} s after reconnecting")
        first = c.wait_for(lambda: c.states[0][0] if c.states else None, s.connect_timeout_s)
        if first is None:
            raise _Failed(f"no joint state within {s.connect_timeout_s:g} s after reconnecting")
        resumed = first - c.opened
        c.heartbeats_on()
        time.sleep(2 * s.heartbeat_period_s)
        q = self._arm_position()
        # The trivial trajectory: back to where the kit found the arm if the motion checks left it
        # elsewhere (a few hundredths of a radian, slowly), else hold still.
        home = self.start_position if self.start_position is not None else q
        distance = float(np.abs(home - q).max())
        if distance > 1e-3 and distance < 0.2:
            trajectory = self._trajectory(q, home, max(1.0, 20 * distance))
            what = f"a {distance:.3f} rad move back to where the kit found the arm"
        else:
            trajectory, what = self._hold(q), "a hold of the measured position"
        request_id = protocol.new_request_id()
        data = c.query(self.keys.trajectory, protocol.encode_trajectory(request_id, trajectory), TRAJECTORY_TIMEOUT_S)
        if data is None:
            raise _Failed(f"no reply within {TRAJECTORY_TIMEOUT_S:g} s to a trajectory after reconnecting", resumed)
        try:
            answer = protocol.decode_trajectory_answer(data)
        except protocol.ProtocolError as error:
            raise _Failed(f"malformed reply after reconnecting: {error}", resumed) from None
        if not answer.ok:
            raise _Failed(f"{what} was refused after reconnecting: {answer.error}", resumed)
        got = c.wait_for(lambda: c.results.get(request_id), trajectory.duration + 3.0)
        if got is None:
            self._stop_quietly("conformance: no result")
            raise _Failed(f"no trajectory_result within {trajectory.duration + 3.0:.1f} s after reconnecting", resumed)
        result = got[1]
        if result.outcome != "succeeded":
            raise _Failed(f"{what}: outcome {result.outcome!r}: {result.error}", resumed)
        if resumed > s.connect_timeout_s:
            raise _Failed(f"joint states resumed {resumed:.2f} s after the new session opened", resumed)
        return _Outcome(resumed, f"states resumed {resumed * 1000:.0f} ms after the new session opened; "
                                 f"{what} succeeded")


def _with_version(message: bytes, version: int) -> bytes:
    """``message`` with its header's ``"v"`` set to ``version``, everything else as it was."""
    (length,) = struct.unpack(">I", message[4:8])
    header = json.loads(message[8:8 + length])
    header["v"] = version
    text = json.dumps(header, separators=(",", ":")).encode()
    return message[:4] + struct.pack(">I", len(text)) + text + message[8 + length:]


def _decode_version_1_reply(data: bytes) -> protocol.Reply:
    """A version 1 ``reply`` (docs/zenoh_protocol.md §9: ``{"v":1,"kind":"reply","ok":..,"error":..}``),
    as a version 1 client reads it; ProtocolError saying what is wrong, e.g. a version 2 answer,
    which such a client cannot read."""
    data = bytes(data)
    if len(data) < 8 or data[:4] != protocol.MAGIC:
        raise protocol.ProtocolError(f"not an LFP message (starts {data[:8]!r})")
    (length,) = struct.unpack(">I", data[4:8])
    try:
        header = json.loads(data[8:8 + length])
    except ValueError as error:
        raise protocol.ProtocolError(f"header is not JSON: {error}") from None
    if not isinstance(header, dict):
        raise protocol.ProtocolError("header is not a JSON object")
    if header.get("v") != 1 or isinstance(header.get("v"), bool):
        raise protocol.ProtocolError(f"answered in protocol version {header.get('v')!r}'s framing, not version 1's: "
                                     "a version 1 client cannot read it (§9)")
    if header.get("kind") != "reply" or set(header) != {"v", "kind", "ok", "error"}:
        raise protocol.ProtocolError(f"not a version 1 reply (fields ok, error): {json.dumps(header)[:200]}")
    ok, error = header["ok"], header["error"]
    if not isinstance(ok, bool) or not (error is None if ok else isinstance(error, str) and error):
        raise protocol.ProtocolError(f"bad ok/error in a version 1 reply: ok={ok!r}, error={error!r}")
    return protocol.Reply(ok=ok, error=error)


__all__ = ["CHECKS", "CHECK_NAMES", "GRIPPER_CHECKS", "MOTION_CHECKS", "BridgeAddress", "CheckResult", "Settings",
           "default_arm_limits", "default_frame_size", "format_row", "format_table", "parse_bridge_url",
           "run_conformance", "table_header"]

