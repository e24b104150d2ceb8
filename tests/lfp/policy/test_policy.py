"""Algorithm 1's pieces: the metrics, the fused action predictors, and the policy's two modes."""

import numpy as np
import pytest
import torch
from tests.support.prednet_helpers import random_prednet as shared_random_prednet

from lfp_baxter.core.grid import ACTIONS, Action
from lfp_baxter.lfp.policy.action_selection import METRICS, ActionPredictors, LfPPolicy, choose_action
from lfp_baxter.lfp.policy.metrics import high_pass
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig
from lfp_baxter.lfp.observation.grid_view import GridView

H, W = 16, 24
CONFIG = PredNetConfig(height=H, width=W, stack_sizes=(3, 4, 8), r_stack_sizes=(3, 4, 8))


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def random_prednet(seed: int) -> PredNet:
    return shared_random_prednet(CONFIG, seed, bias_range=0.3)


def synthetic_images(count: int, seed: int = 0, size=(45, 72)) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, size=(*size, 3), dtype=np.uint8) for _ in range(count)]


def two_step_predictions(model: PredNet, images: torch.Tensor) -> torch.Tensor:
    """The plain single-image read-out: PredNet.forward on [image, noise], output of step 1."""
    with torch.no_grad():
        return model(torch.stack([images, torch.rand_like(images)], dim=1))[0][:, 1]


def full_image_view(size=(45, 72)) -> GridView:
    h, w = size
    return GridView(((-0.5, h - 0.5), (w - 0.5, h - 0.5), (w - 0.5, -0.5), (-0.5, -0.5)), H, W)


# --- metrics -----------------------------------------------------------------------------------


def _image(values) -> torch.Tensor:
    """A 3 x 1 x len(values) image, all channels alike."""
    return torch.tensor(values, dtype=torch.float32).reshape(1, 1, -1).expand(3, 1, -1).clone()


def test_mse_picks_the_closest_prediction():
    expert = _image([0.2, 0.8, 0.0])
    state = _image([1.0, 0.0, 0.0])
    actions = torch.stack([_image([0.0, 0.0, 1.0]), _image([0.3, 0.7, 0.0]),   # up, down (closest)
                           _image([0.9, 0.1, 0.0]), _image([0.0, 1.0, 0.5])])  # left, right
    scores = METRICS["mse"](expert, actions, state)
    assert choose_action(scores.tolist()) is Action.DOWN
    assert scores[1] == pytest.approx(((actions[1] - expert) ** 2).mean().item())


def test_mse_minus_change_fixes_the_copy_like_failure():
    # The notes' failure case: the expert prediction P is an imperfect half-move; "down" predicts a
    # near copy of the state, "right" the full, correct move. Plain MSE prefers the near copy.
    state = _image([1.0, 0.0, 0.0])
    expert = _image([0.5, 0.5, 0.0])
    actions = torch.stack([
        _image([0.0, 0.0, 1.0]),  # up: a wrong move
        _image([0.9, 0.05, 0.0]),  # down: nearly copies the state
        _image([0.8, 0.0, 0.3]),  # left: something else
        _image([0.0, 1.0, 0.0]),  # right: the move the expert makes
    ])
    assert choose_action(METRICS["mse"](expert, actions, state).tolist()) is Action.DOWN
    scores = METRICS["mse-minus-change"](expert, actions, state)
    assert choose_action(scores.tolist()) is Action.RIGHT
    change = ((actions[3] - state) ** 2).mean()
    assert scores[3].item() == pytest.approx((((actions[3] - expert) ** 2).mean() - change).item())


def _scene(pucks=(), shift=0.0) -> torch.Tensor:
    """An 18 x 30 table (0.4) brightened by ``shift``, with dark 4 x 4 pucks ((row, column), how dark)."""
    image = torch.full((3, 18, 30), 0.4 + shift)
    for (row, column), alpha in pucks:
        patch = image[:, row:row + 4, column:column + 4]
        image[:, row:row + 4, column:column + 4] = patch * (1 - alpha) + 0.05 * alpha
    return image


