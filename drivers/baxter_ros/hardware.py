"""Baxter's hardware interface over ROS 1: what ``lfp bridge --backend baxter`` serves.

Every ``Hardware`` method maps to Baxter's own topics (``lfp_baxter.drivers.baxter_ros.topics``):

* ``joint_state`` — the latest ``/robot/joint_states``; one older than ``state_timeout_s`` is a
  fault (the robot, or the link to it, is gone);
* ``camera_frame`` — the latest ``sensor_msgs/Image`` of the overhead camera, paired with the
  joint state nearest its stamp; after a motion, only a frame taken after the motion ended;
* ``follow`` — a ``control_msgs/FollowJointTrajectory`` goal, cancelled (and the arm held) as soon
  as ``keep_going()`` says False: the bridge's watchdog and ``stop`` end it within ~20 ms;
* ``gripper`` — an ``EndEffectorCommand`` ``go`` with its sequence number, done when the state
  echoes that number and is no longer ``moving``; ``gripping`` is whether it holds something;
* ``stop`` — cancel the goal and send one ``JointCommand`` in ``POSITION_MODE`` at the measured
  position (the robot holds there once commands stop coming);
* ``fault`` — ``/robot/state`` (disabled, e-stop, error); stale joint states, a silent topic;
* ``recover`` — waits for the operator to release the e-stop and enable the robot (the bridge
  never enables a robot itself), then opens the gripper and moves the arm slowly to the rest
  position the driver asks for.

A real Baxter has no ``reset_puck`` nor ``empty_scene``: the stand-in's extras add them
(``stand_in.extras``). Messages become the stack's types in ``conversions``; a restarted
rosmaster learns this node again through ``master_watch``.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lfp_baxter.core.errors import DriverError, DriverTimeoutError, StaleFrameError
from lfp_baxter.core.types import GripperCommand, JointState, JointTrajectory
from lfp_baxter.drivers.baxter_ros.conversions import image_to_rgb, trajectory_goal
from lfp_baxter.drivers.baxter_ros.master_watch import MasterWatch
from lfp_baxter.drivers.baxter_ros.messages import baxter_core_msgs, control_msgs
from lfp_baxter.drivers.baxter_ros.rest_move import move_to_rest
from lfp_baxter.drivers.baxter_ros.ros_python import import_ros, init_node
from lfp_baxter.drivers.baxter_ros.silence import TopicSilence
from lfp_baxter.drivers.baxter_ros.topics import BaxterTopics
from lfp_baxter.drivers.grid_arm.motion.limits import shipped_arm_joint_limits
from lfp_baxter.drivers.hardware import CameraFrame, Fault, Hardware, check_positive
from lfp_baxter.robots.baxter import model as baxter
from lfp_baxter.robots.viewer_urdf import viewer_urdf_path

__all__ = ["BaxterRosConfig", "BaxterRosHardware"]

log = logging.getLogger("baxter_ros")


@dataclass(frozen=True)
class BaxterRosConfig:
    """How the bridge talks to the robot. The master is ``ROS_MASTER_URI``'s, as for any ROS node."""

    topics: BaxterTopics = field(default_factory=BaxterTopics)
    node_name: str = "lfp_baxter_bridge"
    connect_timeout_s: float = 30.0  # for the first joint state, camera frame and the action server
    state_timeout_s: float = 0.5  # a joint state older than this: the robot is not talking
    # How long to wait for a frame taken after the last motion: under the client's 1 s query
    # timeout, so that a stopped camera is the bridge's StaleFrameError, not the client's timeout.
    frame_timeout_s: float = 0.6
    frame_max_age_s: float = 0.5  # an older frame is not the camera's latest: the camera stopped
    # A topic silent this long is a fault that passes by itself (robot state, gripper state, camera).
    topic_timeout_s: float = 1.0
    gripper_timeout_s: float = 3.0
    recover_timeout_s: float = 120.0  # how long recover() waits for the operator
    goal_margin_s: float = 2.0  # a goal that has not ended this long after its duration failed
    recovery_speed: float = 0.2  # recover()'s move to rest, as a share of the velocity limits

    def __post_init__(self) -> None:
        for name in ("connect_timeout_s", "state_timeout_s", "frame_timeout_s", "frame_max_age_s", "topic_timeout_s",
                     "gripper_timeout_s",
                     "recover_timeout_s", "goal_margin_s", "recovery_speed"):
            check_positive(name, getattr(self, name))


