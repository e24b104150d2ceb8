"""Algorithm 1 and the scoring apart from learning: oracle predictors in place of the networks.

The oracles predict from images alone, as the networks do: they find the puck's cell by matching
the view against the simulator's own image of every cell, and answer with the simulator's image
of the cell the expert (or the action) leads to. With such perfect predictions LfPPolicy must
choose the expert's action at every step, under either metric, and the scorer must call every
trajectory a success without deviation.
"""

import pytest
import torch

from drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp.evaluate import evaluate, summarise
from lfp.grid import ACTIONS, GRID, Cell
from lfp.policy import METRICS, LfPPolicy
from lfp.tasks import TASKS
from lfp.view import GridView

HEIGHT, WIDTH = 36, 60


@pytest.fixture(scope="module")
def world():
    """A kinematic sim, its grid view, and the view of the puck in every cell (robot not shown).

    The renderer hides the robot (no arm removal, a few ms an image instead of ~60): these tests
    are about Algorithm 1 and the scoring, and the arm never moves in kinematic mode."""
    with MujocoSimDriver(SimConfig(motion="kinematic", robot_images="hidden")) as driver:
        view = GridView.from_camera(driver.describe()["camera"], HEIGHT, WIDTH)
        images = {}
        for cell in GRID.cells():
            driver.reset_puck(cell)
            images[cell] = torch.from_numpy(view(driver.observe().image))
        yield driver, view, images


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
        action = self.task.expert_action(cell)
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
            assert chosen == [a.value for a in task.expert_actions(result.start)]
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
