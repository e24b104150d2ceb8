"""The SO-101's mask from its own meshes (robots/so101, pinocchio and the rasterizer) through its
calibrated camera, against MuJoCo's segmentation of the same robot (which the mask never sees)."""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_pose import workspace_camera
from lfp_baxter.calibration.perception.robot_silhouette import RobotSilhouette
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from tests.support.robot_segmentation import mujoco_robot_mask, segmentation_renderer

POSES = 12


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(robot="so101", motion="kinematic")) as driver:
        yield driver


@pytest.fixture(scope="module")
def segmenter(sim):
    with segmentation_renderer(sim) as renderer:
        yield renderer


def random_poses(sim, segmenter, count, seed=0):
    """Arm poses about the IK posture, inside the limits, the gripper above the table top (a real
    arm's poses: the table would hide what is below it), the arm in view."""
    rng = np.random.default_rng(seed)
    robot, ws = sim.robot, sim.workspace
    while count:
        q = np.clip(np.array(robot.ik_posture) + rng.uniform(-0.8, 0.8, len(robot.arm_joints)),
                    sim.limits.lower, sim.limits.upper)
        sim.set_arm(q)
        if sim.gripper_position()[2] < ws.table_top_z + 0.02:
            continue
        truth = mujoco_robot_mask(sim, segmenter)
        if truth.sum() < 2000:
            continue
        count -= 1
        yield sim.hardware.joint_state(), truth


def test_the_mask_from_its_meshes_is_mujocos_segmentation(sim, segmenter):
    cal, ws = sim.calibration, sim.workspace
    calibrated = RobotSilhouette(cal.info, cal.pose, ws.table_top_corners(), robot=sim.robot)
    info, pose = workspace_camera(ws.camera)
    true_camera = RobotSilhouette(info, pose, ws.table_top_corners(), robot=sim.robot)
    ious, true_ious, sizes = [], [], []
    try:
        for state, truth in random_poses(sim, segmenter, POSES):
            for into, silhouette in ((ious, calibrated), (true_ious, true_camera)):
                mask = silhouette.mask(state)
                into.append((mask & truth).sum() / (mask | truth).sum())
            sizes.append(truth.sum())
    finally:
        sim.reset_puck(sim.puck_cell)  # back to the driver's own arm pose
    print(f"IoU calibrated min {min(ious):.4f} median {np.median(ious):.4f}; true camera min {min(true_ious):.4f}; "
          f"sizes {min(sizes)}..{max(sizes)} px")
    assert len(ious) == POSES
    assert min(true_ious) >= 0.999, min(true_ious)
    assert min(ious) >= 0.995 and np.median(ious) >= 0.998, (min(ious), np.median(ious))
