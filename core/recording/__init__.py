"""Rerun recordings of the robot loop: the file, its timelines, and what a driver logs into it.

Needs the ``record`` extra (rerun-sdk, pyarrow, OpenCV for the frames' JPEG): the one part of
core/ beyond numpy and the standard library, so it is imported only by whoever records (a driver
with a recorder attached, ``lfp view``, the loop's recording), never by core's other modules.

A recording is one ``.rrd`` file written while the run goes, with no viewer needed; open it
later with ``lfp view FILE.rrd`` (or ``rerun FILE.rrd``).

* ``entities``: the timelines (``step``, ``trajectory``, ``sim_time``) and entity paths;
* ``recording_file``: the file and its stream (``RecordingFile``; ``check_recording_path``);
* ``joint_transforms``: Baxter's joint transforms from its URDF, vectorised;
* ``robot_recorder``: the robot's side (``drivers/`` never imports torch): Baxter and its joints
  over time, the table, the calibrated camera and its frames, the arm-removed frame, the arm's
  motions, what the robot checked of its room in each view (the camera's residual, the light,
  every correction) and, in the simulation, where the puck really is; ``bridge_blueprint``;
* ``reading``: reading a recording back (``read_rows``, ``summarise_recording``).

``lfp/evaluation/loop_recording.py`` logs the policy's side into the same stream and lays both
out for the viewer.
"""

from lfp_baxter.core.recording.entities import (ARM_JOINTS, ARM_REMOVED, CAMERA, CAMERA_RESIDUAL, JOINTS, LIGHT, PUCK,
                                                RIGHT_ARM, ROBOT, ROBOT_LOG, ROOM_LOG, ROOM_PLOTS, SIM_TIME, STEP,
                                                TABLE, TRAJECTORY, WORLD)
from lfp_baxter.core.recording.joint_transforms import UrdfJointModel, joint_transforms
from lfp_baxter.core.recording.reading import read_rows, summarise_recording
from lfp_baxter.core.recording.recording_file import RecordingError, RecordingFile, check_recording_path
from lfp_baxter.core.recording.robot_recorder import RobotRecorder, bridge_blueprint

__all__ = ["ARM_JOINTS", "ARM_REMOVED", "CAMERA", "CAMERA_RESIDUAL", "JOINTS", "LIGHT", "PUCK", "RIGHT_ARM", "ROBOT",
           "ROBOT_LOG", "ROOM_LOG", "ROOM_PLOTS", "SIM_TIME",
           "STEP", "TABLE", "TRAJECTORY", "WORLD", "RecordingError", "RecordingFile", "RobotRecorder",
           "UrdfJointModel", "bridge_blueprint", "check_recording_path", "joint_transforms", "read_rows",
           "summarise_recording"]
