"""The robustness suite's picture of a scene (``OUT/pictures/NAME.png``): what the camera sees
under a perturbation, what the networks see, and the policy's first decision there."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lfp_baxter.core.atomic_files import atomic_path
from lfp_baxter.core.grid import Cell
from lfp_baxter.lfp.observation.grid_view import GridView

__all__ = ["write_picture"]


def _titled(image: np.ndarray, title: str, font: float = 0.55) -> np.ndarray:
    image = np.ascontiguousarray(image)
    band = np.full((28, image.shape[1], 3), 255, np.uint8)
    cv2.putText(band, title, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), 1, cv2.LINE_AA)
    return np.pad(np.vstack([band, image]), ((0, 0), (0, 6), (0, 0)), constant_values=255)


def _view_image(view: np.ndarray, scale: int) -> np.ndarray:
    """A network-resolution (3, h, w) array in [0, 1] as an RGB image, ``scale`` x larger."""
    image = (np.clip(np.transpose(view, (1, 2, 0)), 0, 1) * 255).round().astype(np.uint8)
    return cv2.resize(image, (image.shape[1] * scale, image.shape[0] * scale), interpolation=cv2.INTER_NEAREST)


def write_picture(driver, demonstrations: bool, path: Path, cell: Cell, policy=None, task_name: str = "") -> None:
    """The camera frame under the perturbation ``driver`` acts in, the robot's image made from it,
    and what the networks see, side by side (with ``demonstrations``, a perturbation only the
    human's demonstrations show: a demonstration frame); with ``policy``, a second row: its first
    decision from ``cell`` (the expert's P and every Q(a), each with its score and mean
    brightness), to show which prediction goes wrong."""
    view = GridView.from_camera(driver.describe()["camera"], 36, 60)
    if demonstrations:
        human = driver.human_demonstrator()
        human.start(cell)
        frame = human.observe().image
        human.finish()
        top = [(frame, "human demonstration (camera frame)"),
               (_view_image(view(frame), 8), "what the expert trains on (60 x 36)")]
    driver.reset_puck(cell)
    observation = driver.observe()
    if not demonstrations:
        raw = observation.raw_image if observation.raw_image is not None else observation.image
        top = [(raw, "camera frame"), (observation.image, "robot image (arm removed)"),
               (_view_image(view(observation.image), 8), "the grid's view (60 x 36), before the room's light is mapped")]
    height = max(image.shape[0] for image, _ in top)
    rows = [[_titled(np.pad(image, ((0, height - image.shape[0]), (0, 0), (0, 0)), constant_values=255), title)
             for image, title in top]]
    if policy is not None:
        policy.reset()
        decision = policy.decide(observation.image, cell)
        scores = decision.scores
        # s_t is what the networks see: the view in the training room's light (lfp/observation/room_light.py)
        panels = [(decision.state_view, f"s_t at {cell.as_list()}, mean {decision.state_view.mean():.3f}"),
                  (decision.expert_prediction, f"P {task_name}, mean {decision.expert_prediction.mean():.3f}")]
        for action, q in zip(("up", "down", "left", "right"), decision.action_predictions):
            mark = " (chosen)" if action == decision.action.value else ""
            panels.append((q, f"Q({action}) {scores[action]:+.4f}, mean {q.mean():.3f}{mark}"))
        rows.append([_titled(_view_image(v, 5), t, font=0.42) for v, t in panels])
    width = max(sum(panel.shape[1] for panel in row) for row in rows)
    lines = []
    for row in rows:
        line = np.hstack(row)
        lines.append(np.pad(line, ((0, 0), (0, width - line.shape[1]), (0, 0)), constant_values=255))
    picture = np.vstack(lines)
    picture = cv2.resize(picture, (picture.shape[1] * 2 // 3, picture.shape[0] * 2 // 3), interpolation=cv2.INTER_AREA)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        png = tmp.with_name(tmp.name + ".png")
        if not cv2.imwrite(str(png), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {path}")
        png.replace(tmp)