def test_mse_minus_local_change_is_not_fooled_by_a_global_shift():
    # P half-moves the puck right, in a slightly brighter light (an expert falling back to its
    # training light); "left" predicts no move at all, only the whole image brighter (an action
    # predictor falling back the same way). The change term of mse-minus-change rewards that
    # shift and chooses "left"; measured on high-passed images it does not.
    state = _scene([((7, 4), 1.0)])
    expert = _scene([((7, 4), 0.4), ((7, 12), 0.6)], shift=0.05)
    actions = torch.stack([_scene([((1, 4), 1.0)]), _scene([((13, 4), 1.0)]),
                           _scene([((7, 4), 1.0)], shift=0.2), _scene([((7, 12), 1.0)])])
    assert choose_action(METRICS["mse-minus-change"](expert, actions, state).tolist()) is Action.LEFT
    scores = METRICS["mse-minus-local-change"](expert, actions, state)
    assert choose_action(scores.tolist()) is Action.RIGHT
    # a uniform shift has no high-passed change at all
    assert high_pass(state + 0.2).sub(high_pass(state)).abs().max().item() < 1e-5
    # and a move keeps its change: the local term of "right" is as large as its plain one, nearly
    local = ((high_pass(actions[3]) - high_pass(state)) ** 2).mean().item()
    assert 0.5 * ((actions[3] - state) ** 2).mean().item() < local


def test_the_local_change_metric_still_fixes_the_copy_like_failure():
    state = _scene([((7, 4), 1.0)])
    expert = _scene([((7, 4), 0.5), ((7, 12), 0.5)])
    actions = torch.stack([_scene([((1, 4), 1.0)]), _scene([((7, 4), 0.9)]),  # down: a near copy
                           _scene([((7, 0), 1.0)]), _scene([((7, 12), 1.0)])])
    assert choose_action(METRICS["mse"](expert, actions, state).tolist()) is Action.DOWN
    assert choose_action(METRICS["mse-minus-local-change"](expert, actions, state).tolist()) is Action.RIGHT


def test_ties_go_to_the_earlier_action():
    assert choose_action([0.5, 0.1, 0.1, 0.1]) is Action.DOWN
    assert choose_action([0.0, 0.0, 0.0, 0.0]) is ACTIONS[0]


# --- fused action predictors ---------------------------------------------------------------------


def test_fused_action_predictors_equal_four_separate_networks():
    models = {action: random_prednet(seed) for seed, action in enumerate(ACTIONS)}
    fused = ActionPredictors(models)
    torch.manual_seed(10)
    views = torch.rand(2, 3, H, W)
    separate = torch.stack([two_step_predictions(models[a], views) for a in ACTIONS], dim=1)
    assert separate.std(dim=1).mean() > 1e-3  # the four networks really differ
    together = fused.predict(views)
    assert together.shape == (2, 4, 3, H, W)
    torch.testing.assert_close(together, separate, atol=1e-5, rtol=0)
    single = fused.predict(views[1])
    assert single.shape == (4, 3, H, W)
    torch.testing.assert_close(single, separate[1], atol=1e-5, rtol=0)


def test_action_predictors_copy_the_weights():
    models = [random_prednet(seed) for seed in range(4)]
    actions = ActionPredictors(models)
    view = torch.rand(3, H, W)
    before = actions.predict(view)
    with torch.no_grad():
        models[2].ahat[0].bias.add_(0.5)  # e.g. training goes on after the policy was built
    torch.testing.assert_close(actions.predict(view), before, atol=0, rtol=0)
    assert not torch.allclose(two_step_predictions(models[2], view[None])[0], before[2], atol=1e-3)


def test_action_predictors_need_all_four_actions():
    with pytest.raises(ValueError, match="missing"):
        ActionPredictors({Action.UP: random_prednet(0)})


# --- the policy's two modes ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def networks():
    return random_prednet(100), ActionPredictors([random_prednet(seed) for seed in range(4)])


