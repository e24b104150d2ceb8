"""Joining a Ray cluster, or starting a one-node one: what every ``--executor ray`` starts from.

:func:`connect` joins the cluster ``RAY_ADDRESS`` names (or ``address``), else starts a Ray
instance on this machine with as many CPUs as it has, bound to loopback (:data:`LOOPBACK`) and
reached there. The dashboard is off and Ray's own logging is quiet; no ``runtime_env`` is
shipped: every node runs the same checkout in the same virtual environment (docs/cluster.md), so
the workers import ``lfp`` as this process does.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["LOOPBACK", "RayUnavailableError", "connect", "cluster_cpus", "keep_to_loopback", "require_ray"]

#: Where every Ray node this project starts itself binds and is reached: the one-node instance of
#: :func:`connect`, the clusters of the tests and benchmarks (``node_ip_address=LOOPBACK``). A
#: cluster of the user's (``RAY_ADDRESS``) is joined where it is.
LOOPBACK = "127.0.0.1"

# On Linux Ray swaps a loopback address it is handed (a node's own, or the cluster's to join) for
# the machine's network address, unless this is "0" when ray is first imported (it then takes
# loopback as given: what it does on macOS and Windows, whence the name).
_LOOPBACK_AS_GIVEN = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


class RayUnavailableError(ValueError):  # a ValueError: the CLI ends with its one-line message, exit code 2
    """Ray is not installed (``pip install 'lfp-baxter[ray]'``), or its cluster cannot be reached."""


def require_ray():
    """The ``ray`` module, or a :class:`RayUnavailableError` saying how to install it."""
    try:
        import ray
    except ImportError as error:
        raise RayUnavailableError("--executor ray needs Ray: pip install 'ray>=2.61,<3' "
                                  f"(the project's 'ray' extra); {error}") from None
    return ray


def keep_to_loopback() -> None:
    """Have Ray, in this process and the processes it starts, take :data:`LOOPBACK` as given (a
    node's address, a cluster's to join) instead of the machine's network address. It takes
    effect only before ``ray`` is first imported; a process that joins a user's multi-node
    cluster must not call it (its nodes are reached on the network)."""
    name, value = _LOOPBACK_AS_GIVEN
    os.environ[name] = value


def connect(address: str | None = None, progress: bool = True, resources: dict[str, float] | None = None):
    """The ``ray`` module, initialised: connected to ``address`` (default ``RAY_ADDRESS``; none:
    a Ray instance started here on :data:`LOOPBACK`, one node, all its CPUs, and the custom
    ``resources`` given: this machine is then the workstation of every robot). Calling it again
    while connected is a no-op. A cluster that cannot be reached is a :class:`RayUnavailableError`."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address is None and "ray" not in sys.modules:
        keep_to_loopback()  # where ray was imported before, Ray picks the instance's address itself
    ray = require_ray()
    if ray.is_initialized():
        return ray
    started = time.perf_counter()
    options = dict(include_dashboard=False, logging_level="ERROR")
    try:
        # "local": a new instance, never one that a `ray start` on this machine left running
        if address is None:
            ray.init(address="local", _node_ip_address=LOOPBACK, resources=resources or None, **options)
        else:
            ray.init(address=address, **options)
    except (ConnectionError, RuntimeError, ValueError) as error:
        raise RayUnavailableError(f"could not join the Ray cluster at {address}: {error}") from None
    if progress:
        where = f"joined the Ray cluster at {address}" if address else "started a one-node Ray instance"
        resources = ray.cluster_resources()
        print(f"ray: {where} in {time.perf_counter() - started:.1f} s "
              f"({len(ray.nodes())} nodes, {resources.get('CPU', 0):g} CPUs)", file=sys.stderr, flush=True)
    return ray


def cluster_cpus() -> int:
    """The CPUs the connected cluster has in all (at least 1)."""
    import ray  # optional (the 'ray' extra): this module is importable without it

    return max(1, int(ray.cluster_resources().get("CPU", 1)))
