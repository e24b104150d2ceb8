"""``drivers/mujoco_sim/self_timed_human.py``: the sim's human walks its script on its own clock."""

import time

import numpy as np
import pytest

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
from lfp_baxter.drivers.mujoco_sim.self_timed_human import HumanTiming, SelfTimedHuman
from lfp_baxter.robots.workspace import load_workspace

SCRIPT = (Cell(3, 3), Cell(4, 3), Cell(4, 4))


def _hand_px(image):
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 150) & (r - b > 40) & (g > 100)))  # the arm's skin


@pytest.fixture(scope="module")
def hardware():
    hw = MujocoHardware(load_workspace())
    hw.open()
    hw.park_arm_clear()
    yield hw
    hw.close()


def test_the_human_moves_the_puck_through_its_script_in_view_then_withdraws(hardware):
    seen = []  # (true cell, hand in view) each time the scene changed, as an onlooker sampling it sees it
    timing = HumanTiming(take_s=0.15, carry_s=0.15, hold_s=0.3, away_s=0.3)
    started = hardware.clock()
    with SelfTimedHuman(hardware, SCRIPT, timing) as human:
        deadline = time.monotonic() + 20
        while not human.wait(0.02) and time.monotonic() < deadline:
            with hardware.lock:
                cell, off_centre = hardware.true_puck_cell()
                state = (cell, _hand_px(hardware.camera_frame().image) > 2000, off_centre < 1e-3)
            if not seen or seen[-1] != state:
                seen.append(state)
    assert human.error is None and human.done
    # Where it held the puck on a cell's centre, hand in view, and where it left it alone:
    settled = [(cell, hand) for cell, hand, centred in seen if centred]
    collapsed = [s for i, s in enumerate(settled) if i == 0 or settled[i - 1] != s]
    assert collapsed == [(Cell(3, 3), True), (Cell(3, 3), False), (Cell(3, 3), True), (Cell(4, 3), True),
                         (Cell(4, 3), False), (Cell(4, 3), True), (Cell(4, 4), True), (Cell(4, 4), False)]
    assert any(not centred and hand for _, hand, centred in seen)  # carried between cells, in the hand
    assert hardware.clock() - started > 5 * 0.3  # the sim's clock moved on with the human's
    assert hardware.true_puck_cell()[0] == SCRIPT[-1]


def test_a_stopped_human_stops_and_a_bad_script_is_refused(hardware):
    human = SelfTimedHuman(hardware, SCRIPT, HumanTiming(hold_s=5.0)).start()
    t0 = time.monotonic()
    human.stop()
    assert time.monotonic() - t0 < 1.0 and not human.done and human.error is None
    with pytest.raises(ValueError, match="off the 15 x 9 grid"):
        SelfTimedHuman(hardware, [Cell(3, 3), Cell(15, 3)])
    with pytest.raises(ValueError, match="HumanTiming.hold_s must be a number >= 0"):
        HumanTiming(hold_s=-1)
