"""The grid view: the overhead image rectified to exactly the grid, puck at the right cell."""

import numpy as np
import pytest

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.observation.grid_view import GridView

H, W = 36, 60  # 4 px per cell


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


def _dark_centroid(view_image):
    darkness = 1.0 - view_image.mean(axis=0)
    mask = darkness > 0.8
    ys, xs = np.nonzero(mask)
    return xs.mean(), ys.mean()


@pytest.mark.parametrize("cell", [Cell(0, 0), Cell(14, 0), Cell(0, 8), Cell(14, 8), Cell(7, 4), Cell(3, 6)], ids=str)
def test_the_puck_appears_in_its_cell(sim, cell):
    view = GridView.from_camera(sim.describe()["camera"], H, W)
    sim.reset_puck(cell)
    image = view(sim.observe().image)
    assert image.shape == (3, H, W) and image.dtype == np.float32
    assert 0.0 <= image.min() and image.max() <= 1.0
    x, y = _dark_centroid(image)
    cell_h, cell_w = view.cell_px
    # Cell (x, y): x left to right, y bottom to top; the view's row 0 is the top of the grid.
    assert x == pytest.approx((cell.x + 0.5) * cell_w - 0.5, abs=0.5)
    assert y == pytest.approx((8 - cell.y + 0.5) * cell_h - 0.5, abs=0.5)


def test_the_view_spans_exactly_the_grid(sim):
    # At 16 px per cell the outer grid lines sit on the view's border rows and columns.
    view = GridView.from_camera(sim.describe()["camera"], 9 * 16, 15 * 16)
    sim.reset_puck(Cell(7, 4))
    image = view(sim.observe().image).mean(axis=0)
    inner = image[8:-8, 8:-8]
    assert image[:, 0].mean() > inner.mean() + 0.1 and image[:, -1].mean() > inner.mean() + 0.1
    assert image[0, :].mean() > inner.mean() + 0.1 and image[-1, :].mean() > inner.mean() + 0.1


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="4 finite"):
        GridView(((0, 0), (1, 0), (1, 1)), H, W)
    with pytest.raises(ValueError, match="grid_corners_px"):
        GridView.from_camera({"width": 640}, H, W)
    view = GridView(((0, 100), (100, 100), (100, 0), (0, 0)), H, W)
    with pytest.raises(ValueError, match="uint8"):
        view(np.zeros((100, 100, 3), np.float32))
