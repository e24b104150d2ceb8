"""Where the robot appears in the calibrated camera's image, from its joint state alone.

The robot's visual geometry as example-robot-data ships it (the URDF's meshes and primitives,
``lfp_baxter.robots.robot_model``) is placed by pinocchio forward kinematics (the robot's root at
its ``[base]`` in the world), moved into the camera's optical frame by the calibrated
pose, projected with the calibrated intrinsics (distortion included) and rasterised. Nothing here
looks at the image: the mask is what the robot model says the camera must see.

Seen from above, nothing stands between the camera and the arm; the only thing that hides part
of the robot is the table, under which Baxter's pedestal stands. Given the table top's corners,
robot geometry wholly below the table top is masked only where the table does not cover it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np
import pinocchio as pin
import trimesh

from lfp_baxter.calibration.camera.camera_info import CameraInfo
from lfp_baxter.calibration.camera.camera_pose import CameraPose
from lfp_baxter.calibration.perception.rasterize import fill_triangles
from lfp_baxter.robots import robot_model
from lfp_baxter.robots.description import RobotDescription, load_robot
from lfp_baxter.robots.mesh_simplification import simplified_mesh

_NEAR_M = 0.02  # geometry closer to the camera than this is not drawn (it cannot be in focus)
_CYLINDER_SECTIONS = 48  # a smooth renderer's cylinder differs from this polygon by < 0.1 px


class JointStateError(ValueError):
    """A joint state the robot model cannot be posed with; the message says what is wrong."""


@dataclass(frozen=True)
class _Part:
    frame_id: int
    vertices: np.ndarray  # (n, 3) in the link frame (the visual origin applied)
    faces: np.ndarray  # (m, 3)
    normals: np.ndarray  # (m, 3) outward face normals in the link frame
    offsets: np.ndarray  # (m,) normal . first vertex: with it the facing test is one product
    corners: np.ndarray  # (8, 3) bounding box in the link frame, for culling
    static: bool  # fixed to the base: its mask never changes


def _read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    mesh = trimesh.load(str(path), force="mesh")
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _local_geometry(visual: robot_model.Visual, cell_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of ``visual`` in its own frame; a mesh clustered at ``cell_m`` when the
    robot asks for it (the cell is the mesh file's: its scale applied after)."""
    if visual.kind == "mesh" and cell_m is not None:
        vertices, faces = simplified_mesh(visual.mesh_file, cell_m, _read_mesh)
        scale = np.asarray(visual.size, dtype=float)
        # A mirroring scale turns the faces inside out: wound the other way, they face out again.
        return vertices * scale, (faces[:, ::-1] if np.prod(scale) < 0 else faces)
    if visual.kind == "mesh":
        mesh = trimesh.load(str(visual.mesh_file), force="mesh")
        mesh.apply_scale(visual.size)
    elif visual.kind == "box":
        mesh = trimesh.creation.box(extents=visual.size)
    elif visual.kind == "cylinder":  # the URDF's cylinder axis is z, as trimesh's
        mesh = trimesh.creation.cylinder(radius=visual.size[0], height=visual.size[1], sections=_CYLINDER_SECTIONS)
    else:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=visual.size[0])
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


