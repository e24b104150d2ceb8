import numpy as np
import pytest

from lfp.sequences import PREDICTORS, build_sequences, predictor_episodes, windows
from lfp.tasks import TRAIN, VAL


def test_six_predictors_and_their_episodes():
    assert PREDICTORS == ("movetopos", "pushpull", "up", "down", "left", "right")
    demos = predictor_episodes("movetopos", TRAIN)
    assert len(demos) == 4 and all(s.task == "movetopos" and s.kind == "demonstration" for s in demos)
    assert len(predictor_episodes("pushpull", VAL)) == 2
    ups = predictor_episodes("up", TRAIN)
    assert len(ups) == 2 and all(s.kind == "primitive" and s.action == "up" for s in ups)
    assert [s.split for s in predictor_episodes("left", VAL)] == [VAL]
    with pytest.raises(ValueError, match="unknown predictor 'jump'"):
        predictor_episodes("jump", TRAIN)
    with pytest.raises(ValueError, match="split"):
        predictor_episodes("up", "test")


def test_windows_are_every_run_of_consecutive_frames():
    frames = np.arange(7, dtype=np.float32).reshape(7, 1, 1, 1)
    cut = windows(frames, 5)
    assert cut.shape == (3, 5, 1, 1, 1)
    np.testing.assert_array_equal(cut[:, :, 0, 0, 0], [[0, 1, 2, 3, 4], [1, 2, 3, 4, 5], [2, 3, 4, 5, 6]])
    assert windows(frames[:3], 5).shape == (0, 5, 1, 1, 1)
    with pytest.raises(ValueError, match="at least 2"):
        windows(frames, 1)


def test_build_sequences_cuts_the_predictors_episodes():
    specs = predictor_episodes("down", TRAIN)
    views = {s.name: np.full((len(s.cells), 3, 4, 4), i, np.float32) for i, s in enumerate(specs)}
    built = build_sequences(views, "down", TRAIN, 5)
    assert len(built) == sum(len(s.cells) - 4 for s in specs)
    assert built.episodes == tuple(s.name for s in specs)
    with pytest.raises(ValueError, match="not collected"):
        build_sequences(views, "down", VAL, 5)
