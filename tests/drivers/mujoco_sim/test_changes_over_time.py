"""drivers/mujoco_sim/changes_over_time.py: each change does what its numbers say at each frame
(or simulated second), and nothing before its moment; several fold into one room."""

from __future__ import annotations

import math

import pytest

from lfp_baxter.drivers.mujoco_sim.changes_over_time import (
    CameraKnock, Flicker, LightRamp, LightStep, Moment, ObjectDrop, RoomState, Shadow, room_at,
)

AXIS, DIRECTION = (0.6, 0.8, 0.0), (0.8, 0.6)


def test_a_ramp_goes_linearly_from_1_to_its_factor_then_holds():
    ramp = LightRamp("light-ramp=0.4:50", 0.4, Moment(50))
    assert [room_at([ramp], n, 0.0).light_factor for n in (0, 25, 50, 80)] == pytest.approx([1.0, 0.7, 0.4, 0.4])
    # Held: the room drawn after the ramp is the same, so its frames are too.
    assert room_at([ramp], 50, 0.0).drawn == room_at([ramp], 900, 0.0).drawn


def test_a_step_changes_at_its_frame_and_not_before():
    step = LightStep("light-step=2:10", 2.0, Moment(10))
    assert room_at([step], 9, 0.0).drawn == RoomState().drawn
    assert room_at([step], 10, 0.0).light_factor == 2.0 and room_at([step], 11, 0.0).light_factor == 2.0


def test_flicker_follows_its_sine():
    flicker = Flicker("flicker=0.2:8", 0.2, Moment(8))
    for n in range(9):
        assert room_at([flicker], n, 0.0).light_factor == pytest.approx(1 + 0.2 * math.sin(2 * math.pi * n / 8))


def test_light_changes_multiply():
    parts = [LightStep("a", 0.5, Moment(0)), LightRamp("b", 2.0, Moment(10))]
    assert room_at(parts, 5, 0.0).light_factor == pytest.approx(0.5 * 1.5)


def test_a_knock_and_a_drop_happen_at_their_frame_and_stay():
    knock, drop = CameraKnock("k", 4.0, 1.0, Moment(40), AXIS, DIRECTION), ObjectDrop("o", Moment(3))
    assert room_at([knock, drop], 2, 0.0).drawn == RoomState().drawn
    assert room_at([knock, drop], 3, 0.0).dropped and not room_at([knock], 39, 0.0).knocks
    assert room_at([knock], 40, 0.0).knocks == room_at([knock], 400, 0.0).knocks == ((4.0, 1.0, AXIS, DIRECTION),)


def test_a_shadow_passes_in_its_window_then_is_gone():
    shadow = Shadow("s", 0.5, Moment(10), Moment(4))
    assert [room_at([shadow], n, 0.0).shadows for n in (9, 10, 12, 13, 14)] == [
        (), ((0.5, 0.0),), ((0.5, 0.5),), ((0.5, 0.75),), ()]


def test_a_moment_in_seconds_reads_the_simulated_clock_not_the_frames():
    step = LightStep("light-step=0.5:2s", 0.5, Moment(2.0, seconds=True))
    assert room_at([step], 1000, 1.99).light_factor == 1.0
    assert room_at([step], 1, 2.0).light_factor == 0.5
    ramp = LightRamp("light-ramp=2:4s", 2.0, Moment(4.0, seconds=True))
    assert room_at([ramp], 7, 1.0).light_factor == pytest.approx(1.25)
    assert str(Moment(30, True)) == "30 s of simulated time" and Moment(40).point() == "frame 40"


def test_the_room_records_its_clock_but_the_drawn_part_leaves_it_out():
    room = room_at([], 7, 1.5)
    assert (room.frame, room.seconds) == (7, 1.5) and room.drawn == RoomState().drawn
