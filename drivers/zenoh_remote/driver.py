"""The Zenoh-remote Baxter: the driver interface, with the robot behind a bridge (docs/zenoh_protocol.md).

Everything but execution stays on this side, shared with the simulation backend: mink IK and
ruckig planning (``drivers.motion``), the camera calibration and arm removal (``calibration``).
The bridge next to the robot receives whole timed joint trajectories and gripper commands and
streams joint states; it never plans.

Nothing the bridge does can hang the caller: every query has a timeout, a result is awaited
only while the bridge's liveliness token stands (a killed bridge is noticed within about a
second), and a failure moves the driver to ERROR (``reconnect()`` brings it back once a bridge
answers again).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zenoh

from calibration.arm_removal import DEFAULT_MARGIN_PX, ArmRemover
from calibration.camera_calibration import CameraCalibration, calibrate_camera
from calibration.camera_pose import workspace_camera
from calibration.puck_locator import PuckLocator
from calibration.puck_visibility import RETRACT_CHECK, PuckVisibility
from calibration.robot_silhouette import RobotSilhouette
from calibration.table_view import undistort
from drivers.base import Lifecycle, RobotDriver
from drivers.closed_loop import carry_puck, perform_grid_action
from core.errors import (
    CommandRefusedError,
    DriverError,
    DriverTimeoutError,
    MotionError,
    NotConnectedError,
    StaleFrameError,
)
from drivers.motion.ik import ArmIK
from drivers.motion.limits import arm_joint_limits
from drivers.motion.pick_place import PickPlacePlanner
from drivers.motion.retract_cache import RetractCache
from core.types import (
    ActionOutcome,
    EmptyScene,
    GripperCommand,
    JointState,
    JointTrajectory,
    Observation,
)
from drivers.zenoh_remote import messages as wire
from drivers.zenoh_remote.errors import ProtocolError
from drivers.zenoh_remote.keys import Keys, check_robot_id
from drivers.zenoh_remote.keys import zenoh_config as default_zenoh_config
from core.grid import Action, Cell
from robots.baxter import model as baxter
from robots.workspace import DEFAULT_WORKSPACE_FILE, load_workspace

_GRIPPER_TIMEOUT_S = 3.0  # how long a bridge may take for one gripper event (docs/zenoh_protocol.md §5)


class BridgeLostError(DriverError):
    """The bridge's liveliness token went away (bridge stopped, killed or unreachable)."""


class NotServedError(DriverError):
    """The bridge does not serve this query at all (a real robot's bridge has no ``sim/*``)."""


EMPTY_SCENE_FRAMES = 8  # frames averaged into a real camera's empty scene (sensor noise)


@dataclass(frozen=True)
class ZenohConfig:
    robot_id: str = "baxter"
    endpoint: str = "tcp/127.0.0.1:7447"  # where the bridge listens (loopback by default)
    zenoh_config_file: Path | None = None  # a whole Zenoh JSON5 config instead (TLS, access control)
    workspace_file: Path = DEFAULT_WORKSPACE_FILE
    calibration_dir: Path | None = None  # None: calibrate from a simulation bridge's empty scene
    # Asked to do what a real robot's bridge cannot (clear the table for the empty scene):
    # called with what to do, returns when it is done. None: such a request is an error.
    operator: Callable[[str], None] | None = None
    start_cell: Cell = Cell(0, 0)  # where the puck is at connect (a sim bridge puts it there)
    connect_timeout_s: float = 5.0
    query_timeout_s: float = 1.0  # trajectory / camera / stop replies (docs/zenoh_protocol.md §6)
    slow_query_timeout_s: float = 10.0  # gripper and simulation queries
    result_margin_s: float = 5.0  # a trajectory's result may come this long after its duration
    placement_tolerance_m: float = 0.005  # the puck must be seen this close to the target's centre
    max_frame_age_s: float = 0.5
    # A frame younger than this on the robot's clock is the camera's latest (30 fps): while no
    # command was sent since, observing again reuses it instead of fetching it again.
    frame_period_s: float = 1.0 / 30.0
    max_state_age_s: float = 0.5
    heartbeat_period_s: float = 0.1
    arm_removal_margin_px: int = DEFAULT_MARGIN_PX

    def __post_init__(self) -> None:
        check_robot_id(self.robot_id)

    def zenoh_config(self) -> zenoh.Config:
        if self.zenoh_config_file is not None:
            return zenoh.Config.from_file(str(self.zenoh_config_file))
        host, _, port = self.endpoint.removeprefix("tcp/").rpartition(":")
        try:
            return zenoh.Config.from_json5(json.dumps(default_zenoh_config("client", int(port), host=host)))
        except ValueError as error:
            raise ValueError(f"bad Zenoh endpoint {self.endpoint!r} (expected tcp/HOST:PORT): {error}") from None


