"""Algorithm 1 and the scoring apart from learning: oracle predictors in place of the networks.

The oracles predict from images alone, as the networks do: they find the puck's cell by matching
the view against the simulator's own image of every cell, and answer with the simulator's image
of the cell the expert (or the action) leads to. With such perfect predictions LfPPolicy must
choose the expert's action at every step, under either metric, and the scorer must call every
trajectory a success without deviation.
"""

import pytest
import torch

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.lfp.evaluation.evaluate import evaluate, summarise
from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell
from lfp_baxter.lfp.policy.action_selection import METRICS, LfPPolicy
from lfp_baxter.lfp.tasks.catalogue import TASKS, get_task
from lfp_baxter.lfp.observation.grid_view import GridView
from tests.support.picture_robot import PictureRobot

HEIGHT, WIDTH = 36, 60


@pytest.fixture(scope="module")
def world():
    """A robot showing the sim's picture of the puck in every cell, its grid view, and each
    picture as the networks see it.

    The pictures are the kinematic sim's, the renderer hiding the robot: these tests are about
    Algorithm 1 and the scoring, so the robot is a test double below them (``PictureRobot``) and
    the sim's own loop is tested through the real driver elsewhere."""
    with MujocoSimDriver(SimConfig(motion="kinematic", robot_images="hidden")) as driver:
        robot = PictureRobot.of(driver)
    view = GridView.from_camera(robot.describe()["camera"], HEIGHT, WIDTH)
    images = {cell: torch.from_numpy(view(picture)) for cell, picture in robot.pictures.items()}
    yield robot, view, images


class _Oracle:
    def __init__(self, images: dict[Cell, torch.Tensor]):
        self.images = images
        self.cells = list(images)
        self.stack = torch.stack([images[c] for c in self.cells])

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        return tuple(self.stack.shape[1:])

    def cell_of(self, state: torch.Tensor) -> Cell:
        return self.cells[int(((self.stack - state) ** 2).mean(dim=(1, 2, 3)).argmin())]


class OracleExpert(_Oracle):
    """The simulator's image after the expert's action, from the current image."""

    def __init__(self, images, task):
        super().__init__(images)
        self.task, self.observed = task, 0

    def reset(self) -> None:
        self.observed = 0

    def predict_single(self, state: torch.Tensor) -> torch.Tensor:
        cell = self.cell_of(state)
        action = self.task.expert_move(cell)
        return self.images[cell if action is None else GRID.step(cell, action)[0]]

    def observe(self, state: torch.Tensor) -> torch.Tensor:
        self.observed += 1
        return self.predict_single(state)


class OracleActions(_Oracle):
    """The simulator's image after each action (blocked: the same cell), in ACTIONS order."""

    def predict(self, state: torch.Tensor) -> torch.Tensor:
        cell = self.cell_of(state)
        return torch.stack([self.images[GRID.step(cell, a)[0]] for a in ACTIONS])


@pytest.mark.parametrize("metric", sorted(METRICS))
@pytest.mark.parametrize("mode", ["sequence", "single"])
def test_oracle_predictions_solve_both_tasks_from_every_start(world, mode, metric):
    driver, view, images = world
    for name, task in TASKS.items():
        expert = OracleExpert(images, task)
        policy = LfPPolicy(expert, OracleActions(images), view, mode=mode, metric=metric)
        starts = task.starts if (mode, metric) == ("single", "mse") else task.starts[::9]
        results = evaluate(driver, policy, task, starts=starts, progress=False)
        assert [r.start for r in results] == list(starts)
        for result in results:
            assert result.success and not result.deviated, (name, result.start, result.visited)
            assert result.visited == list(task.expert_path(result.start))
            chosen = [min(s[metric], key=s[metric].get) for s in result.scores]
            assert chosen == [a.value for a in task.expert_moves(result.start)]
        assert (expert.observed > 0) == (mode == "sequence")  # sequence mode feeds the trajectory
        figures = summarise(results)[name][mode]
        assert figures["success_rate"] == 1.0 and figures["no_deviation_rate"] == 1.0
        assert figures["extra_steps"] is None
        if mode == "single":
            assert figures["correct_single_image_action_rate"] == 1.0


def test_a_mismatched_oracle_is_refused(world):
    _, view, images = world
    small = {c: im[:, :12, :20] for c, im in images.items()}
    with pytest.raises(ValueError, match="36x60"):
        LfPPolicy(OracleExpert(images, TASKS["movetopos"]), OracleActions(small), view)


# ---- a human who moves otherwise than the robot: the two-action look-ahead


def test_look_ahead_follows_a_diagonal_human_step_for_step(world):
    """Perfect predictions of a human who steps diagonally: no single action's image is P, but
    a pair's is, so horizon 2 performs both and visits every cell the human did."""
    driver, view, images = world
    task = get_task("movetopos-diagonal")
    for mode, start in (("sequence", Cell(9, 3)), ("single", Cell(11, 4))):
        policy = LfPPolicy(OracleExpert(images, task), OracleActions(images), view, mode=mode, horizon=2)
        for result in evaluate(driver, policy, task, starts=[start], progress=False):
            assert result.success and not result.deviated, (mode, result.start, result.visited)
            assert result.steps == task.ground_truth_length(result.start)
            diagonal = [p for p in result.plans if len(p) == 2]
            assert len(diagonal) == sum(len(m.primitives) == 2 for m in task.expert_moves(result.start)
                                        if not isinstance(m, Action))
            assert all(set(p) == {"up", "right"} for p in diagonal)


