"""Rerun recordings of the robot loop: the file, its timelines, and what a driver logs into it.

A recording is one ``.rrd`` file written while the run goes, with no viewer needed; open it
later with ``lfp view FILE.rrd`` (or ``rerun FILE.rrd``). It is written as ``FILE.rrd.partial``
and renamed to ``FILE.rrd`` when the run ends, in an error too (a failed run is what one most
wants to scrub through). A killed run leaves the ``.partial``, which Rerun reads up to where it
stopped. A path that cannot be written is refused when the recording is opened, before any work.

Timelines, set on every row:

* ``step``: one per observe -> decide -> act (or per recorded frame), counted through the run;
* ``trajectory``: one per evaluated trajectory or recorded episode;
* ``sim_time``: the driver's clock in seconds (simulated time in the sim; on a remote robot the
  bridge's clock, which its frames and joint states are stamped with).

This module logs the robot's side (``drivers/`` never imports torch): Baxter from its URDF and its
joints over time, the table, the calibrated overhead camera and its frames, the arm-removed
frame, the arm's motions and, in the simulation, where the puck really is. ``lfp/evaluation/loop_recording.py``
logs the policy's side into the same stream and lays both out for the viewer.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import rerun as rr

from lfp_baxter.core.types import ActionOutcome, JointState, Observation
from lfp_baxter.core.atomic_files import fsync_dir, fsync_file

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

RIGHT_ARM = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")


class RecordingError(ValueError):
    """A recording that cannot be written where it was asked for; the message says why."""


def check_recording_path(path: str | Path) -> Path:
    """``path`` as a writable ``.rrd`` destination, else a RecordingError naming the problem.

    Creates missing parent folders and probes the folder with the partial file, so a run that
    could not save its recording fails here, before it starts.
    """
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path} is a folder; give the recording's file name")
    if path.suffix != ".rrd":
        raise RecordingError(f"a recording's file name must end in .rrd, got {str(path)!r}")
    partial = path.with_name(path.name + ".partial")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(partial, "wb"):
            pass
    except OSError as error:
        raise RecordingError(f"cannot write the recording {path}: {error.strerror or error}") from None
    return path


class RecordingFile:
    """One ``.rrd`` file and the stream that writes it; also a context manager.

    ``set_step`` / ``set_sim_time`` move the current time of the calling thread (Rerun keeps it
    per thread); rows logged afterwards carry it. Columns sent in one call (``send_columns``)
    carry the step and trajectory kept here.
    """

    def __init__(self, path: str | Path, application_id: str = "lfp", name: str | None = None,
                 blueprint=None) -> None:
        self.path = check_recording_path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.stream = rr.RecordingStream(application_id)
        try:
            self.stream.save(self.partial, default_blueprint=blueprint)
        except RuntimeError as error:
            raise RecordingError(f"cannot write the recording {self.path}: {error}") from None
        if name:
            self.stream.send_recording_name(name)
        self.step: int | None = None
        self.trajectory: int | None = None
        self._closed = False

    def set_step(self, step: int, trajectory: int | None = None) -> None:
        self.step, self.trajectory = int(step), None if trajectory is None else int(trajectory)
        self.stream.set_time(STEP, sequence=self.step)
        if self.trajectory is not None:
            self.stream.set_time(TRAJECTORY, sequence=self.trajectory)

    def set_sim_time(self, seconds: float) -> None:
        self.stream.set_time(SIM_TIME, duration=float(seconds))

    def step_indexes(self, n: int) -> list[rr.TimeColumn]:
        """The step and trajectory index columns for ``n`` rows sent at once."""
        columns = []
        if self.step is not None:
            columns.append(rr.TimeColumn(STEP, sequence=np.full(n, self.step)))
        if self.trajectory is not None:
            columns.append(rr.TimeColumn(TRAJECTORY, sequence=np.full(n, self.trajectory)))
        return columns

    def close(self) -> None:
        """Flush everything and move the file into place (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self.stream.flush()
        self.stream.disconnect()
        fsync_file(self.partial)  # on disk before it takes the recording's name
        os.replace(self.partial, self.path)
        fsync_dir(self.path.parent)

    def __enter__(self) -> RecordingFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ------------------------------------------------------------------------------------------------
# Joint transforms from the URDF, vectorised (Rerun's per-joint helper costs ~1 ms a call)


def _quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions, broadcasting."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _rpy_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) as an xyzw quaternion."""
    qx = np.array([math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2)])
    qy = np.array([0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)])
    qz = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    return _quaternion_multiply(qz, _quaternion_multiply(qy, qx))


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by the unit quaternion ``q`` (xyzw)."""
    u, w = q[:3], q[3]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


@dataclass(frozen=True)
class UrdfJointModel:
    """A moving URDF joint: its frames, its fixed origin and its axis."""

    name: str
    parent: str
    child: str
    prismatic: bool
    origin_translation: np.ndarray  # (3,)
    origin_quaternion: np.ndarray  # (4,) xyzw
    axis: np.ndarray  # (3,) unit

    @classmethod
    def from_rerun(cls, joint) -> UrdfJointModel:
        axis = np.asarray(joint.axis, dtype=float)
        return cls(joint.name, joint.parent_link, joint.child_link, joint.joint_type == "prismatic",
                   np.asarray(joint.origin_xyz, dtype=float), _rpy_quaternion(*joint.origin_rpy),
                   axis / np.linalg.norm(axis))


def joint_transforms(joints: Sequence[UrdfJointModel], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parent-from-child transforms of ``joints`` at ``values`` (n, len(joints)): translations
    (n, j, 3) and xyzw quaternions (n, j, 4), all at once. Unclamped: a recording shows where a
    joint was, limits or not."""
    origin_t = np.array([j.origin_translation for j in joints]).reshape(-1, 3)
    origin_q = np.array([j.origin_quaternion for j in joints]).reshape(-1, 4)
    axes = np.array([j.axis for j in joints]).reshape(-1, 3)
    prismatic = np.array([j.prismatic for j in joints], dtype=bool)
    values = np.asarray(values, dtype=float)
    turn = np.where(prismatic, 0.0, values) / 2.0  # a prismatic joint turns nothing
    about_axis = np.concatenate([np.sin(turn)[..., None] * axes, np.cos(turn)[..., None]], axis=-1)
    slide = np.where(prismatic, values, 0.0)[..., None] * np.array([_rotate(q, a) for q, a in zip(origin_q, axes)]
                                                                   ).reshape(-1, 3)
    return origin_t + slide, _quaternion_multiply(origin_q, about_axis)


