import numpy as np
import pytest

from lfp_baxter.lfp.training.sequences import PREDICTORS, EpisodeViews, build_sequences, predictor_episodes, windows
from lfp_baxter.lfp.tasks.catalogue import TRAIN, VAL


def test_six_predictors_and_their_episodes():
    assert PREDICTORS == ("movetopos", "pushpull", "up", "down", "left", "right")
    demos = predictor_episodes("movetopos", TRAIN)
    assert len(demos) == 4 and all(s.task == "movetopos" and s.kind == "demonstration" for s in demos)
    assert len(predictor_episodes("pushpull", VAL)) == 2
    ups = predictor_episodes("up", TRAIN)  # two runs across the grid, three into its edge
    assert len(ups) == 5 and all(s.kind == "primitive" and s.action == "up" for s in ups)
    assert sum("edge" in s.name for s in ups) == 3
    assert [s.split for s in predictor_episodes("left", VAL)] == [VAL, VAL]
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
    views = {s.name: EpisodeViews(np.full((len(s.cells), 3, 4, 4), i, np.float32)) for i, s in enumerate(specs)}
    built = build_sequences(views, "down", TRAIN, 5)
    assert len(built) == sum(len(s.cells) - 4 for s in specs)
    assert built.episodes == tuple(s.name for s in specs)
    with pytest.raises(ValueError, match="not collected"):
        build_sequences(views, "down", VAL, 5)


def _expert_views(withdrawn=True):
    # The paper's frames hold 1, the frames with the hand withdrawn 2.
    return {s.name: EpisodeViews(np.full((len(s.cells), 3, 4, 4), 1, np.float32),
                                 np.full((len(s.cells), 3, 4, 4), 2, np.float32) if withdrawn else None)
            for s in predictor_episodes("pushpull", TRAIN)}


def test_the_human_arm_option_picks_the_experts_frames():
    views = _expert_views()
    windows_per_stream = sum(len(s.cells) - 4 for s in predictor_episodes("pushpull", TRAIN))
    keep = build_sequences(views, "pushpull", TRAIN, 5, "keep").sequences
    remove = build_sequences(views, "pushpull", TRAIN, 5, "remove").sequences
    both = build_sequences(views, "pushpull", TRAIN, 5, "both").sequences
    assert len(keep) == len(remove) == windows_per_stream and len(both) == 2 * windows_per_stream
    assert set(np.unique(keep)) == {1} and set(np.unique(remove)) == {2} and set(np.unique(both)) == {1, 2}
    # No window mixes the two kinds of frame.
    assert all(len(np.unique(w)) == 1 for w in both)


def test_the_human_arm_option_is_checked_and_needs_the_frames():
    with pytest.raises(ValueError, match="unknown human-arm option 'blur'"):
        build_sequences(_expert_views(), "pushpull", TRAIN, 5, "blur")
    with pytest.raises(ValueError, match="no frames with the hand withdrawn"):
        build_sequences(_expert_views(withdrawn=False), "pushpull", TRAIN, 5, "both")
    # Action predictors never see a human: the option does not apply to them.
    specs = predictor_episodes("up", TRAIN)
    views = {s.name: EpisodeViews(np.zeros((len(s.cells), 3, 4, 4), np.float32)) for s in specs}
    assert len(build_sequences(views, "up", TRAIN, 5, "remove")) == sum(len(s.cells) - 4 for s in specs)
