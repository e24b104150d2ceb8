"""The policy's side of a Rerun recording, and the layout that follows one image through the loop.

``--record FILE.rrd`` on ``lfp collect``, ``lfp evaluate`` and ``lfp reproduce`` opens a
:class:`LoopRecorder`; the driver logs the robot's side into the same file
(``core/recording/``). One step, in the order the image travels:

=========================== ================================================= ===========
entity                      what                                              logged by
=========================== ================================================= ===========
``world/camera``            the camera's frame (also drawn in 3D, in its       driver
                            calibrated pinhole)
``images/arm_removed``      the frame with the robot's arm removed             driver
``images/view``             s_t: that image rectified to the grid, what the    policy
                            networks see
``predictions/expert``      P: the expert's predicted next image               policy
``predictions/<action>``    Q(a): each action predictor's next image           policy
``scores/<metric>/<a>``     every metric's score per action (``scores/mse``    policy
                            are the MSEs between P and each Q(a))
``scores/margin``           how far the chosen action beat the runner-up       policy
``log/decision``            the chosen action and the puck's cell, as text,    policy
                            with the same as values (``AnyValues``)
``world/baxter``,           the arm's motion over ``sim_time``; the puck's     driver
``world/puck``, ``log/robot`` true cell (simulation)
=========================== ================================================= ===========

Timelines: ``step`` (the loop's steps through the whole run), ``trajectory`` and ``sim_time``.
No torch here: a decision's predictions arrive as numpy arrays.
"""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from lfp_baxter.core import recording as robot
from lfp_baxter.core.recording import RecordingFile, RobotRecorder
from lfp_baxter.core.grid import ACTIONS, Action, Cell, parse_move

VIEW = "images/view"
EXPERT = "predictions/expert"
PREDICTIONS = "predictions"  # + "/<action>"
SCORES = "scores"  # + "/<metric>/<action>"
MARGIN = "scores/margin"
DECISION = "log/decision"
TRAJECTORY_LOG = "log/trajectory"

# One colour per action, the same in every plot.
ACTION_COLOURS = {"up": [230, 80, 60], "down": [60, 120, 230], "left": [60, 180, 90], "right": [220, 170, 40]}


def prediction_path(action: Action | str) -> str:
    return f"{PREDICTIONS}/{Action.parse(action).value}"


def score_path(metric: str, action: Action | str) -> str:
    return f"{SCORES}/{metric}/{Action.parse(action).value}"


def _image(chw: np.ndarray) -> np.ndarray:
    """A (3, H, W) float view in [0, 1] as an H x W x 3 uint8 image."""
    return np.ascontiguousarray((np.clip(chw, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8).transpose(1, 2, 0))


def _png(chw: np.ndarray) -> rr.EncodedImage:
    """The view or a prediction, losslessly compressed (a third of the raw size)."""
    ok, encoded = cv2.imencode(".png", _image(chw)[:, :, ::-1])
    if not ok:
        raise ValueError("could not PNG-encode an image")
    return rr.EncodedImage(contents=encoded.tobytes(), media_type="image/png")


def blueprint(metrics: tuple[str, ...] = ("mse",)) -> rrb.Blueprint:
    """The viewer's layout: the 3D scene and the text log on the left; on the right the image's
    way through the loop (camera frame, arm removed, rectified view, P and the four Q(a)) above
    the score plots."""
    predictions = rrb.Grid(*[rrb.Spatial2DView(origin=prediction_path(a), name=f"Q({a.value})") for a in ACTIONS],
                           grid_columns=4, name="action predictions")
    scores = [rrb.TimeSeriesView(origin=f"{SCORES}/{m}", name=f"{m} score per action (lowest wins)") for m in metrics]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin=robot.WORLD, name="robot, table and camera"),
                rrb.TextLogView(origin="log", name="decisions and robot events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=robot.CAMERA, name="camera frame"),
                    rrb.Spatial2DView(origin=robot.ARM_REMOVED, name="arm removed"),
                ),
                rrb.Horizontal(
                    rrb.Spatial2DView(origin=VIEW, name="s_t: rectified view"),
                    rrb.Spatial2DView(origin=EXPERT, name="P: expert's next image"),
                ),
                predictions,
                rrb.Horizontal(*scores, rrb.TimeSeriesView(origin=robot.ARM_JOINTS, name="arm joints (rad)"),
                               rrb.TimeSeriesView(origin=robot.ROOM_PLOTS, name="camera residual (px), light (x calibration)")),
                row_shares=[3, 2, 2, 2],
            ),
            column_shares=[2, 3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=robot.STEP, state="collapsed"),
    )


