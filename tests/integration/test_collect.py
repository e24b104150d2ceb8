"""``lfp collect``: episodes recorded through the sim driver, written whole, resumed after a kill."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lfp_baxter.core.output_folder import MARK
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.lfp.datasets.collect import CollectError, collect, stale_reason
from lfp_baxter.lfp.datasets.episodes import FORMAT_VERSION, EpisodeStore
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.tasks.catalogue import demonstration_episodes, get_episode

DEMO = "movetopos-demo-val-01-x12y4"  # 6 human moves
PRIMITIVE = "primitive-up-val-col7"  # 8 robot moves


def _skin_pixels(image):
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 150) & (r - b > 40) & (g > 100)))


def test_collect_records_demos_with_the_human_and_primitives_with_the_arm(tmp_path):
    store = EpisodeStore(tmp_path)
    specs = [get_episode(DEMO), get_episode(PRIMITIVE)]
    with MujocoSimDriver() as driver:
        report = collect(driver, store, specs, progress=False)
        assert report.recorded == [DEMO, PRIMITIVE] and report.skipped == []
        # The puck really travelled by arm: the sim's own puck ends at the episode's last cell.
        assert driver.true_puck_cell()[0] == specs[1].cells[-1]
    demo, primitive = store.load(DEMO), store.load(PRIMITIVE)
    assert demo.cells == specs[0].cells and primitive.actions == specs[1].actions
    assert len(demo) == 7 and len(primitive) == 9
    assert all(_skin_pixels(f) > 2000 for f in demo.frames())  # the human arm stays in view
    assert all(_skin_pixels(f) == 0 for f in primitive.frames())  # no human, no robot
    assert primitive.manifest["source"]["motion"] == "arm"
    assert primitive.manifest["camera"]["width"] == 640
    stamps = primitive.timestamps
    assert all(b - a > 0.5 for a, b in zip(stamps, stamps[1:]))  # each frame after a real motion
    # Consecutive primitive frames differ exactly where the puck moved.
    frames = primitive.frames().astype(int)
    assert all(np.abs(b - a).max() > 100 for a, b in zip(frames, frames[1:]))

    with MujocoSimDriver() as driver:
        again = collect(driver, store, specs, progress=False)
    assert again.recorded == [] and again.skipped == [DEMO, PRIMITIVE]


def test_demonstrations_also_hold_frames_with_the_hand_withdrawn(tmp_path):
    from lfp_baxter.lfp.observation.grid_view import GridView

    store = EpisodeStore(tmp_path)
    with MujocoSimDriver() as driver:
        collect(driver, store, [get_episode(DEMO)], progress=False)
        demo = store.load(DEMO)
        withdrawn = demo.frames(withdrawn=True)
        assert len(withdrawn) == len(demo) and all(_skin_pixels(f) == 0 for f in withdrawn)
        # What the expert trains on with the hand withdrawn is what the robot sees of that cell.
        view = GridView.from_camera(demo.manifest["camera"], 36, 60)
        for index in (0, 3, len(demo) - 1):
            driver.reset_puck(demo.cells[index])
            robot = view(driver.observe().image)
            assert np.abs(view(withdrawn[index]) - robot).mean() < 1e-3
            assert np.abs(view(demo.frame(index)) - robot).mean() > 1e-2  # the arm is in the recorded frame


def test_an_episode_that_no_longer_fits_is_recorded_again_saying_why(tmp_path, capsys):
    store = EpisodeStore(tmp_path)
    spec = get_episode("primitive-right-val-row4")
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        collect(driver, store, [spec], progress=False)
    with MujocoSimDriver() as driver:  # another motion mode: what was recorded is not what is asked
        report = collect(driver, store, [spec], progress=False)
    assert report.recorded == [spec.name] and "motion 'kinematic', the driver has 'arm'" in report.stale[spec.name]
    assert f"recording {spec.name} again: it was recorded with motion" in capsys.readouterr().err
    assert store.load(spec.name).manifest["source"]["motion"] == "arm"
    # An episode of the previous format is recorded again too.
    manifest = store.path(spec.name) / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"format_version": 2', '"format_version": 1'))
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        report = collect(driver, store, [spec], progress=False)
    assert report.recorded == [spec.name] and "format_version 1, this code reads 2" in report.stale[spec.name]


def test_an_interrupted_episode_leaves_nothing_and_is_redone(tmp_path):
    store = EpisodeStore(tmp_path)
    specs = [get_episode("primitive-right-val-row4"), get_episode(PRIMITIVE)]
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        real_perform, calls = driver.perform, []

        def perform_then_die(action):
            calls.append(action)
            if len(calls) == 20:  # in the middle of the second episode
                raise KeyboardInterrupt
            return real_perform(action)

        driver.perform = perform_then_die
        with pytest.raises(KeyboardInterrupt):
            collect(driver, store, specs, progress=False)
        assert store.names() == [specs[0].name]
        assert [p.name for p in tmp_path.iterdir()] == [specs[0].name]  # no half episode
        driver.perform = real_perform
        report = collect(driver, store, specs, progress=False)
    assert report.recorded == [PRIMITIVE] and report.skipped == [specs[0].name]
    assert len(store.load(PRIMITIVE)) == 9


def test_collect_refuses_an_episode_whose_puck_goes_astray(tmp_path):
    store = EpisodeStore(tmp_path)
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        driver.perform = lambda action: type("Outcome", (), {"cell": Cell(0, 0), "start": Cell(7, 0)})()
        with pytest.raises(CollectError, match="expected"):
            collect(driver, store, [get_episode(PRIMITIVE)], progress=False)
    assert store.names() == []


def test_lfp_collect_killed_midway_resumes_to_the_full_data_set(tmp_path):
    out = tmp_path / "data"
    # One task's demonstrations (resuming is the same for every kind of episode).
    command = [sys.executable, "-m", "lfp_baxter.lfp.app.cli", "collect", "--out", str(out), "--driver", "sim+kinematic",
               "--task", "movetopos", "--kind", "demonstration", "--no-progress"]
    wanted = sorted(spec.name for spec in demonstration_episodes("movetopos"))
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    store = EpisodeStore(out)
    deadline = time.monotonic() + 120
    while len(store.names()) < 3 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    first = store.names()
    assert 3 <= len(first) < len(wanted)
    for name in first:  # whatever survived the kill is whole
        episode = store.load(name)
        assert len(episode.frames()) == len(get_episode(name).cells)
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert f"{len(first)} already complete" in result.stdout
    assert store.names() == wanted
    assert not [p for p in out.iterdir() if p.name.startswith(".") and p.name != MARK]  # no partial left; the mark
    manifest = json.loads((out / wanted[-1] / "manifest.json").read_text())
    assert manifest["format_version"] == FORMAT_VERSION and manifest["image_size"] == [480, 640]


EDGE = "primitive-down-val-edge-col9"  # 2 moves onto the bottom row, then 3 pushes into the edge


def test_blocked_edge_primitives_keep_the_puck_and_the_image(tmp_path):
    from lfp_baxter.lfp.training.sequences import windows

    store = EpisodeStore(tmp_path)
    spec = get_episode(EDGE)
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        report = collect(driver, store, [spec], progress=False)  # each outcome is checked against the spec
        assert report.recorded == [EDGE] and driver.true_puck_cell()[0] == Cell(9, 0)
    episode = store.load(EDGE)
    assert episode.cells == (Cell(9, 2), Cell(9, 1)) + (Cell(9, 0),) * 4
    frames = episode.frames().astype(int)
    assert np.abs(frames[2] - frames[1]).max() > 100  # the last move
    assert all(np.array_equal(frames[2], f) for f in frames[3:])  # against the edge nothing moves
    # The action predictor's windows end in (image, same image) pairs.
    cut = windows(frames, 5)
    assert len(cut) == 2 and all(np.array_equal(w[-2], w[-1]) for w in cut)


def test_randomised_rooms_are_recorded_reproducible_and_stale_when_the_seed_changes(tmp_path):
    from lfp_baxter.drivers.mujoco_sim.rooms import random_room, room_perturbation
    from lfp_baxter.lfp.app.cli import randomised_rooms

    store = EpisodeStore(tmp_path)
    specs = [get_episode(EDGE), get_episode("primitive-left-val-edge-row3")]
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        report = collect(driver, store, specs, progress=False, rooms=randomised_rooms(7, "sim+kinematic"))
        assert report.recorded == [s.name for s in specs] and len(report.room_connect_s) == 2
        rooms = [store.load(s.name).manifest["room"] for s in specs]
        assert rooms == [random_room(7, s.name) for s in specs]  # reproducible from (seed, name)
        assert rooms[0] != rooms[1] and random_room(8, EDGE) != rooms[0]
        assert random_room(7, EDGE) == random_room(7, EDGE)
        source = store.load(EDGE).manifest["source"]
        assert source["perturbation"] == room_perturbation(rooms[0]) and source["motion"] == "kinematic"
        # Each episode looks like its own room (calibrated there: its background is its own).
        backgrounds = [store.load(s.name).background().astype(float) for s in specs]
        assert np.abs(backgrounds[0] - backgrounds[1]).mean() > 5
        # Kept with the same seed; stale with another seed, or with none.
        again = collect(driver, store, specs, progress=False, rooms=randomised_rooms(7, "sim+kinematic"))
        assert again.skipped == [s.name for s in specs] and again.room_connect_s == []
        description = driver.describe()
    assert stale_reason(store, specs[0], description, random_room(7, EDGE)) is None
    assert stale_reason(store, specs[0], description, random_room(8, EDGE)) == \
        "it was recorded in another room (room seed 7), this one is asked for (room seed 8)"
    assert stale_reason(store, specs[0], description) == "it was recorded in a random room, none is asked for"
