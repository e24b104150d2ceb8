import mujoco
import numpy as np
import pinocchio
import pytest

from lfp_baxter.robots import robot_model
from lfp_baxter.robots.baxter import model as baxter


@pytest.fixture(scope="module")
def models():
    robot = baxter.baxter()
    mj = mujoco.MjModel.from_xml_string(robot_model.mujoco_urdf(robot))
    pin = robot_model.load_pinocchio_model(robot)
    return mj, pin


def test_mujoco_model_has_all_joints_and_gripper_frames(models):
    mj, pin = models
    mj_joints = {mj.joint(i).name for i in range(mj.njnt)}
    pin_joints = set(pin.names[1:])
    assert mj_joints == pin_joints
    for frame in baxter.GRIPPER_FRAMES:
        assert mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, frame) >= 0, frame
    assert set(baxter.RIGHT_ARM_JOINTS) <= mj_joints


def test_visual_meshes_are_loaded(models):
    mj, _ = models
    assert mj.nmesh >= 10
    # every arm link carries a visual mesh
    for body in ("right_upper_shoulder", "right_lower_forearm", "right_wrist"):
        body_id = mj.body(body).id
        geoms = [g for g in range(mj.ngeom) if mj.geom_bodyid[g] == body_id]
        assert any(mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in geoms), body


def test_gripper_forward_kinematics_match_pinocchio(models):
    mj, pin = models
    data = mujoco.MjData(mj)
    pdata = pin.createData()
    rng = np.random.default_rng(0)
    frame_ids = {f: pin.getFrameId(f) for f in baxter.GRIPPER_FRAMES}
    worst = 0.0
    for _ in range(100):
        q_pin = rng.uniform(pin.lowerPositionLimit, pin.upperPositionLimit)
        for j in range(1, pin.njoints):
            name = pin.names[j]
            data.qpos[mj.joint(name).qposadr[0]] = q_pin[pin.joints[j].idx_q]
        mujoco.mj_kinematics(mj, data)
        pinocchio.framesForwardKinematics(pin, pdata, q_pin)
        for frame, fid in frame_ids.items():
            body = mj.body(frame).id
            placement = pdata.oMf[fid]
            worst = max(worst, np.linalg.norm(data.xpos[body] - placement.translation))
            rot_err = np.linalg.norm(data.xmat[body].reshape(3, 3) - placement.rotation)
            assert rot_err < 1e-6, (frame, rot_err)
    assert worst < 1e-6, worst


# -- any robot: the base placement, other packages' meshes ----------------------------------------
def test_a_robot_placed_by_its_base_has_its_frames_where_the_placement_says(tmp_path):
    """Baxter moved 10 cm forward, 2 cm left and turned 5 degrees: the scene's MuJoCo, the IK's
    arm model and pinocchio put every frame at the placement times the unmoved frame."""
    from lfp_baxter.robots.description import load_robot
    from lfp_baxter.robots.scene import build_scene
    from tests.support.moved_robot import moved_baxter

    moved, home = moved_baxter(tmp_path, (0.1, 0.02, 0.0), 5.0), load_robot()
    scene, unmoved = build_scene(robot=moved), build_scene(robot=home)
    arm = robot_model.load_arm_model(moved)
    pin_model = robot_model.load_pinocchio_model(moved)
    pin_data = pin_model.createData()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = np.array(moved.ik_posture) + rng.uniform(-0.5, 0.5, 7)
        datas = []
        for model, qpos_adr in ((scene.model, scene.arm_qpos_adr), (unmoved.model, unmoved.arm_qpos_adr),
                                (arm, np.arange(7))):
            data = mujoco.MjData(model)
            data.qpos[qpos_adr] = q
            mujoco.mj_kinematics(model, data)
            datas.append(data)
        placed, at_home, in_arm = (d.xpos[m.body(moved.ik_frame).id] for d, m in
                                   zip(datas, (scene.model, unmoved.model, arm)))
        np.testing.assert_allclose(placed, moved.base.to_world(at_home), atol=1e-9)
        np.testing.assert_allclose(in_arm, placed, atol=1e-9)
        rotation = datas[0].xmat[scene.model.body(moved.ik_frame).id].reshape(3, 3)
        np.testing.assert_allclose(rotation, moved.base.rotation @ datas[1].xmat[unmoved.model.body(moved.ik_frame).id]
                                   .reshape(3, 3), atol=1e-9)
        full = np.zeros(pin_model.nq)
        for joint, value in zip(moved.arm_joints, q):
            full[pin_model.joints[pin_model.getJointId(joint)].idx_q] = value
        pinocchio.framesForwardKinematics(pin_model, pin_data, full)
        frame = pin_data.oMf[pin_model.getFrameId(moved.ik_frame)]
        np.testing.assert_allclose(frame.translation, placed, atol=1e-9)
        np.testing.assert_allclose(frame.rotation, rotation, atol=1e-9)
    base = scene.model.body("base").id
    np.testing.assert_allclose(scene.model.body_pos[base], [0.1, 0.02, 0.0])


