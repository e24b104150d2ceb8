"""robots/scene.py: the MjSpec-built world, and what the overhead camera renders of it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lfp_baxter.core.grid import Cell
from lfp_baxter.robots.baxter import model as baxter
from lfp_baxter.robots.scene import (
    CAMERA, GRASP_WELD, GROUP_HUMAN, GROUP_ROBOT, GROUP_WORLD, PUCK, build_scene,
)

DARK, WHITE = 60, 200
PUCK_CELLS = [Cell(0, 0), Cell(14, 8), Cell(7, 4), Cell(14, 0), Cell(3, 6)]


@pytest.fixture(scope="module")
def scene():
    return build_scene()


@pytest.fixture(scope="module")
def renderer(scene):
    cam = scene.workspace.camera
    r = mujoco.Renderer(scene.model, height=cam.height, width=cam.width)
    yield r
    r.close()


def body_geoms(model, body_ids) -> np.ndarray:
    return np.flatnonzero(np.isin(model.geom_bodyid, list(body_ids)))


def subtree(model, root: int) -> set[int]:
    """Bodies below ``root`` (``root`` included)."""
    bodies = {root}
    for b in range(model.nbody):
        parent = b
        while parent != 0:
            if parent == root:
                bodies.add(b)
                break
            parent = model.body_parentid[parent]
    return bodies


# -- structure ---------------------------------------------------------------------------------

def test_camera_matches_the_workspace(scene):
    m, ws = scene.model, scene.workspace
    assert scene.camera == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA) >= 0
    assert m.cam_fovy[scene.camera] == pytest.approx(ws.camera.fovy_deg)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.cam_xpos[scene.camera], ws.camera.position, atol=1e-12)
    # MuJoCo's camera frame is (x right, y up, looking along -z): flip y and z to get OpenCV's.
    optical = d.cam_xmat[scene.camera].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    np.testing.assert_allclose(optical, ws.camera.rotation_base_from_optical, atol=1e-9)
    assert m.vis.global_.offwidth >= ws.camera.width and m.vis.global_.offheight >= ws.camera.height


def test_puck_is_a_free_body(scene):
    m, ws = scene.model, scene.workspace
    assert scene.puck_body == m.body(PUCK).id
    assert m.body_jntnum[scene.puck_body] == 1
    joint = m.body_jntadr[scene.puck_body]
    assert m.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE
    assert scene.puck_qpos_adr == m.jnt_qposadr[joint]
    geom = body_geoms(m, [scene.puck_body])
    assert len(geom) == 1
    g = geom[0]
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
    np.testing.assert_allclose(m.geom_size[g][:2], [ws.puck_diameter / 2, ws.puck_height / 2])
    assert m.body_mass[scene.puck_body] == pytest.approx(ws.puck_mass)
    assert m.geom_contype[g] and m.geom_conaffinity[g]  # the puck rests on the table by contact


def test_grid_lines(scene):
    m, ws = scene.model, scene.workspace
    names = [m.geom(i).name for i in range(m.ngeom)]
    columns = [n for n in names if n.startswith("grid_col_line_")]
    rows = [n for n in names if n.startswith("grid_row_line_")]
    assert len(columns) == ws.grid.columns + 1 == 16
    assert len(rows) == ws.grid.rows + 1 == 10
    for name in columns + rows:
        g = m.geom(name).id
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
        assert m.geom_group[g] == GROUP_WORLD
        assert m.geom_pos[g][2] > ws.table_top_z  # painted on top of the table


def test_grasp_weld_starts_inactive(scene):
    m = scene.model
    eq = scene.grasp_weld
    assert eq == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, GRASP_WELD) >= 0
    assert m.eq_type[eq] == mujoco.mjtEq.mjEQ_WELD
    assert {m.eq_obj1id[eq], m.eq_obj2id[eq]} == {m.body("right_gripper").id, scene.puck_body}  # the IK frame's body
    assert scene.gripper_body == m.body(scene.robot.ik_frame).id
    assert not m.eq_active0[eq]
    assert not mujoco.MjData(m).eq_active[eq]


def test_the_held_joints_and_the_gripper_have_their_servos(scene):
    """Baxter's left arm and head held by servos at robot.toml's gains, the finger by its own."""
    m, robot = scene.model, scene.robot
    held = [m.actuator_trnid[a, 0] for a in scene.held_actuators]
    assert held == [m.joint(j).id for j in robot.held_joints]
    assert tuple(m.actuator_gainprm[scene.held_actuators, 0]) == robot.held_servo_kp
    assert [m.actuator_trnid[a, 0] for a in scene.gripper_actuators] == [m.joint("r_gripper_l_finger_joint").id]
    assert m.actuator_gainprm[scene.gripper_actuators[0], 0] == 200.0
    np.testing.assert_array_equal(m.actuator_gainprm[scene.arm_actuators, 0], robot.servo_kp)
    assert list(scene.arm_actuators) + list(scene.held_actuators) + list(scene.gripper_actuators) == list(range(m.nu))


def test_right_arm_has_position_servos(scene):
    m = scene.model
    assert scene.arm_joints == baxter.RIGHT_ARM_JOINTS
    assert len(scene.arm_actuators) == 7
    for joint, act in zip(baxter.RIGHT_ARM_JOINTS, scene.arm_actuators):
        assert m.actuator_trntype[act] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.actuator_trnid[act, 0] == m.joint(joint).id
        kp = m.actuator_gainprm[act, 0]
        # A position servo: force = kp * ctrl - kp * q - kv * qdot.
        assert kp > 0
        assert m.actuator_biasprm[act, 1] == pytest.approx(-kp)
        assert m.actuator_biasprm[act, 2] < 0
        assert m.actuator_gaintype[act] == mujoco.mjtGain.mjGAIN_FIXED
        assert m.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_AFFINE


def test_geom_groups_and_collisions(scene):
    m = scene.model
    robot = body_geoms(m, subtree(m, m.body("base").id))
    assert len(robot) > 20
    assert np.all(m.geom_group[robot] == GROUP_ROBOT)
    assert np.all(m.geom_contype[robot] == 0) and np.all(m.geom_conaffinity[robot] == 0)
    human = body_geoms(m, [m.body(f"human_{s}").id for s in scene.human_mocap])
    assert len(human) == 3
    assert np.all(m.geom_group[human] == GROUP_HUMAN)
    assert np.all(m.geom_contype[human] == 0) and np.all(m.geom_conaffinity[human] == 0)
    world = np.setdiff1d(np.arange(m.ngeom), np.concatenate([robot, human]))
    assert np.all(m.geom_group[world] == GROUP_WORLD)


def test_world_frame_is_baxters_base(scene):
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    base = m.body("base").id
    assert m.body_parentid[base] == 0
    np.testing.assert_allclose(d.xpos[base], 0.0, atol=1e-12)
    np.testing.assert_allclose(d.xmat[base].reshape(3, 3), np.eye(3), atol=1e-12)
    floor = m.geom("floor").id
    assert m.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
    assert d.geom_xpos[floor][2] == pytest.approx(-0.93) == pytest.approx(scene.workspace.floor_z)
    # The pedestal's mesh reaches down to the floor (its model ends a few mm above it).
    pedestal = body_geoms(m, [m.body("pedestal").id])
    lowest = min(
        (m.mesh_vert[m.mesh_vertadr[m.geom_dataid[g]]:][: m.mesh_vertnum[m.geom_dataid[g]]]
         @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g])[:, 2].min()
        for g in pedestal if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
    )
    assert abs(lowest - scene.workspace.floor_z) < 0.015


# -- rendering ---------------------------------------------------------------------------------

def project(ws, points) -> np.ndarray:
    """Pixel coordinates (u, v) of base-frame points through the workspace's camera model."""
    cam = ws.camera
    K, R, t = cam.intrinsics, cam.rotation_base_from_optical, cam.position
    p = (np.atleast_2d(points) - t) @ R  # rows: R^T (p - t)
    assert np.all(p[:, 2] > 0), "point behind the camera"
    u = K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]
    v = K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]
    return np.column_stack([u, v])


