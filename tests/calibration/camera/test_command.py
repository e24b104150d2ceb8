"""``calibration/camera/command.py``: the calibration replaces its folder whole, so a folder holding
anything but a calibration's own files is refused before the operator is asked for anything."""

import argparse

import pytest

from lfp_baxter.calibration.camera.camera_calibration import FILES
from lfp_baxter.calibration.camera.command import CALIBRATION_OUTPUT, run_calibrate
from lfp_baxter.core.output_folder import OutputFolderError, check_output_folder


def test_an_earlier_calibration_is_its_own_and_anything_else_is_refused(tmp_path):
    for name in FILES:
        (tmp_path / name).write_text("x")
    check_output_folder(tmp_path, CALIBRATION_OUTPUT)
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match=f"{tmp_path / 'notes.txt'} would be lost"):
        check_output_folder(tmp_path, CALIBRATION_OUTPUT)


def test_the_folder_is_checked_before_any_robot_is_opened(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")

    def open_driver(*args, **kwargs):
        raise AssertionError("a robot was opened for a folder that is refused")

    args = argparse.Namespace(out=tmp_path, workspace=None, driver="sim")
    with pytest.raises(OutputFolderError, match="notes.txt would be lost"):
        run_calibrate(args, open_driver)
    assert (tmp_path / "notes.txt").read_text() == "mine"
