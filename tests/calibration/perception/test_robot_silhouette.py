"""The robot's mask from its joint state and the calibrated camera (and the camera's true pose),
against MuJoCo's own segmentation of the robot in the same camera (which the mask never looks at)."""

import mujoco
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_pose import workspace_camera
from lfp_baxter.calibration.perception.arm_removal import ArmRemover
from lfp_baxter.calibration.perception.robot_silhouette import JointStateError, RobotSilhouette
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.robots.scene import GROUP_ROBOT
from tests.support.robot_segmentation import mujoco_robot_mask, segmentation_renderer
from lfp_baxter.robots.description import load_robot, robot_names


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


@pytest.fixture(scope="module")
def silhouette(sim):
    cal = sim.calibration  # calibrated from the sim's image of the grid, not its true camera
    return RobotSilhouette(cal.info, cal.pose, sim.workspace.table_top_corners())


@pytest.fixture(scope="module")
def segmenter(sim):
    with segmentation_renderer(sim) as renderer:
        yield renderer


def _into_the_table(sim) -> bool:
    """Whether a moving part of the robot reaches into the table (where the table, not the mask,
    hides it from the camera): a pose no real arm takes, left out of the comparison."""
    model, data, ws = sim.scene.model, sim.data, sim.workspace
    low, high = ws.table_centre_xy - ws.table_size_xy / 2, ws.table_centre_xy + ws.table_size_xy / 2
    for g in np.flatnonzero((model.geom_group == GROUP_ROBOT) & (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH)):
        if model.body_weldid[model.geom_bodyid[g]] == 0:
            continue  # fixed to the base (the pedestal stands under the table)
        centre, radius = data.geom_xpos[g], model.geom_rbound[g]
        if centre[2] - radius >= ws.table_top_z or np.any(centre[:2] + radius <= low) or np.any(centre[:2] - radius >= high):
            continue  # its bounding sphere is clear of the table: no need to look at its vertices
        mesh = model.geom_dataid[g]
        local = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
        points = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        inside = np.all((points[:, :2] > low) & (points[:, :2] < high), axis=1)
        if np.any(inside & (points[:, 2] < ws.table_top_z)):
            return True
    return False