class RobotSilhouette:
    """Masks of the robot in one calibrated camera's image.

    ``mask(joint_state)`` takes the joint state as a ``lfp_baxter.core.types.JointState`` (anything with
    ``names`` and ``position``), a mapping from joint name to position, or an array in
    ``joint_names`` order. Every joint of the model must be given, each a finite number.
    """

    def __init__(self, info: CameraInfo, pose: CameraPose, table_top: np.ndarray | None = None,
                 robot: RobotDescription | None = None) -> None:
        """``table_top``: the table top's four corners (4 x 3, world frame, in order around it),
        if a table hides the robot's lower parts (``lfp_baxter.robots.workspace.Workspace.table_top_corners``);
        ``robot``: the robot of the catalogue (default: Baxter)."""
        self.info = info
        self.robot = robot or load_robot()
        self.model = robot_model.load_pinocchio_model(self.robot)
        self._data = self.model.createData()
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self._parts = []
        for visual in robot_model.visuals(self.robot):
            vertices, faces = _local_geometry(visual, self.robot.silhouette_cell_m)
            origin = pin.SE3(pin.rpy.rpyToMatrix(*visual.rpy), np.array(visual.xyz))
            vertices = vertices @ origin.rotation.T + origin.translation
            lo, hi = vertices.min(axis=0), vertices.max(axis=0)
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            frame = self.model.getFrameId(visual.link, pin.FrameType.BODY)
            if frame >= self.model.nframes:
                raise ValueError(f"the pinocchio model has no link {visual.link!r} for its visual")
            faces = np.asarray(faces, dtype=np.int64)
            a, b, c = (vertices[faces[:, k]] for k in range(3))
            static = self.model.frames[frame].parentJoint == 0
            normals = np.cross(b - a, c - a)
            offsets = np.einsum("ij,ij->i", normals, a)
            self._parts.append(_Part(frame, vertices, faces, normals, offsets, corners, static))
        self._table_top = None
        if table_top is not None:
            corners = np.asarray(table_top, dtype=float)
            if corners.shape != (4, 3) or not np.all(np.isfinite(corners)):
                raise ValueError(f"table_top must be 4 finite base-frame corners (4 x 3), got shape {corners.shape}")
            self._table_top = corners
        self._rvec = np.zeros(3)
        self._place_camera(pose)

    @property
    def triangle_count(self) -> int:
        """The triangles the model is drawn with (the simplified meshes' where the robot asks)."""
        return sum(len(part.faces) for part in self._parts)

    def with_pose(self, pose: CameraPose) -> RobotSilhouette:
        """The same robot model seen from a camera at ``pose`` (the model's geometry shared, not loaded again)."""
        moved = copy.copy(self)
        moved._data = self.model.createData()  # forward kinematics' scratch: one per silhouette
        moved._place_camera(pose)
        return moved

    def _place_camera(self, pose: CameraPose) -> None:
        """Everything that follows from the camera's pose: the transform into its optical frame,
        the table's outline and the parts fixed to the base, drawn once."""
        self.pose = pose
        # Base frame -> optical frame, applied to every posed vertex.
        self._rotation = pose.rotation_base_from_optical.T
        self._translation = -self._rotation @ pose.position
        self._table_z, self._table_mask = None, None
        if self._table_top is not None:
            corners = self._table_top
            self._table_z = float(corners[:, 2].max())
            uv = self._project(self._to_optical(corners))
            self._table_mask = fill_triangles(uv[[[0, 1, 2], [0, 2, 3]]], self.info.height, self.info.width)
        # Parts fixed to the base (pedestal, torso) look the same in every image: draw them once.
        pin.framesForwardKinematics(self.model, self._data, pin.neutral(self.model))
        self._static_mask = self._draw([part for part in self._parts if part.static])
        self._moving = [part for part in self._parts if not part.static]

    def _to_optical(self, points_base: np.ndarray) -> np.ndarray:
        return points_base @ self._rotation.T + self._translation

    # -- the joint state ------------------------------------------------------------------------
    def joint_positions(self, joint_state) -> np.ndarray:
        """The model's configuration vector for ``joint_state``; raises JointStateError if it is
        not one (wrong joints or count, NaN, infinite)."""
        if hasattr(joint_state, "names") and hasattr(joint_state, "position"):
            joint_state = dict(zip(joint_state.names, np.asarray(joint_state.position, dtype=float)))
        if isinstance(joint_state, Mapping):
            missing = [name for name in self.joint_names if name not in joint_state]
            if missing:
                raise JointStateError(f"the joint state lacks {len(missing)} of {self.robot.name}'s "
                                      f"{len(self.joint_names)} joints: {missing}")
            q = np.array([float(joint_state[name]) for name in self.joint_names])
        else:
            q = np.asarray(joint_state, dtype=float)
            if q.shape != (self.model.nq,):
                raise JointStateError(f"a joint position array must hold {self.robot.name}'s {self.model.nq} joints "
                                      f"({', '.join(self.joint_names)}), got shape {q.shape}")
        bad = [name for name, value in zip(self.joint_names, q) if not np.isfinite(value)]
        if bad:
            raise JointStateError(f"the joint state has NaN or infinite positions for {bad}")
        return q

    # -- the mask -------------------------------------------------------------------------------
    def mask(self, joint_state) -> np.ndarray:
        """(height, width) bool mask of the pixels the robot covers."""
        q = self.joint_positions(joint_state)
        pin.framesForwardKinematics(self.model, self._data, q)
        return self._draw(self._moving) | self._static_mask

    def _draw(self, parts) -> np.ndarray:
        """The mask of ``parts`` posed as the last forward kinematics left them."""
        h, w = self.info.height, self.info.width
        above, below = [], []  # triangles above the table top, and wholly below it
        for part in parts:
            placement = self._data.oMf[part.frame_id]
            # Link frame -> optical frame in one transform.
            rotation = self._rotation @ placement.rotation
            translation = self._rotation @ placement.translation + self._translation
            if not self._may_be_in_view(part.corners @ rotation.T + translation):
                continue
            points = part.vertices @ rotation.T + translation
            # Back faces: the front faces of a closed surface already cover its silhouette. A face
            # faces the camera when n . (p - c) < 0, all in the link frame (c: the camera centre).
            camera_in_link = placement.rotation.T @ (self.pose.position - placement.translation)
            faces = part.faces[part.normals @ camera_in_link > part.offsets]
            if points[:, 2].min() <= _NEAR_M:
                faces = faces[np.all(points[faces, 2] > _NEAR_M, axis=1)]
            if not len(faces):
                continue
            triangles = self._project(points)[faces]
            base_z = part.corners @ placement.rotation[2] + placement.translation[2]
            if self._table_z is None or base_z.min() >= self._table_z:
                above.append(triangles)
                continue
            z = part.vertices @ placement.rotation[2] + placement.translation[2]  # height in the base frame
            hidden = np.all(z[faces] < self._table_z, axis=1)
            above.append(triangles[~hidden])
            below.append(triangles[hidden])
        above = [t for t in above if len(t)]
        below = [t for t in below if len(t)]
        mask = fill_triangles(np.concatenate(above), h, w) if above else np.zeros((h, w), dtype=bool)
        if below:
            mask |= fill_triangles(np.concatenate(below), h, w) & ~self._table_mask
        return mask

    def _project(self, points: np.ndarray) -> np.ndarray:
        info = self.info
        if not info.is_distorted:
            z = np.maximum(points[:, 2:3], _NEAR_M)
            return (points[:, :2] / z) * np.diag(info.K)[:2] + info.K[:2, 2]
        projected = points.reshape(-1, 1, 3)
        if info.distortion_model == "equidistant":
            uv, _ = cv2.fisheye.projectPoints(projected, self._rvec, np.zeros(3), info.K, info.D)
        else:
            uv, _ = cv2.projectPoints(projected, self._rvec, np.zeros(3), info.K, info.D)
        return uv.reshape(-1, 2)

    def _may_be_in_view(self, corners: np.ndarray) -> bool:
        """False only when a part's bounding box lies wholly outside the image (or behind)."""
        in_front = corners[:, 2] > _NEAR_M
        if not in_front.any():
            return False
        if not in_front.all():
            return True  # straddles the camera plane: let the per-face test decide
        uv = self._project(corners)
        # A wide margin: distortion can bend the box's projection past its corners'.
        margin = 0.1 * max(self.info.width, self.info.height)
        return not (uv[:, 0].max() < -margin or uv[:, 0].min() > self.info.width - 1 + margin
                    or uv[:, 1].max() < -margin or uv[:, 1].min() > self.info.height - 1 + margin)
