"""``lfp bridge --envelope FILE``: the lab's envelope file is what the bridge holds commands to;
a bad one stops it before it serves anything (exit 2, the entry named)."""

import pytest

from bench.envelope_cases import cosine_trajectory
from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE
from lfp_baxter.robots.workspace import DEFAULT_WORKSPACE_FILE


def test_lfp_bridge_holds_commands_to_the_envelope_file_it_is_given(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere.toml"  # a lab's own table, named relative to the file: not there
    elsewhere.write_text('workspace_file = "workspace.toml"\n' + DEFAULT_ENVELOPE_FILE.read_text())
    assert main(["bridge", "--envelope", str(elsewhere)]) == 2  # refused before anything is opened
    assert "workspace_file (the table): workspace file not found" in capsys.readouterr().err
    (tmp_path / "workspace.toml").write_text(DEFAULT_WORKSPACE_FILE.read_text())
    broken = tmp_path / "broken.toml"
    broken.write_text(DEFAULT_ENVELOPE_FILE.read_text().replace("body_margin_m = 0.01", "body_margin_m = -1"))
    assert main(["bridge", "--envelope", str(broken)]) == 2
    assert "body_margin_m must be a finite number >= 0" in capsys.readouterr().err
    strict = tmp_path / "strict.toml"  # the gripper 15 cm above the table: more than the sim's start pose has
    strict.write_text(DEFAULT_ENVELOPE_FILE.read_text().replace("table_margin_m = 0.005", "table_margin_m = 0.15"))
    port = free_port()
    bridge = start_bridge(port, "strict", "--realtime-factor", "0", "--envelope", str(strict))
    client = ZenohHardware(ZenohLink(robot_id="strict", endpoint=f"tcp/127.0.0.1:{port}"))
    try:
        client.open()
        q = client.joint_state().select(client.arm_joint_names)
        with pytest.raises(CommandRefusedError, match="below the table's plane plus its 0.15 m margin"):
            client.follow(cosine_trajectory([q, q + [0, 0, 0, 0, 0, 0, 0.05]]))
    finally:
        client.close()
        stop_bridge(bridge)
