"""Position made learnable: a rule that depends on where the puck is, on a small synthetic grid.

The puck moves right in the top half of the grid and left in the bottom half (pushpull's rule).
A convolutional PredNet sees the same thing in every row of a uniform grid, except within its
receptive field of the image's edge; with coordinate channels it can tell the rows apart. Both
networks train the same way, with the project's training code, for a few seconds on one core:
a one-layer PredNet on a 12 x 8 grid of 1-pixel cells (its receptive field reaches 2 pixels), so
rows 3 to 8 are out of reach of an edge. Only the one with coordinates learns the rule there.
"""

import numpy as np
import pytest
import torch

from lfp_baxter.lfp.prednet import PredNetConfig, StatefulPredictor
from lfp_baxter.lfp.training.predictor import TrainConfig, train_predictor

ROWS, COLUMNS = 12, 8
MIDDLE_ROWS = range(3, 9)  # more than the receptive field away from the top and bottom edges


def _frame(x: int, y: int) -> np.ndarray:
    """The dark puck in cell (x, y) of a light grid; row 0 at the bottom."""
    frame = np.full((3, ROWS, COLUMNS), 0.8, np.float32)
    frame[:, ROWS - 1 - y, x] = 0.1
    return frame


def _direction(y: int) -> int:
    return 1 if y >= ROWS // 2 else -1


def _training_windows() -> np.ndarray:
    """Every move the rule makes, as a two-frame window."""
    return np.stack([[_frame(x, y), _frame(x + _direction(y), y)] for y in range(ROWS) for x in range(COLUMNS)
                     if 0 <= x + _direction(y) < COLUMNS])


def _rule_followed(model) -> np.ndarray:
    """Per middle-row start with a cell on either side: is the single-image prediction darker in the
    cell the rule moves to than in the one on the other side?"""
    starts = [(x, y) for y in MIDDLE_ROWS for x in range(1, COLUMNS - 1)]
    with torch.no_grad():
        frames = torch.from_numpy(np.stack([_frame(x, y) for x, y in starts]))
        predictions = StatefulPredictor(model).predict_single(frames).numpy()
    row = lambda y: ROWS - 1 - y  # noqa: E731
    return np.array([predictions[k, :, row(y), x + _direction(y)].mean() < predictions[k, :, row(y), x - _direction(y)].mean()
                     for k, (x, y) in enumerate(starts)])


def _train(coordinates: bool):
    torch.set_num_threads(1)
    config = PredNetConfig(height=ROWS, width=COLUMNS, stack_sizes=(3,), r_stack_sizes=(8,),
                           coordinate_channels=coordinates)
    schedule = TrainConfig(batch_size=8, samples_per_epoch=64, max_epochs=40, patience_epochs=40, learning_rate=1e-2,
                           learning_rate_after_drop=1e-3, drop_at_fraction=0.9, change_weight=10.0)
    windows = _training_windows()
    model, _ = train_predictor("rule", windows, windows, config, schedule, progress=False)
    return model


@pytest.fixture(scope="module")
def followed():
    return {coordinates: _rule_followed(_train(coordinates)) for coordinates in (False, True)}


def test_with_coordinate_channels_the_position_rule_is_learned(followed):
    assert followed[True].mean() >= 0.95


def test_without_them_the_middle_rows_are_a_guess(followed):
    # Every middle row looks the same to it: it moves them all one way (half the starts right).
    assert followed[False].mean() <= 0.6
