"""Position made learnable: a rule that depends on where the puck is, on a small synthetic grid.

The puck moves right in the top half of the grid and left in the bottom half (pushpull's rule).
A convolutional PredNet sees the same thing in every row of a uniform grid, except within its
receptive field of the image's edge; with coordinate channels it can tell the rows apart. Both
networks train the same way (the project's training code, a few seconds on one core); only the
one with coordinates learns the rule in the middle rows.
"""

import numpy as np
import pytest
import torch

from lfp.prednet import PredNetConfig, StatefulPredictor
from lfp.train import TrainConfig, train_predictor

ROWS, COLUMNS, CELL = 12, 8, 2  # a 24 x 16 image
HEIGHT, WIDTH = ROWS * CELL, COLUMNS * CELL


def _frame(x: int, y: int) -> np.ndarray:
    """The puck (dark) in cell (x, y) of a light grid; row 0 at the bottom."""
    frame = np.full((3, HEIGHT, WIDTH), 0.8, np.float32)
    frame[:, (ROWS - 1 - y) * CELL : (ROWS - y) * CELL, x * CELL : (x + 1) * CELL] = 0.1
    return frame


def _direction(y: int) -> int:
    return 1 if y >= ROWS // 2 else -1


def _pairs():
    return [(x, y) for y in range(ROWS) for x in range(COLUMNS) if 0 <= x + _direction(y) < COLUMNS]


def _windows(pairs) -> np.ndarray:
    return np.stack([[_frame(x, y), _frame(x + _direction(y), y)] for x, y in pairs])


def _rule_followed(model, pairs) -> np.ndarray:
    """Per start: is the predicted next frame darker in the cell the rule moves to than in the other one?"""
    with torch.no_grad():
        predictions = StatefulPredictor(model).predict_single(torch.from_numpy(_windows(pairs)[:, 0])).numpy()

    def darkness(k, x, y):
        if not 0 <= x < COLUMNS:
            return 0.0
        return 1.0 - predictions[k, :, (ROWS - 1 - y) * CELL : (ROWS - y) * CELL, x * CELL : (x + 1) * CELL].mean()

    return np.array([darkness(k, x + _direction(y), y) > darkness(k, x - _direction(y), y)
                     for k, (x, y) in enumerate(pairs)])


def _train(coordinates: bool):
    torch.set_num_threads(1)
    config = PredNetConfig(height=HEIGHT, width=WIDTH, stack_sizes=(3, 6), r_stack_sizes=(3, 6),
                           coordinate_channels=coordinates)
    windows = _windows(_pairs())
    schedule = TrainConfig(batch_size=8, samples_per_epoch=64, max_epochs=EPOCHS, patience_epochs=EPOCHS,
                           learning_rate=5e-3, learning_rate_after_drop=5e-4, drop_at_fraction=0.9,
                           change_weight=20.0)
    model, _ = train_predictor("rule", windows, windows, config, schedule, progress=False)
    return model


EPOCHS = 25
MIDDLE = [(x, y) for x, y in _pairs() if 3 <= y <= 8]  # rows out of the plain network's reach of an edge


@pytest.fixture(scope="module")
def learned():
    return {coordinates: _rule_followed(_train(coordinates), MIDDLE) for coordinates in (False, True)}


def test_with_coordinate_channels_the_position_rule_is_learned(learned):
    assert learned[True].mean() >= 0.95


def test_without_them_the_middle_rows_are_a_guess(learned):
    assert learned[False].mean() <= 0.8