class BaxterRosHardware(Hardware):
    """Baxter's right arm, gripper and overhead camera over ROS (see the module's docstring)."""

    def __init__(self, config: BaxterRosConfig | None = None) -> None:
        self.config = config or BaxterRosConfig()
        self._robot = baxter.baxter()  # this backend drives a Baxter, always
        self._joints = self._robot.arm_joints
        # The URDF's limits from the shipped table: the bridge's workstation needs no MuJoCo.
        self._limits = shipped_arm_joint_limits(self._robot)
        self._states: deque[JointState] = deque(maxlen=200)  # 2 s at 100 Hz: for pairing frames
        self._image = None  # (stamp, msg)
        self._silence = TopicSilence(self.config.topic_timeout_s)
        self._robot_state = None
        self._gripper_state = None
        self._changed = threading.Condition()
        self._motion_ended = 0.0  # a frame must be taken after this (ROS time)
        self._results = 0  # trajectory results seen, and the robot's stamp of the latest
        self._result_stamp = 0.0
        self._sequence = 0
        self._goal_lock = threading.Lock()
        self._rospy = None
        self._master_watch = MasterWatch()

    # -- what the robot is ---------------------------------------------------------------------
    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self._joints

    robot = property(lambda self: self._robot)
    limits = property(lambda self: self._limits)

    def robot_urdf(self):
        return viewer_urdf_path(self._robot)

    def describe(self) -> dict:
        return {"backend": "baxter_ros", "camera": self.config.topics.camera}

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        if self._rospy is not None:
            return
        rospy = self._rospy = import_ros()
        # ROS's Python packages exist only where the ros extra is; this module is imported without
        # them (the bridge's install imports it before it talks to any robot).
        import actionlib
        from actionlib_msgs.msg import GoalStatusArray
        from sensor_msgs.msg import Image, JointState as RosJointState

        m, c, t = baxter_core_msgs(), control_msgs(), self.config.topics
        self._msgs, self._control = m, c
        # actionlib's SimpleActionClient logs an error for every status update of a goal it has
        # finished with once the next is sent (one goal after another is how this is used).
        logging.getLogger("rosout").addFilter(
            lambda record: "goal handle that we're not tracking" not in record.getMessage())
        try:
            init_node(rospy, self.config.node_name, anonymous=True, disable_signals=True)
        except rospy.exceptions.ROSException as error:
            if "already" not in str(error):
                raise DriverError(f"cannot start the ROS node: {error}") from None

        def watched(topic, message_type, attribute, **options):  # the latest kept, its silence watched
            return rospy.Subscriber(topic, message_type, self._keep_latest(attribute, topic), **options)

        self._subscribers = [
            rospy.Subscriber(t.joint_states, RosJointState, self._on_joint_state, queue_size=20, tcp_nodelay=True),
            watched(t.camera, Image, "_image", queue_size=1, buff_size=2 ** 24, tcp_nodelay=True),
            rospy.Subscriber(t.robot_state, m.AssemblyState, self._keep_latest("_robot_state"), queue_size=2),  # silence.py
            watched(t.gripper_state, m.EndEffectorState, "_gripper_state", queue_size=10, tcp_nodelay=True),
            # The action server's status (5 Hz from actionlib): silent, the server is gone or hangs.
            watched(t.trajectory_action + "/status", GoalStatusArray, "_action_status", queue_size=2),
            # The action's results again, for their stamps: when the robot ended the motion, on its clock.
            rospy.Subscriber(t.trajectory_action + "/result", c.FollowJointTrajectoryActionResult, self._on_result,
                             queue_size=10, tcp_nodelay=True),
        ]
        self._joint_command = rospy.Publisher(t.joint_command, m.JointCommand, queue_size=2, tcp_nodelay=True)
        self._gripper_command = rospy.Publisher(t.gripper_command, m.EndEffectorCommand, queue_size=2,
                                                tcp_nodelay=True)
        self._action = actionlib.SimpleActionClient(t.trajectory_action, c.FollowJointTrajectoryAction)
        self._master_watch.start(rospy)  # a restarted rosmaster would not know this node
        deadline = time.monotonic() + self.config.connect_timeout_s
        if not self._action.wait_for_server(rospy.Duration(self.config.connect_timeout_s)):
            raise DriverTimeoutError(f"no trajectory action server at {t.trajectory_action} within "
                                     f"{self.config.connect_timeout_s:g} s (on a real Baxter: rosrun baxter_interface "
                                     "joint_trajectory_action_server.py --limb right)")
        self._wait_for(lambda: self._states and self._image and self._robot_state and self._gripper_state,
                       max(0.1, deadline - time.monotonic()),
                       lambda: "no " + ", ".join(name for name, got in (
                           (t.joint_states, self._states), (t.camera, self._image),
                           (t.robot_state, self._robot_state), (t.gripper_state, self._gripper_state)) if not got))
        self._wait_for(lambda: self._joint_command.get_num_connections() > 0
                       and self._gripper_command.get_num_connections() > 0, max(0.1, deadline - time.monotonic()),
                       lambda: f"the robot does not listen on {t.joint_command} and {t.gripper_command}")
        if not self._gripper_state.calibrated and not self.fault():
            log.info("calibrating the gripper (it must be, once after the robot starts)")
            self._gripper("calibrate", {}, self.config.gripper_timeout_s * 2)

    def close(self) -> None:
        rospy, self._rospy = self._rospy, None
        if rospy is None:
            return
        self._master_watch.stop()
        try:
            self._action.cancel_all_goals()
            for sub in self._subscribers:
                sub.unregister()
        except Exception:  # closing never raises
            pass

    # -- what comes in ---------------------------------------------------------------------------
    def _on_joint_state(self, msg) -> None:
        state = JointState(tuple(msg.name), np.array(msg.position), np.array(msg.velocity)
                           if len(msg.velocity) == len(msg.name) else np.zeros(len(msg.name)), msg.header.stamp.to_sec())
        with self._changed:
            self._states.append(state)
            self._changed.notify_all()

    def _keep_latest(self, attribute: str, topic: str | None = None):
        """A callback that keeps the latest message in ``attribute`` and wakes whoever waits (and
        notes that ``topic`` spoke)."""
        def keep(msg) -> None:
            if topic is not None:
                self._silence.heard(topic)
            with self._changed:
                setattr(self, attribute, msg)
                self._changed.notify_all()
        return keep

    def _on_result(self, msg) -> None:
        with self._changed:
            self._results += 1
            self._result_stamp = msg.header.stamp.to_sec()
            self._changed.notify_all()

    def _wait_for(self, ready, timeout_s: float, what) -> None:
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not ready():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DriverTimeoutError(f"{what() if callable(what) else what} within {timeout_s:g} s")
                self._changed.wait(min(left, 0.05))

    # -- state ---------------------------------------------------------------------------------
    def clock(self) -> float:
        return self._rospy.get_time() if self._rospy is not None else time.time()

    def joint_state(self) -> JointState:
        if not self._states:
            raise DriverError("no joint state from the robot yet")
        state = self._states[-1]
        age = self.clock() - state.stamp
        if age > self.config.state_timeout_s:
            raise StaleFrameError(f"the latest joint state on {self.config.topics.joint_states} is {age:.2f} s old "
                                  f"(more than {self.config.state_timeout_s:g} s): the robot is not publishing")
        return state

    def _moved_until(self, stamp: float) -> None:
        """The scene changed until ``stamp`` (the robot's clock): frames taken before it are not
        served, and this returns once a joint state stamped after it has come (one already on
        its way may show the arm before it stopped)."""
        self._motion_ended = stamp
        self._wait_for(lambda: self._states and self._states[-1].stamp >= stamp, self.config.state_timeout_s,
                       lambda: f"no joint state on {self.config.topics.joint_states} after the last command")

    def _state_near(self, stamp: float) -> JointState:
        """The joint state nearest ``stamp`` among those since the last motion ended (the arm at
        rest where it ended: one from before may show it on its way)."""
        with self._changed:
            states = [s for s in self._states if s.stamp >= self._motion_ended] or list(self._states)
        return min(states, key=lambda s: abs(s.stamp - stamp))

    def camera_frame(self) -> CameraFrame:
        t, config = self.config.topics, self.config
        after = self._motion_ended

        def fresh() -> bool:
            msg = self._image
            stamp = msg.header.stamp.to_sec() if msg is not None else -1.0
            return stamp >= after and self.clock() - stamp <= config.frame_max_age_s

        try:
            self._wait_for(fresh, config.frame_timeout_s, "")
        except DriverTimeoutError:
            msg = self._image
            age = f"{self.clock() - msg.header.stamp.to_sec():.2f} s old" if msg is not None else "none yet"
            raise StaleFrameError(f"no frame on {t.camera} younger than {config.frame_max_age_s:g} s and taken after "
                                  f"the last motion within {config.frame_timeout_s:g} s (the latest: {age})") from None
        msg = self._image
        stamp = msg.header.stamp.to_sec()
        # A frame's joint state: the nearest, or (once the arm is at rest after a motion) any
        # from then on: the newest is the one its stamp was taken at within the states' period.
        self._wait_for(lambda: self._states[-1].stamp >= stamp, self.config.state_timeout_s,
                       lambda: f"no joint state after the frame's stamp on {t.joint_states}")
        return CameraFrame(image_to_rgb(msg), stamp, self._state_near(stamp), key=(msg.header.seq, stamp))

    def fault(self) -> Fault | None:
        """What the robot says (e-stop, error, disabled) needs its operator; a topic that went
        quiet (no /robot/state, stale joint states) passes by itself once it comes back."""
        state = self._robot_state
        if state is None:
            return Fault.transient(f"no {self.config.topics.robot_state} from the robot")
        if state.stopped:
            button = {1: "pressed (release it, then reset and enable the robot)",
                      3: "released, the robot still stopped (reset and enable it)"}.get(
                state.estop_button, "asserted (release it, then reset and enable the robot)")
            return Fault.operator(f"e-stop {button}")
        if state.error:
            return Fault.operator(f"the robot reports an error ({self.config.topics.robot_state}): clear it at the "
                                  "robot, then reset and enable it (rosrun baxter_tools enable_robot.py -r, then -e)")
        if not state.enabled:
            return Fault.operator("the robot is disabled (enable it: rosrun baxter_tools enable_robot.py -e)")
        quiet = self._silence.first_silent()
        if quiet is not None:
            return Fault.transient(quiet)
        try:
            self.joint_state()
        except DriverError as error:
            return Fault.transient(str(error))
        return None

    # -- commands ------------------------------------------------------------------------------
    def follow(self, trajectory: JointTrajectory, keep_going=None) -> bool:
        import actionlib  # the ros extra's (see open)

        status = actionlib.GoalStatus
        state = self._robot_state
        if state is not None and state.stopped:  # refused here: a stopped robot's server may take long to abort
            raise DriverError(f"the trajectory was not sent: {self.fault()}")
        with self._goal_lock:
            results_before = self._results
            self._action.send_goal(trajectory_goal(self._control.FollowJointTrajectoryGoal, trajectory))
            deadline = time.monotonic() + trajectory.duration + self.config.goal_margin_s
            try:
                while True:
                    if self._action.wait_for_result(self._rospy.Duration(0.01)):
                        break
                    if keep_going is not None and not keep_going():
                        self.stop()
                        return False
                    if time.monotonic() > deadline:
                        self.stop()
                        raise DriverTimeoutError(f"the trajectory goal did not end within "
                                                 f"{trajectory.duration + self.config.goal_margin_s:.2f} s")
                state = self._action.get_state()
                if state == status.SUCCEEDED:
                    return True
                if state == status.PREEMPTED:
                    return False
                result = self._action.get_result()
                why = (result.error_string if result is not None and result.error_string
                       else self._action.get_goal_status_text())
                raise DriverError(f"the trajectory failed ({status.to_string(state)}): {self.fault() or why}")
            finally:
                self._ended_with_result(results_before)

    def _ended_with_result(self, results_before: int) -> None:
        """The motion ended when the robot stamped its result (its clock: a camera frame taken
        after that shows where it ended); the stamp of now where no result came (a cancel)."""
        try:
            self._wait_for(lambda: self._results > results_before, 0.2, "")
            ended = self._result_stamp
        except DriverTimeoutError:
            ended = self.clock()
        self._moved_until(ended)

    def gripper(self, command: GripperCommand) -> bool:
        if not self._gripper_state.calibrated and not self.fault():
            # The robot restarted since open (its gripper forgets its calibration): calibrate again.
            log.warning("the gripper is no longer calibrated (the robot restarted?): calibrating it")
            self._gripper("calibrate", {}, self.config.gripper_timeout_s * 2)
        state = self._gripper("go", {"position": 100.0 * command.position}, self.config.gripper_timeout_s)
        self._moved_until(state.timestamp.to_sec())  # the robot's stamp of the state that says it is done
        return bool(state.gripping)

    def _gripper(self, command: str, args: dict, timeout_s: float):
        self._sequence += 1
        sequence, state = self._sequence, self._gripper_state
        self._gripper_command.publish(self._msgs.EndEffectorCommand(
            id=state.id, command=command, args=json.dumps(args), sender="lfp_bridge", sequence=sequence))
        self._wait_for(lambda: self._gripper_state.command_sequence == sequence and not self._gripper_state.moving,
                       timeout_s, f"the gripper did not finish {command!r}")
        state = self._gripper_state
        if state.error:
            reason = self.fault() or ("it is not calibrated" if not state.calibrated else "its state reports an error")
            raise DriverError(f"the gripper did not {command}: {reason}")
        return state

    def stop(self) -> None:
        if self._rospy is None:
            return
        self._action.cancel_all_goals()
        try:
            position = self.arm_position()
        except (DriverError, KeyError):
            return  # no state to hold at: the robot holds by itself once commands stop
        self._joint_command.publish(self._msgs.JointCommand(
            mode=self._msgs.JointCommand.POSITION_MODE, command=position.tolist(), names=list(self._joints)))

    def settle(self) -> None:
        """At rest once the joint states say so (the robot's goal ends with the arm still)."""
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            if np.abs(self.joint_state().velocity).max(initial=0.0) < 2e-3:
                return
            time.sleep(0.01)

    def recover(self, rest_position: np.ndarray | None = None) -> None:
        """Wait for the operator to clear the fault (release the e-stop, reset, enable), then open
        the gripper and move slowly to ``rest_position``."""
        if self.fault():
            log.warning("recover: waiting up to %g s for the operator: %s", self.config.recover_timeout_s, self.fault())
        self._wait_for(lambda: self.fault() is None, self.config.recover_timeout_s,
                       lambda: f"the robot is still in fault ({self.fault()})")
        self.gripper(GripperCommand(1.0))
        if rest_position is not None:
            move = move_to_rest(self._joints, self.arm_position(), rest_position, self._limits, self.config.recovery_speed)
            if not self.follow(move):
                raise DriverError("recover: the move to rest was stopped")
