"""What a driver logs into a recording: Baxter from its URDF and its joints over time, the table,
the calibrated overhead camera and its frames, the arm-removed frame, the arm's motions and, in
the simulation, where the puck really is; and the viewer's layout for what a bridge serves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.urdf import UrdfTree

from lfp_baxter.core.recording.entities import (ARM_JOINTS, ARM_REMOVED, CAMERA, JOINTS, PUCK, RIGHT_ARM, ROBOT,
                                                CAMERA_RESIDUAL, LIGHT, ROBOT_LOG, ROOM_LOG, SIM_TIME, TABLE, WORLD)
from lfp_baxter.core.recording.joint_transforms import UrdfJointModel, joint_transforms
from lfp_baxter.core.recording.recording_file import RecordingError, RecordingFile
from lfp_baxter.core.types import ActionOutcome, JointState, Observation, ViewCheck


def _jpeg(image: np.ndarray, quality: int) -> rr.EncodedImage:
    ok, encoded = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RecordingError("could not JPEG-encode a camera frame")
    return rr.EncodedImage(contents=encoded.tobytes(), media_type="image/jpeg")


class RobotRecorder:
    """What a driver logs into a :class:`RecordingFile`.

    Camera frames are stored as JPEG (``jpeg_quality``; a small fraction of the raw frame's size);
    motions are logged ``motion_rate_hz`` times per second of the driver's clock.
    """

    def __init__(self, recording: RecordingFile, jpeg_quality: int = 90, motion_rate_hz: float = 15.0) -> None:
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must lie in 1..100, got {jpeg_quality}")
        if not (math.isfinite(motion_rate_hz) and motion_rate_hz > 0):
            raise ValueError(f"motion_rate_hz must be a positive number, got {motion_rate_hz}")
        self.recording = recording
        self.stream = recording.stream
        self.jpeg_quality = int(jpeg_quality)
        self.motion_period_s = 1.0 / motion_rate_hz
        self._joints: dict[str, UrdfJointModel] = {}
        self._index: dict[tuple[str, ...], tuple[list[int], list[UrdfJointModel], list[int]]] = {}
        self._robot_entity, self._joints_entity, self._arm = ROBOT, JOINTS, RIGHT_ARM

    # -- what is fixed for the run ---------------------------------------------------------------
    def log_setup(self, urdf_path, workspace=None, calibration=None, arm_joints: Sequence[str] | None = None) -> None:
        """Log the robot from its URDF (``lfp_baxter.robots.viewer_urdf.viewer_urdf_path(robot)``: its
        root placed in the world), and the table and the calibrated camera where given.
        ``arm_joints``: the commanded arm's joints, plotted (default: Baxter's right arm)."""
        tree = UrdfTree.from_file_path(str(urdf_path), entity_path_prefix=WORLD)
        self._robot_entity = f"{WORLD}/{tree.name}"  # ROBOT for Baxter
        self._joints_entity = f"{self._robot_entity}/joint_transforms"  # JOINTS for Baxter
        self._arm = RIGHT_ARM if arm_joints is None else tuple(arm_joints)
        self._index.clear()
        tree.log_urdf_to_recording(self.stream)
        # The URDF's frames hang from its root link; hang that from the world entity (the viewer's
        # URDF has its root at the robot's base in the world frame).
        self.stream.log(self._robot_entity, rr.Transform3D(parent_frame=f"tf#/{WORLD}",
                                                           child_frame=tree.root_link().name), static=True)
        self._joints = {j.name: UrdfJointModel.from_rerun(j) for j in tree.joints()
                        if j.joint_type in ("revolute", "continuous", "prismatic")}
        if workspace is not None:
            self._log_table(workspace)
        if calibration is not None:
            self._log_camera(calibration)

    def _log_table(self, workspace) -> None:
        crossings = workspace.grid_line_intersections()  # (rows + 1) x (columns + 1) x 3
        lines = [crossings[j, [0, -1]] for j in range(crossings.shape[0])]
        lines += [crossings[[0, -1], i] for i in range(crossings.shape[1])]
        self.stream.log(f"{TABLE}/grid", rr.LineStrips3D(lines, colors=[40, 40, 40], radii=0.002), static=True)
        corners = workspace.table_top_corners()
        self.stream.log(f"{TABLE}/top", rr.LineStrips3D([np.vstack([corners, corners[:1]])],
                                                        colors=[150, 110, 70], radii=0.004), static=True)

    def _log_camera(self, calibration) -> None:
        info, pose = calibration.info, calibration.pose
        self.stream.log(CAMERA, rr.Transform3D(translation=pose.position, mat3x3=pose.rotation_base_from_optical),
                        rr.Pinhole(image_from_camera=info.K, resolution=[info.width, info.height],
                                   camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.25),
                        static=True)

    # -- what changes ------------------------------------------------------------------------------
    def _columns_for(self, names: Sequence[str]):
        """Which of ``names`` are URDF joints (cached per name tuple), and which are the arm's."""
        key = tuple(names)
        if key not in self._index:
            known = [i for i, n in enumerate(key) if n in self._joints]
            arm = [key.index(n) for n in self._arm if n in key]
            self._index[key] = (known, [self._joints[key[i]] for i in known], arm)
        return self._index[key]

    def log_motion(self, names: Sequence[str], stamps: np.ndarray, positions: np.ndarray) -> None:
        """Joint positions ``(n, len(names))`` at ``stamps`` (n,) on the driver's clock: the arm's
        transforms and joint angles over ``sim_time``, under the current step and trajectory.
        Of several samples only the joints that moved are logged (a third of the size)."""
        stamps = np.asarray(stamps, dtype=float)
        positions = np.asarray(positions, dtype=float).reshape(len(stamps), len(names))
        if not len(stamps) or not self._joints:
            return
        known, models, arm = self._columns_for(names)
        if len(stamps) > 1:  # a motion: only the joints that moved (the rest hold their last transform)
            moved = [k for k, column in enumerate(known) if np.ptp(positions[:, column]) > 1e-9]
            known, models = [known[k] for k in moved], [models[k] for k in moved]
        n, j = len(stamps), len(models)
        if j:
            self._send_transforms(stamps, positions, known, models)
        if arm:
            self.stream.send_columns(
                ARM_JOINTS,
                indexes=[rr.TimeColumn(SIM_TIME, duration=stamps), *self.recording.step_indexes(n)],
                columns=rr.Scalars.columns(scalars=positions[:, arm].reshape(-1)).partition([len(arm)] * n),
            )

    def _send_transforms(self, stamps, positions, known, models) -> None:
        n, j = len(stamps), len(models)
        translations, quaternions = joint_transforms(models, positions[:, known])
        # One row per (time, joint): every joint's transform names its own frames.
        times = np.repeat(stamps, j)
        self.stream.send_columns(
            self._joints_entity,
            indexes=[rr.TimeColumn(SIM_TIME, duration=times), *self.recording.step_indexes(n * j)],
            columns=rr.Transform3D.columns(translation=translations.reshape(-1, 3),
                                           quaternion=quaternions.reshape(-1, 4),
                                           parent_frame=[m.parent for m in models] * n,
                                           child_frame=[m.child for m in models] * n),
        )

    def log_joint_state(self, state: JointState) -> None:
        self.log_motion(state.names, np.array([state.stamp]), state.position[None, :])

    def log_camera_frame(self, image: np.ndarray, stamp: float) -> None:
        """A frame as the camera took it (with the arm, or the human demonstrating, in view)."""
        self.recording.set_sim_time(stamp)
        self.stream.log(CAMERA, _jpeg(image, self.jpeg_quality))

    def log_observation(self, observation: Observation) -> None:
        """The camera frame, the frame with the arm removed, and the joint state it was removed at."""
        self.recording.set_sim_time(observation.stamp)
        if observation.raw_image is not None:
            self.stream.log(CAMERA, _jpeg(observation.raw_image, self.jpeg_quality))
        self.stream.log(ARM_REMOVED, _jpeg(observation.image, self.jpeg_quality))
        self.log_joint_state(observation.joint_state)
        if observation.check is not None:
            self.log_view_check(observation.check)

    def log_view_check(self, check: ViewCheck) -> None:
        """What the robot checked of its room in a view, on the timeline: the camera's residual
        and the light as plots, each correction as a line of the room's log."""
        if check.camera_residual_px is not None:
            self.stream.log(CAMERA_RESIDUAL, rr.Scalars(float(check.camera_residual_px)))
        if check.light is not None:
            self.stream.log(LIGHT, rr.Scalars([float(v) for v in check.light]))
        for correction in check.corrections:
            fields = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                               for k, v in correction.items() if k != "kind")
            self.stream.log(ROOM_LOG, rr.TextLog(f"{correction.get('kind', 'correction')}: {fields}",
                                                 level=rr.TextLogLevel.WARN))

    def log_outcome(self, outcome: ActionOutcome, stamp: float) -> None:
        self.recording.set_sim_time(stamp)
        verb = "moved" if outcome.moved else "blocked"
        self.stream.log(ROBOT_LOG, rr.TextLog(f"{outcome.action.value}: {verb}, puck {outcome.start} -> {outcome.cell}"
                                              f" in {outcome.duration_s:.2f} s", level=rr.TextLogLevel.INFO))

    def log_event(self, text: str, stamp: float | None = None, warn: bool = False) -> None:
        """A line in the robot's log (a bridge's commands, refusals and faults); ``stamp`` None:
        at the calling thread's current time (a failed driver may have no clock to read)."""
        if stamp is not None:
            self.recording.set_sim_time(stamp)
        self.stream.log(ROBOT_LOG, rr.TextLog(text, level=rr.TextLogLevel.WARN if warn else rr.TextLogLevel.INFO))

    def log_reset(self, cell, stamp: float) -> None:
        self.recording.set_sim_time(stamp)
        self.stream.log(ROBOT_LOG, rr.TextLog(f"reset: puck placed at {cell}", level=rr.TextLogLevel.DEBUG))

    def log_true_puck(self, position: np.ndarray, cell, stamp: float, radius: float, height: float) -> None:
        """Where the puck really is (the simulation knows): in 3D, and its cell as text."""
        self.recording.set_sim_time(stamp)
        self.stream.log(PUCK, rr.Cylinders3D(lengths=[height], radii=[radius], centers=[np.asarray(position, float)],
                                             colors=[20, 20, 20], labels=[f"true cell {cell}"]))
        self.stream.log(f"{ROBOT_LOG}/puck_true_cell", rr.TextLog(f"puck's true cell {cell}"))


def bridge_blueprint():
    """The viewer's layout for what a bridge serves: the robot in 3D, the frames it sent, its
    log and the arm's joints, over ``sim_time``."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin=WORLD, name="robot, table and camera"),
            rrb.Vertical(
                rrb.Spatial2DView(origin=CAMERA, name="camera frames served"),
                rrb.TimeSeriesView(origin=ARM_JOINTS, name="arm joints (rad)"),
                rrb.TextLogView(origin="log", name="bridge log"),
            ),
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=SIM_TIME, state="collapsed"),
    )