# ------------------------------------------------------------------------------------------------
# The robot's side of a recording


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

    # -- what is fixed for the run ---------------------------------------------------------------
    def log_setup(self, urdf_path, workspace=None, calibration=None) -> None:
        """Log the robot from its URDF (``lfp_baxter.robots.baxter.model.viewer_urdf_path()`` for Baxter), and
        the table and the calibrated camera where given."""
        from rerun.urdf import UrdfTree

        tree = UrdfTree.from_file_path(str(urdf_path), entity_path_prefix=WORLD)
        if f"{WORLD}/{tree.name}" != ROBOT:
            raise RecordingError(f"the URDF's robot is {tree.name!r}; recordings lay out {ROBOT!r}")
        tree.log_urdf_to_recording(self.stream)
        # The URDF's frames hang from its root link; hang that from the world entity (the base
        # frame is the world frame of every scene here).
        self.stream.log(ROBOT, rr.Transform3D(parent_frame=f"tf#/{WORLD}", child_frame=tree.root_link().name),
                        static=True)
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
            arm = [key.index(n) for n in RIGHT_ARM if n in key]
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
            JOINTS,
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
    import rerun.blueprint as rrb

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


# ------------------------------------------------------------------------------------------------
# Reading a recording back (tests, ``lfp view`` without a viewer)


def _python_column(column: pa.Array) -> list:
    if pa.types.is_duration(column.type):
        return [None if v is None else v / 1e9 for v in column.cast(pa.int64()).to_pylist()]
    if pa.types.is_timestamp(column.type):
        return column.cast(pa.int64()).to_pylist()
    return column.to_pylist()


def _chunks(path: str | Path):
    """(recording id, chunk) for every chunk of every recording in the file (a merged file has several)."""
    reader = rr.chunk.RrdReader(Path(path))
    for store in reader.recordings():
        for chunk in reader.stream(store=store):
            yield store.recording_id, chunk


def read_rows(path: str | Path, entity: str) -> list[dict]:
    """Every row logged to ``entity`` in the recording(s) at ``path``: a dict of its timelines
    (``sim_time`` in seconds), its components (``"Scalars:scalars"``, ``"TextLog:text"``, ...) as
    Rerun's own reader returns them, and ``recording_id``; sorted by recording (in file order),
    step and sim_time."""
    wanted = "/" + entity.strip("/")
    rows, order = [], {}
    for recording_id, chunk in _chunks(path):
        order.setdefault(recording_id, len(order))
        if chunk.entity_path != wanted:
            continue
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        columns = [_python_column(batch.column(n)) for n in names]
        rows += [{**dict(zip(names, values)), "recording_id": recording_id} for values in zip(*columns)]
    return sorted(rows, key=lambda r: (order[r["recording_id"]], r.get(STEP) or 0, r.get(SIM_TIME) or 0.0))


def summarise_recording(path: str | Path) -> dict[str, dict]:
    """``{entity: {"rows", "static", "timelines"}}`` over every recording in the file."""
    summary: dict[str, dict] = {}
    for _, chunk in _chunks(path):
        entry = summary.setdefault(chunk.entity_path, {"rows": 0, "static": True, "timelines": set()})
        entry["rows"] += chunk.num_rows
        entry["static"] &= chunk.is_static
        entry["timelines"] |= set(chunk.timeline_names) - {"log_time"}
    return {entity: {**e, "timelines": sorted(e["timelines"])} for entity, e in sorted(summary.items())}