def test_look_ahead_performs_two_cells_at_once(world):
    driver, view, images = world
    task = get_task("pushpull-two-cell")
    policy = LfPPolicy(OracleExpert(images, task), OracleActions(images), view, mode="single", horizon=2)
    (result,) = evaluate(driver, policy, task, starts=[Cell(9, 6)], progress=False)
    assert result.success and not result.deviated
    assert result.plans == [["right", "right"], ["right", "right"], ["right"]]


def test_without_look_ahead_a_diagonal_step_matches_no_action(world):
    """Horizon 1 against the same perfect predictions: every Q(a) misses P by the same amount
    (the puck's image lands in none of them), so the scores cannot tell the actions apart."""
    _, view, images = world
    task = get_task("movetopos-diagonal")
    state = images[Cell(5, 3)]
    expert_prediction = OracleExpert(images, task).predict_single(state)
    assert torch.equal(expert_prediction, images[Cell(6, 4)])
    scores = METRICS["mse"](expert_prediction, OracleActions(images).predict(state), state)
    assert float(scores.max() - scores.min()) < 0.05 * float(scores.min())


# ---- recovering from an incorrect prediction


class _StuckPolicy:
    """Always prefers "down", then "left" (the seed-1 plain-MSE pushpull failure: down at the
    bottom edge is blocked, so the puck never moves)."""

    mode, metric = "single", "mse"

    def __init__(self, recovery=None):
        self.recovery, self.resets = recovery, 0

    def reset(self) -> None:
        self.resets += 1

    scores = {"up": 3.0, "down": 1.0, "left": 2.0, "right": 4.0}

    def decide(self, image, puck_cell=None):
        from lfp_baxter.lfp.policy.action_selection import Decision

        return Decision(action=Action.DOWN, scores_by_metric={"mse": dict(self.scores)}, metric="mse",
                        expert_prediction=None, action_predictions=None, state_view=None)


def test_runner_up_recovers_from_a_repeated_blocked_move(world):
    driver, _, _ = world
    task = TASKS["pushpull"]
    (stuck,) = evaluate(driver, _StuckPolicy(), task, starts=[Cell(3, 0)], max_steps=12, progress=False)
    assert not stuck.success and stuck.visited == [Cell(3, 0)] * 13 and stuck.recoveries == 0
    (recovered,) = evaluate(driver, _StuckPolicy("runner-up"), task, starts=[Cell(3, 0)], max_steps=12, progress=False)
    assert recovered.success
    # Each blocked "down" is followed by the runner-up "left": down, left three times.
    assert [a.value for a in recovered.actions] == ["down", "left"] * 3
    assert recovered.recoveries == 3 and recovered.to_dict()["recoveries"] == 3


def test_reset_expert_forgets_the_trajectory_when_stuck(world):
    driver, _, _ = world
    policy = _StuckPolicy("reset-expert")
    (result,) = evaluate(driver, policy, TASKS["pushpull"], starts=[Cell(3, 0)], max_steps=5, progress=False)
    assert not result.success  # the same choice again: reading the expert afresh cannot help this one
    assert policy.resets == 1 + 5 - 1  # the trajectory's start, then before every step after the first
    assert result.recoveries == 4


def test_an_unknown_recovery_is_refused(world):
    _, view, images = world
    with pytest.raises(ValueError, match="unknown recovery 'retry'.*runner-up, untried, reset-expert"):
        LfPPolicy(OracleExpert(images, TASKS["movetopos"]), OracleActions(images), view, recovery="retry")


class _TwoWrongPolicy(_StuckPolicy):
    """Prefers "down", then "right", then "left": at the bottom edge the runner-up leads away
    from the goal and back, so taking it once is not enough."""

    scores = {"up": 4.0, "down": 1.0, "left": 3.0, "right": 2.0}


def test_untried_does_not_take_a_failed_runner_up_twice(world):
    driver, _, _ = world
    task = TASKS["pushpull"]
    # In the corner (14, 0) down and right are both blocked: the runner-up is right every time.
    (runner_up,) = evaluate(driver, _TwoWrongPolicy("runner-up"), task, starts=[Cell(14, 0)], max_steps=8,
                            progress=False)
    assert runner_up.visited == [Cell(14, 0)] * 9
    (untried,) = evaluate(driver, _TwoWrongPolicy("untried"), task, starts=[Cell(14, 0)], max_steps=8,
                          progress=False)
    # down, then right (untried there), then left (both tried): out of the corner.
    assert [a.value for a in untried.actions[:3]] == ["down", "right", "left"]
    assert untried.visited[3] == Cell(13, 0) and untried.recoveries >= 2