def test_sequence_mode_predicts_from_the_whole_trajectory(networks):
    expert, actions = networks
    view = full_image_view()
    policy = LfPPolicy(expert, actions, view, mode="sequence", metric="mse")
    images = synthetic_images(6)
    frames = torch.from_numpy(view.many(images))
    with torch.no_grad():
        reference = expert(frames[None])[0][0]  # [T, 3, H, W]; output t predicts frame t
    policy.reset()
    for t in range(5):
        decision = policy.decide(images[t])
        np.testing.assert_allclose(decision.expert_prediction, reference[t + 1].numpy(), atol=1e-5)
        np.testing.assert_allclose(decision.state_view, frames[t].numpy())
        np.testing.assert_allclose(decision.action_predictions, actions.predict(frames[t]).numpy(), atol=1e-6)
        assert set(decision.scores_by_metric) == set(METRICS)
        assert decision.scores == decision.scores_by_metric["mse"]
        assert decision.action is choose_action([decision.scores[a.value] for a in ACTIONS])
    assert not torch.is_inference_mode_enabled() and torch.is_grad_enabled()
    # After a reset the history is gone: the first prediction is the single-image one again.
    policy.reset()
    again = policy.decide(images[3])
    single = two_step_predictions(expert, frames[3:4])[0]
    np.testing.assert_allclose(again.expert_prediction, single.numpy(), atol=1e-5)
    assert not np.allclose(reference[4].numpy(), single.numpy(), atol=1e-3)  # history mattered


def test_single_mode_predicts_from_the_current_image_alone(networks):
    expert, actions = networks
    view = full_image_view()
    policy = LfPPolicy(expert, actions, view, mode="single")
    images = synthetic_images(3, seed=1)
    policy.reset()
    for image in images:
        decision = policy.decide(image)
        frame = torch.from_numpy(view(image))[None]
        np.testing.assert_allclose(decision.expert_prediction, two_step_predictions(expert, frame)[0].numpy(), atol=1e-5)
        separate = torch.cat([two_step_predictions(model, frame) for model in actions.models])
        np.testing.assert_allclose(decision.action_predictions, separate.numpy(), atol=1e-5)
        assert decision.scores == decision.scores_by_metric["mse-minus-change"]
        assert decision.action is choose_action([decision.scores[a.value] for a in ACTIONS])


def test_policy_refuses_a_mismatched_view_or_unknown_settings(networks):
    expert, actions = networks
    with pytest.raises(ValueError, match="view"):
        LfPPolicy(expert, actions, GridView(((0, 10), (10, 10), (10, 0), (0, 0)), 8, 8))
    with pytest.raises(ValueError, match="mode"):
        LfPPolicy(expert, actions, full_image_view(), mode="both")
    with pytest.raises(ValueError, match="metric"):
        LfPPolicy(expert, actions, full_image_view(), metric="cosine")
    with pytest.raises(ValueError, match="horizon"):
        LfPPolicy(expert, actions, full_image_view(), horizon=3)


def test_horizon_two_scores_every_pair_from_the_predicted_images(networks):
    """Q(a, b) is the action predictor's Q(b) of Q(a); the plan is the argmin over the four
    actions and the sixteen pairs, the first action its ``action``."""
    from lfp_baxter.lfp.policy.action_selection import PLANS_2, plan_name

    expert, actions = networks
    view = full_image_view()
    plain = LfPPolicy(expert, actions, view, mode="single")
    ahead = LfPPolicy(expert, actions, view, mode="single", horizon=2)
    image = synthetic_images(1, seed=4)[0]
    one, two = plain.decide(image), ahead.decide(image)
    assert one.plan == (one.action,) and one.plan_scores is None
    np.testing.assert_allclose(two.action_predictions, one.action_predictions, atol=1e-6)
    assert list(two.plan_scores) == [plan_name(p) for p in PLANS_2] and len(two.plan_scores) == 20
    state = torch.from_numpy(view(image))
    first = torch.from_numpy(one.action_predictions)
    for k, a in enumerate(ACTIONS):  # the single plans score as horizon 1 scores the actions
        assert two.plan_scores[a.value] == pytest.approx(one.scores[a.value], abs=1e-7)
    up_then_left = actions.predict(first[ACTIONS.index(Action.UP)])[ACTIONS.index(Action.LEFT)]
    expected = METRICS["mse-minus-change"](torch.from_numpy(one.expert_prediction), up_then_left[None], state)
    assert two.plan_scores["up,left"] == pytest.approx(float(expected[0]), abs=1e-7)
    best = min(two.plan_scores, key=two.plan_scores.get)
    assert plan_name(two.plan) == best and two.action is two.plan[0]


