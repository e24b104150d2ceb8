"""The driver's perception measuring its puck (``Perception.measure_puck``), on real renders.

A puck of another size than the workspace file's (``bench.bench_puck_locator.PuckScene``: the
sim's world with that puck, the background retaken as the robot does); the robot's side is told
only the nominal puck and measures its own.
"""

import numpy as np
import pytest

from lfp_baxter.calibration.camera.table_view import undistort
from lfp_baxter.calibration.perception.puck_size import MEASURED, PuckSizeError
from lfp_baxter.calibration.perception.scene_change import HAND_PUCKS
from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.grid_arm.perception import Perception


@pytest.fixture(scope="module")
def sim():
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


def _half_hidden(scene, perception, xy, share):
    """The puck's left half painted over with the background, as arm removal paints the arm."""
    image = scene.image(xy)
    u, v = np.round(perception.locator._silhouette(xy, share * perception.locator.nominal_radius)[2]).astype(int)
    r = int(np.ceil(40 * share))
    background = undistort(scene.calibration.info, scene.calibration.background)
    image[v - r : v + r, u - r : u] = background[v - r : v + r, u - r : u]
    return image


@pytest.mark.parametrize("share", [0.75, 1.5])
def test_a_puck_partly_hidden_at_start_up_is_measured_once_the_view_is_clear(sim, share):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, share)
    perception = Perception(scene.calibration, ws, remove_arm=False)
    xy = ws.cell_centre_xy(Cell(0, 0))
    views = {"hidden": _half_hidden(scene, perception, xy, share), "clear": scene.image(xy)}
    state = {"view": "hidden", "cleared": 0}

    def clear_view():
        state["view"], state["cleared"] = "clear", state["cleared"] + 1

    with pytest.raises(PuckSizeError, match="no puck to measure"):  # no clear_view: nothing changes
        perception.measure_puck(lambda: views[state["view"]])
    assert perception.puck_size.is_nominal and perception.locator.radius == perception.locator.nominal_radius
    size = perception.measure_puck(lambda: views[state["view"]], clear_view)
    assert state["cleared"] == 1 and size.source == MEASURED and perception.puck_size is size
    assert abs(size.diameter_m / (share * ws.puck_diameter) - 1.0) <= 0.03, size
    # from now on the locator and the visibility check both know this puck
    assert perception.locator.puck_size is size and perception.visibility.puck_size is size
    sighting = perception.locate(scene.image(ws.cell_centre_xy(Cell(6, 3))))
    assert sighting.found and sighting.cell == Cell(6, 3), sighting.detail
    assert "puck_diameter_mm" in perception.cache_key()
    # a hand changes more than three pucks' areas: the measured puck's when larger, so that it
    # alone is no hand; the file's when smaller, so that the watch is no more jumpy than today
    larger = max(share, 1.0) ** 2 * perception.locator.nominal_puck_px
    assert abs(perception.scene_change.hand_min_px / (HAND_PUCKS * larger) - 1.0) < 0.1


def test_a_puck_hidden_even_with_the_view_clear_is_an_error_naming_what_was_seen(sim):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    scene = PuckScene(sim.calibration, ws, 1.0)
    perception = Perception(scene.calibration, ws, remove_arm=False)
    hidden = _half_hidden(scene, perception, ws.cell_centre_xy(Cell(4, 4)), 1.0)
    with pytest.raises(PuckSizeError, match=r"no puck to measure .*IoU 0\.[4-7]"):
        perception.measure_puck(lambda: hidden, lambda: None)
    assert perception.puck_size.source != MEASURED


def test_a_size_that_cannot_be_trusted_keeps_the_files_puck_when_the_usual_gate_sees_it(sim):
    from bench.bench_puck_locator import PuckScene

    ws = sim.workspace
    xy = ws.cell_centre_xy(Cell(5, 2))
    nominal, larger = PuckScene(sim.calibration, ws, 1.0), PuckScene(sim.calibration, ws, 1.06)
    perception = Perception(nominal.calibration, ws, remove_arm=False)
    looks = iter([nominal.image(xy), larger.image(xy)] * 3)  # two looks that disagree on the size, each time
    size = perception.measure_puck(lambda: next(looks), lambda: None)
    assert size.is_nominal and size.measured_m is None and perception.puck_size is size
    assert size.source.startswith("the workspace file's (not measured): the puck's size changed between 2 looks")
