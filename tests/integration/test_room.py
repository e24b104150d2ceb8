"""lfp/observation/room_light.py: views mapped into the training room's light by the background each room measured."""

from pathlib import Path

import numpy as np
import pytest

from lfp_baxter.lfp.datasets.episodes import EpisodeFormatError, EpisodeStore
from lfp_baxter.lfp.runtime.fleet import room_normaliser
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.lfp.observation.room_light import ROOM_FILE, RoomError, RoomNormaliser, RoomReference
from lfp_baxter.lfp.training.sequences import load_views, training_room
from lfp_baxter.lfp.tasks.catalogue import EpisodeSpec

H, W = 9, 15


def table(level=0.4, tint=(1.0, 0.9, 0.7)) -> np.ndarray:
    """A view of an empty table: brown, with a bright grid line across it."""
    view = np.empty((3, H, W), np.float32)
    view[:] = level * np.asarray(tint, np.float32)[:, None, None]
    view[:, 4, :] = 0.9
    return view


def with_puck(view: np.ndarray) -> np.ndarray:
    out = view.copy()
    out[:, 1:3, 2:4] = 0.05 * out[:, 1:3, 2:4] / 0.4  # a dark puck: 5% reflectance of the light
    return out


def test_flat_field_takes_a_view_back_to_the_reference_room_light_wherever_it_falls():
    reference = table()
    # another room: light from one side (a gradient across the table) and a bluer light
    light = np.linspace(0.5, 1.3, W, dtype=np.float32)[None, None, :] * np.array([0.9, 1.0, 1.2], np.float32)[:, None, None]
    today_background = reference * light
    today = with_puck(reference) * light
    normalise = RoomNormaliser("flat-field", reference, today_background)
    assert np.abs(normalise(today) - with_puck(reference)).max() < 1e-5
    assert np.abs(normalise(today_background) - reference).max() < 1e-5
    # gain-offset fits exposure and colour, not a light's direction: it leaves the gradient
    affine = RoomNormaliser("gain-offset", reference, today_background)
    assert np.abs(affine(today) - with_puck(reference)).max() > 0.05


def test_gain_offset_undoes_an_exposure_and_colour_change():
    reference = table()
    gain, offset = np.array([0.6, 0.7, 0.8], np.float32)[:, None, None], 0.03
    today_background = reference * gain + offset
    normalise = RoomNormaliser("gain-offset", reference, today_background)
    assert np.abs(normalise(with_puck(reference) * gain + offset) - with_puck(reference)).max() < 1e-4
    assert normalise.describe()["method"] == "gain-offset"


def test_the_training_room_itself_is_left_exactly_as_it_is():
    reference = table()
    for method in ("flat-field", "gain-offset", "none"):
        normalise = RoomNormaliser(method, reference, reference.copy())
        view = with_puck(reference)
        assert np.array_equal(normalise(view), view), method
    assert RoomNormaliser("flat-field", reference, reference.copy()).identity


def test_a_black_background_does_not_blow_up_the_view():
    reference = table()
    black = np.zeros_like(reference)
    out = RoomNormaliser("flat-field", reference, black)(np.full_like(reference, 0.01))
    assert np.all(out <= 1.0) and np.all(np.isfinite(out))


def test_bad_input_is_named():
    reference = table()
    with pytest.raises(RoomError, match="unknown normalisation 'sharpen'"):
        RoomNormaliser("sharpen", reference, reference)
    with pytest.raises(RoomError, match="today's background is 3x4x4, expected 3x9x15"):
        RoomNormaliser("flat-field", reference, np.ones((3, 4, 4)))
    with pytest.raises(RoomError, match="a 3x4x4 view for a normaliser of 3x9x15 views"):
        RoomNormaliser("flat-field", reference, reference)(np.ones((3, 4, 4)))
    with pytest.raises(RoomError, match="finite"):
        RoomReference("flat-field", np.full((3, H, W), np.nan))


