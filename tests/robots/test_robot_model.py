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
