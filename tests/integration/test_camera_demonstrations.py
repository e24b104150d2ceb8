"""Demonstrations recorded from the camera stream alone (``lfp/datasets/camera_demonstrations.py``).

The sim's human moves on its own clock (a thread, ``SelfTimedHuman``); the recorder is given only
the robot's looks at its table, never told when a move happens. What it records must be what the
sim's demonstrator records when told each move: the same cells, moves and pixels.
"""

import numpy as np
import pytest

from lfp_baxter.core.grid import Cell
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.mujoco_sim.self_timed_human import HumanTiming, SelfTimedHuman
from lfp_baxter.lfp.datasets.camera_demonstrations import CameraDemonstrations, WatchSettings, rejection
from lfp_baxter.lfp.datasets.collect import CAMERA_DEMONSTRATOR, CollectError, collect
from lfp_baxter.lfp.datasets.episodes import EpisodeStore
from lfp_baxter.lfp.tasks.catalogue import get_episode, get_task

DEMO = "movetopos-demo-val-01-x12y4"  # (12, 4) right, right, up x 4 to (14, 8)
TIMING = HumanTiming(take_s=0.2, carry_s=0.2, hold_s=0.6, away_s=1.0)  # a few looks each, on a loaded 2-core CPU too


@pytest.fixture(scope="module")
def driver():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as d:
        yield d


def test_rejection_names_jumps_and_moves_against_the_rule():
    movetopos, pushpull = get_task("movetopos"), get_task("pushpull")
    assert rejection(movetopos, Cell(12, 4), Cell(13, 4), Cell(13, 4)) is None
    assert "a jump of 2 cells from (12, 4) to (14, 4) (right+right)" in rejection(movetopos, Cell(12, 4), Cell(14, 4), Cell(13, 4))
    assert "is not a move of task movetopos's human" in rejection(movetopos, Cell(12, 4), Cell(13, 5), Cell(13, 4))
    # pushpull row 2 pushes left: a step right is against the rule
    assert rejection(pushpull, Cell(10, 2), Cell(11, 2), Cell(9, 2)) == \
        "task pushpull's rule moves the puck left from (10, 2), not right ((10, 2) -> (11, 2))"


def test_a_self_timed_human_is_recorded_as_the_sim_demonstrator_records_it(driver, tmp_path):
    spec = get_episode(DEMO)
    told = []
    c = list(spec.cells)
    # The person errs twice: a jump of two cells (put back), a step the rule does not make (put back).
    script = c[:2] + [Cell(13, 6), c[1]] + c[2:4] + [Cell(13, 5), c[3]] + c[4:]
    camera = CameraDemonstrations(WatchSettings(timeout_s=15), say=told.append)
    store = EpisodeStore(tmp_path / "camera")
    with SelfTimedHuman(driver.hardware, script, TIMING) as human:
        report = collect(driver, store, [spec], progress=False, camera=camera)
    assert human.error is None and report.recorded == [DEMO]
    watched = store.load(DEMO)
    assert watched.cells == spec.cells and watched.actions == spec.actions
    assert watched.manifest["source"]["demonstrator"] == CAMERA_DEMONSTRATOR
    assert all(b > a for a, b in zip(watched.timestamps, watched.timestamps[1:]))  # on the sim's clock, as it moved
    # What the operator was told, in order.
    assert told[0] == f"episode 1/1 {DEMO}, frame 1/7: put the puck on (12, 4), hold it there a moment, then draw your hand back"
    assert f"episode 1/1 {DEMO}, frame 2/7: saw the puck move (12, 4) -> (13, 4): right" in told
    rejected = [m for m in told if "move rejected" in m]
    assert len(rejected) == 2
    assert "a jump of 2 cells from (13, 4) to (13, 6) (up+up)" in rejected[0] and rejected[0].endswith("put the puck back on (13, 4)")
    assert "task movetopos's rule moves the puck up from (14, 5), not left" in rejected[1]
    assert told[-1] == f"episode 1/1 {DEMO}: done, 7 frames"

    # The sim's demonstrator, told each move, records the very same pixels, frame for frame.
    told_store = EpisodeStore(tmp_path / "sim")
    collect(driver, told_store, [spec], progress=False)
    told_episode = told_store.load(DEMO)
    assert told_episode.cells == watched.cells and told_episode.actions == watched.actions
    assert np.array_equal(watched.frames(), told_episode.frames())
    assert np.array_equal(watched.frames(withdrawn=True), told_episode.frames(withdrawn=True))
    assert not np.array_equal(watched.frame(0), watched.frames(withdrawn=True)[0])  # the hand is in one, not the other


def test_a_demonstration_cut_short_leaves_nothing_of_it(driver, tmp_path):
    spec = get_episode(DEMO)
    store = EpisodeStore(tmp_path)
    told = []
    camera = CameraDemonstrations(WatchSettings(timeout_s=3), say=told.append)
    with SelfTimedHuman(driver.hardware, spec.cells[:3], TIMING):  # the person walks away after 3 frames
        with pytest.raises(CollectError, match=r"nothing seen to record for 3 s \(waiting for: .*frame \d/7"):
            collect(driver, store, [spec], progress=False, camera=camera)
    assert f"episode 1/1 {DEMO}, frame 2/7: saw the puck move (12, 4) -> (13, 4): right" in told
    assert store.names() == [] and list(tmp_path.iterdir()) == []  # no half episode


def test_lfp_collect_watches_the_camera_where_asked_and_says_when_nothing_happens(tmp_path, capsys):
    from lfp_baxter.lfp.app.cli import main

    out = tmp_path / "data"
    code = main(["collect", "--out", str(out), "--driver", "sim+kinematic", "--kind", "demonstration",
                 "--only", DEMO, "--demonstrator", "camera", "--watch-timeout", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert f"episode 1/1 {DEMO}, frame 1/7: put the puck on (12, 4)" in err
    assert "lfp collect: error: movetopos-demo-val-01-x12y4: nothing seen to record for 1 s" in err
    assert EpisodeStore(out).names() == []
