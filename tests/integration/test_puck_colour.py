"""lfp/observation/puck_colour.py: a puck of another shade shown to the networks in the training puck's colour."""

import numpy as np
import pytest

from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.observation.puck_colour import COLOUR_TOLERANCE, PuckRecolour, puck_colour_at
from lfp_baxter.lfp.observation.room_light import RoomError, RoomReference
from lfp_baxter.lfp.training.sequences import training_room
from lfp_baxter.lfp.observation.grid_view import cell_box

H, W = 36, 60  # the networks' view: 4 x 4 pixels a cell
TABLE = np.array([0.51, 0.43, 0.34], np.float32)
LINE = np.array([0.69, 0.62, 0.55], np.float32)
TRAINING_PUCK = np.full(3, 0.024, np.float32)


def empty_grid() -> np.ndarray:
    """The brown table with a white line along every cell edge (one pixel wide)."""
    view = np.empty((3, H, W), np.float32)
    view[:] = TABLE[:, None, None]
    view[:, ::4, :] = LINE[:, None, None]
    view[:, :, ::4] = LINE[:, None, None]
    return view


def puck_share(cell: Cell, offset=(0.0, 0.0), diameter=3.6) -> np.ndarray:
    """How much of each view pixel a disc of ``diameter`` pixels at ``cell``'s centre covers
    (supersampled 16 x 16 a pixel)."""
    cy = (8 - cell.y) * 4 + 2 + offset[0]
    cx = cell.x * 4 + 2 + offset[1]
    fine = (np.arange(H * 16) + 0.5) / 16, (np.arange(W * 16) + 0.5) / 16
    inside = ((fine[0][:, None] - cy) ** 2 + (fine[1][None, :] - cx) ** 2) <= (diameter / 2) ** 2
    return inside.reshape(H, 16, W, 16).mean(axis=(1, 3)).astype(np.float32)


def with_puck(view: np.ndarray, cell: Cell, colour, **disc) -> np.ndarray:
    share = puck_share(cell, **disc)
    return view * (1 - share) + share * np.asarray(colour, np.float32)[:, None, None]


def test_the_cell_box_is_the_cells_pixels_with_row_zero_at_the_top():
    assert cell_box(Cell(0, 8), H, W, 0) == (slice(0, 4), slice(0, 4))
    assert cell_box(Cell(14, 0), H, W, 0) == (slice(32, 36), slice(56, 60))
    assert cell_box(Cell(14, 0), H, W, 4) == (slice(28, 36), slice(52, 60))  # clipped at the view's edge


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.5, 0.5), (-0.3, 0.2)])
def test_the_measured_colour_is_the_pucks_even_where_it_crosses_a_white_line(offset):
    grey = np.array([0.34, 0.34, 0.34], np.float32)
    # (3, 4)'s box begins on a white line: a part-covered line pixel differs more from the empty
    # grid than a covered table pixel does, yet it is not the puck's colour
    for cell in (Cell(3, 4), Cell(0, 0), Cell(14, 8)):
        view = with_puck(empty_grid(), cell, grey, offset=offset)
        assert np.abs(puck_colour_at(view, empty_grid(), cell) - grey).max() < 1e-5, cell


def test_what_stands_in_the_next_cell_is_not_taken_for_the_puck():
    view = with_puck(empty_grid(), Cell(5, 4), TRAINING_PUCK)
    view[:, 16:20, 24:28] = np.array([0.1, 0.2, 0.9], np.float32)[:, None, None]  # a blue block in (6, 4)
    assert np.abs(puck_colour_at(view, empty_grid(), Cell(5, 4)) - TRAINING_PUCK).max() < 1e-5


def test_a_grey_puck_becomes_the_training_puck_edges_and_all():
    cell, grey = Cell(6, 3), np.array([0.30, 0.33, 0.36], np.float32)
    recolour = PuckRecolour(empty_grid(), TRAINING_PUCK)
    out = recolour(with_puck(empty_grid(), cell, grey, offset=(0.3, -0.4)), cell)
    assert recolour.active
    assert np.abs(out - with_puck(empty_grid(), cell, TRAINING_PUCK, offset=(0.3, -0.4))).max() < 1e-4
    # once measured, the colour holds for the trajectory: the puck seen one cell on is exchanged too
    moved = recolour(with_puck(empty_grid(), Cell(7, 3), grey), Cell(7, 3))
    assert np.abs(moved - with_puck(empty_grid(), Cell(7, 3), TRAINING_PUCK)).max() < 1e-4


def test_only_the_pucks_neighbourhood_changes_and_the_rest_is_kept():
    cell, grey = Cell(6, 3), np.full(3, 0.34, np.float32)
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.01, (3, H, W)).astype(np.float32)
    view = with_puck(empty_grid(), cell, grey) + noise
    view[:, 2:4, 50:54] = 0.05  # something dark far away: not the puck
    out = PuckRecolour(empty_grid(), TRAINING_PUCK)(view, cell)
    rows, columns = cell_box(cell, H, W, 4)
    outside = np.ones((H, W), bool)
    outside[rows, columns] = False
    assert np.array_equal(out[:, outside], view[:, outside])
    # beyond the puck, inside the neighbourhood, noise keeps its size
    far_from_puck = puck_share(cell, diameter=6.0)[rows, columns] == 0
    assert np.abs(out[:, rows, columns][:, far_from_puck] - view[:, rows, columns][:, far_from_puck]).max() < 0.05


