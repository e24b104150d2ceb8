"""robots/description.py: a robot's folder read into a RobotDescription; Baxter's values are the
ones the code held before the catalogue; bad files are refused naming the file and the field."""

import re
import subprocess
import sys

import numpy as np
import pytest

from lfp_baxter.robots.description import (CATALOGUE_DIR, DEFAULT_ROBOT, RobotDescription, load_robot,
                                           load_robot_file, robot_names)

BAXTER_FILE = CATALOGUE_DIR / "baxter" / "robot.toml"


def test_baxters_values_are_the_ones_written_in_code_before():
    robot = load_robot()
    assert isinstance(robot, RobotDescription) and robot.name == DEFAULT_ROBOT == "baxter"
    assert robot.arm_joints == tuple(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))
    # robots/workspace.toml's old [robot] section
    assert robot.ik_posture == (0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.50)  # right_untucked
    assert robot.clear_posture == (-0.9, -1.0, 1.19, 1.94, -0.67, 1.03, 0.50)  # right_clear
    assert robot.held_joints == {"left_s0": -1.0, "left_s1": -2.07, "left_e0": 3.0, "left_e1": 2.55,
                                 "left_w0": 0.0, "left_w1": 0.01, "left_w2": 0.0, "head_pan": 0.0}  # left_tucked
    assert (robot.acceleration_rad_s2, robot.jerk_rad_s3) == (5.0, 80.0)
    # robots/scene.py's old gains: the arm's per joint, the left arm's the same, the head's 500, the finger's 200
    assert robot.servo_kp == (1500.0, 3000.0, 1000.0, 1500.0, 300.0, 300.0, 100.0)
    assert robot.held_servo_kp == robot.servo_kp + (500.0,)
    assert robot.gripper_joints == ("r_gripper_l_finger_joint",) and robot.gripper_kp == 200.0
    # drivers/mujoco_sim/physics.py's FINGER_OPEN, FINGER_CLOSED; ik.py's frame and TOP_GRASP_ROTATION
    assert (robot.gripper_open, robot.gripper_closed) == (0.020833, 0.0)
    assert robot.ik_frame == "right_gripper" and robot.tcp_offset_m == (0.0, 0.0, 0.0)
    assert robot.grasp_rotation == ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0))
    assert robot.posture_cost == 1e-3
    assert robot.base.is_identity and robot.workspace_file == CATALOGUE_DIR / "workspace.toml"
    assert robot.collision_model_file == CATALOGUE_DIR / "baxter" / "collision_model.toml"
    assert robot.shipped_limits()["right_w1"] == (-1.57079632679, 2.094, 4.0)
    assert load_robot("baxter") is robot  # read once


def test_the_catalogue_lists_the_folders_with_a_robot_file_and_refuses_other_names(tmp_path):
    assert "baxter" in robot_names()
    (tmp_path / "not_a_robot").mkdir()
    (tmp_path / "lone").mkdir()
    (tmp_path / "lone" / "robot.toml").write_text("")
    assert robot_names(tmp_path) == ("lone",)
    with pytest.raises(ValueError, match=re.escape("unknown robot 'atlas'; the catalogue") + ".*holds: .*baxter"):
        load_robot("atlas")


def test_the_base_places_the_root_frame_in_the_world():
    from lfp_baxter.robots.description import Base

    base = Base((0.1, -0.2, 0.3), 90.0)
    np.testing.assert_allclose(base.to_world([[1.0, 0.0, 0.0]]), [[0.1, 0.8, 0.3]], atol=1e-12)
    np.testing.assert_allclose(base.quaternion, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])
    assert not base.is_identity and Base().is_identity


def _write(tmp_path, replace: dict[str, str], arm_limits: str | None = None):
    folder = tmp_path / "baxter"
    folder.mkdir(exist_ok=True)
    text = BAXTER_FILE.read_text().replace('workspace = "workspace.toml"',
                                           f'workspace = "{CATALOGUE_DIR / "workspace.toml"}"')
    text = text.replace('collision_model = "collision_model.toml"', "")
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    (folder / "robot.toml").write_text(text)
    (folder / "arm_limits.toml").write_text(arm_limits if arm_limits is not None
                                            else (CATALOGUE_DIR / "baxter" / "arm_limits.toml").read_text())
    return folder / "robot.toml"


def test_a_copy_elsewhere_reads_the_same_but_for_its_folder(tmp_path):
    copy = load_robot_file(_write(tmp_path, {}), tmp_path)
    shipped = load_robot()
    assert copy.folder == tmp_path / "baxter" and copy.collision_model_file is None
    for field in ("arm_joints", "ik_posture", "held", "servo_kp", "grasp_rotation", "arm_limits", "workspace_file"):
        assert getattr(copy, field) == getattr(shipped, field), field


