"""The LfP policy built from ``lfp train``'s checkpoints, seen through a robot's own camera and
mapped into the light of the room the models learnt in."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lfp_baxter.core.grid import ACTIONS
from lfp_baxter.lfp.policy.action_selection import Policy
from lfp_baxter.lfp.tasks.catalogue import Task

__all__ = ["CheckpointPolicy", "room_normaliser"]


@dataclass(frozen=True)
class CheckpointPolicy:
    """The LfP policy from ``lfp train``'s checkpoints in ``models``, seen through the robot's own
    camera. Picklable, so a :class:`lfp_baxter.lfp.runtime.fleet_members.ProcessRobot` builds it in its own process."""

    models: Path
    mode: str
    metric: str
    device: str = "cpu"
    action_predictor: str = "four"  # or "conditional": one action-conditional network (lfp_baxter.lfp.experimental.action_conditional)
    horizon: int = 1  # 2: a two-action look-ahead (LfPPolicy)
    recovery: str | None = None  # lfp_baxter.lfp.policy.loop_breaking.RECOVERIES; None: Algorithm 1 as the paper has it
    # lfp_baxter.lfp.observation.room_light.NORMALISATIONS; None: as the models' room.npz says (none where they have none)
    normalise: str | None = None

    def load(self, task: str):
        """The task's expert and the action predictors; a missing or bad checkpoint fails here."""
        from lfp_baxter.lfp.experimental.action_conditional import ACTION_PREDICTOR_KINDS, load_conditional
        from lfp_baxter.lfp.policy.action_selection import ActionPredictors
        from lfp_baxter.lfp.prednet import load_checkpoint

        if self.action_predictor not in ACTION_PREDICTOR_KINDS:
            raise ValueError(f"unknown action predictor {self.action_predictor!r}; expected one of "
                             f"{', '.join(ACTION_PREDICTOR_KINDS)}")
        if self.action_predictor == "conditional":
            actions = load_conditional(Path(self.models), self.device)
        else:
            actions = ActionPredictors([load_checkpoint(Path(self.models) / f"{a.value}.safetensors",
                                                        map_location=self.device)[0] for a in ACTIONS])
        expert = load_checkpoint(Path(self.models) / f"{task}.safetensors", map_location=self.device)[0]
        return expert, actions

    def __call__(self, driver, task: Task) -> Policy:
        from lfp_baxter.lfp.policy.action_selection import LfPPolicy
        from lfp_baxter.lfp.observation.grid_view import GridView

        expert, actions = self.load(task.name)
        view = GridView.from_camera(driver.describe()["camera"], actions.config.height, actions.config.width)
        return LfPPolicy(expert, actions, view, mode=self.mode, metric=self.metric, horizon=self.horizon,
                         recovery=self.recovery, room=room_normaliser(Path(self.models), driver, view, self.normalise))


def room_normaliser(models: Path, driver, view, method: str | None = None):
    """The map of ``driver``'s views into the light of the room the models learnt in
    (:mod:`lfp_baxter.lfp.observation.room_light`), from the models' ``room.npz`` and the background the robot measured of its
    own room; None where nothing is to be done (``method`` "none", or None with models that have
    no room reference)."""
    from lfp_baxter.lfp.observation.room_light import RoomError, RoomReference, check_normalisation

    reference = RoomReference.load(models)
    method = check_normalisation(method) if method is not None else (reference.method if reference else "none")
    if method == "none":
        return None
    if reference is None:
        raise RoomError(f"{models} has no room.npz (the training room's background): train the models "
                        f"again with lfp train, or evaluate with --normalise none")
    if (reference.background.shape[1], reference.background.shape[2]) != (view.height, view.width):
        raise RoomError(f"{models}/room.npz is for {reference.background.shape[1]}x{reference.background.shape[2]} "
                        f"views, the models take {view.height}x{view.width}")
    return reference.normaliser(view(driver.background()), method)