class LoopRecorder:
    """Writes one run's recording; attach it to the driver whose loop it records.

    ``open`` checks the path first (a RecordingError before the run if it cannot be written).
    Use as a context manager, or call ``close``: the file is moved into place then.
    """

    def __init__(self, recording: RecordingFile, metrics: tuple[str, ...] = ("mse",)) -> None:
        self.recording = recording
        self.stream = recording.stream
        self.robot = RobotRecorder(recording)
        self._driver = None
        self.step = -1
        self.trajectory = -1
        self._fresh_trajectory = False
        self._series_declared: set[str] = set()
        for metric in metrics:
            self._declare_series(metric)
        self.stream.log(robot.ARM_JOINTS, rr.SeriesLines(names=list(robot.RIGHT_ARM)), static=True)
        self.stream.log(MARGIN, rr.SeriesLines(names=["margin"], colors=[[120, 120, 120]]), static=True)

    @classmethod
    def open(cls, path: str | Path, name: str, driver=None, metrics: tuple[str, ...] = ("mse",)) -> LoopRecorder:
        """A recording at ``path`` named ``name``, laid out for ``metrics``, with ``driver``'s
        robot side attached (its scene is logged now if it is connected)."""
        recording = RecordingFile(path, application_id="lfp", name=name,
                                  blueprint=blueprint(tuple(dict.fromkeys(("mse", *metrics)))))
        recorder = cls(recording, metrics)
        if driver is not None:
            recorder.attach(driver)
        return recorder

    @classmethod
    def optional(cls, path: str | Path | None, name: str, metrics: tuple[str, ...] = ("mse",)):
        """``open(path, ...)`` for a ``--record PATH``, or a context giving None when there is none."""
        return nullcontext(None) if path is None else cls.open(path, name, metrics=metrics)

    def attach(self, driver) -> None:
        """Let ``driver`` log the robot's side into this recording (until ``close``)."""
        self._driver = driver
        driver.attach_recorder(self.robot)

    def _declare_series(self, metric: str) -> None:
        if metric in self._series_declared:
            return
        self._series_declared.add(metric)
        for a in ACTIONS:
            self.stream.log(score_path(metric, a), rr.SeriesLines(names=[a.value], colors=[ACTION_COLOURS[a.value]]),
                            static=True)

    # -- time ------------------------------------------------------------------------------------
    def begin_trajectory(self, label: str) -> int:
        """A new trajectory (or episode) begins: a new value on the trajectory and step timelines."""
        self.trajectory += 1
        self.step += 1
        self._fresh_trajectory = True
        self.recording.set_step(self.step, self.trajectory)
        self.stream.log(TRAJECTORY_LOG, rr.TextLog(f"trajectory {self.trajectory}: {label}", level=rr.TextLogLevel.INFO))
        return self.trajectory

    def next_step(self) -> int:
        """The next step of the current trajectory (the first one shares the trajectory's start)."""
        if not self._fresh_trajectory:
            self.step += 1
            self.recording.set_step(self.step, self.trajectory)
        self._fresh_trajectory = False
        return self.step

    # -- what the policy did ---------------------------------------------------------------------
    def log_decision(self, decision, before: Cell, after: Cell, step_in_trajectory: int) -> None:
        """One step of Algorithm 1: s_t, P, every Q(a), every metric's scores, the choice and the
        puck's cell before and after the action."""
        self.stream.log(VIEW, _png(decision.state_view))
        self.stream.log(EXPERT, _png(decision.expert_prediction))
        for k, a in enumerate(ACTIONS):
            self.stream.log(prediction_path(a), _png(decision.action_predictions[k]))
        for metric, scores in decision.scores_by_metric.items():
            self._declare_series(metric)
            for a in ACTIONS:
                self.stream.log(score_path(metric, a), rr.Scalars(scores[a.value]))
        chosen = Action.parse(decision.action)
        scores = decision.scores
        runner_up = min((a for a in ACTIONS if a != chosen), key=lambda a: scores[a.value])
        margin = scores[runner_up.value] - scores[chosen.value]
        self.stream.log(MARGIN, rr.Scalars(margin))
        text = (f"step {step_in_trajectory}: {chosen.value} ({decision.metric} {scores[chosen.value]:.6f}; "
                f"{runner_up.value} next by {margin:.6f}); puck {before} -> {after}")
        self.stream.log(DECISION, rr.TextLog(text, level=rr.TextLogLevel.INFO),
                        rr.AnyValues(action=chosen.value, metric=decision.metric, margin=margin,
                                     step_in_trajectory=step_in_trajectory,
                                     cell_before=[before.x, before.y], cell_after=[after.x, after.y]))

    def log_result(self, result) -> None:
        """How the scorer judged the trajectory that just ended."""
        verdict = "success" if result.success else "failure"
        self.stream.log(TRAJECTORY_LOG, rr.TextLog(
            f"trajectory {self.trajectory}: {verdict} in {result.steps} steps (ground truth "
            f"{result.ground_truth_length}), ended at {result.visited[-1]}",
            level=rr.TextLogLevel.INFO if result.success else rr.TextLogLevel.WARN))

    def log_episode_step(self, episode: str, index: int, action: Action | None, cell: Cell) -> None:
        """A recorded episode's frame ``index``: the action that led to it and the puck's cell."""
        what = "start" if action is None else parse_move(action).value
        self.stream.log(DECISION, rr.TextLog(f"{episode} frame {index}: {what}, puck at {cell}"),
                        rr.AnyValues(action=what, step_in_trajectory=index, cell_after=[cell.x, cell.y]))

    def close(self) -> None:
        if self._driver is not None:
            self._driver.attach_recorder(None)
            self._driver = None
        self.recording.close()

    def __enter__(self) -> LoopRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
