"""robots/safety_envelope.py: the lab's file read, the table taken from the robot's workspace
file (or the lab's own), the box drawn around it, the lengths scaled to the robot's table, bad
entries refused naming them."""

import numpy as np
import pytest

from lfp_baxter.robots.description import load_robot
from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE, load_envelope_config
from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE, load_workspace


def test_the_shipped_envelope_takes_its_table_from_the_workspace():
    config = load_envelope_config()
    workspace = load_workspace()
    assert config.table_top_z == workspace.table_top_z
    np.testing.assert_allclose(config.table_upper_xy - config.table_lower_xy, workspace.table_size_xy)
    assert config.other_arm_posture == load_robot("baxter").held_joints  # Baxter's left arm tucked
    assert config.other_arm_posture["left_s1"] == -2.07
    assert "top_z" not in DEFAULT_ENVELOPE_FILE.read_text()  # the table's height is written once
    assert config.box_lower[2] <= config.table_top_z < config.box_upper[2]
    # Baxter's box as it was written before it was drawn around the table
    np.testing.assert_allclose(config.box_lower, [0.25, -0.81, -0.03], atol=1e-12)
    np.testing.assert_allclose(config.box_upper, [1.07, 0.29, 0.57], atol=1e-12)


def test_each_robot_gets_its_own_table_and_the_lengths_scaled_to_it():
    baxter, panda, so101 = (load_envelope_config(robot=load_robot(n)) for n in ("baxter", "panda", "so101"))
    np.testing.assert_array_equal(panda.box_lower, baxter.box_lower)  # the same table
    workspace = load_robot("so101").workspace()
    assert so101.table_top_z == workspace.table_top_z and workspace.scale == pytest.approx(0.45)
    np.testing.assert_allclose(so101.table_upper_xy - so101.table_lower_xy, workspace.table_size_xy)
    for field in ("gripper_table_margin", "link_table_margin", "body_margin", "max_point_step"):
        assert getattr(so101, field) == pytest.approx(getattr(baxter, field) * 0.45)
    assert so101.box_upper[2] - so101.table_top_z == pytest.approx(0.60 * 0.45)


def _copy(tmp_path, replace=None):
    text = f'workspace_file = "{DEFAULT_WORKSPACE_FILE}"\n' + DEFAULT_ENVELOPE_FILE.read_text()
    for old, new in (replace or {}).items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "envelope.toml"
    path.write_text(text)
    return path


def test_a_lab_file_elsewhere_names_its_workspace(tmp_path):
    config = load_envelope_config(_copy(tmp_path, {"table_margin_m = 0.005": "table_margin_m = 0.02"}))
    assert config.gripper_table_margin == 0.02 and config.source == tmp_path / "envelope.toml"


@pytest.mark.parametrize("old, new, message", [
    ("box_beyond_table_m = 0.10", "box_beyond_table_m = -0.1", "box_beyond_table_m must be a finite number >= 0"),
    ("box_height_m = 0.60", "box_height_m = 0", "box_height_m must be a finite number > 0"),
    ("box_height_m = 0.60", "box_height_m = 0.004", "lowest height the table allows"),
    ("body_margin_m = 0.01", "body_margin_m = -0.01", "body_margin_m must be a finite number >= 0"),
    ("max_point_step_m = 0.004", "max_point_step_m = 0", "max_point_step_m must be a finite number > 0"),
    ('assumed_posture = "held"', 'assumed_posture = "left_waving"', "is not one of"),
    ("self_margin_m = 0.0\n", "", "lacks the entry 'self_margin_m'"),
])
def test_bad_entries_are_refused_naming_them(tmp_path, old, new, message):
    with pytest.raises(ValueError, match=message):
        load_envelope_config(_copy(tmp_path, {old: new}))


def test_a_missing_or_broken_file(tmp_path):
    (tmp_path / "alone.toml").write_text('workspace_file = "workspace.toml"\n' + DEFAULT_ENVELOPE_FILE.read_text())
    with pytest.raises(ValueError, match="workspace_file .the table.: workspace file not found"):
        load_envelope_config(tmp_path / "alone.toml")
    with pytest.raises(FileNotFoundError, match="safety envelope file not found"):
        load_envelope_config(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("[[[")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_envelope_config(tmp_path / "bad.toml")
