"""robots/safety_envelope.py: the lab's file read, the table taken from the workspace file, bad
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


def _copy(tmp_path, replace=None):
    text = DEFAULT_ENVELOPE_FILE.read_text().replace('workspace_file = "workspace.toml"',
                                                     f'workspace_file = "{DEFAULT_WORKSPACE_FILE}"')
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
    ("box_lower_m = [0.25", "box_lower_m = [1.5", "must lie below box_upper_m"),
    ("box_lower_m = [0.25, -0.81, -0.03]", "box_lower_m = [0.25, -0.85]", "3 finite numbers"),
    ("box_lower_m = [0.25, -0.81, -0.03]", "box_lower_m = [0.25, -0.81, 0.2]", "lowest height the table allows"),
    ("body_margin_m = 0.01", "body_margin_m = -0.01", "body_margin_m must be a finite number >= 0"),
    ("max_point_step_m = 0.004", "max_point_step_m = 0", "max_point_step_m must be a finite number > 0"),
    ('assumed_posture = "held"', 'assumed_posture = "left_waving"', "is not one of"),
    ("self_margin_m = 0.0\n", "", "lacks the entry 'self_margin_m'"),
])
def test_bad_entries_are_refused_naming_them(tmp_path, old, new, message):
    with pytest.raises(ValueError, match=message):
        load_envelope_config(_copy(tmp_path, {old: new}))


def test_a_missing_or_broken_file(tmp_path):
    (tmp_path / "alone.toml").write_text(DEFAULT_ENVELOPE_FILE.read_text())  # its workspace.toml is not beside it
    with pytest.raises(ValueError, match="workspace_file .the table.: workspace file not found"):
        load_envelope_config(tmp_path / "alone.toml")
    with pytest.raises(FileNotFoundError, match="safety envelope file not found"):
        load_envelope_config(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("[[[")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_envelope_config(tmp_path / "bad.toml")