def pixel(image, uv) -> np.ndarray:
    u, v = int(round(uv[0])), int(round(uv[1]))  # OpenCV: pixel centres at integers
    return image[v, u]


@pytest.fixture(scope="module")
def world_option():
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[GROUP_WORLD] = 1
    return option


@pytest.fixture(scope="module")
def renders(scene, renderer, world_option):
    """World-only renders with the puck in each of PUCK_CELLS."""
    m, ws = scene.model, scene.workspace
    d = mujoco.MjData(m)
    images = {}
    for cell in PUCK_CELLS:
        d.qpos[scene.puck_qpos_adr : scene.puck_qpos_adr + 3] = ws.puck_rest_position(cell)
        d.qpos[scene.puck_qpos_adr + 3 : scene.puck_qpos_adr + 7] = [1, 0, 0, 0]
        mujoco.mj_forward(m, d)
        renderer.update_scene(d, camera=scene.camera, scene_option=world_option)
        images[cell] = (renderer.render().copy(), d.xpos[scene.puck_body].copy())
    return images


def test_render_size(scene, renders):
    cam = scene.workspace.camera
    for image, _ in renders.values():
        assert image.shape == (cam.height, cam.width, 3) and image.dtype == np.uint8


@pytest.mark.parametrize("cell", PUCK_CELLS, ids=str)
def test_puck_reads_dark_where_projected(scene, renders, cell):
    ws = scene.workspace
    image, puck = renders[cell]
    np.testing.assert_allclose(puck, ws.puck_rest_position(cell), atol=1e-12)
    uv = project(ws, puck)[0]
    assert np.all(pixel(image, uv) < DARK), pixel(image, uv)
    # The dark blob is the puck: centred on the projection, about the puck's projected size.
    dark = np.all(image < DARK, axis=2)
    rows, cols = np.nonzero(dark)
    np.testing.assert_allclose([cols.mean(), rows.mean()], uv, atol=1.5)
    radius_px = ws.camera.focal_px * (ws.puck_diameter / 2) / (ws.camera.position[2] - puck[2])
    assert dark.sum() == pytest.approx(np.pi * radius_px**2, rel=0.15)
    # A table pixel (the centre of a cell two columns away) is not dark.
    other = Cell(cell.x + 2 if cell.x < 12 else cell.x - 2, cell.y)
    table_uv = project(ws, [*ws.cell_centre_xy(other), ws.table_top_z])[0]
    assert np.any(pixel(image, table_uv) >= DARK), pixel(image, table_uv)
    assert not np.all(pixel(image, table_uv) > WHITE)