def _random_poses_in_view(sim, segmenter, count, seed=0):
    """Random joint states (both arms, fingers, head) whose right arm the camera sees and that
    keep the robot out of the table."""
    rng = np.random.default_rng(seed)
    model, data, scene = sim.scene.model, sim.data, sim.scene
    joints = [j for j in range(model.njnt) if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
    untucked = np.array(load_robot().ik_posture)
    base_only = None
    while count:
        for j in joints:
            lo, hi = model.jnt_range[j]
            data.qpos[model.jnt_qposadr[j]] = rng.uniform(lo, hi)
        data.qpos[scene.arm_qpos_adr] = np.clip(untucked + rng.uniform(-0.9, 0.9, 7),
                                                sim.limits.lower, sim.limits.upper)
        mujoco.mj_forward(model, data)
        if _into_the_table(sim):
            continue
        truth = mujoco_robot_mask(sim, segmenter)
        if base_only is None:  # what the fixed base shows (part of the pedestal beside the table)
            saved = data.qpos.copy()
            data.qpos[scene.arm_qpos_adr] = load_robot().clear_posture
            mujoco.mj_forward(model, data)
            base_only = mujoco_robot_mask(sim, segmenter).sum()
            data.qpos[:] = saved
            mujoco.mj_forward(model, data)
        if truth.sum() < base_only + 3000:  # the arm itself must be in view
            continue
        count -= 1
        yield sim.read_joint_state(), truth


def test_mask_matches_mujoco_segmentation_over_30_random_poses(sim, silhouette, segmenter):
    # docs/results/arm_removal.md's figures: with the camera's true pose the mask is the renderer's (the
    # rasterizer and the robot model against MuJoCo); with the pose calibrated from the image of
    # the grid, as the sim uses it, calibration error shows at the silhouette's edges.
    info, pose = workspace_camera(sim.workspace.camera)
    true_camera = RobotSilhouette(info, pose, sim.workspace.table_top_corners())
    ious, true_camera_ious, sizes = [], [], []
    try:
        for joint_state, truth in _random_poses_in_view(sim, segmenter, 30):
            for masks, mask in ((ious, silhouette.mask(joint_state)), (true_camera_ious, true_camera.mask(joint_state))):
                masks.append((mask & truth).sum() / (mask | truth).sum())
            sizes.append(truth.sum())
    finally:
        sim.reset_puck(sim.puck_cell)  # back to the driver's own arm pose
    assert len(ious) == 30
    assert min(true_camera_ious) >= 0.9995, (min(true_camera_ious), np.argmin(true_camera_ious))
    assert min(ious) >= 0.99, (min(ious), np.argmin(ious))
    assert np.median(ious) >= 0.998
    assert min(sizes) > 3000 and max(sizes) > 40000  # small and large silhouettes were both seen


def test_the_table_hides_the_pedestal(sim, silhouette):
    cal = sim.calibration
    no_table = RobotSilhouette(cal.info, cal.pose)
    joint_state = sim.read_joint_state()
    assert no_table.mask(joint_state).sum() > silhouette.mask(joint_state).sum() + 5000


def test_bad_joint_states_are_refused_with_a_clear_error(sim, silhouette):
    joint_state = sim.read_joint_state()
    q = silhouette.joint_positions(joint_state)
    assert q.shape == (19,)
    with pytest.raises(JointStateError, match="19 joints.*shape \\(7,\\)"):
        silhouette.mask(q[:7])
    with pytest.raises(JointStateError, match="NaN or infinite positions for \\['right_e1'\\]"):
        bad = dict(zip(joint_state.names, joint_state.position))
        bad["right_e1"] = float("nan")
        silhouette.mask(bad)
    with pytest.raises(JointStateError, match="lacks 1 of baxter's 19 joints: \\['head_pan'\\]"):
        silhouette.mask({n: p for n, p in zip(joint_state.names, joint_state.position) if n != "head_pan"})
    with pytest.raises(JointStateError, match="NaN"):
        silhouette.mask(np.full(19, np.inf))


def test_the_same_model_re_posed_for_a_moved_camera_draws_what_a_new_one_would(sim, silhouette):
    import dataclasses

    cal = sim.calibration
    moved = dataclasses.replace(cal.pose, position=cal.pose.position + [0.004, -0.003, 0.002])
    joint_state = sim.read_joint_state()
    again = silhouette.with_pose(moved)
    fresh = RobotSilhouette(cal.info, moved, sim.workspace.table_top_corners())
    np.testing.assert_array_equal(again.mask(joint_state), fresh.mask(joint_state))
    assert (again.mask(joint_state) != silhouette.mask(joint_state)).any()  # it did move
    assert silhouette.pose is cal.pose and again.pose is moved  # the original is left as it was


def test_a_robot_placed_by_its_base_is_masked_where_mujoco_renders_it(tmp_path):
    """Baxter moved 10 cm forward and turned 3 degrees (a test-only robot.toml): its silhouette,
    posed by pinocchio at the placement, is MuJoCo's segmentation of the moved robot."""
    from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
    from lfp_baxter.robots.workspace import load_workspace
    from tests.support.moved_robot import moved_baxter

    moved = moved_baxter(tmp_path, (0.1, 0.0, 0.0), 3.0)
    workspace = load_workspace(moved.workspace_file)
    hardware = MujocoHardware(workspace, robot=moved)
    hardware.open()
    renderer = mujoco.Renderer(hardware.scene.model, workspace.camera.height, workspace.camera.width)
    renderer.enable_segmentation_rendering()
    try:
        info, pose = workspace_camera(workspace.camera)
        placed = RobotSilhouette(info, pose, workspace.table_top_corners(), robot=moved)
        at_home = RobotSilhouette(info, pose, workspace.table_top_corners())
        rng = np.random.default_rng(3)
        for _ in range(4):
            hardware.set_arm(np.array(moved.ik_posture) + rng.uniform(-0.3, 0.3, 7))
            truth = mujoco_robot_mask(hardware, renderer)
            state = hardware.joint_state()
            mask, home = placed.mask(state), at_home.mask(state)
            assert truth.sum() > 3000
            assert (mask & truth).sum() / (mask | truth).sum() >= 0.999
            assert (home & truth).sum() / (home | truth).sum() < 0.95  # it did move
    finally:
        renderer.close()
        hardware.close()


@pytest.fixture(scope="module", params=[n for n in robot_names() if n != "baxter"])
def other_robot(request):
    """A kinematic sim of each other robot of the catalogue, and a segmentation renderer of it."""
    with MujocoSimDriver(SimConfig(robot=request.param, motion="kinematic")) as other, \
            segmentation_renderer(other) as renderer:
        yield other, renderer


def test_every_other_robot_of_the_catalogue_is_masked_from_its_own_meshes(other_robot):
    """The Panda's (the SO-101's) silhouette from its own URDF's visuals (simplified where its
    robot.toml asks), posed by its joint state at its base, against MuJoCo's segmentation of the
    same robot: with the camera's true pose and with the pose the sim calibrated from its image
    of the grid (as the driver uses it); grown by the arm remover's margin, it covers every robot
    pixel."""
    sim, renderer = other_robot
    robot, cal = sim.robot, sim.calibration
    calibrated = RobotSilhouette(cal.info, cal.pose, sim.workspace.table_top_corners(), robot=robot)
    info, pose = workspace_camera(sim.workspace.camera)
    true_camera = RobotSilhouette(info, pose, sim.workspace.table_top_corners(), robot=robot)
    grown = ArmRemover(calibrated, cal.background)
    rng = np.random.default_rng(5)
    ious, true_camera_ious, uncovered = [], [], []
    try:
        while len(ious) < 8:
            sim.set_arm(np.clip(np.array(robot.ik_posture) + rng.uniform(-0.6, 0.6, len(robot.arm_joints)),
                                sim.limits.lower, sim.limits.upper))
            if _into_the_table(sim):
                continue
            truth = mujoco_robot_mask(sim, renderer)
            if truth.sum() < 3000:  # the arm must be in view
                continue
            state = sim.read_joint_state()
            for masks, silhouette in ((ious, calibrated), (true_camera_ious, true_camera)):
                mask = silhouette.mask(state)
                masks.append((mask & truth).sum() / (mask | truth).sum())
            uncovered.append(int((truth & ~grown.mask(state)).sum()))
    finally:
        sim.reset_puck(sim.puck_cell)
    print(f"{robot.name}: IoU calibrated min {min(ious):.4f} median {np.median(ious):.4f}; "
          f"true camera min {min(true_camera_ious):.4f}; uncovered {uncovered}")
    assert min(true_camera_ious) >= 0.999, true_camera_ious
    assert min(ious) >= 0.995 and np.median(ious) >= 0.998, ious
    assert max(uncovered) == 0, uncovered  # arm removal leaves no pixel of the arm
