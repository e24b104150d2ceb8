"""What the Baxter's networks see of the SO-101's table: ``lfp calibrate`` of its camera from its
empty scene, then the rectified 36 x 60 grid (``GridView``) of its empty table and of its puck
against Baxter's. The SO-101's table is Baxter's scaled by 0.45 (camera, puck, lines, light), so
the two views differ only by the renderer's rounding."""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.camera_calibration import CameraCalibration
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.lfp.app.cli import main
from lfp_baxter.lfp.observation.grid_view import GridView
from lfp_baxter.robots.description import load_robot

CELLS = [Cell(0, 0), Cell(7, 4), Cell(14, 8)]


@pytest.fixture(scope="module")
def so101_calibration(tmp_path_factory):
    folder = tmp_path_factory.mktemp("so101") / "overhead"
    assert main(["calibrate", "--driver", "sim+robot=so101+kinematic", "--out", str(folder)]) == 0
    return folder


def views(spec: str, **options) -> dict[str, np.ndarray]:
    """The networks' views (0..255) of the empty table and of the puck in each of ``CELLS``."""
    with open_driver(spec, **options) as driver:
        view = GridView.from_camera(driver.describe()["camera"], 36, 60)
        seen = {"empty": view(driver.hardware.empty_scene().background)}
        for cell in CELLS:
            driver.reset_puck(cell)
            seen[str(cell)] = view(driver.observe().image)
    return {name: image * 255.0 for name, image in seen.items()}


@pytest.fixture(scope="module")
def both(so101_calibration):
    return views("sim+kinematic"), views("sim+robot=so101+kinematic", calibration_dir=so101_calibration)


def test_lfp_calibrate_finds_the_so101s_camera_over_its_own_table(so101_calibration):
    ws = load_robot("so101").workspace()
    cal = CameraCalibration.load(so101_calibration)
    assert cal.points == 160 and cal.reprojection_rms_px < 0.3
    assert np.linalg.norm(cal.pose.position - ws.camera.position) < 0.001  # 0.63 m above its table
    np.testing.assert_allclose(cal.grid_corners_px(ws), ws.grid_image_corners(), atol=0.3)


def test_the_networks_view_of_the_so101s_table_is_baxters(both):
    baxter, so101 = both
    for name in baxter:
        difference = np.abs(baxter[name] - so101[name])
        assert difference.mean() < 0.5, (name, difference.mean())  # grey levels of 255
        assert difference.max() <= 4.0, (name, difference.max())
        assert abs(baxter[name].mean() - so101[name].mean()) < 0.5, name  # the same light


def test_the_puck_shows_where_it_lies_in_both_views(both):
    for seen in both:
        for cell in CELLS:
            difference = seen["empty"] - seen[str(cell)]  # the dark puck against the table
            row, column = np.unravel_index(np.argmax(difference.mean(axis=0)), difference.shape[1:])
            assert (column // 4, (35 - row) // 4) == (cell.x, cell.y), (cell, row, column)
