"""What the kit demands and how it moves (defaults from docs/zenoh_protocol.md §7), and the
reply timeouts a client uses (§6)."""

from __future__ import annotations

from dataclasses import dataclass

# Reply timeouts the client uses (docs/zenoh_protocol.md §6).
TRAJECTORY_TIMEOUT_S = 1.0  # pick_place too
STOP_TIMEOUT_S = 0.5
CAMERA_TIMEOUT_S = 1.0
GRIPPER_TIMEOUT_S = 5.0
GRIPPER_EVENT_S = 3.0  # §5: a bridge waits at most this long for the fingers to move


def motion_joint(arm_joints) -> str:
    """The joint the kit moves: the arm's last, its wrist roll on every arm of the catalogue
    (Baxter's right_w2, the Panda's panda_joint7, the SO-101's wrist_roll): turning it turns the
    gripper about its own axis and carries nothing toward the table or the body."""
    return tuple(arm_joints)[-1]


@dataclass(frozen=True)
class Settings:
    """What the kit demands and how it moves; defaults from docs/zenoh_protocol.md §7."""

    connect_timeout_s: float = 5.0  # for the liveliness token and the first joint state
    state_window_s: float = 2.0  # joint states and status are counted over this long
    min_state_rate_hz: float = 50.0  # the protocol's >= 50 Hz, of distinct states
    rate_slack: float = 0.1  # ... measured over a second: it may read 10 % low (45 Hz), e.g. a simulation's
    #                          clock stepping 20 ms at a time, sampled at 50 Hz, repeats a stamp now and then
    max_status_gap_s: float = 1.2  # status at least once a second, plus jitter
    max_frame_age_s: float = 0.5
    watchdog_s: float = 0.3  # the protocol's heartbeat watchdog
    max_watchdog_s: float = 0.4  # the result 'stopped' within this of the last heartbeat (0.3 s, the
    #                              bridge's 20 ms check, transit): a watchdog of 0.45 s fails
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
    dwell_s: float = 0.5  # refused commands hold the arm still this long before anything else:
    #                       5 x the reply limit, for the kit to see an acceptance and send stop
    refusal_watch_s: float = 0.4  # a refused command's arm is watched this long past when a wrongly
    #                               executed one would start moving (past its dwell)
    max_reply_s: float = 0.1  # trajectory_reply / pick_place_reply within 100 ms of the request (§5)
    clock_tolerance: float = 0.15  # while the arm moves, the bridge's clock runs 1 +- this x the wall clock
    observe_motion_s: float = 1.0  # clock_realtime, joint_state_motion, camera_fresh: a motion watched this long
    pick_place_rad: float = 0.025  # segments 1 and 2 each turn the wrist roll this much; 3 turns it back
    pick_place_segment_s: float = 0.8  # ... each in this long (the retract in twice this)
    tracking_tolerance_rad: float = 0.01  # a succeeded pick_place ends this close to its last point
    duplicate_wait_s: float = 0.3  # after a result, a second one for the same id is awaited this long
    # What the robot does (tracking, timing, velocity, camera): one turn of the wrist roll run to its end.
    watch_rad: float = 0.06  # the turn ...
    watch_s: float = 2.0  # ... in this long (peak 0.047 rad/s)
    frames_before_s: float = 0.5  # frames asked for this long with the arm at rest before the turn ...
    frames_after_s: float = 1.0  # ... and after its result (well past the latency limit)
    frame_period_s: float = 0.05  # frames asked for at most this often
    max_tracking_rms_rad: float = 0.006  # measured against commanded over the motion: RMS of the worst joint ...
    max_tracking_error_rad: float = 0.015  # ... and the largest error (a Baxter's elastic joints lag a little)
    timing_tolerance: float = 0.2  # the motion lasts 1 +- this x its trajectory's duration, robot and wall clock
    velocity_factor: float = 1.3  # measured speeds <= this x the commanded peak (and the velocity limit) ...
    velocity_noise_rad_s: float = 0.01  # ... plus this, for a real arm's noise
    velocity_window_s: float = 0.1  # speeds measured over this long (a real encoder's noise averaged)
    max_image_latency_s: float = 0.2  # frames show the arm where the joint states had it this long before their stamp
    pixel_threshold: int = 25  # a pixel changed: a channel differs by more than this (a real camera's noise is less)
    min_changed_pixels: int = 20  # a frame differs from another: more pixels changed than this
    min_finger_travel: float = 0.003  # commanded to close or open, a finger joint moves at least this (m)
    finger_act_share: float = 0.07  # in a pick_place the fingers act once they have moved this share of
    #                                 their travel, closed to open (Baxter's: 1.5 mm of 20.8, half the above)
    gripper_settle_s: float = 0.3  # after a gripper reply, the fingers' state is read this much later
