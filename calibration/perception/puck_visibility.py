"""Does the camera see the puck in a cell past the robot? Answered from what a robot knows.

The robot model's silhouette, posed by a joint state and grown by the arm removal's margin
(:class:`lfp_baxter.calibration.perception.arm_removal.ArmRemover`), against the puck's outline projected with the
calibrated camera: no image is looked at, so a real robot answers it as the simulation does.
Both drivers choose their retract poses with it (``drivers/grid_arm/motion/pick_place.py``).

The puck is drawn whole, as a cylinder resting on the table at the cell's centre (top face,
bottom face and the side between): from an oblique camera its side shows too, and an arm that
hides the side hides part of what the locator may use. Its diameter is the puck the robot knows
(``use_puck_size``: the one measured at start-up, ``calibration/perception/puck_size.py``): a
retract pose that leaves a nominal puck in view may hide the edge of a larger one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lfp_baxter.calibration.camera.camera_pose import project
from lfp_baxter.calibration.perception.puck_size import PuckSize, nominal_puck
from lfp_baxter.calibration.perception.rasterize import fill_triangles

MIN_VISIBLE_FRACTION = 0.99
# The retract cache's name for this check (drivers/grid_arm/motion/retract_cache.py): change it when the
# check changes. Both backends share it, and so their cached retracts, for the same camera.
RETRACT_CHECK = "model-silhouette-v2"
_RIM_POINTS = 32


def puck_mask(calibration, workspace, cell, diameter_m: float | None = None) -> np.ndarray:
    """(height, width) bool: the pixels of a puck (``diameter_m``, default the workspace's)
    resting at the centre of ``cell``."""
    info = calibration.info
    radius = (workspace.puck_diameter if diameter_m is None else diameter_m) / 2
    height = workspace.puck_height
    bottom_centre = workspace.puck_rest_position(cell) - [0.0, 0.0, height / 2]
    angles = np.linspace(0.0, 2 * np.pi, _RIM_POINTS + 1)[:-1]
    rim = radius * np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    top_centre = bottom_centre + [0.0, 0.0, height]
    points = np.vstack([top_centre, top_centre + rim, bottom_centre, bottom_centre + rim])
    uv = project(info, calibration.pose, points)
    top_c, top, bottom_c, bottom = uv[0], uv[1 : 1 + _RIM_POINTS], uv[1 + _RIM_POINTS], uv[2 + _RIM_POINTS :]
    top_next, bottom_next = np.roll(top, -1, axis=0), np.roll(bottom, -1, axis=0)
    n = _RIM_POINTS
    triangles = np.concatenate([
        np.stack([np.repeat(top_c[None], n, axis=0), top, top_next], axis=1),  # the top face
        np.stack([np.repeat(bottom_c[None], n, axis=0), bottom, bottom_next], axis=1),  # the bottom face
        np.stack([top, top_next, bottom_next], axis=1),  # the side, two triangles per facet
        np.stack([top, bottom_next, bottom], axis=1),
    ])
    return fill_triangles(triangles, info.height, info.width)


class PuckVisibility:
    """``visible(cell, joint_state)``: does the robot, posed so, leave (nearly) all of a puck in
    ``cell`` in view? ``arm_remover``: the driver's; its mask is what the robot's images lose."""

    def __init__(self, arm_remover, calibration, workspace, min_fraction: float = MIN_VISIBLE_FRACTION) -> None:
        self.arm_remover, self.calibration, self.workspace = arm_remover, calibration, workspace
        self.min_fraction = float(min_fraction)
        self.puck_size = nominal_puck(workspace.puck_diameter)

    def use_puck_size(self, size: PuckSize) -> None:
        """From now on, check the view of the puck ``size`` (the one measured at start-up)."""
        if not isinstance(size, PuckSize):
            raise TypeError(f"expected a lfp_baxter.calibration.perception.puck_size.PuckSize, got {type(size).__name__}")
        self.puck_size = size

    def visible_fraction(self, cell, joint_state) -> float:
        """The share of the puck's pixels the robot's mask leaves; 0 for a puck wholly out of the image."""
        puck = puck_mask(self.calibration, self.workspace, cell, self.puck_size.diameter_m)
        total = np.count_nonzero(puck)
        if total == 0:
            return 0.0
        rows, cols = np.nonzero(puck)
        window = np.s_[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
        robot = self.arm_remover.mask(joint_state)[window]
        return float(np.count_nonzero(puck[window] & ~robot)) / total

    def visible(self, cell, joint_state) -> bool:
        return self.visible_fraction(cell, joint_state) >= self.min_fraction

    def visible_with_arm(self, cell, joint_state, arm_joints: Sequence[str], arm_q) -> bool:
        """As :meth:`visible`, with the joints ``arm_joints`` of ``joint_state`` (a JointState or
        a name -> position mapping) replaced by ``arm_q``: a pose the arm is not in yet."""
        if not isinstance(joint_state, Mapping):
            joint_state = dict(zip(joint_state.names, np.asarray(joint_state.position, dtype=float)))
        q = dict(joint_state)
        q.update(zip(arm_joints, np.asarray(arm_q, dtype=float)))
        return self.visible(cell, q)

    def cache_key(self) -> str:
        """What the answers depend on beyond the workspace and the robot model: the calibrated
        camera, rounded (1 mm, 1e-3 of rotation, 1e-2 px of focal length) so that the same
        calibration made again finds the same key and a moved camera does not; and the puck's
        diameter (0.1 mm) where the robot measured another than the workspace file's."""
        cal = self.calibration

        def rounded(values, decimals):
            return (np.round(np.asarray(values, dtype=float), decimals) + 0.0).tolist()  # + 0.0: no "-0.0"

        key = {"position_m": rounded(cal.pose.position, 3),
               "rotation": rounded(cal.pose.rotation_base_from_optical, 3),
               "size": [cal.info.width, cal.info.height], "K": rounded(cal.info.K, 2),
               "D": rounded(cal.info.D, 4), "margin_px": self.arm_remover.margin_px,
               "min_fraction": self.min_fraction}
        if not self.puck_size.is_nominal:  # the nominal puck's key is what it always was
            key["puck_diameter_mm"] = round(self.puck_size.diameter_m * 1000, 1)
        return repr(key)
