"""``lfp calibrate`` and the calibration folder it writes, read back by the driver."""

import cv2
import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_calibration import FILES, CalibrationError, CameraCalibration
from lfp_baxter.calibration.camera.camera_info import CameraInfo, write_camera_info
from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.lfp.app.cli import main


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal") / "overhead"
    assert main(["calibrate", "--driver", "sim+kinematic", "--out", str(folder)]) == 0
    return folder


def test_lfp_calibrate_writes_a_calibration_that_fits(calibrated, ws):
    assert sorted(p.name for p in calibrated.iterdir()) == sorted(FILES)
    cal = CameraCalibration.load(calibrated)
    assert cal.points == 160 and cal.reprojection_rms_px < 0.5
    assert np.linalg.norm(cal.pose.position - ws.camera.position) < 0.002
    np.testing.assert_allclose(cal.grid_corners_px(ws), ws.grid_image_corners(), atol=0.3)
    assert cal.background.shape == (480, 640, 3)


def test_the_driver_uses_the_calibration_it_is_given(calibrated, ws):
    cal = CameraCalibration.load(calibrated)
    with open_driver("sim+kinematic", calibration_dir=calibrated) as driver:
        camera = driver.describe()["camera"]
        assert camera["calibration"]["source"] == str(calibrated)
        np.testing.assert_allclose(camera["grid_corners_px"], cal.grid_corners_px(ws))
        np.testing.assert_array_equal(driver.perception.arm_remover.background, cal.background)


def test_a_calibration_for_another_camera_size_is_refused(calibrated, tmp_path):
    cal = CameraCalibration.load(calibrated)
    small = CameraCalibration(CameraInfo(320, 240, cal.info.K / 2 + np.diag([0, 0, 0.5])), cal.pose,
                              cv2.resize(cal.background, (320, 240)), 0.1, 0.2, 160)
    small.save(tmp_path / "small")
    with pytest.raises(DriverError, match="320 x 240 camera, this one is 640 x 480"):
        open_driver("sim+kinematic", calibration_dir=tmp_path / "small").connect()


def test_a_failed_save_leaves_the_old_calibration_whole(calibrated, tmp_path, monkeypatch):
    cal = CameraCalibration.load(calibrated)
    target = cal.save(tmp_path / "cal")
    moved = CameraCalibration(cal.info, type(cal.pose)(cal.pose.rotation_base_from_optical, cal.pose.position + 0.01),
                              cal.background, 9.0, 9.0, 160)
    monkeypatch.setattr(cv2, "imwrite", lambda *a, **k: False)
    with pytest.raises(CalibrationError, match="could not write"):
        moved.save(target)
    again = CameraCalibration.load(target)
    np.testing.assert_array_equal(again.pose.position, cal.pose.position)
    assert [p.name for p in tmp_path.iterdir()] == ["cal"]  # no half-written folder left behind


def test_an_incomplete_folder_says_what_is_missing(calibrated, tmp_path):
    target = CameraCalibration.load(calibrated).save(tmp_path / "cal")
    (target / "background.png").unlink()
    with pytest.raises(CalibrationError, match="missing background.png"):
        CameraCalibration.load(target)
    (target / "background.png").write_bytes(b"not a png")
    with pytest.raises(CalibrationError, match="not a readable image"):
        CameraCalibration.load(target)


def test_calibrate_refuses_a_poor_fit_and_bad_intrinsics(tmp_path, capsys):
    out = tmp_path / "cal"
    assert main(["calibrate", "--driver", "sim+kinematic", "--out", str(out), "--max-rms", "0.001"]) == 1
    assert "Nothing written" in capsys.readouterr().err and not out.exists()
    wrong = tmp_path / "wrong.yaml"
    write_camera_info(wrong, CameraInfo(320, 240, np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])))
    assert main(["calibrate", "--driver", "sim+kinematic", "--out", str(out), "--camera-info", str(wrong)]) == 2
    assert "320 x 240" in capsys.readouterr().err
    (tmp_path / "views").mkdir()
    assert main(["calibrate", "--out", str(out), "--intrinsics-images", str(tmp_path / "views")]) == 2
    assert "0 view(s) given" in capsys.readouterr().err and not out.exists()
