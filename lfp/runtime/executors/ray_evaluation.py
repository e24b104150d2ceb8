"""``--executor ray`` for an evaluation: the starts as tasks on actors of a Ray cluster.

Two shapes, both a :class:`lfp_baxter.lfp.runtime.fleet.Fleet` of :class:`lfp_baxter.lfp.runtime.executors.ray_fleet.RayRobot`:

* **a sim pool** (one ``--driver``, a simulation): ``actors`` copies of the sim, each an actor
  with its driver connected, its calibration and the evaluation's policy built once; the starts
  go to whichever actor is free; the results name no robot, so the log is the local executor's:
  the same trajectories start for start (with one actor, or without arm motion, byte for byte;
  several sims with arm motion differ in the scores' last digits: docs/cluster.md). Default size: the cluster's CPUs // ``threads`` (each actor asks
  for ``threads`` CPUs and runs its networks on as many torch threads), at most one per start.
* **a fleet of robots** (``--driver`` given several times): one actor per robot, each pinned to
  the node that has its custom resource (``resources[i]``, or for ``zenoh://HOST:PORT/ROBOT_ID``
  the robot id; a sim needs none and runs anywhere). A robot that faults leaves the fleet, its
  starts go to the others (:mod:`lfp_baxter.lfp.runtime.fleet`'s semantics and report).

An actor whose node is lost hands its start back to the fleet's queue, to run from scratch on
another; the fleet ends in a :class:`lfp_baxter.lfp.runtime.fleet.FleetError` only when no actor is left.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from lfp_baxter.core.driver_spec import SimSpec, ZenohSpec, parse_driver_spec
from lfp_baxter.lfp.runtime.executors.ray_cluster import cluster_cpus, connect
from lfp_baxter.lfp.runtime.executors.ray_fleet import Placement, make_ray_robots
from lfp_baxter.lfp.runtime.fleet import Fleet, robot_names
from lfp_baxter.lfp.runtime.fleet_members import DriverOpener

__all__ = ["ScenePools", "open_ray_fleet", "placements_for", "pool_size", "robot_resource"]


def robot_resource(spec: str) -> str | None:
    """The custom resource a robot's actor needs by default: a Zenoh robot's id; a sim: none."""
    parsed = parse_driver_spec(spec)
    return parsed.robot_id if isinstance(parsed, ZenohSpec) else None


def pool_size(actors: int | None, threads: int, largest: int) -> int:
    """How many sim actors: ``actors`` if given, else the cluster's CPUs // ``threads``; at most
    ``largest`` (the most starts any evaluation has), at least 1."""
    if actors is not None and actors < 1:
        raise ValueError(f"--actors must be at least 1, got {actors}")
    wanted = actors if actors is not None else max(1, cluster_cpus() // max(1, threads))
    return max(1, min(wanted, largest))


def placements_for(specs: Sequence[str], resources: Sequence[str] | None, actors: int) -> list[Placement]:
    """The actors for ``specs``: one spec that is a sim: a pool of ``actors``; else one per spec,
    with ``resources`` (one per spec, in order; default :func:`robot_resource`)."""
    if resources and len(resources) != len(specs):
        raise ValueError(f"--robot-resource is given {len(resources)} times for {len(specs)} --driver; "
                         "give one per --driver, in the same order (or none: a Zenoh robot's id)")
    if len(specs) == 1 and not resources and isinstance(parse_driver_spec(specs[0]), SimSpec):
        return [Placement(f"sim-actor-{i + 1}", specs[0], None, name_results=False) for i in range(actors)]
    names = robot_names(list(specs))
    chosen = list(resources) if resources else [robot_resource(spec) for spec in specs]
    return [Placement(name, spec, resource or None) for name, spec, resource in zip(names, specs, chosen)]


def open_ray_fleet(specs: Sequence[str], calibration_dir: Path | None = None, threads: int = 1,
                   actors: int | None = None, resources: Sequence[str] | None = None, largest: int = 1,
                   address: str | None = None, progress: bool = True, *, open_driver: DriverOpener) -> Fleet:
    """A :class:`lfp_baxter.lfp.runtime.fleet.Fleet` of Ray actors for ``specs`` (the module docstring), connected;
    each actor opens its driver with ``open_driver``."""
    for spec in specs:  # a bad spec fails now, before Ray starts
        open_driver(spec, calibration_dir)
    # A Ray instance started here has every robot's resource: this machine reaches them all.
    needed = {p.resource: 1 for p in placements_for(specs, resources, 1) if p.resource is not None}
    connect(address, progress=progress, resources=needed)
    size = pool_size(actors, threads, largest) if len(specs) == 1 else len(specs)
    placements = placements_for(specs, resources, size)
    robots = make_ray_robots(placements, open_driver, calibration_dir, threads)
    if progress:
        print(f"ray: {len(robots)} actors: " + ", ".join(
            p.name + (f" (on {p.resource})" if p.resource else "") for p in placements), file=sys.stderr, flush=True)
    return Fleet.connected(robots, progress)


class ScenePools:
    """``lfp robustness --executor ray``: each scene's groups on a pool of sim actors of that
    scene's driver spec (the perturbation is in the spec); a new scene closes the last one's pool
    first, so the cluster's CPUs go to one scene at a time. Use as a context manager."""

    def __init__(self, threads: int = 1, actors: int | None = None, progress: bool = True, *,
                 open_driver: DriverOpener) -> None:
        self.threads, self.actors, self.progress, self.open_driver = threads, actors, progress, open_driver
        self.key, self.fleet = None, None

    def __call__(self, spec: str, calibration_dir: Path | None, make_policy, task, starts, max_steps: int, log: Path):
        if self.key != (spec, calibration_dir):
            self.close()
            self.fleet = open_ray_fleet([spec], calibration_dir, self.threads, self.actors, largest=len(starts),
                                        progress=self.progress, open_driver=self.open_driver)
            self.key = (spec, calibration_dir)
        return self.fleet.evaluate(make_policy, task, starts, max_steps, log, progress=self.progress)

    def close(self) -> None:
        if self.fleet is not None:
            self.fleet.close()
        self.key, self.fleet = None, None

    def __enter__(self) -> ScenePools:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
