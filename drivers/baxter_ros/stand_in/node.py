"""The stand-in's ROS node: a Baxter on a real ROS master, played by the MuJoCo simulation.

A ROS node, registered with a real ``rosmaster``, that publishes and serves the topics and the
trajectory action a Baxter has (``lfp_baxter.drivers.baxter_ros.topics``), with their message
types, backed by the simulation's physics and camera. It is the robot's side of a real Baxter
for everything above it (the bridge's ``BaxterRosHardware``, then the Zenoh client), not a
double inside the client. What the real robot enforces, it enforces:

* joint limits: a trajectory goal outside them is rejected (INVALID_GOAL), a joint command is
  clipped to them;
* the 0.2 s command timeout: a position-mode command not renewed within 0.2 s stops, the arm
  holds where it is;
* disabled and e-stop states (``/robot/state``, ``robot_state.RobotState``): nothing moves
  unless enabled; an e-stop aborts the running goal and holds the arm where it is;
* the gripper must be calibrated before use (``calibrate`` command); a ``go`` before that is
  an error in its state.

The trajectory action runs in here rather than in the SDK's ``joint_trajectory_action_server``
on the workstation, so that the simulation can run faster than real time (``realtime_factor``
0); on a real robot the SDK's server streams joint commands to the same effect. What only a
simulation can do (reset the puck, render the empty table, press the e-stop) is on the
``/baxter_stand_in`` topics (``SimTopics``), which a real robot does not have.
"""

from __future__ import annotations

import json
import logging
import threading
import time

import numpy as np

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.grid import Cell
from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.drivers.baxter_ros.conversions import rgb_to_image, ros_trajectory_to_core
from lfp_baxter.drivers.baxter_ros.messages import baxter_core_msgs, control_msgs
from lfp_baxter.drivers.baxter_ros.master_watch import MasterWatch
from lfp_baxter.drivers.baxter_ros.ros_python import import_ros, init_node
from lfp_baxter.drivers.baxter_ros.stand_in.carry_faults import CarryFaults
from lfp_baxter.drivers.baxter_ros.stand_in.robot_state import RobotState
from lfp_baxter.drivers.baxter_ros.topics import COMMAND_TIMEOUT_S, JOINT_STATE_RATE_HZ, BaxterTopics, SimTopics

__all__ = ["BaxterStandIn"]

log = logging.getLogger("baxter_stand_in")

GRIPPER_ID = 65538  # the right electric gripper's hardware id (any fixed id; the client reads it from the state)
_ROBOT_STATE_RATE_HZ = 20.0
_CAMERA_REPUBLISH_S = 0.1  # an unchanged scene is published again this often (a camera keeps streaming)


