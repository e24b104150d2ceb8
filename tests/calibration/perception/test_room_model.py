"""The room model (``lfp_baxter.calibration.perception.room_model``) on a synthetic table: it
follows the light, and only the light, and takes in what stays changed on the table."""

import cv2
import numpy as np
import pytest

from lfp_baxter.calibration.perception.lasting_change import LASTING_S, LASTING_VIEWS
from lfp_baxter.calibration.perception.room_model import RoomModel
from lfp_baxter.core.errors import RoomChangedError

H, W = 480, 640
PUCK = ((300, 200), 16)  # centre (u, v), radius px
KEEP = [(300, 200, 32)]  # the puck's place, as the robot's perception keeps it out


def _table_mask() -> np.ndarray:
    table = np.zeros((H, W), bool)
    table[40:440, 60:580] = True
    return table


def _background() -> np.ndarray:
    rng = np.random.default_rng(0)
    image = np.zeros((H, W, 3), np.float32)
    image[:] = (40, 40, 45)  # the floor
    image[40:440, 60:580] = (120, 95, 70)  # the table
    image *= 1 + 0.05 * cv2.GaussianBlur(rng.standard_normal((H, W)).astype(np.float32), (0, 0), 3)[..., None]
    image[60:420:40, 80:560] = (235, 235, 230)  # the grid's lines
    image[60:420, 80:561:40] = (235, 235, 230)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


BACKGROUND = _background()


def _lit(field) -> np.ndarray:
    """The empty room under a light ``field`` (a number, or H x W x 3 gains)."""
    return np.clip(np.rint(BACKGROUND * np.asarray(field, np.float32)), 0, 255).astype(np.uint8)


def _with_puck(image: np.ndarray, centre=PUCK[0], radius=PUCK[1]) -> np.ndarray:
    image = image.copy()
    cv2.circle(image, centre, radius, (12, 12, 12), -1)
    return image


@pytest.fixture
def model() -> RoomModel:
    return RoomModel(BACKGROUND, _table_mask())


def _error(model: RoomModel, truth: np.ndarray) -> float:
    """Mean absolute difference (grey levels) of the model's background from ``truth`` on the table."""
    return float(np.abs(model.background.astype(int) - truth)[_table_mask()].mean())


def test_with_no_change_in_the_room_the_background_is_the_calibrations(model):
    noisy = np.random.default_rng(1)
    for i in range(2 * LASTING_VIEWS):
        frame = _with_puck(BACKGROUND)
        if i % 2:  # a camera's noise
            frame = np.clip(np.rint(frame + noisy.normal(0, 3, frame.shape)), 0, 255).astype(np.uint8)
        update = model.update(frame, keep=KEEP, stamp=float(i))
        assert not update.changed and update.corrections == ()
    assert model.version == 0 and model.background is model.calibration_background
    assert model.update(_with_puck(BACKGROUND), keep=KEEP).light == (1.0, 1.0, 1.0)


def test_a_step_of_the_light_is_followed_and_reported(model):
    update = model.update(_with_puck(_lit(0.7)), keep=KEEP)
    np.testing.assert_allclose(update.light, 0.7, atol=0.01)
    (correction,) = update.corrections
    assert correction["kind"] == "light" and correction["size"] == pytest.approx(0.3, abs=0.02)
    assert _error(model, _lit(0.7)) < 1.0
    assert not model.update(_with_puck(_lit(0.7)), keep=KEEP).changed  # followed: nothing left to do


def test_a_lamp_from_one_side_and_a_ramp_of_light_are_followed(model):
    u = np.linspace(0.0, 1.0, W, dtype=np.float32)
    lamp = np.repeat((1.0 + 0.3 * u ** 2)[None, :, None], H, axis=0) * np.array([1.0, 0.97, 0.9], np.float32)
    model.update(_with_puck(_lit(lamp)), keep=KEEP)
    assert _error(model, _lit(lamp)) < 2.0
    for level in np.linspace(1.0, 0.7, 30):  # a slow fade, view by view
        model.update(_with_puck(_lit(lamp * level)), keep=KEEP)
    assert _error(model, _lit(lamp * 0.7)) < 2.0


def test_flicker_is_followed_view_by_view(model):
    for i in range(12):
        light = 1.0 + 0.15 * (-1) ** i
        update = model.update(_with_puck(_lit(light)), keep=KEEP)
        np.testing.assert_allclose(update.light, light, atol=0.01)
        assert _error(model, _lit(light)) < 1.5


