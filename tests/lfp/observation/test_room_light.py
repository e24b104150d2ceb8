"""``FollowedRoom``: the map into the training room's light follows the robot's background as the
room's light changes during a run (``lfp_baxter.lfp.observation.room_light``)."""

import numpy as np
import pytest

from lfp_baxter.lfp.observation.grid_view import GridView
from lfp_baxter.lfp.observation.room_light import FollowedRoom, RoomReference

H, W = 12, 20  # the networks' view
CAMERA = (45, 72)  # the camera's image


def _view() -> GridView:
    h, w = CAMERA
    return GridView(((-0.5, h - 0.5), (w - 0.5, h - 0.5), (w - 0.5, -0.5), (-0.5, -0.5)), H, W)


class _Room:
    """A robot's background source: the same array until the room changes."""

    def __init__(self, background: np.ndarray) -> None:
        self.now = background
        self.asked = 0

    def background(self) -> np.ndarray:
        self.asked += 1
        return self.now


@pytest.fixture
def scene():
    rng = np.random.default_rng(3)
    background = rng.integers(90, 170, size=(*CAMERA, 3), dtype=np.uint8)
    reference = RoomReference("flat-field", rng.uniform(0.3, 0.7, size=(3, H, W)).astype(np.float32))
    return background, reference


def test_with_no_change_it_is_the_normaliser_of_today(scene):
    background, reference = scene
    view, room = _view(), _Room(background)
    followed = FollowedRoom(reference, room.background, view)
    fixed = reference.normaliser(view(background))
    frames = np.random.default_rng(4).uniform(0, 1, size=(5, 3, H, W)).astype(np.float32)
    for frame in frames:
        assert np.array_equal(followed(frame), fixed(frame))  # the policy's inputs, so its scores, as today
    room.now = background.copy()  # an equal background, another array: compared, not remade
    assert np.array_equal(followed(frames[0]), fixed(frames[0]))
    assert followed.remade == 0 and room.asked == 1 + len(frames) + 1
    assert followed.gain.shape == (3, H, W)


def test_a_changed_background_remakes_the_map_by_the_room_now(scene):
    background, reference = scene
    view, room = _view(), _Room(background)
    followed = FollowedRoom(reference, room.background, view)
    empty_today = view(background)
    assert np.allclose(followed(empty_today), reference.background, atol=1e-5)
    dimmed = np.rint(background * 0.7).astype(np.uint8)
    room.now = dimmed
    # the empty table in the dimmed room still maps onto the training room's
    assert np.allclose(followed(view(dimmed)), reference.background, atol=1e-5)
    assert followed.remade == 1 and followed.describe()["followed"]
    # a puck's darkness keeps its share of the table's light
    puck = view(dimmed) * 0.2
    assert np.allclose(followed(puck), reference.background * 0.2, atol=1e-5)


def test_it_takes_the_method_asked(scene):
    background, reference = scene
    room = _Room(background)
    assert FollowedRoom(reference, room.background, _view(), "none").identity
    with pytest.raises(ValueError, match="unknown normalisation"):
        FollowedRoom(reference, room.background, _view(), "sharpen")