class BaxterStandIn:
    """The node. ``hardware``: an opened ``MujocoHardware``; the node owns it from ``start``."""

    def __init__(self, hardware, topics: BaxterTopics = BaxterTopics(), sim_topics: SimTopics = SimTopics(),
                 joint_state_rate_hz: float = JOINT_STATE_RATE_HZ, camera_rate_hz: float = 30.0,
                 gripper_calibrated: bool = False) -> None:
        self.hardware = hardware
        self.topics, self.sim_topics = topics, sim_topics
        self.joint_state_rate_hz, self.camera_rate_hz = joint_state_rate_hz, camera_rate_hz
        self._msgs, self._control = baxter_core_msgs(), control_msgs()
        self._stop = threading.Event()
        self.state = RobotState(self._msgs.AssemblyState)  # as /robot/state reports it
        # The gripper's, as its state topic reports it.
        self.gripper = {"calibrated": bool(gripper_calibrated), "moving": False, "gripping": False, "error": False,
                        "position": 100.0, "command": "", "sender": "", "sequence": 0}
        self._position_command: tuple[float, np.ndarray] | None = None  # (wall time, target)
        self._moving = threading.Lock()  # one motion at a time: a goal or a position command
        self._threads: list[threading.Thread] = []
        self._scene_changed = threading.Event()  # a command ended: the camera takes a frame at once
        self.carry_faults = CarryFaults(self.inject, hardware)
        self._rospy = None
        self._master_watch = MasterWatch()

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self, node_name: str = "baxter_stand_in") -> None:
        rospy = import_ros()
        # ROS's Python packages exist only where the ros extra is: imported here, so that this
        # module (and the command's parser, which imports it) loads without them.
        import actionlib
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import Bool, Empty, String

        init_node(rospy, node_name, anonymous=False, disable_signals=True)
        m, t = self._msgs, self.topics
        self._rospy = rospy
        self._pub_joints = rospy.Publisher(t.joint_states, JointState, queue_size=10)
        self._pub_state = rospy.Publisher(t.robot_state, m.AssemblyState, queue_size=2, latch=True)
        self._pub_gripper = rospy.Publisher(t.gripper_state, m.EndEffectorState, queue_size=10)
        self._pub_image = rospy.Publisher(t.camera, Image, queue_size=2)
        self._pub_reply = rospy.Publisher(self.sim_topics.reply, String, queue_size=20)
        self._pub_sim_images = rospy.Publisher(self.sim_topics.images, Image, queue_size=4)
        self._JointState, self._Image, self._String = JointState, Image, String
        rospy.Subscriber(t.joint_command, m.JointCommand, self._on_joint_command, queue_size=10)
        rospy.Subscriber(t.gripper_command, m.EndEffectorCommand, self._on_gripper_command, queue_size=10)
        rospy.Subscriber(t.set_super_enable, Bool, self._on_enable, queue_size=2)
        rospy.Subscriber(t.set_super_reset, Empty, self._on_reset, queue_size=2)
        rospy.Subscriber(self.sim_topics.request, String, self._on_sim_request, queue_size=10)
        self._action = actionlib.SimpleActionServer(t.trajectory_action, self._control.FollowJointTrajectoryAction,
                                                    execute_cb=self._execute_goal, auto_start=False)
        self._action.start()
        # A stalled server (drop:trajectory_action) says nothing: actionlib's 5 Hz status stops too.
        status, publish_status = self._action.action_server.status_pub, self._action.action_server.status_pub.publish
        status.publish = lambda msg: None if "trajectory_action" in self.state.dropped else publish_status(msg)
        for name, loop in (("joint-states", self._joint_state_loop), ("camera", self._camera_loop),
                           ("robot-state", self._robot_state_loop), ("position-mode", self._position_loop)):
            thread = threading.Thread(target=loop, name=f"stand-in-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        self._publish_robot_state()
        self._master_watch.start(rospy)  # a restarted rosmaster would not know this node
        log.info("Baxter stand-in up: %s (the simulation behind Baxter's topics)", rospy.get_name())

    def is_shutdown(self) -> bool:
        """Has the node been told to stop (``signal_shutdown``, or by ROS)?"""
        return self._rospy.is_shutdown()

    def signal_shutdown(self, reason: str) -> None:
        """Tell the node to stop; ``shutdown`` then stops it."""
        self._rospy.signal_shutdown(reason)

    def shutdown(self) -> None:
        self._stop.set()
        self._master_watch.stop()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._rospy.signal_shutdown("stand-in stopped")
        self.hardware.close()

    # -- what the robot publishes ----------------------------------------------------------------
    def _now(self):
        return self._rospy.Time.from_sec(time.time())

    def _joint_state_loop(self) -> None:
        period = 1.0 / self.joint_state_rate_hz
        next_time = time.monotonic()
        while not self._stop.is_set():
            if "joint_states" not in self.state.dropped:
                stamp = self._now()  # before the read: a state stamped after a result was read after it
                state = self.hardware.joint_state()
                msg = self._JointState(name=list(state.names), position=state.position.tolist(),
                                       velocity=state.velocity.tolist(), effort=[])
                msg.header.stamp = stamp
                self._pub_joints.publish(msg)
            next_time += period
            time.sleep(max(0.0, next_time - time.monotonic()))
            if time.monotonic() - next_time > 0.5:  # fell far behind (a long render): start again from now
                next_time = time.monotonic()

    def _camera_loop(self) -> None:
        """Frames at ``camera_rate_hz`` at most, and one at once when a command has ended (a
        camera streams anyway; the simulation, faster than real time, would otherwise make the
        client wait a frame period for the scene a command left)."""
        last_key, last_sent = object(), 0.0
        while not self._stop.is_set():
            self._scene_changed.clear()
            started = time.monotonic()
            if self._moving.locked() and self.hardware.realtime_factor == 0:
                # Faster than real time, a camera could not follow the motion anyway: the frames
                # worth taking are the ones a command leaves, taken the moment it ends.
                self._scene_changed.wait(0.1)
                continue
            try:
                taken = self._now()
                frame = self.hardware.camera_frame()
            except DriverError as error:
                log.warning("camera: %s", error)
                time.sleep(0.1)
                continue
            if "camera" not in self.state.dropped and (frame.key != last_key
                                                       or started - last_sent >= _CAMERA_REPUBLISH_S):
                self._pub_image.publish(rgb_to_image(self._Image, frame.image, taken, "overhead_camera"))
                last_key, last_sent = frame.key, started
            self._scene_changed.wait(max(0.0, 1.0 / self.camera_rate_hz - (time.monotonic() - started)))

    def _robot_state_loop(self) -> None:
        while not self._stop.wait(1.0 / _ROBOT_STATE_RATE_HZ):
            self._publish_robot_state()
            self._publish_gripper_state()

    def _publish_robot_state(self) -> None:
        if "robot_state" not in self.state.dropped:
            self._pub_state.publish(self.state.message())

    def _publish_gripper_state(self) -> None:
        if "gripper_state" in self.state.dropped:
            return
        g, enabled = self.gripper, self.state.enabled
        msg = self._msgs.EndEffectorState(
            timestamp=self._now(), id=GRIPPER_ID, enabled=int(enabled), calibrated=int(g["calibrated"]),
            ready=int(enabled and not g["moving"]), moving=int(g["moving"]), gripping=int(g["gripping"]),
            missed=0, error=int(g["error"]), reverse=0, position=float(g["position"]), force=0.0,
            state=json.dumps({"calibrated": g["calibrated"]}), command=g["command"], command_sender=g["sender"],
            command_sequence=g["sequence"])
        self._pub_gripper.publish(msg)

    # -- what it is commanded --------------------------------------------------------------------
    def _execute_goal(self, goal) -> None:
        Result = self._control.FollowJointTrajectoryResult
        limits = self.hardware.limits
        try:
            trajectory = ros_trajectory_to_core(goal.trajectory, tuple(self.hardware.arm_joint_names))
            outside = (trajectory.positions < limits.lower - 1e-9) | (trajectory.positions > limits.upper + 1e-9)
            if outside.any():
                joint = trajectory.joint_names[int(np.argwhere(outside)[0][1])]
                raise ValueError(f"the trajectory leaves {joint}'s position limits")
            start_error = float(np.abs(self.hardware.arm_position() - trajectory.positions[0]).max())
            if start_error > 0.05:  # the SDK's server starts from where the arm is; a jump this big is refused
                raise ValueError(f"the trajectory starts {start_error:.3f} rad from the arm's position")
        except ValueError as error:
            self._action.set_aborted(Result(error_code=Result.INVALID_GOAL, error_string=str(error)), str(error))
            return
        reason = self.state.can_move()
        if reason:
            self._action.set_aborted(Result(error_code=Result.INVALID_GOAL, error_string=reason), reason)
            return
        while "trajectory_action" in self.state.dropped:  # the action server stalled: no result, no motion
            if self._action.is_preempt_requested() or self._stop.wait(0.01):
                self._action.set_preempted(Result(error_code=Result.SUCCESSFUL, error_string="cancelled"), "cancelled")
                return
        self._position_command = None
        carrying = bool(self.gripper["gripping"])
        if carrying:
            self.carry_faults.carry_started()
        with self._moving:
            try:
                completed = self.hardware.follow(
                    trajectory,
                    keep_going=lambda: not self._action.is_preempt_requested() and self.state.can_move() is None)
                if completed:
                    self.hardware.settle()
            except DriverError as error:
                if carrying:
                    self.carry_faults.carry_ended()
                self._action.set_aborted(Result(error_code=Result.PATH_TOLERANCE_VIOLATED, error_string=str(error)),
                                         str(error))
                return
        if carrying:
            self.carry_faults.carry_ended()
        reason = self.state.can_move()
        if completed:
            self._action.set_succeeded(Result(error_code=Result.SUCCESSFUL))
        elif reason:  # stopped by the robot itself: the goal is aborted, as the SDK's server does
            self._action.set_aborted(Result(error_code=Result.PATH_TOLERANCE_VIOLATED, error_string=reason), reason)
        else:
            self._action.set_preempted(Result(error_code=Result.SUCCESSFUL, error_string="cancelled"), "cancelled")
        self._scene_changed.set()  # after the result's stamp: the next frame shows where the arm ended

    def _on_joint_command(self, msg) -> None:
        if msg.mode != self._msgs.JointCommand.POSITION_MODE:
            log.warning("joint command mode %d ignored: this stand-in serves POSITION_MODE only", msg.mode)
            return
        names = tuple(self.hardware.arm_joint_names)
        if sorted(msg.names) != sorted(names) or len(msg.command) != len(msg.names):
            log.warning("joint command for %s ignored: it must name the limb's joints %s", msg.names, names)
            return
        if self.state.can_move():
            return  # a disabled robot ignores commands
        limits = self.hardware.limits
        target = np.array([msg.command[list(msg.names).index(name)] for name in names], dtype=float)
        self._position_command = (time.monotonic(), np.clip(target, limits.lower, limits.upper))

    def _position_loop(self) -> None:
        """Position mode: the arm moves toward the latest command at half its velocity limit, and
        holds where it is once no command has come for ``COMMAND_TIMEOUT_S``."""
        limits = self.hardware.limits
        while not self._stop.wait(0.01):
            command = self._position_command
            if command is None:
                continue
            issued, target = command
            if time.monotonic() - issued > COMMAND_TIMEOUT_S:
                self._position_command = None
                continue
            here = self.hardware.arm_position()
            duration = max(0.02, float(np.max(np.abs(target - here) / (0.5 * limits.velocity))))
            zero = np.zeros((2, len(target)))
            step = JointTrajectory(tuple(self.hardware.arm_joint_names), np.array([0.0, duration]),
                                   np.vstack([here, target]), zero, zero)
            with self._moving:
                try:
                    self.hardware.follow(step, keep_going=lambda: self._position_command is command and time.monotonic()
                                         - issued <= COMMAND_TIMEOUT_S and self.state.can_move() is None)
                except DriverError as error:
                    log.warning("position command: %s", error)
            if self._position_command is command:
                self._position_command = None

    def _on_gripper_command(self, msg) -> None:
        threading.Thread(target=self._run_gripper_command, args=(msg,), daemon=True).start()

    def _run_gripper_command(self, msg) -> None:
        C, g = self._msgs.EndEffectorCommand, self.gripper
        g.update(command=msg.command, sender=msg.sender)
        try:
            if not self.state.enabled or self.state.stopped:
                g["error"] = True
            elif msg.command == C.CMD_CALIBRATE:
                g.update(moving=True, error=False)
                self.hardware.gripper(GripperCommand(1.0))
                g.update(calibrated=True, position=100.0, gripping=False)
            elif msg.command in (C.CMD_GO, C.CMD_GRIP, C.CMD_RELEASE):
                if not g["calibrated"]:
                    g["error"] = True  # the real gripper will not move before it is calibrated
                else:
                    if msg.command == C.CMD_GO:
                        position = float(json.loads(msg.args or "{}").get("position", 100.0))
                    else:
                        position = 0.0 if msg.command == C.CMD_GRIP else 100.0
                    g.update(moving=True, error=False)
                    holding = self.hardware.gripper(GripperCommand(min(max(position, 0.0), 100.0) / 100.0))
                    g.update(gripping=bool(holding), position=position)
            elif msg.command == C.CMD_CLEAR_CALIBRATION:
                g["calibrated"] = False
        except DriverError as error:
            log.warning("gripper: %s", error)
            g["error"] = True
        finally:
            g["moving"] = False
            g["sequence"] = msg.sequence
            self._publish_gripper_state()
            self._scene_changed.set()

    def _on_enable(self, msg) -> None:
        self.state.enable(bool(msg.data))
        self._publish_robot_state()

    def _on_reset(self, msg) -> None:
        self.state.reset()
        self._publish_robot_state()

    # -- what only a simulation does -------------------------------------------------------------
    def _on_sim_request(self, msg) -> None:
        threading.Thread(target=self._run_sim_request, args=(msg.data,), daemon=True).start()

    def _run_sim_request(self, text: str) -> None:
        request_id = None
        try:
            request = json.loads(text)
            request_id, op = request["id"], request["op"]
            if op == "reset_puck":
                arm = request.get("arm_position")
                with self._moving:
                    self.hardware.reset_puck(Cell(*request["cell"]), None if arm is None else np.array(arm))
                self.gripper.update(gripping=False, position=100.0)
            elif op == "empty_scene":
                scene = self.hardware.empty_scene()
                stamp = self._now()
                for name, image in (("grid", scene.grid_image), ("background", scene.background)):
                    self._pub_sim_images.publish(rgb_to_image(self._Image, image, stamp, f"{request_id}/{name}"))
            elif op == "inject":
                self.inject(request["fault"])
            else:
                raise ValueError(f"unknown request {op!r}")
            reply = {"id": request_id, "ok": True, "stamp": time.time()}
            self._scene_changed.set()
        except Exception as error:  # every request gets its one reply, whatever went wrong
            reply = {"id": request_id, "ok": False, "error": f"{type(error).__name__}: {error}"}
        self._pub_reply.publish(self._String(data=json.dumps(reply)))

    def inject(self, fault: str) -> None:
        """Press or release the e-stop, disable the robot, drop or restore a topic, as told:
        ``estop``, ``release_estop``, ``disable``, ``error``, ``drop:joint_states``, ``restore:camera``;
        ``estop_in_carry:0.3``, ``in_carry:0.3 FAULT`` and ``drop_for:TOPIC:S`` are timed
        (``carry_faults``); ``reset`` and ``enable`` are the operator's (``enable_robot.py -r`` /
        ``-e``), ``puck:X,Y`` too (the puck put back on the grid, the gripper emptied);
        ``realtime:F`` sets the simulation's pace."""
        if self.carry_faults.handles(fault):
            self.carry_faults.take(fault)
            return
        kind, _, value = fault.partition(":")
        if kind == "puck":
            try:
                cell = Cell(*(int(v) for v in value.split(",")))
            except (TypeError, ValueError):
                raise ValueError(f"puck needs a cell X,Y, got {value!r}") from None
            with self._moving:
                self.hardware.reset_puck(cell, None)
            self.gripper.update(gripping=False, position=100.0)
            return
        if kind in ("reset", "enable"):
            self.state.reset() if kind == "reset" else self.state.enable(True)
            self._publish_robot_state()
            return
        if kind == "realtime":
            number = float(value)
            if not number >= 0:
                raise ValueError(f"{kind} needs a number >= 0, got {value!r}")
            self.hardware.realtime_factor = number
            return
        if self.state.apply(fault):
            self.hardware.stop()  # brakes on: the arm holds where it is
        log.warning("fault injected: %s", fault)
        self._publish_robot_state()