def test_a_puck_within_the_tolerance_is_left_exactly_as_it_is():
    cell = Cell(2, 2)
    for shift in (0.0, COLOUR_TOLERANCE * 0.9):
        view = with_puck(empty_grid(), cell, TRAINING_PUCK + shift)
        recolour = PuckRecolour(empty_grid(), TRAINING_PUCK)
        assert recolour(view, cell) is view and not recolour.active
    view = with_puck(empty_grid(), cell, TRAINING_PUCK + COLOUR_TOLERANCE * 1.2)
    recolour = PuckRecolour(empty_grid(), TRAINING_PUCK)
    assert not np.array_equal(recolour(view, cell), view) and recolour.active


def test_reset_measures_the_next_puck_afresh():
    recolour = PuckRecolour(empty_grid(), TRAINING_PUCK)
    recolour(with_puck(empty_grid(), Cell(2, 2), np.full(3, 0.34)), Cell(2, 2))
    assert recolour.active and recolour.describe()["colour"][0] == pytest.approx(0.34, abs=1e-4)
    recolour.reset()
    view = with_puck(empty_grid(), Cell(2, 2), TRAINING_PUCK)
    assert recolour(view, Cell(2, 2)) is view and not recolour.active


def test_the_room_keeps_the_training_puck_and_checks_it(tmp_path):
    room = RoomReference("flat-field", empty_grid(), TRAINING_PUCK)
    room.save(tmp_path)
    loaded = RoomReference.load(tmp_path)
    assert np.array_equal(loaded.puck_colour, TRAINING_PUCK)
    assert loaded.normaliser(empty_grid()).puck_recolour() is not None
    assert loaded.normaliser(empty_grid(), "none").puck_recolour() is None
    assert RoomReference("flat-field", empty_grid()).normaliser(empty_grid()).puck_recolour() is None  # older models
    with pytest.raises(RoomError, match="training puck colour must be 3 finite values"):
        RoomReference("flat-field", empty_grid(), np.array([0.1, np.nan, 0.1]))


# -- the training puck, measured in the episodes ----------------------------------------------------
# The camera's frames at 4 x the view (a real camera's are 7 x): the view's resampling then
# leaves a covered pixel covered.
CAMERA = {"grid_corners_px": [[-0.5, 4 * H - 0.5], [4 * W - 0.5, 4 * H - 0.5], [4 * W - 0.5, -0.5], [-0.5, -0.5]]}


def _as_image(view: np.ndarray) -> np.ndarray:
    image = np.round(np.clip(view, 0, 1).transpose(1, 2, 0) * 255).astype(np.uint8)
    return image.repeat(4, axis=0).repeat(4, axis=1)


def _store(tmp_path, shades):
    from lfp_baxter.lfp.datasets.episodes import EpisodeStore
    from lfp_baxter.core.grid import Action
    from lfp_baxter.lfp.tasks.catalogue import EpisodeSpec

    store = EpisodeStore(tmp_path)
    for row, shade in enumerate(shades):
        cells = (Cell(0, row), Cell(1, row))
        spec = EpisodeSpec(f"primitive-right-train-row{row}", "primitive", "primitive", "right", "train",
                           cells, (Action.RIGHT,))
        frames = [_as_image(with_puck(empty_grid(), c, np.full(3, shade))) for c in cells]
        store.write(spec, frames, [0.0, 1.0], CAMERA, {"backend": "synthetic"}, background=_as_image(empty_grid()))
    return store


def test_training_measures_the_one_puck_of_its_episodes(tmp_path):
    room = training_room(_store(tmp_path, [0.02, 0.02, 0.03]), H, W, "flat-field")
    assert np.abs(room.puck_colour - 0.02).max() < 0.005  # the median, in 8-bit frames
    assert training_room(_store(tmp_path / "none", [0.02]), H, W, "none").puck_colour is None


def test_episodes_of_many_puck_shades_have_no_one_training_colour(tmp_path):
    # lfp collect --randomise-rooms: the networks learnt every shade, none is exchanged
    assert training_room(_store(tmp_path, [0.02, 0.1, 0.2, 0.3, 0.35]), H, W, "flat-field").puck_colour is None


# -- the simulated room: a mid-grey puck, through the robot's own eyes ------------------------------
def test_a_mid_grey_puck_in_the_sim_looks_like_the_training_puck_once_recoloured():
    from lfp_baxter.drivers.registry import open_driver
    from lfp_baxter.lfp.observation.grid_view import GridView

    seen = {}
    for name, spec in (("nominal", "sim+kinematic"), ("grey", "sim+kinematic+perturb=puck-shade=0.3")):
        with open_driver(spec) as driver:
            view = GridView.from_camera(driver.describe()["camera"], H, W)
            frames = []
            for cell in (Cell(3, 5), Cell(4, 5)):
                driver.reset_puck(cell)
                frames.append(view(driver.observe().image))
            seen[name] = view(driver.background()), frames
    reference, nominal = seen["nominal"]
    background, grey = seen["grey"]
    room = RoomReference("flat-field", reference, puck_colour_at(nominal[0], reference, Cell(3, 5)))
    normalise = room.normaliser(background)
    recolour = normalise.puck_recolour()
    for cell, seen_grey, seen_nominal in zip((Cell(3, 5), Cell(4, 5)), grey, nominal):
        rows, columns = cell_box(cell, H, W, 2)
        before = np.abs(normalise(seen_grey) - seen_nominal)[:, rows, columns]
        after = np.abs(recolour(normalise(seen_grey), cell) - seen_nominal)[:, rows, columns]
        covered = (seen_nominal[:, rows, columns] < 0.05).all(axis=0)  # wholly under the training puck
        assert covered.sum() >= 2 and before[:, covered].min() > 0.25 and after[:, covered].max() < 0.02, cell
        # at its edges the sim's grey puck mixes in its own side and shadow: nearer, not equal
        assert after.mean() < before.mean() / 3, (cell, before.mean(), after.mean())
    assert recolour.active