def test_principal_point_to_sub_pixel(scene, renders):
    """The puck at the grid centre lies on the optical axis: its blob is centred on (cx, cy)."""
    ws = scene.workspace
    image, puck = renders[Cell(7, 4)]
    dark = np.all(image < DARK, axis=2)
    rows, cols = np.nonzero(dark)
    uv = project(ws, puck)[0]
    np.testing.assert_allclose(uv, ws.camera.intrinsics[:2, 2], atol=1e-9)
    np.testing.assert_allclose([cols.mean(), rows.mean()], uv, atol=0.1)


def test_grid_corners_show_white_lines(scene, renders):
    ws = scene.workspace
    image, _ = renders[Cell(7, 4)]
    white = np.all(image > WHITE, axis=2)
    corners = project(ws, [[*c, ws.table_top_z] for c in ws.grid_corners_xy()])
    for uv in corners:
        u, v = int(round(uv[0])), int(round(uv[1]))
        window = white[v - 3 : v + 4, u - 3 : u + 4]
        assert window.any(), f"no grid line pixels within 3 px of corner {uv}"
    # Between lines (a cell centre) there is no white.
    u, v = np.round(project(ws, [*ws.cell_centre_xy(Cell(7, 4)) + [0.0, -ws.cell_size], ws.table_top_z])[0]).astype(int)
    assert not white[v - 3 : v + 4, u - 3 : u + 4].any()


def test_image_orientation_matches_the_grid_protocol(scene, renders):
    """Cell (0, 0) bottom-left, (14, 8) top-right; x grows to the right, y upward."""
    cam = scene.workspace.camera

    def blob_centre(cell):
        dark = np.all(renders[cell][0] < DARK, axis=2)
        rows, cols = np.nonzero(dark)
        return cols.mean(), rows.mean()

    u0, v0 = blob_centre(Cell(0, 0))
    u1, v1 = blob_centre(Cell(14, 8))
    u2, v2 = blob_centre(Cell(14, 0))
    assert u0 < cam.width / 2 and v0 > cam.height / 2  # bottom-left (rows count downward)
    assert u1 > cam.width / 2 and v1 < cam.height / 2  # top-right
    assert u2 > cam.width / 2 and v2 > cam.height / 2  # bottom-right
    assert u2 - u0 > 0.6 * cam.width and abs(v2 - v0) < 1.0  # a row is horizontal in the image
    assert v0 - v1 > 0.4 * cam.height