def test_a_passing_dark_object_or_hand_is_not_taken_for_light(model):
    for step in range(8):  # 120 x 90 px, crossing the table
        frame = _with_puck(BACKGROUND)
        frame[250:340, 100 + 50 * step:220 + 50 * step] = (30, 25, 22)
        model.update(frame, keep=KEEP, stamp=float(step))
    hand = _with_puck(BACKGROUND)
    hand[0:300, 250:400] = (180, 140, 120)  # an arm reaching in over the table's edge
    model.update(hand, keep=KEEP)
    assert model.version == 0 and model.background is model.calibration_background


def test_the_arms_pixels_are_left_out(model):
    frame = _with_puck(_lit(0.8))
    arm = np.zeros((H, W), bool)
    arm[100:400, 400:470] = True
    frame[arm] = BACKGROUND[arm]  # arm removal filled them from the background the model had
    model.update(frame, exclude=arm, keep=KEEP)
    assert _error(model, _lit(0.8)) < 1.0


def test_a_change_that_stays_is_taken_in_after_it_lasted_but_never_the_pucks_place(model):
    left = _with_puck(BACKGROUND)
    left[300:360, 420:500] = (60, 50, 200)  # a box put down and left
    views = max(LASTING_VIEWS, int(LASTING_S)) + 2
    stamps = [0.5 * i for i in range(3 * views)]  # two views a second
    taken = None
    for stamp in stamps:
        update = model.update(left, keep=KEEP, stamp=stamp)
        if update.corrections:
            taken = stamp
            break
    assert taken is not None and taken >= LASTING_S
    (correction,) = update.corrections
    assert correction["kind"] == "background" and 60 * 80 <= correction["size"] <= 2 * 60 * 80
    background = model.background
    assert np.abs(background[310:350, 430:490].astype(int) - (60, 50, 200)).max() <= 1
    assert np.array_equal(background[190:210, 290:310], BACKGROUND[190:210, 290:310])  # the puck stays out
    # taken in as the table is: in a dimmer light it is dimmed with it
    model.update(np.clip(np.rint(left * 0.7), 0, 255).astype(np.uint8), keep=KEEP)
    assert np.abs(model.background[310:350, 430:490].astype(int) - np.rint(np.array([60, 50, 200]) * 0.7)).max() <= 2


@pytest.mark.parametrize("light, named", [(0.05, "too dark"), (3.0, "too bright")])
def test_a_table_beyond_measure_is_named(model, light, named):
    with pytest.raises(RoomChangedError, match=named):
        model.update(_lit(light))


def test_bad_input_is_refused(model):
    with pytest.raises(ValueError, match="uint8"):
        RoomModel(BACKGROUND.astype(np.float32), _table_mask())
    with pytest.raises(ValueError, match="table mask"):
        RoomModel(BACKGROUND, _table_mask()[:10])
    with pytest.raises(ValueError, match="no pixel of the table"):
        RoomModel(BACKGROUND, np.zeros((H, W), bool))
    with pytest.raises(ValueError, match="frame"):
        model.update(BACKGROUND[:100])
    with pytest.raises(ValueError, match="excluded"):
        model.update(BACKGROUND, exclude=np.zeros((10, 10), bool))


def test_paint_a_brighter_light_saturates_is_no_lasting_change(model):
    # a lamp on (+25 %): the grid's lines (235) clip at 255 and stay dimmer than the relit
    # background for as long as the light stays; nothing of the table changed
    lit = _with_puck(_lit(1.25))
    views = max(LASTING_VIEWS, int(LASTING_S)) + 2
    corrections = [c for i in range(3 * views) for c in model.update(lit, keep=KEEP, stamp=0.5 * i).corrections]
    assert [c["kind"] for c in corrections] == ["light"]  # the step, and no background taken in


def test_a_lasting_change_smaller_than_asked_is_never_taken_in():
    model = RoomModel(BACKGROUND, _table_mask(), least_lasting_px=3 * np.pi * PUCK[1] ** 2)
    frame = _with_puck(BACKGROUND)  # a puck whose place nobody told the model
    for i in range(3 * LASTING_VIEWS):
        assert model.update(frame, stamp=2.0 * i).corrections == ()
    assert model.version == 0