# --- the fast path against the plain networks ------------------------------------------------


def test_the_metrics_scored_together_are_each_metric():
    from lfp_baxter.lfp.policy.metrics import score_every_metric

    torch.manual_seed(3)
    expert, actions, state = torch.rand(3, H, W), torch.rand(4, 3, H, W), torch.rand(3, H, W)
    together = score_every_metric(expert, actions, state)
    assert list(together) == list(METRICS)
    for name, metric in METRICS.items():
        torch.testing.assert_close(together[name], metric(expert, actions, state), atol=1e-7, rtol=1e-5)


def test_the_high_pass_takes_the_box_mean_without_the_padding():
    images = torch.rand(2, 4, 3, 18, 30)
    local = torch.nn.functional.avg_pool2d(images.flatten(0, 1), 9, stride=1, padding=4, count_include_pad=False)
    torch.testing.assert_close(high_pass(images), images - local.unflatten(0, (2, 4)), atol=1e-6, rtol=0)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("mode", ["sequence", "single"])
def test_the_policy_step_equals_the_plain_networks(mode, threads):
    """The default recipes' shapes (an expert with coordinate channels and wider stacks than the
    action predictors), random weights and biases: over several steps P, every Q(a) and every
    score equal what PredNet.forward and the metrics give."""
    from lfp_baxter.lfp.app.reproduce import FULL

    expert_config, action_config = FULL.recipes["pushpull"].model, FULL.recipes["up"].model
    expert = shared_random_prednet(expert_config, 11, bias_range=0.3)
    models = [shared_random_prednet(action_config, 20 + k, bias_range=0.3) for k in range(4)]
    size = (45, 72)
    h, w = size
    view = GridView(((-0.5, h - 0.5), (w - 0.5, h - 0.5), (w - 0.5, -0.5), (-0.5, -0.5)),
                    expert_config.height, expert_config.width)
    images = synthetic_images(5, seed=7, size=size)
    frames = torch.from_numpy(view.many(images))
    torch.set_num_threads(threads)
    policy = LfPPolicy(expert, ActionPredictors(models), view, mode=mode)
    policy.reset()
    with torch.no_grad():  # output t + 1 predicts frame t + 1 from frames 0..t: any last frame will do
        sequence = expert(torch.cat([frames, frames[:1]])[None])[0][0]
    for t, image in enumerate(images):
        decision = policy.decide(image)
        plain_p = sequence[t + 1] if mode == "sequence" else two_step_predictions(expert, frames[t : t + 1])[0]
        plain_q = torch.cat([two_step_predictions(m, frames[t : t + 1]) for m in models])
        np.testing.assert_allclose(decision.expert_prediction, plain_p.numpy(), atol=1e-5, rtol=0)
        np.testing.assert_allclose(decision.action_predictions, plain_q.numpy(), atol=1e-5, rtol=0)
        for name, metric in METRICS.items():
            expected = metric(plain_p, plain_q, frames[t]).tolist()
            np.testing.assert_allclose([decision.scores_by_metric[name][a.value] for a in ACTIONS], expected,
                                       atol=1e-5, rtol=0)
    assert torch.get_num_threads() == threads
    assert sequence[1:].sub(sequence[:-1]).abs().max() > 1e-2  # the trajectory's predictions do differ