def test_ik_on_the_placed_arm_reaches_world_targets(tmp_path):
    from lfp_baxter.drivers.grid_arm.motion.ik import ArmIK
    from tests.support.moved_robot import moved_baxter

    moved = moved_baxter(tmp_path, (0.1, 0.0, 0.0))
    ik = ArmIK.for_robot(moved, robot_model.load_arm_model(moved))
    target = np.array([0.70, -0.26, 0.05])  # over the grid, 10 cm nearer the moved base than for Baxter at home
    pose = ik.forward(ik.solve(target))
    np.testing.assert_allclose(pose.translation(), target, atol=5e-4)


_MINI_URDF = """<robot name="mini">
  <link name="root"><visual><geometry><mesh filename="meshes/cube.stl"/></geometry></visual></link>
  <link name="tip">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://example-robot-data/robots/so_arm_description/meshes/so101/base_so101_v2.stl"/></geometry></visual>
    <visual><origin xyz="0 0 0.1"/><geometry><mesh filename="{absolute}"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute"><parent link="root"/><child link="tip"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
</robot>
"""


def test_meshes_of_other_packages_relative_and_absolute_paths_and_stl_as_they_are(tmp_path, monkeypatch):
    import trimesh

    from lfp_baxter.robots.description import CATALOGUE_DIR, load_robot_file

    monkeypatch.setenv("LFP_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "urdf" / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "urdf" / "meshes" / "cube.stl")
    trimesh.creation.icosphere(radius=0.02).export(tmp_path / "ball.dae")  # converted, not copied
    urdf = tmp_path / "urdf" / "mini.urdf"
    urdf.write_text(_MINI_URDF.format(absolute=tmp_path / "ball.dae"))
    folder = tmp_path / "robots" / "mini"
    folder.mkdir(parents=True)
    (folder / "arm_limits.toml").write_text("j1 = [-1.0, 1.0, 2.0]\n")
    (folder / "robot.toml").write_text(f"""name = "mini"
title = "a test's one-joint arm"
urdf = "{urdf}"
workspace = "{CATALOGUE_DIR / 'workspace.toml'}"
[arm]
joints = ["j1"]
acceleration_rad_s2 = 1.0
jerk_rad_s3 = 10.0
servo_kp = [10.0]
[postures]
ik = [0.0]
clear = [0.5]
[ik]
frame = "tip"
tcp_offset_m = [0.0, 0.0, 0.0]
grasp_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
posture_cost = 1e-3
[gripper]
joints = ["j1_finger"]
open = 0.01
closed = 0.0
kp = 1.0
""")
    mini = load_robot_file(folder / "robot.toml", tmp_path / "robots")
    names = robot_model.mesh_names(mini)
    # one file each, named by its path below the meshes' common folder, all of them STL for MuJoCo
    assert len(set(names.values())) == 3 and all(name.endswith(".stl") for name in names.values())
    assert names["meshes/cube.stl"].endswith("urdf__meshes__cube.stl")
    model = mujoco.MjModel.from_xml_string(robot_model.mujoco_urdf(mini))
    assert model.nmesh == 3 and model.njnt == 1
    shipped = robot_model.in_example_robot_data("so_arm_description/meshes/so101/base_so101_v2.stl")
    copies = [v.mesh_file for v in robot_model.visuals(mini) if v.mesh_file.name.endswith("base_so101_v2.stl")]
    assert len(copies) == 1 and copies[0].read_bytes() == shipped.read_bytes()  # an STL is copied as it is
    assert {v.link for v in robot_model.visuals(mini)} == {"root", "tip"}
    assert robot_model.load_pinocchio_model(mini).nq == 1
    assert robot_model.urdf_limits(mini) == {"j1": (-1.0, 1.0, 2.0)}
