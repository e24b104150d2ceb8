"""``calibration/perception/scene_change.py``: a hand told from a puck, and a still scene from a moving one."""

import cv2
import numpy as np
import pytest

from lfp_baxter.calibration.perception.scene_change import SceneChange

PUCK_PX = np.pi * 14 ** 2  # a puck 28 px across


def _table():
    """A brown table with white grid lines, 480 x 640."""
    image = np.full((480, 640, 3), (150, 110, 80), np.uint8)
    image[::40, :] = image[:, ::40] = 235
    return image


def _lit(image, level):
    """The scene in a room ``level`` times as bright (everything in it lit alike)."""
    return np.clip(image.astype(np.float32) * level, 0, 255).astype(np.uint8)


def _with_puck(image, centre=(300, 200)):
    out = image.copy()
    cv2.circle(out, centre, 14, (6, 6, 6), -1)
    return out


def _with_hand(image, tip=(300, 200)):
    out = image.copy()  # a skin-coloured arm from the image's top edge to the puck
    cv2.line(out, (tip[0] + 60, 0), tip, (220, 170, 140), 40)
    return out


def _noisy(image, sigma, seed):
    noise = np.random.default_rng(seed).normal(0.0, sigma, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def test_a_puck_is_no_hand_and_a_hand_is():
    background = _table()
    change = SceneChange(background, hand_min_px=3 * PUCK_PX)
    assert change.changed_px(background) == 0
    puck = _with_puck(background)
    assert 0.8 * PUCK_PX < change.changed_px(puck) < 1.3 * PUCK_PX
    assert not change.hand_in_view(puck)
    held = _with_hand(puck)
    assert change.changed_px(held) > 5 * PUCK_PX and change.hand_in_view(held)


@pytest.mark.parametrize("level", [0.5, 1.6])
def test_in_a_dim_or_bright_room_with_a_noisy_camera_only_the_puck_changes(level):
    background = _table()
    change = SceneChange(_noisy(_lit(background, level), 6, 0), hand_min_px=3 * PUCK_PX)
    frame = _noisy(_lit(_with_puck(background), level), 6, 1)
    assert change.noise_sigma(frame) > 5  # both noisy: ~ sqrt(2) x 6
    assert 0.6 * PUCK_PX < change.changed_px(frame) < 1.3 * PUCK_PX
    assert not change.hand_in_view(frame)
    assert change.hand_in_view(_noisy(_lit(_with_hand(_with_puck(background)), level), 6, 2))


def test_a_still_scene_moves_nothing_a_moving_hand_does():
    background = _table()
    change = SceneChange(background, hand_min_px=3 * PUCK_PX)
    held = _with_hand(_with_puck(background))
    assert change.moved_px(_noisy(held, 4, 3), _noisy(held, 4, 4)) < 20  # the same scene, two noisy frames
    moved = _with_hand(_with_puck(background, (340, 200)), (340, 200))  # one cell on
    assert change.moved_px(held, moved) > PUCK_PX


def test_images_of_another_size_or_kind_are_refused():
    change = SceneChange(_table(), hand_min_px=100)
    with pytest.raises(ValueError, match="image is 320 x 240, the background 640 x 480"):
        change.changed_px(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="H x W x 3 uint8"):
        change.changed_px(np.zeros((480, 640), np.uint8))
    with pytest.raises(ValueError, match="hand_min_px must be positive"):
        SceneChange(_table(), hand_min_px=0)


def test_the_background_it_is_given_is_what_it_compares_with():
    background = _table()
    change = SceneChange(background, hand_min_px=3 * PUCK_PX)
    dimmed = _lit(background, 0.7)
    change.use_background(dimmed)
    assert change.changed_px(dimmed) == 0
    puck = _with_puck(dimmed)
    assert 0.8 * PUCK_PX < change.changed_px(puck) < 1.3 * PUCK_PX and not change.hand_in_view(puck)
    assert change.hand_in_view(_with_hand(puck))
    with pytest.raises(ValueError, match="background"):
        change.use_background(background[:100])
