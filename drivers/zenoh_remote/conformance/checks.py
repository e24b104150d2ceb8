"""The checks, one record each, in the order they run: the one list every other name derives from."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from lfp_baxter.drivers.zenoh_remote.conformance import (
    camera_latency,
    envelope_refusals,
    gripper_motion,
    moving,
    pick_place,
    reconnection,
    refusals,
    replies,
    stopping,
    streams,
    tracking,
)
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Kit, Outcome
from lfp_baxter.drivers.zenoh_remote.conformance.settings import Settings

GROUPS = ("always", "motion", "gripper")


@dataclass(frozen=True)
class Check:
    """One check: its name, what it checks, the unit of its figure, its limit (a format string
    over ``Settings``' fields), its group and the function that runs it.

    ``group``: "motion" moves a conforming arm (skipped by ``--no-motion``); "gripper" moves its
    arm and closes and opens its gripper (skipped by ``--no-motion`` and by ``--no-gripper``);
    "always" runs unless left out by name.
    """

    name: str
    what: str
    unit: str
    limit: str
    group: str
    run: Callable[[Kit], Outcome]

    def __post_init__(self) -> None:
        if self.group not in GROUPS:
            raise ValueError(f"check {self.name}: group {self.group!r} is not one of {GROUPS}")

    @property
    def moves_arm(self) -> bool:
        return self.group in ("motion", "gripper")

    @property
    def moves_gripper(self) -> bool:
        return self.group == "gripper"

    def limit_text(self, settings: Settings) -> str:
        return self.limit.format(**asdict(settings))


_UNMOVED = "moved <= {unmoved_tolerance_rad:g} rad"
_STOPPED = "<= {max_stop_s:g} s"
_TRACKED = "rms<={max_tracking_rms_rad:g} max<={max_tracking_error_rad:g} end<={tracking_tolerance_rad:g}"

CHECKS: tuple[Check, ...] = (
    Check("bridge_alive", "liveliness token lfp/<id>/bridge/alive declared",
          "s", "<= {connect_timeout_s:g} s", "always", streams.bridge_alive),
    Check("joint_state_rate", "joint states: rate (of new stamps, if the clock runs), every arm joint, stamps never "
          "going back, all well formed", "Hz", ">= {min_state_rate_hz:g} Hz", "always", streams.joint_state_rate),
    Check("status_stream", "status published at least once a second, not in fault",
          "s", "gap <= {max_status_gap_s:g} s", "always", streams.status_stream),
    Check("camera_frame", "latest frame: age on the bridge's clock, size, rgb8",
          "s", "age <= {max_frame_age_s:g} s", "always", streams.camera_frame),
    Check("refuse_position_limit", "a trajectory beyond a position limit is refused, nothing moves",
          "rad", _UNMOVED, "always", refusals.refuse_position_limit),
    Check("refuse_velocity_limit", "a trajectory too fast for the velocity limit is refused, nothing moves",
          "rad", _UNMOVED, "always", refusals.refuse_velocity_limit),
    Check("refuse_point_jump", "a jump between consecutive points is refused, nothing moves",
          "rad", _UNMOVED, "always", refusals.refuse_point_jump),
    Check("refuse_start_away", "a trajectory starting away from the measured position is refused",
          "rad", _UNMOVED, "always", refusals.refuse_start_away),
    Check("refuse_pick_place_gap",
          "a pick_place whose carry does not start where segment 1 ends is refused, nothing moves",
          "rad", _UNMOVED, "always", refusals.refuse_pick_place_gap),
    Check("refuse_pick_place_limit",
          "a pick_place whose retract goes beyond a position limit is refused, nothing moves",
          "rad", _UNMOVED, "always", refusals.refuse_pick_place_limit),
    Check("refuse_gripper_below_table", "a slow trajectory within the limits taking the gripper below the table's "
          "plane is refused, nothing moves", "rad", _UNMOVED, "always", envelope_refusals.refuse_gripper_below_table),
    Check("refuse_gripper_outside_box", "a slow trajectory within the limits taking the gripper out of its box is "
          "refused, nothing moves", "rad", _UNMOVED, "always", envelope_refusals.refuse_gripper_outside_box),
    Check("refuse_body_collision", "a slow trajectory within the limits driving an arm link into the robot's body "
          "is refused, nothing moves", "rad", _UNMOVED, "always", envelope_refusals.refuse_body_collision),
    Check("refuse_wrong_version", "a message of another protocol version is refused",
          "rad", _UNMOVED, "always", refusals.refuse_wrong_version),
    Check("refuse_version_1", "a version 1 message is refused in version 1's framing, saying why",
          "rad", _UNMOVED, "always", refusals.refuse_version_1),
    Check("refuse_bad_magic", "a message without the LFP magic is refused",
          "rad", _UNMOVED, "always", refusals.refuse_bad_magic),
    Check("refuse_without_heartbeat", "no heartbeat for longer than the watchdog: a trajectory is refused",
          "rad", _UNMOVED, "always", stopping.refuse_without_heartbeat),
    Check("clock_realtime", "while the arm moves, the bridge's clock runs at the wall clock's pace",
          "x", "1 +- {clock_tolerance:g} x", "motion", moving.clock_realtime),
    Check("joint_state_motion", "while the arm moves, new joint states (new stamp, new positions, or the same "
          "below an encoder's step) at the rate",
          "Hz", ">= {min_state_rate_hz:g} Hz", "motion", moving.joint_state_motion),
    Check("camera_fresh", "the frame after the arm moved is not the one before re-stamped",
          "s", "not re-stamped", "motion", moving.camera_fresh),
    Check("watchdog_stop", "heartbeats stop mid-trajectory: result 'stopped' within the limit of the last "
          "heartbeat, the arm still within 0.5 s (max_stop_s) of the watchdog's deadline",
          "s", "<= {max_watchdog_s:g} s", "motion", stopping.watchdog_stop),
    Check("stop_command", "a stop query mid-trajectory: stopped and still within the limit",
          "s", _STOPPED, "motion", stopping.stop_command),
    # What the robot does: one turn of the wrist roll run to its end, frames taken all along.
    Check("trajectory_tracking", "a trajectory run to its end: measured joint positions against the commanded ones "
          "over time (on the robot's clock, from the execution's start), and where it ended",
          "rad", _TRACKED,
          "motion", tracking.trajectory_tracking),
    Check("trajectory_timing", "the motion's duration on the robot's clock and on the wall clock against the "
          "trajectory's", "x", "1 +- {timing_tolerance:g} x", "motion", tracking.trajectory_timing),
    Check("velocity_measured", "speeds measured while the arm moves: within the commanded peak and the velocity limits",
          "rad/s", "<= {velocity_factor:g} x cmd + {velocity_noise_rad_s:g}", "motion", tracking.velocity_measured),
    Check("camera_latency", "frames against their stamps: when they show the arm where the joint states had it, "
          "as it starts and stops moving", "s", "|lag| <= {max_image_latency_s:g} s", "motion",
          camera_latency.camera_latency),
    Check("frame_age_moving", "a frame's age when delivered while the arm moves (the median)",
          "s", "<= {max_frame_age_s:g} s", "motion", camera_latency.frame_age_moving),
    Check("gripper_moves", "gripper close and open: the finger joints in the joint states move",
          "m", ">= {min_finger_travel:g} m", "gripper", gripper_motion.gripper_moves),
    Check("pick_place_succeeds", "a tiny pick_place (gripper closes, opens) runs: one result, succeeded, segment 3",
          "rad", "end <= {tracking_tolerance_rad:g} rad", "gripper", pick_place.pick_place_succeeds),
    Check("pick_place_tracking", "that pick_place: measured joint positions against its segments over time",
          "rad", _TRACKED,
          "gripper", tracking.pick_place_tracking),
    Check("pick_place_grasp", "that pick_place: the fingers close with the arm at the grasp, open at the release",
          "rad", "<= {tracking_tolerance_rad:g} rad", "gripper", gripper_motion.pick_place_grasp),
    Check("pick_place_stop", "a stop in a pick_place's carry: one result, stopped, naming segment 2; arm still",
          "s", _STOPPED, "gripper", pick_place.pick_place_stop),
    Check("reconnection", "a new session after closing the old: token, states, a trajectory succeeds",
          "s", "<= {connect_timeout_s:g} s", "always", reconnection.reconnection),
    Check("reply_time", "trajectory_reply and pick_place_reply (the median of each) within the limit of the request",
          "s", "<= {max_reply_s:g} s", "always", replies.reply_time),
)
BY_NAME = {check.name: check for check in CHECKS}
assert len(BY_NAME) == len(CHECKS), "check names are unique"

CHECK_NAMES = tuple(check.name for check in CHECKS)
# Checks that move a conforming arm (skipped by motion=False / --no-motion).
MOTION_CHECKS = tuple(check.name for check in CHECKS if check.moves_arm)
# Checks that close and open a conforming robot's gripper (skipped by gripper=False / --no-gripper).
GRIPPER_CHECKS = tuple(check.name for check in CHECKS if check.moves_gripper)


def select(only: Sequence[str] | None = None, motion: bool = True, gripper: bool = True) -> list[Check]:
    """The checks to run, in CHECKS order: ``only`` these (all by default), without those that
    move the arm (``motion`` False) or the gripper (``gripper`` False). ValueError for an
    unknown name."""
    unknown = sorted(set(only or ()) - set(BY_NAME))
    if unknown:
        raise ValueError(f"unknown check(s) {unknown}; the checks are: {', '.join(CHECK_NAMES)}")
    return [c for c in CHECKS if (only is None or c.name in only) and (motion or not c.moves_arm)
            and (gripper or not c.moves_gripper)]