def test_room_reference_round_trip_and_a_damaged_file(tmp_path):
    assert RoomReference.load(tmp_path) is None  # models trained before rooms were stored
    room = RoomReference.from_backgrounds("gain-offset", [table(0.3), table(0.4), table(0.9)])
    assert np.allclose(room.background, table(0.4))  # the median room
    room.save(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == [ROOM_FILE]  # no temporary file left
    assert (tmp_path / ROOM_FILE).stat().st_mode & 0o044  # readable by others, as open() makes it
    loaded = RoomReference.load(tmp_path)
    assert loaded.method == "gain-offset" and np.array_equal(loaded.background, room.background)
    (tmp_path / ROOM_FILE).write_bytes(b"not a room")
    with pytest.raises(RoomError, match="room.npz: not a room reference"):
        RoomReference.load(tmp_path)


# -- the demonstrations: each episode keeps its room's background ---------------------------------
CAMERA = {"grid_corners_px": [[-0.5, H - 0.5], [W - 0.5, H - 0.5], [W - 0.5, -0.5], [-0.5, -0.5]]}


def _as_image(view: np.ndarray) -> np.ndarray:
    return np.round(view.transpose(1, 2, 0) * 255).astype(np.uint8)


def _episode(store, name, light):
    cells = (Cell(0, 2), Cell(1, 2))
    spec = EpisodeSpec(name, "primitive", "primitive", "right", "train", cells, (Action.RIGHT,))
    frames = [_as_image(with_puck(table()) * light), _as_image(table() * light)]
    store.write(spec, frames, [0.0, 1.0], CAMERA, {"backend": "synthetic"}, background=_as_image(table() * light))


def test_training_views_of_episodes_from_two_rooms_are_mapped_into_one(tmp_path):
    store = EpisodeStore(tmp_path)
    _episode(store, "primitive-right-train-row2", 1.0)
    _episode(store, "primitive-right-train-row3", 0.5)  # recorded in a room half as bright
    _episode(store, "primitive-right-train-row4", 1.0)
    room = training_room(store, H, W, "flat-field")
    from lfp_baxter.lfp.observation.grid_view import GridView

    view = GridView.from_camera(CAMERA, H, W)
    assert np.array_equal(room.background, view(_as_image(table())))  # the median: the bright room
    raw = load_views(store, store.names(), H, W)
    views = load_views(store, store.names(), H, W, room)
    dim, bright = "primitive-right-train-row3", "primitive-right-train-row2"
    assert np.abs(raw[dim].frames - raw[bright].frames).max() > 0.2
    assert np.abs(views[dim].frames - views[bright].frames).max() < 0.02  # 8-bit frames of half the light


def test_an_episode_without_its_room_cannot_be_normalised(tmp_path):
    store = EpisodeStore(tmp_path)
    spec = EpisodeSpec("primitive-right-train-row2", "primitive", "primitive", "right", "train",
                       (Cell(0, 2), Cell(1, 2)), (Action.RIGHT,))
    frame = _as_image(table())
    store.write(spec, [frame, frame], [0.0, 1.0], CAMERA, {"backend": "synthetic"})
    with pytest.raises(EpisodeFormatError, match="no background of its room"):
        store.load(spec.name).background()
    with pytest.raises(RoomError, match="no episode .* holds a background"):
        training_room(store, H, W, "flat-field")
    assert training_room(store, H, W, "none") is None


def test_the_policy_side_refuses_models_without_a_room(tmp_path):
    class Driver:
        def background(self):
            return _as_image(table())

    from lfp_baxter.lfp.observation.grid_view import GridView

    view = GridView(tuple(map(tuple, CAMERA["grid_corners_px"])), H, W)
    assert room_normaliser(tmp_path, Driver(), view) is None  # no room.npz: as the paper
    with pytest.raises(RoomError, match="has no room.npz .* --normalise none"):
        room_normaliser(tmp_path, Driver(), view, "flat-field")
    RoomReference("flat-field", view(_as_image(table()))).save(tmp_path)
    normalise = room_normaliser(tmp_path, Driver(), view)
    assert normalise.method == "flat-field" and normalise.identity  # the robot is in the training room
    assert room_normaliser(tmp_path, Driver(), view, "none") is None
    with pytest.raises(RoomError, match="for 9x15 views, the models take 18x30"):
        room_normaliser(tmp_path, Driver(), GridView(view.corners_px, 18, 30))


# -- the simulated rooms ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rooms():
    """The nominal room and one lit from the side, through the robot's own eyes: the background
    its calibration measured at start-up and a frame with the puck."""
    from lfp_baxter.drivers.registry import open_driver
    from lfp_baxter.lfp.observation.grid_view import GridView

    seen = {}
    for name, spec in (("nominal", "sim+kinematic"), ("side", "sim+kinematic+perturb=light-side")):
        with open_driver(spec) as driver:
            driver.reset_puck(Cell(3, 5))
            view = GridView.from_camera(driver.describe()["camera"], 36, 60)
            seen[name] = view(driver.background()), view(driver.observe().image)
    return seen


def test_a_room_lit_from_the_side_looks_like_the_training_room_once_normalised(rooms):
    reference, nominal = rooms["nominal"]
    background, frame = rooms["side"]
    room = RoomReference("flat-field", reference)
    error = {m: float(((room.normaliser(background, m)(frame) - nominal) ** 2).mean())
             for m in ("none", "gain-offset", "flat-field")}
    assert error["flat-field"] < 1e-4 and error["flat-field"] < error["none"] / 100, error
    assert error["gain-offset"] < error["none"], error
