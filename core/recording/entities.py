"""The timelines and entity paths of a recording: where the robot's side logs what, and where the
policy's side (``lfp/evaluation/loop_recording.py``) and the viewer's layouts find it.

Timelines, set on every row:

* ``step``: one per observe -> decide -> act (or per recorded frame), counted through the run;
* ``trajectory``: one per evaluated trajectory or recorded episode;
* ``sim_time``: the driver's clock in seconds (simulated time in the sim; on a remote robot the
  bridge's clock, which its frames and joint states are stamped with).
"""

from __future__ import annotations

STEP, TRAJECTORY, SIM_TIME = "step", "trajectory", "sim_time"

#: The robot's entities (the policy's are in lfp/evaluation/loop_recording.py).
WORLD = "world"  # Baxter's base frame
ROBOT = "world/baxter"  # Baxter's visual geometry, from its URDF (static; Rerun names it for the robot)
JOINTS = "world/baxter/joint_transforms"  # per moving joint and time: parent link -> child link
TABLE = "world/table"  # the table top and the grid's lines (static)
CAMERA = "world/camera"  # the calibrated pose and pinhole (static) and every camera frame
PUCK = "world/puck"  # where the puck really is (simulation only)
ARM_REMOVED = "images/arm_removed"  # the frame with the robot's arm removed: what lfp/ gets
ARM_JOINTS = "plots/arm_joints"  # the right arm's seven joint angles (rad) over time
ROBOT_LOG = "log/robot"  # motions, resets and the puck's true cell, as text
ROOM_PLOTS = "plots/room"  # what the robot checked of its room in each view:
CAMERA_RESIDUAL = f"{ROOM_PLOTS}/camera_residual_px"  # the grid's lines off the camera's pose (px)
LIGHT = f"{ROOM_PLOTS}/light"  # each view: the light as a share of calibration's, per channel (R, G, B)
ROOM_LOG = "log/room"  # every correction of the robot's view of its room (the camera's pose, the light)

RIGHT_ARM = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