@pytest.mark.parametrize("old, new, message", [
    ("yaw_deg = 0.0", 'yaw_deg = "north"', "base.yaw_deg must be a finite number"),
    ("jerk_rad_s3 = 80.0", "jerk_rad_s3 = -80.0", "arm.jerk_rad_s3 must be a finite number > 0"),
    ("servo_kp = [1500.0, 3000.0, 1000.0, 1500.0, 300.0, 300.0, 100.0]", "servo_kp = [1500.0]",
     "arm.servo_kp must be 7 finite numbers > 0"),
    ("clear = [-0.9, ", "clear = [", "postures.clear must be 7 finite numbers"),
    ("frame = \"right_gripper\"\n", "", "ik.frame is missing"),
    ("grasp_rotation = [[-1.0, 0.0, 0.0]", "grasp_rotation = [[1.0, 0.0, 0.0]", "ik.grasp_rotation must be a rotation"),
    ('name = "baxter"', 'name = "panda"', "name must be the folder's name 'baxter'"),
    ("head_pan = 500.0\n", "", "held_servo_kp must give a gain for exactly the joints of \\[held\\]"),
    ('joints = ["r_gripper_l_finger_joint"]', 'joints = ["right_w2"]', "\\[held\\] or gripper.joints must not name the arm's joints: \\['right_w2'\\]"),
    ("[gripper]", "[grip]", "\\[gripper\\] is missing"),
    ('frame = "right_gripper"\n', 'frame = "right_gripper"\norientation = "sideways"\n',
     "ik.orientation must be one of 'full', 'down-axis', got 'sideways'"),
    ('workspace = "/', 'workspace = "/nowhere', "workspace workspace file not found"),
])
def test_bad_fields_are_refused_naming_the_file_and_the_field(tmp_path, old, new, message):
    path = _write(tmp_path, {old: new})
    with pytest.raises(ValueError, match=f"robot description {re.escape(str(path))}: {message}"):
        load_robot_file(path, tmp_path)


def test_bad_arm_limits_are_refused_naming_their_file_and_joint(tmp_path):
    path = _write(tmp_path, {}, arm_limits="right_s0 = [-1.7, 1.7, 1.5]\n")
    with pytest.raises(ValueError, match=re.escape(f"arm limits file {path.parent / 'arm_limits.toml'}") + " gives no limits"):
        load_robot_file(path, tmp_path)
    limits = (CATALOGUE_DIR / "baxter" / "arm_limits.toml").read_text().replace("right_e1 = [-0.05, 2.618, 1.5]",
                                                                               "right_e1 = [2.618, -0.05, 1.5]")
    with pytest.raises(ValueError, match="right_e1 must be \\[lower, upper, velocity\\] with lower < upper"):
        load_robot_file(_write(tmp_path, {}, arm_limits=limits), tmp_path)


def test_the_description_reads_without_mujoco_pinocchio_or_the_urdf():
    """The bridge's install has none of them (bench/bench_bridge_install.py)."""
    code = ("import sys\n"
            "for name in ('mujoco', 'pinocchio', 'example_robot_data', 'trimesh', 'mink'): sys.modules[name] = None\n"
            "from lfp_baxter.robots.description import load_robot\n"
            "from lfp_baxter.drivers.grid_arm.motion.limits import shipped_arm_joint_limits\n"
            "print(shipped_arm_joint_limits(load_robot()).names[0])\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "right_s0"


def test_the_ik_orientation_is_full_unless_the_file_says_down_axis(tmp_path):
    assert load_robot("baxter").ik_orientation == "full" and load_robot("panda").ik_orientation == "full"
    assert load_robot("so101").ik_orientation == "down-axis"
    down = load_robot_file(_write(tmp_path, {'frame = "right_gripper"\n':
                                             'frame = "right_gripper"\norientation = "down-axis"\n'}), tmp_path)
    assert down.ik_orientation == "down-axis"


def test_the_silhouette_meshes_are_simplified_only_where_the_file_asks(tmp_path):
    assert load_robot("baxter").silhouette_cell_m is None and load_robot("panda").silhouette_cell_m is None
    assert load_robot("so101").silhouette_cell_m == 0.001
    asked = load_robot_file(_write(tmp_path, {"[gripper]": "[silhouette]\ncell_m = 0.002\n\n[gripper]"}), tmp_path)
    assert asked.silhouette_cell_m == 0.002
    path = _write(tmp_path, {"[gripper]": "[silhouette]\ncell_m = 0\n\n[gripper]"})
    with pytest.raises(ValueError, match=f"{re.escape(str(path))}: silhouette.cell_m must be a finite number > 0"):
        load_robot_file(path, tmp_path)
