"""``lfp bridge --camera SPEC``: the bridge serves another camera's frames (a video file here, a
USB camera at a real table) in place of the robot's own, through the unchanged protocol."""

import numpy as np
import pytest

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.lfp.app.cli import main
from tests.support.camera_video import sim_renders, write_video


def test_the_bridge_serves_the_video_files_frames(tmp_path):
    frame = sim_renders([Cell(9, 5)])[0]
    video = write_video(tmp_path / "table.avi", [frame] * 4, fps=20)
    port = free_port()
    bridge = start_bridge(port, "camerabridge", "--realtime-factor", "0", "--camera", f"video:{video}?loop=1")
    hardware = ZenohHardware(ZenohLink(robot_id="camerabridge", endpoint=f"tcp/127.0.0.1:{port}"))
    try:
        hardware.open()
        served = hardware.camera_frame()
        assert np.array_equal(served.image, frame)  # lossless video: the very pixels
        assert not hardware.serves("empty_scene")  # the sim's render of the empty table is not this camera's
    finally:
        hardware.close()
        stop_bridge(bridge)


def test_a_bad_camera_spec_is_refused_before_anything_starts(capsys):
    assert main(["bridge", "--camera", "webcam:0"]) == 2
    assert "camera" in capsys.readouterr().err
    assert main(["bridge", "--backend", "baxter", "--camera", "usb:0", "--camera-topic", "/image"]) == 2
    assert "--camera-topic and --camera" in capsys.readouterr().err
