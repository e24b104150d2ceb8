"""The LfP policy built from ``lfp train``'s checkpoints, seen through a robot's own camera and
mapped into the light of the room the models learnt in."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from lfp_baxter.core.grid import ACTIONS
from lfp_baxter.lfp.policy.action_selection import Policy
from lfp_baxter.lfp.policy.config import PolicyConfig
from lfp_baxter.lfp.tasks.catalogue import Task

__all__ = ["ActionNetworks", "CheckpointPolicy", "FourActionNetworks", "room_normaliser"]


class ActionNetworks(Protocol):
    """Which checkpoints of a models folder give the action predictors, and how they are read
    (picklable: a :class:`CheckpointPolicy` travels to other processes)."""

    def files(self) -> tuple[str, ...]: ...

    def load(self, models: Path, device: str): ...  # an ActionPredictor (lfp_baxter.lfp.policy.action_selection)


@dataclass(frozen=True)
class FourActionNetworks:
    """The paper's: one PredNet per action, ``up``, ``down``, ``left``, ``right.safetensors``."""

    def files(self) -> tuple[str, ...]:
        return tuple(f"{a.value}.safetensors" for a in ACTIONS)

    def load(self, models: Path, device: str):
        from lfp_baxter.lfp.policy.action_selection import ActionPredictors
        from lfp_baxter.lfp.prednet import load_checkpoint

        return ActionPredictors([load_checkpoint(Path(models) / name, map_location=device)[0] for name in self.files()])


@dataclass(frozen=True)
class CheckpointPolicy:
    """The LfP policy from ``lfp train``'s checkpoints in ``models``, seen through the robot's own
    camera, deciding as ``config`` says. Picklable, so a
    :class:`lfp_baxter.lfp.runtime.fleet_members.ProcessRobot` builds it in its own process."""

    models: Path
    mode: str
    config: PolicyConfig = PolicyConfig()
    device: str = "cpu"
    action_networks: ActionNetworks = FourActionNetworks()

    @property
    def metric(self) -> str:
        return self.config.metric

    def files(self, task: str) -> tuple[str, ...]:
        """The files of ``models`` this policy reads for ``task`` (room.npz where there is one)."""
        room = ("room.npz",) if (Path(self.models) / "room.npz").is_file() else ()
        return (f"{task}.safetensors", *self.action_networks.files(), *room)

    def load(self, task: str):
        """The task's expert and the action predictors; a missing or bad checkpoint fails here."""
        from lfp_baxter.lfp.prednet import load_checkpoint

        actions = self.action_networks.load(Path(self.models), self.device)
        expert = load_checkpoint(Path(self.models) / f"{task}.safetensors", map_location=self.device)[0]
        return expert, actions

    def __call__(self, driver, task: Task) -> Policy:
        from lfp_baxter.lfp.observation.grid_view import GridView
        from lfp_baxter.lfp.policy.action_selection import LfPPolicy

        expert, actions = self.load(task.name)
        view = GridView.from_camera(driver.describe()["camera"], actions.config.height, actions.config.width)
        c = self.config
        return LfPPolicy(expert, actions, view, mode=self.mode, metric=c.metric, horizon=c.horizon,
                         recovery=c.recovery_strategy,
                         room=room_normaliser(Path(self.models), driver, view, c.normalise))


def room_normaliser(models: Path, driver, view, method: str | None = None):
    """The map of ``driver``'s views into the light of the room the models learnt in
    (:mod:`lfp_baxter.lfp.observation.room_light`), from the models' ``room.npz`` and the background the robot measured of its
    own room; None where nothing is to be done (``method`` "none", or None with models that have
    no room reference)."""
    from lfp_baxter.lfp.observation.room_light import FollowedRoom, RoomError, RoomReference, check_normalisation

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
    # The robot's background is its room as it is now: the map follows it view by view.
    return FollowedRoom(reference, driver.background, view, method)
