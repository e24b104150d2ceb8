"""``LastingChange``: a difference is taken as lasting only once it stayed steady long enough."""

import numpy as np

from lfp_baxter.calibration.perception.lasting_change import LASTING_S, LASTING_VIEWS, STEADY_LEVELS, LastingChange

SIZE = (8, 6)  # width, height (reduced pixels)


def _view(level: int) -> np.ndarray:
    return np.full((SIZE[1], SIZE[0], 3), level, np.uint8)


def _differs() -> np.ndarray:
    mask = np.zeros((SIZE[1], SIZE[0]), bool)
    mask[2:4, 3:5] = True
    return mask


def test_a_steady_difference_lasts_after_enough_views_and_seconds():
    change = LastingChange(SIZE)
    ready_at = None
    for i in range(4 * LASTING_VIEWS + int(4 * LASTING_S)):
        ready = change.lasting(_view(100), _differs(), stamp=0.25 * i)
        if ready is not None:
            ready_at = i
            break
    assert ready_at is not None and 0.25 * ready_at >= LASTING_S and ready_at >= LASTING_VIEWS
    assert np.array_equal(ready, _differs())


def test_without_stamps_views_alone_count():
    change = LastingChange(SIZE)
    results = [change.lasting(_view(100), _differs(), None) for _ in range(LASTING_VIEWS + 1)]
    assert all(r is None for r in results[:-1]) and np.array_equal(results[-1], _differs())


def test_what_keeps_moving_never_lasts():
    change = LastingChange(SIZE)
    for i in range(3 * LASTING_VIEWS):  # a hand held almost still: it moves more than the camera's noise
        level = 100 + (STEADY_LEVELS + 2) * (i % 2)
        assert change.lasting(_view(level), _differs(), stamp=float(i)) is None
