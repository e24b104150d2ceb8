"""Robots as Ray actors: a fleet member (:class:`lfp_baxter.lfp.runtime.fleet_members.FleetMember`) whose driver
lives in an actor on whichever node of the Ray cluster it is placed on.

:class:`RobotActor` is the actor: it opens the driver with the application's opener, shipped to
it (``open_driver(spec, calibration)``, a module-level function: pickled by reference), keeps
it connected, builds the policy of each evaluation there (the recipe, a
:class:`lfp_baxter.lfp.policy.checkpoint_policy.CheckpointPolicy`, is shipped; the checkpoints are read from the
node's own disk) and runs one start at a time. :class:`RayRobot` is its stand-in in the
evaluating process, so :class:`lfp_baxter.lfp.runtime.fleet.Fleet` dispatches starts to actors exactly as to child
processes: one queue, a start at a time to whichever robot is free, results in the order of the
starts, and a robot that faults, or whose actor dies (its node lost), leaves the fleet with its
start handed back to the others. The actors are made with ``max_restarts=0``: a lost actor is a
lost robot, as a child process that dies is (the fleet's semantics, not Ray's retries, decide
where the start runs next).

Placement (:class:`Placement`): a robot needs ``resource`` (a custom resource its workstation was
started with, ``ray start --resources='{"baxter-a": 1}'``) or, with none, runs on any node; each
actor asks for ``threads`` CPUs, the torch threads it runs on.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from lfp_baxter.lfp.runtime.fleet_members import (DriverOpener, DriverRobot, FleetError, FleetMember,
                                                  PolicyFactory, RobotLost, remote_reply, reply_payload)

__all__ = ["Placement", "RayRobot", "RobotActor", "make_ray_robots"]

# Passed on to the actors' processes (a Ray node's workers get the environment of its `ray start`).
_FORWARDED_ENV = ("MUJOCO_GL",)


@dataclass(frozen=True)
class Placement:
    """One robot of a Ray fleet: its name, driver spec and the custom resource it needs (None: any node)."""

    name: str
    spec: str
    resource: str | None = None
    name_results: bool = True  # False: a sim pool's results name no robot, as one sim's do


class RobotActor:
    """The actor's class (made remote by :func:`make_ray_robots`). Every method answers
    ``(kind, payload)``: ``done``, ``lost`` (the robot faulted) or ``error`` (a bug, with its traceback)."""

    def __init__(self, placement: Placement, open_driver: DriverOpener, calibration_dir: Path | None, threads: int,
                 env: dict) -> None:
        for key, value in env.items():  # before the driver is opened: MUJOCO_GL is read when MuJoCo renders first
            os.environ.setdefault(key, value)
        torch.set_num_threads(threads)
        self.placement = placement
        self.robot = DriverRobot(placement.name, open_driver(placement.spec, calibration_dir))

    def connect(self):
        import ray  # Ray is optional (the 'ray' extra): this module is importable without it

        def where() -> str:
            self.robot.connect()
            return ray.get_runtime_context().get_node_id()

        return remote_reply(where)

    def begin(self, make_policy: PolicyFactory, task):
        return remote_reply(self.robot.begin, make_policy, task)

    def run(self, start, max_steps: int):
        def one():
            result = self.robot.run(start, max_steps)
            return result if self.placement.name_results else replace(result, robot=None)

        return remote_reply(one)

    def close(self) -> None:
        self.robot.close()


class RayRobot(FleetMember):
    """A :class:`RobotActor` seen as a fleet member; ``node_id``: the Ray node it runs on (after connect)."""

    def __init__(self, placement: Placement, actor) -> None:
        self.name, self.placement, self.actor = placement.name, placement, actor
        self.node_id: str | None = None

    def _ask(self, method: str, *arguments):
        import ray  # optional, as above
        from ray.exceptions import RayActorError, RayTaskError

        try:
            kind, payload = ray.get(getattr(self.actor, method).remote(*arguments))
        except RayActorError as error:  # the actor died: its process, or its node, is gone
            raise RobotLost(f"its Ray actor died ({type(error).__name__}: {_first_line(error)})") from None
        except RayTaskError as error:
            raise FleetError(f"robot {self.name}: {error}") from None
        return reply_payload(self.name, kind, payload)

    def connect(self) -> None:
        self.node_id = self._ask("connect")

    def begin(self, make_policy: PolicyFactory, task) -> None:
        self._ask("begin", make_policy, task)

    def run(self, start, max_steps: int):
        return self._ask("run", start, max_steps)

    def close(self) -> None:
        import ray  # optional, as above
        from ray.exceptions import RayError

        try:  # a close waits for the start under way; then the actor goes (a robot's bridge stops its arm)
            ray.get(self.actor.close.remote(), timeout=10)
        except RayError:
            pass  # gone already, or still busy
        ray.kill(self.actor, no_restart=True)


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else "no message"


def make_ray_robots(placements: list[Placement], open_driver: DriverOpener, calibration_dir: Path | None,
                    threads: int) -> list[RayRobot]:
    """An actor per placement (not yet connected), on the connected Ray cluster: ``threads``
    CPUs each, the placement's custom resource where it names one, spread over the nodes; each
    opens its driver with ``open_driver``."""
    import ray  # optional, as above

    if len({p.name for p in placements}) != len(placements):
        raise ValueError(f"robot names must be unique: {[p.name for p in placements]}")
    resources = ray.cluster_resources()
    for placement in placements:
        if placement.resource is not None and resources.get(placement.resource, 0) < 1:
            raise ValueError(f"robot {placement.name}: no node of the Ray cluster has the resource "
                             f"{placement.resource!r}; start its workstation with "
                             f"ray start --address HEAD:PORT --resources='{{\"{placement.resource}\": 1}}'")
    env = {key: os.environ[key] for key in _FORWARDED_ENV if key in os.environ}
    remote = ray.remote(RobotActor)
    robots = []
    for placement in placements:
        options = dict(num_cpus=threads, max_restarts=0, max_task_retries=0, max_concurrency=1,
                       scheduling_strategy="SPREAD")
        if placement.resource is not None:
            options["resources"] = {placement.resource: 1}
        actor = remote.options(**options).remote(placement, open_driver, calibration_dir, threads, env)
        robots.append(RayRobot(placement, actor))
    return robots