class ZenohDriver(RobotDriver):
    def __init__(self, config: ZenohConfig | None = None) -> None:
        super().__init__()
        self.config = config or ZenohConfig()
        self.keys = Keys(self.config.robot_id)
        self.workspace = load_workspace(self.config.workspace_file)
        self._session: zenoh.Session | None = None
        self._alive = threading.Event()  # the bridge's liveliness token is up
        self._lost = threading.Event()  # ... and went away since we last looked
        self._state_lock = threading.Lock()
        self._latest_state: tuple[JointState, float] | None = None  # (state, local arrival time)
        self._motion_states: list[JointState] | None = None  # states kept while a recorded motion runs
        self._motion_period_s = 0.0  # ... at most one per this much of the bridge's clock
        self._results: dict[str, wire.TrajectoryResult | wire.PickPlaceResult] = {}  # by request id
        self._result_arrived = threading.Condition(self._state_lock)
        self._stop_heartbeat = threading.Event()
        self._declared = []
        self._puck_cell = self.config.start_cell
        self._arm_after_command: tuple[np.ndarray, float] | None = None  # (position, local time)
        self._commands_sent = 0  # queries that may change the scene (all but camera frames)
        self._last_observation: tuple[int, Observation] | None = None  # (commands sent then, observation)

    # -- lifecycle -----------------------------------------------------------------------------
    def _connect(self) -> None:
        cfg = self.config
        try:
            self._session = zenoh.open(cfg.zenoh_config())
        except Exception as error:  # zenoh raises its own ZError
            raise NotConnectedError(f"cannot open a Zenoh session for {cfg.endpoint}: {error}") from None
        s, k = self._session, self.keys
        self._declared = [
            s.liveliness().declare_subscriber(k.alive, self._on_liveliness, history=True),
            s.declare_subscriber(k.joint_states, self._on_joint_state),
            s.declare_subscriber(k.trajectory_result, self._on_result(wire.decode_trajectory_result)),
            s.declare_subscriber(k.pick_place_result, self._on_result(wire.decode_pick_place_result)),
        ]
        self._heartbeat = s.declare_publisher(k.heartbeat)
        self._client_id = f"client-{s.zid()}"[:64].replace(":", "-")
        self._stop_heartbeat.clear()
        self._heartbeat_thread = threading.Thread(target=self._beat, name="lfp-heartbeat", daemon=True)
        self._heartbeat_thread.start()
        self._wait_for_bridge(cfg.connect_timeout_s)
        arm_model = baxter.load_arm_model(baxter.RIGHT_ARM_JOINTS)
        self.arm_joints = baxter.RIGHT_ARM_JOINTS
        self.limits = arm_joint_limits(self.workspace, arm_model, self.arm_joints)
        self.ik = ArmIK(arm_model, np.array(self.workspace.robot["right_untucked"]))
        self.planner = PickPlacePlanner(self.ik, self.limits, self.workspace, puck_visible=self._puck_visible)
        self.calibration = self._camera_calibration()
        if self.calibration is not None:
            silhouette = RobotSilhouette(self.calibration.info, self.calibration.pose, self.workspace.table_top_corners())
            self.arm_remover = ArmRemover(silhouette, self.calibration.background, cfg.arm_removal_margin_px)
            self.locator = PuckLocator(self.calibration, self.workspace)  # where the camera sees the puck
            self.puck_visibility = PuckVisibility(self.arm_remover, self.calibration, self.workspace)
        # Retract points chosen by the robot model's silhouette, searched once per cell and camera
        # pose per machine (with no calibration yet nothing can be searched, nor found).
        camera = "uncalibrated" if self.calibration is None else self.puck_visibility.cache_key()
        self._retract_cache = RetractCache(cfg.workspace_file, self.planner.geometry, RETRACT_CHECK, camera)
        self.planner.add_known_retracts(self._retract_cache.load())

    def _wait_for_bridge(self, timeout_s: float, since: float | None = None) -> None:
        """Until the bridge's token stands and a joint state is fresh (with ``since``: one that
        arrived after that time; after a fault, the last state may still look fresh and a dead
        bridge's token may not be withdrawn yet)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._alive.is_set() and self._fresh_state(raise_if_stale=False) is not None \
                    and (since is None or self._latest_state[1] > since):
                self._lost.clear()
                return
            time.sleep(0.01)
        what = "no liveliness token" if not self._alive.is_set() else "no joint states"
        raise NotConnectedError(f"no bridge for robot {self.config.robot_id!r} at {self.config.endpoint}: "
                                f"{what} within {timeout_s:.1f} s")

    def reconnect(self, timeout_s: float | None = None) -> None:
        """Back to ACTIVE from ERROR once a bridge answers again (e.g. after it restarted)."""
        if self.state is not Lifecycle.ERROR:
            raise NotConnectedError(f"reconnect() is for a driver in error, this one is {self.state.value}")
        self._wait_for_bridge(self.config.connect_timeout_s if timeout_s is None else timeout_s, since=time.monotonic())
        self._state, self._error = Lifecycle.ACTIVE, None

    def _recover(self) -> None:
        self._wait_for_bridge(self.config.connect_timeout_s, since=time.monotonic())

    def _close(self) -> None:
        self._stop_heartbeat.set()
        if getattr(self, "_retract_cache", None) is not None:
            self._retract_cache.save(self.planner.known_retracts())
        if self._session is not None:
            try:
                self._session.close()
            except Exception:  # closing a session whose peer vanished must not raise
                pass
            self._session = None

    def _camera_calibration(self) -> CameraCalibration | None:
        """The calibration named in the config; else one made from a simulation bridge's empty
        scene; else (a real robot, no calibration given) None: the driver connects, so that
        ``lfp calibrate`` can capture the empty scene with an operator, and refuses to look."""
        cfg = self.config
        if cfg.calibration_dir is not None:
            return CameraCalibration.load(cfg.calibration_dir)
        try:
            scene = self._sim_empty_scene()
        except NotServedError:
            return None
        info, _ = workspace_camera(self.workspace.camera)
        return calibrate_camera(scene.grid_image, scene.background, info, self.workspace)

    def _require_calibrated(self) -> None:
        if self.calibration is None:  # refused before anything moves: the driver stays active
            raise CommandRefusedError(
                f"robot {self.config.robot_id!r} has no camera calibration and its bridge cannot capture the empty "
                f"scene itself: run `lfp calibrate --driver zenoh://... --out CAL` and pass `--calibration CAL`")

    # -- what arrives from the bridge (Zenoh's threads) --------------------------------------
    def _on_liveliness(self, sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._alive.set()
        else:
            self._alive.clear()
            self._lost.set()
            with self._result_arrived:
                self._result_arrived.notify_all()

    def _on_joint_state(self, sample) -> None:
        try:
            state = wire.decode_joint_state(sample.payload.to_bytes())
        except ProtocolError:
            return  # a malformed state counts as missing (docs/zenoh_protocol.md §6)
        with self._state_lock:
            self._latest_state = (state, time.monotonic())
            kept = self._motion_states
            if kept is not None and (not kept or state.stamp - kept[-1].stamp >= self._motion_period_s):
                kept.append(state)

    def _on_result(self, decode):
        """A subscriber's callback for results that ``decode`` decodes (trajectory or pick_place)."""
        def on_result(sample) -> None:
            try:
                result = decode(sample.payload.to_bytes())
            except ProtocolError:
                return
            with self._result_arrived:
                self._results[result.id] = result
                self._result_arrived.notify_all()

        return on_result

    def _beat(self) -> None:
        for seq in itertools.count():
            if self._stop_heartbeat.wait(self.config.heartbeat_period_s):
                return
            try:
                self._heartbeat.put(wire.encode_heartbeat(wire.Heartbeat(self._client_id, seq, time.time())))
            except Exception:  # the session is closing
                return

    # -- queries ---------------------------------------------------------------------------------
    def _require_bridge(self) -> None:
        if self._lost.is_set() or not self._alive.is_set():
            raise BridgeLostError(f"the bridge for robot {self.config.robot_id!r} is gone "
                                  f"(its liveliness token {self.keys.alive} was withdrawn)")

    def _query(self, key: str, payload: bytes, timeout_s: float) -> bytes:
        self._require_bridge()
        asked = time.monotonic()
        if key != self.keys.camera:
            self._commands_sent += 1
        replies = self._session.get(key, payload=payload, timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            # The bridge never answers with an error (docs/zenoh_protocol.md §6): Zenoh does, on a timeout.
            text = reply.err.payload.to_bytes()[:200].decode("utf-8", "replace")
            if text.strip().lower() == "timeout":
                break
            raise DriverError(f"{key}: Zenoh answered with an error: {text}")
        self._require_bridge()
        if time.monotonic() < asked + min(0.5, timeout_s / 2):  # Zenoh ends a query at once when no one serves it
            raise NotServedError(f"{key}: the bridge for robot {self.config.robot_id!r} does not serve this query")
        raise DriverTimeoutError(f"{key}: no reply from the bridge within {timeout_s:.1f} s")

    @staticmethod
    def _check_reply(answer, what: str) -> None:
        if isinstance(answer, wire.Reply) and not answer.ok:
            raise CommandRefusedError(f"{what} refused by the bridge: {answer.error}")

    # -- state ---------------------------------------------------------------------------------
    def _fresh_state(self, raise_if_stale: bool = True) -> JointState | None:
        with self._state_lock:
            latest = self._latest_state
        if latest is None or time.monotonic() - latest[1] > self.config.max_state_age_s:
            if raise_if_stale:
                self._require_bridge()
                raise StaleFrameError(f"no joint state from the bridge in the last {self.config.max_state_age_s} s")
            return None
        return latest[0]

    def _bridge_now(self) -> float:
        """The bridge's clock now: the newest state's stamp plus the time since it arrived."""
        with self._state_lock:
            state, arrived = self._latest_state
        return state.stamp + (time.monotonic() - arrived)

    def _read_joint_state(self) -> JointState:
        return self._fresh_state()

    def _recording_scene(self):
        return self.workspace, self.calibration

    def _clock(self) -> float:
        return self._bridge_now()

    def arm_positions(self) -> np.ndarray:
        """Where the arm is: the newest joint state, or where the last command left it if that
        is newer (a state published before the command can still be on its way)."""
        state = self._fresh_state()
        with self._state_lock:
            arrived = self._latest_state[1]
            after = self._arm_after_command
        if after is not None and after[1] >= arrived:
            return after[0].copy()
        return state.select(self.arm_joints)

    def _await_new_states(self, count: int = 2) -> None:
        """Wait until ``count`` joint states have arrived from now on: the later ones were read
        after whatever the bridge just did (its state thread and its handlers run apart)."""
        with self._state_lock:
            since = time.monotonic()
        seen, last = 0, None
        deadline = since + self.config.max_state_age_s
        while seen < count:
            if time.monotonic() > deadline:
                self._require_bridge()
                raise StaleFrameError(f"no joint state from the bridge in the last {self.config.max_state_age_s} s")
            with self._state_lock:
                arrived = self._latest_state[1] if self._latest_state else None
            if arrived is not None and arrived > since and arrived != last:
                seen, last = seen + 1, arrived
            time.sleep(0.002)

    def _state_after_commands(self) -> JointState:
        """The newest joint state, with the arm where the last command's result left it if that
        result came after the state (a state published before the motion ended can still be on
        its way; the arm removal must mask the arm where it is)."""
        state = self._fresh_state()
        with self._state_lock:
            arrived = self._latest_state[1]
            after = self._arm_after_command
        if after is None or after[1] < arrived:
            return state
        index = {name: i for i, name in enumerate(state.names)}
        position, velocity = state.position.copy(), state.velocity.copy()
        for name, q in zip(self.arm_joints, after[0]):
            position[index[name]], velocity[index[name]] = q, 0.0
        return JointState(state.names, position, velocity, state.stamp)

    @property
    def puck_cell(self) -> Cell:
        return self._puck_cell

    def read_frame(self, max_age_s: float | None = None) -> wire.Frame:
        """The camera's latest frame; StaleFrameError if it is older than ``max_age_s``."""
        self._require_active()
        max_age = self.config.max_frame_age_s if max_age_s is None else max_age_s
        answer = wire.decode_frame_answer(self._query(self.keys.camera, wire.encode_frame_request(),
                                                      self.config.query_timeout_s))
        self._check_reply(answer, "camera frame")
        age = self._bridge_now() - answer.stamp
        if age > max_age:
            raise StaleFrameError(f"the camera frame is {age:.3f} s old (at most {max_age} s allowed)")
        return answer

    # -- hooks ---------------------------------------------------------------------------------
    def _observe(self) -> Observation:
        self._require_calibrated()
        last = self._last_observation
        if last is not None and last[0] == self._commands_sent:
            # Nothing sent since, and the robot's clock (its newest joint state) has not moved on
            # by a camera frame: that frame is still the camera's latest (the policy looks right
            # after the driver located the puck, and the next action looks again before it moves).
            with self._state_lock:
                newest = self._latest_state[0].stamp if self._latest_state else -np.inf
            if newest - last[1].stamp <= self.config.frame_period_s:
                return dataclasses.replace(last[1], image=last[1].image.copy())
        observation = self._fetch_observation()
        self._last_observation = (self._commands_sent, observation)
        return observation

    def _fetch_observation(self) -> Observation:
        # The same path as the sim's: the camera's frame, the arm removed by the robot model.
        frame = self.read_frame()
        joint_state = self._state_after_commands()
        image = undistort(self.calibration.info, self.arm_remover(frame.image, joint_state).image)
        return Observation(image=image, stamp=frame.stamp, joint_state=joint_state, raw_image=frame.image)

    def _capture_empty_scene(self) -> EmptyScene:
        try:
            return self._sim_empty_scene()
        except NotServedError:
            return self._empty_scene_with_an_operator()

    def _sim_empty_scene(self) -> EmptyScene:
        answer = wire.decode_empty_scene_answer(self._query(self.keys.sim_empty_scene, wire.encode_empty_scene_request(),
                                                            self.config.slow_query_timeout_s))
        self._check_reply(answer, "empty scene capture")
        return answer

    def _empty_scene_with_an_operator(self) -> EmptyScene:
        """A real robot's empty scene: the arm swung clear of the camera's view, the operator
        clears the table, frames averaged (the grid image) and their median (the background)."""
        ask = self.config.operator
        if ask is None:
            raise DriverError(f"the bridge for robot {self.config.robot_id!r} cannot clear the table itself: capturing "
                              "the empty scene needs an operator (`lfp calibrate` asks one)")
        self._clear_view()
        ask("take the puck and anything else off the table (the arm is clear of the camera), then confirm")
        frames = []
        for _ in range(EMPTY_SCENE_FRAMES):
            frames.append(self.read_frame().image)
            time.sleep(0.05)
        stack = np.stack(frames).astype(np.float32)
        scene = EmptyScene(grid_image=np.clip(np.rint(stack.mean(axis=0)), 0, 255).astype(np.uint8),
                           background=np.median(stack, axis=0).astype(np.uint8), stamp=self._bridge_now())
        ask("put the puck back on the grid, then confirm")
        return scene

    def _reset_puck(self, cell: Cell) -> None:
        try:
            answer = wire.decode_reply(self._query(self.keys.sim_reset_puck, wire.encode_reset_puck(cell),
                                                   self.config.slow_query_timeout_s))
        except NotServedError:  # a real robot: the arm carries the puck there from where it is seen
            self._require_calibrated()
            carry_puck(cell, self.workspace, self.config.placement_tolerance_m, self.locate_puck,
                       self._move_puck, self._clear_view)
            self._puck_cell = cell
            return
        self._check_reply(answer, f"reset_puck({cell})")
        self._puck_cell = cell
        self._await_new_states()  # the sim moved the arm too: plan from where it is now

    def _perform(self, action: Action) -> ActionOutcome:
        self._require_calibrated()
        # Closed through the camera (drivers/closed_loop.py), as in the sim: the puck is picked
        # where the camera sees it, and the outcome is where the camera sees it afterwards.
        t0 = self._bridge_now()
        outcome = perform_grid_action(action, self.grid, self.workspace, self.config.placement_tolerance_m,
                                      look=self.locate_puck, move=self._move_puck, clear_view=self._clear_view)
        self._puck_cell = outcome.cell
        return dataclasses.replace(outcome, duration_s=self._bridge_now() - t0,
                                   detail={"motion": "arm, over zenoh", **outcome.detail})

    def locate_puck(self):
        """Where the camera sees the puck now (``calibration.puck_locator.PuckSighting``)."""
        return self.locator.locate(self._observe().image)

    def _clear_view(self) -> None:
        """Swing the arm to where it hides nothing from the camera (one trajectory)."""
        motion = self.planner.clear_view_motion(self.arm_positions())
        if motion is not None:
            self._run(motion)
            self._await_new_states()  # the arm removal of the next look needs the arm's new pose

    def _move_puck(self, cell: Cell, grasp_xy, target: Cell) -> dict:
        plan = self.planner.plan(self.arm_positions(), cell, target, grasp_xy=grasp_xy)
        return {"trajectory_s": plan.duration, **self._execute_pick_place(plan)}

    def _execute_pick_place(self, plan) -> dict:
        """Run one pick-and-place plan on the robot as one ``pick_place`` message (protocol v2):
        to the grasp, close, carry, open, retract, executed by the bridge as one unit. Returns what
        the bridge reported (a detail for the outcome): whether the gripper closed on the puck and
        how long the bridge executed, on its clock."""
        segments = plan.segments()
        if self._recorder is not None:  # keep the states the bridge streams while the arm moves
            with self._state_lock:
                self._motion_states, self._motion_period_s = [], self._recorder.motion_period_s
        try:
            request_id = wire.new_request_id()
            # The gripper may take up to its 3 s timeout at each of its two events (§5 gripper).
            allowance = sum(segment.duration for segment in segments) + 2 * _GRIPPER_TIMEOUT_S
            result = self._command("pick_place", request_id, wire.encode_pick_place(request_id, segments),
                                   wire.decode_pick_place_answer, allowance)
        finally:
            with self._state_lock:
                kept, self._motion_states = self._motion_states, None
            if kept:
                self._record_motion(kept[0].names, [k.stamp for k in kept], np.stack([k.position for k in kept]))
        if result.outcome != "succeeded":
            raise MotionError(f"pick_place {request_id} {result.outcome} in segment {result.segment} "
                              f"({wire.SEGMENTS[result.segment - 1]}): {result.error}")
        return {"gripper_closed_on_puck": result.closed_on_object, "bridge_s": result.duration}

    def _send_joint_trajectory(self, trajectory: JointTrajectory) -> None:
        self._run(trajectory)

    def _run(self, trajectory: JointTrajectory) -> None:
        """Send one trajectory and wait for its result, for as long as the bridge lives."""
        request_id = wire.new_request_id()
        result = self._command("trajectory", request_id, wire.encode_trajectory(request_id, trajectory),
                               wire.decode_trajectory_answer, trajectory.duration)
        if result.outcome != "succeeded":
            raise MotionError(f"trajectory {request_id} {result.outcome}: {result.error}")

    def _command(self, kind: str, request_id: str, payload: bytes, decode_answer, duration: float):
        """Send a trajectory or pick_place request; wait for its result while the bridge's token
        stands, at most ``duration`` + result_margin_s. Refused: CommandRefusedError."""
        answer = decode_answer(self._query(getattr(self.keys, kind), payload, self.config.query_timeout_s))
        if not answer.ok:
            raise CommandRefusedError(f"{kind} refused by the bridge: {answer.error}")
        allowed = duration + self.config.result_margin_s
        deadline = time.monotonic() + allowed
        with self._result_arrived:
            while request_id not in self._results:
                if self._lost.is_set():
                    raise BridgeLostError(f"the bridge went away while executing {kind} {request_id}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DriverTimeoutError(f"no result for {kind} {request_id} within {allowed:.1f} s")
                self._result_arrived.wait(min(left, 0.05))
            result = self._results.pop(request_id)
            self._arm_after_command = (np.asarray(result.final_position, dtype=float), time.monotonic())
        return result

    def _command_gripper(self, command: GripperCommand) -> None:
        answer = wire.decode_reply(self._query(self.keys.gripper, wire.encode_gripper(command),
                                               self.config.slow_query_timeout_s))
        self._check_reply(answer, "gripper command")

    def _stop(self) -> None:
        try:
            self._query(self.keys.stop, wire.encode_stop("client stop()"), self.config.query_timeout_s)
        except DriverError:
            pass  # stopping is best effort; the bridge's watchdog stops the arm without us

    # -- the arm must leave the puck in view -----------------------------------------------------
    def _puck_visible(self, cell: Cell, arm_q: np.ndarray) -> bool:
        """Does the robot model, posed at ``arm_q``, leave the puck in ``cell`` (nearly) all in view?"""
        self._require_calibrated()
        return self.puck_visibility.visible_with_arm(cell, self._fresh_state(), self.arm_joints, arm_q)

    def describe(self) -> dict:
        cal = self.calibration
        camera = (None if cal is None else
                  cal.camera_description(self.workspace, str(self.config.calibration_dir or "calibrated at connect")))
        return {"backend": "zenoh", "robot_id": self.config.robot_id, "endpoint": self.config.endpoint,
                "robot_in_images": "removed: robot model + calibrated camera + background (calibration/arm_removal.py)",
                "camera": camera}
