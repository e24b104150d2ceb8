"""A task of the grid as a Gymnasium environment, over any driver (``lfp_baxter.core.driver_spec``).

:class:`GridPuckEnv` is the closed loop of :func:`lfp_baxter.lfp.evaluation.trajectory.run_trajectory` turned inside
out: the agent decides, the environment performs and scores. It opens its driver through
:func:`lfp_baxter.lfp.app.backends.open_driver` (the MuJoCo sim by default, a Baxter behind a Zenoh bridge with
``driver="zenoh://..."``), connects it when built and closes it in :meth:`GridPuckEnv.close`.

* Actions: ``Discrete(4)``, the robot's one-cell moves in ``lfp_baxter.core.grid.ACTIONS`` order:
  0 up, 1 down, 2 left, 3 right (image terms; a move off the grid is blocked: the puck stays).
* Observations (``observation=``): ``"image"`` (default), the robot's overhead image with its
  arm removed, H x W x 3 uint8, as the policy gets it from ``Robot.observe()``; ``"grid"``, that
  image rectified to the grid as the networks see it (``lfp_baxter.lfp.observation.grid_view.GridView``): 3 x 36 x 60
  float32 in [0, 1], before any room normalisation.
* ``reset(options={"start": (x, y)})`` puts the puck at that cell; without it a start is drawn
  from the task's evaluation starts with the environment's ``np_random`` (``reset(seed=...)``).
* ``terminated``: the camera saw the puck at the start's goal (``task.expert_path(start)[-1]``,
  the scorer's rule): success. The goal is the environment's (``GridPuckEnv.goal``), never in
  the observation. ``truncated``: ``max_steps`` steps without it, or a driver error.
* Reward: 1.0 on the step that reaches the goal, else 0.0 (the paper's success, nothing shaped).
* ``info``: ``cell`` (where the camera saw the puck), ``true_cell`` (the backend's truth where it
  has one, the sim; else None), ``steps``, ``start``, ``moved``, ``error``, ``robot_fault`` and
  ``check`` (what the driver checked of its room in the last view: the drift record's entry,
  ``lfp_baxter.core.types.ViewCheck.to_dict``; None where it checks nothing).
* A driver error in ``step`` (the arm could not move the puck, the camera failed, a lost bridge)
  ends the episode as ``run_trajectory`` ends a trajectory: no exception, ``truncated`` with
  ``info["error"]`` naming it (``info["robot_fault"]``: the robot itself failed, so the episode
  says nothing of the agent). The next ``reset`` recovers the driver first, as
  ``lfp_baxter.lfp.evaluation.evaluate.evaluate`` does between starts. An error in ``reset`` itself is raised.
* ``render_mode="rgb_array"``: :meth:`GridPuckEnv.render` gives the camera's frame (the arm in
  view, before removal) of the last observation.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lfp_baxter.core.driver_spec import DEFAULT_DRIVER, DriverSpec, parse_driver_spec
from lfp_baxter.core.errors import DriverError, RobotFaultError
from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell
from lfp_baxter.core.types import Observation
from lfp_baxter.lfp.tasks.catalogue import Task, get_task

__all__ = ["GRID_VIEW_SIZE", "OBSERVATIONS", "GridPuckEnv"]

OBSERVATIONS: tuple[str, ...] = ("image", "grid")
GRID_VIEW_SIZE: tuple[int, int] = (36, 60)  # the networks' view (lfp_baxter.lfp.prednet.config): 4 px a cell


class GridPuckEnv(gym.Env):
    """One task of the grid over a robot (see the module's docstring for the spaces and rules).

    ``task``: a task's name or its file's path (``lfp_baxter.lfp.tasks.catalogue.get_task``) or a Task; ``driver``: a
    driver spec (``sim``, ``sim+kinematic``, ``zenoh://HOST:PORT/ROBOT``, ...); ``calibration``:
    a camera calibration folder written by ``lfp calibrate`` (None: the sim calibrates at
    connect); ``max_steps``: the step limit (``lfp evaluate``'s ``--max-steps``);
    ``view_size``: the grid view's height and width (``observation="grid"``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, task: str | Path | Task = "pushpull", driver: str | DriverSpec = DEFAULT_DRIVER,
                 calibration: str | Path | None = None, max_steps: int = 50, observation: str = "image",
                 render_mode: str | None = None, view_size: tuple[int, int] = GRID_VIEW_SIZE):
        if observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {observation!r}; expected one of {', '.join(OBSERVATIONS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or one of "
                             f"{', '.join(self.metadata['render_modes'])}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be a whole number >= 1, got {max_steps!r}")
        self.task = get_task(task)
        self.driver_spec = parse_driver_spec(driver).text  # a bad spec fails here, before any backend loads
        self.max_steps = int(max_steps)
        self.observation = observation
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(len(ACTIONS))

        from lfp_baxter.lfp.app.backends import open_driver

        self.driver = open_driver(driver, calibration)
        self.driver.connect()
        try:
            self._view = None
            if observation == "grid":
                from lfp_baxter.lfp.observation.grid_view import GridView

                height, width = view_size
                self._view = GridView.from_camera(self.driver.describe()["camera"], height, width)
                self.observation_space = spaces.Box(0.0, 1.0, (3, height, width), np.float32)
            else:
                height, width = self._image_shape()
                self.observation_space = spaces.Box(0, 255, (height, width, 3), np.uint8)
        except BaseException:
            self.driver.close()
            raise
        self.start: Cell | None = None
        self.goal: Cell | None = None
        self._steps = 0
        self._over = True
        self._last: Observation | None = None

    # -- Gymnasium's interface -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"start"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; expected: start")
        start = self._start(options["start"]) if options.get("start") is not None else \
            self.task.starts[int(self.np_random.integers(len(self.task.starts)))]
        self._over = True  # until the puck is at the start: a reset that fails leaves no episode to step
        if getattr(self.driver, "state", None) is not None and self.driver.state.value == "error":
            self.driver.recover()  # the last episode ended in a fault: back to active, or raise
        self.driver.reset_puck(start)
        self._last = self.driver.observe()
        self.start, self.goal = start, self.task.expert_path(start)[-1]
        self._steps, self._over = 0, False
        true = getattr(self.driver, "true_puck_cell", None)
        info = self._info(self.driver.puck_cell, None if true is None else true()[0], moved=False)
        return self._observation(), info

    def step(self, action):
        if self._over:
            raise RuntimeError("the episode is over (terminated or truncated): call reset() first")
        chosen = _action(action)
        self._steps += 1
        try:
            outcome = self.driver.perform(chosen)
            self._last = self.driver.observe()
        except DriverError as failure:
            # As run_trajectory ends a trajectory: a failure that names the error, not a crash.
            self._over = True
            info = self._info(self.driver.puck_cell, None, moved=False,
                              error=f"{type(failure).__name__}: {failure}",
                              robot_fault=isinstance(failure, RobotFaultError))
            return self._observation(), 0.0, False, True, info
        terminated = outcome.cell == self.goal
        truncated = not terminated and self._steps >= self.max_steps
        self._over = terminated or truncated
        true = (outcome.detail or {}).get("true_cell")
        info = self._info(outcome.cell, None if true is None else Cell.from_sequence(true), moved=outcome.moved)
        return self._observation(), 1.0 if terminated else 0.0, terminated, truncated, info

    def render(self):
        """The camera's frame of the last observation (the arm in view), H x W x 3 uint8; None
        unless ``render_mode="rgb_array"``."""
        if self.render_mode is None:
            return None
        if self._last is None:
            self._last = self.driver.observe()
        frame = self._last.raw_image if self._last.raw_image is not None else self._last.image
        return frame.copy()

    def close(self) -> None:
        """Close the driver (again: nothing)."""
        driver = getattr(self, "driver", None)
        if driver is not None:
            driver.close()

    # -- the pieces ------------------------------------------------------------------------------
    @property
    def steps(self) -> int:
        return self._steps

    @property
    def grid_view(self):
        """The ``lfp_baxter.lfp.observation.grid_view.GridView`` of the ``"grid"`` observation (None for ``"image"``)."""
        return self._view

    @property
    def last_observation(self) -> Observation | None:
        """The driver's last :class:`lfp_baxter.core.types.Observation` (what a policy decides on)."""
        return self._last

    def _image_shape(self) -> tuple[int, int]:
        camera = self.driver.describe().get("camera") or {}
        if "height" in camera and "width" in camera:
            return int(camera["height"]), int(camera["width"])
        image = self.driver.observe().image  # a camera that does not say its size: look once
        return image.shape[0], image.shape[1]

    def _observation(self) -> np.ndarray:
        image = self._last.image
        if self._view is not None:
            return self._view(image)  # a new array every call
        if image.shape != self.observation_space.shape:
            raise DriverError(f"the driver's image is {image.shape}, its camera said {self.observation_space.shape}")
        return image.copy()  # the caller keeps it; the driver may reuse its own

    def _start(self, value) -> Cell:
        try:
            cell = value if isinstance(value, Cell) else Cell.from_sequence(value)
        except (TypeError, ValueError):
            raise ValueError(f"start must be a cell (x, y) of whole numbers, got {value!r}") from None
        if not GRID.contains(cell):
            raise ValueError(f"start {cell} is off the {GRID.columns} x {GRID.rows} grid "
                             f"(x 0..{GRID.columns - 1}, y 0..{GRID.rows - 1})")
        if self.task.is_goal(cell):
            raise ValueError(f"start {cell} is a goal of {self.task.name!r}: there is nothing to do from it")
        try:
            self.task.expert_path(cell)
        except ValueError as error:
            raise ValueError(f"start {cell}: {error}") from None
        return cell

    def _info(self, cell: Cell, true_cell: Cell | None, moved: bool, error: str | None = None,
              robot_fault: bool = False) -> dict[str, Any]:
        return {"cell": (cell.x, cell.y), "true_cell": None if true_cell is None else (true_cell.x, true_cell.y),
                "steps": self._steps, "start": (self.start.x, self.start.y) if self.start else None,
                "moved": bool(moved), "error": error, "robot_fault": robot_fault,
                "check": self._check()}

    def _check(self) -> dict | None:
        """What the driver checked of its room in the last view (``ViewCheck.to_dict``), or None."""
        check = getattr(self._last, "check", None) if self._last is not None else None
        return None if check is None else check.to_dict()


def _action(action) -> Action:
    """An action of ``Discrete(4)`` (0..3 in ``ACTIONS`` order), or an ``Action`` / its name."""
    if isinstance(action, (str, Action)):
        return Action.parse(action)
    if isinstance(action, np.ndarray) and action.shape == ():
        action = action.item()
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool) and 0 <= action < len(ACTIONS):
        return ACTIONS[int(action)]
    raise ValueError(f"invalid action {action!r}: expected 0..{len(ACTIONS) - 1} "
                     f"({', '.join(f'{i} {a.value}' for i, a in enumerate(ACTIONS))})")
