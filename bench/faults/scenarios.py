"""The faults the suite injects, and its two settings: ``full`` (the command) and ``short`` (the tests).

A fault is one of:

* ``drop`` — a topic the Baxter bridge reads goes silent for ``seconds`` (the stand-in's
  ``drop_for``; ``trajectory_action``: the action server stalls, no status nor result);
* ``kill`` — a process killed (SIGKILL) and started again ``seconds`` later;
* ``pause`` — a process stopped (SIGSTOP) for ``seconds``, then continued (SIGCONT);
* ``cut`` — the Zenoh link between the client and the bridge cut for ``seconds`` (``LinkProxy``).

Every one lands mid-carry (see ``inject``) and is transient: none needs the
operator, so each must end in a run that went on by itself.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from lfp_baxter.drivers.baxter_ros.stand_in.robot_state import DROPPABLE_TOPICS

__all__ = ["DROP_SECONDS", "FAULT_KINDS", "Fault", "Settings", "full_settings", "short_settings", "scenarios"]

FAULT_KINDS = ("drop", "kill", "pause", "cut")
#: What each chain's processes are (the client: ``lfp evaluate``, on both).
ROLES = {"ros": ("rosmaster", "stand_in", "bridge", "client"), "sim": ("bridge", "client")}
DROP_SECONDS = (0.5, 3.0, 30.0)
PAUSE_SECONDS = 2.0
DOWN_SECONDS = 1.0  # how long a killed process stays down


@dataclass(frozen=True)
class Fault:
    chain: str  # "ros" | "sim"
    kind: str  # one of FAULT_KINDS
    target: str  # a topic (drop), a role (kill, pause), "link" (cut)
    seconds: float

    def __post_init__(self) -> None:
        if self.chain not in ROLES:
            raise ValueError(f"unknown chain {self.chain!r} (one of {', '.join(ROLES)})")
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r} (one of {', '.join(FAULT_KINDS)})")
        valid = {"drop": DROPPABLE_TOPICS if self.chain == "ros" else (), "kill": ROLES[self.chain],
                 "pause": ROLES[self.chain], "cut": ("link",)}[self.kind]
        if self.target not in valid:
            raise ValueError(f"a {self.kind} on the {self.chain} chain targets one of {', '.join(valid) or 'nothing'}, "
                             f"not {self.target!r}")
        if not self.seconds >= 0:
            raise ValueError(f"seconds must be >= 0, got {self.seconds!r}")

    @property
    def name(self) -> str:
        what = {"drop": f"drop {self.target}", "kill": f"kill {self.target}", "pause": f"SIGSTOP {self.target}",
                "cut": "cut the Zenoh link"}[self.kind]
        if self.kind != "kill":
            return f"{what} {self.seconds:g} s"
        return f"{what}, restart after {self.seconds:g} s" + (" (the puck put back)" if self.target == "client" else "")

    def to_dict(self) -> dict:
        return {**asdict(self), "name": self.name}


@dataclass(frozen=True)
class Settings:
    """``sample``: the evaluation's ``--sample`` (its starts); ``realtime_factor``: the simulation's
    pace (1: a real robot's, so that a fault timed from outside lands while the arm carries)."""

    faults: tuple[Fault, ...]
    task: str = "pushpull"
    mode: str = "single"
    sample: int = 3
    realtime_factor: float = 1.0
    client_timeout_s: float = 300.0  # an evaluation still running after this hung


def scenarios(chain: str) -> list[Fault]:
    """Every fault of the full suite on ``chain``."""
    faults = [Fault(chain, "drop", topic, s) for topic in (DROPPABLE_TOPICS if chain == "ros" else ())
              for s in DROP_SECONDS]
    faults += [Fault(chain, "kill", role, DOWN_SECONDS) for role in ROLES[chain]]
    faults += [Fault(chain, "pause", role, PAUSE_SECONDS) for role in ROLES[chain]]
    faults += [Fault(chain, "cut", "link", s) for s in DROP_SECONDS]
    return faults


def full_settings() -> Settings:
    """Every fault, at a robot's pace, on 2 starts (the fault in the first; 14 steps after it)."""
    return Settings(tuple(scenarios("ros") + scenarios("sim")), sample=2)


def short_settings() -> Settings:
    """A few faults of each kind, short drops, 4 starts each (the fault in the first: 3 after it),
    the simulation as fast as it goes."""
    faults = (Fault("ros", "drop", "joint_states", 0.5), Fault("ros", "drop", "camera", 0.5),
              Fault("ros", "kill", "stand_in", DOWN_SECONDS), Fault("ros", "kill", "rosmaster", DOWN_SECONDS),
              Fault("ros", "kill", "bridge", DOWN_SECONDS), Fault("ros", "pause", "bridge", PAUSE_SECONDS),
              Fault("ros", "cut", "link", 0.5),
              Fault("sim", "pause", "bridge", PAUSE_SECONDS), Fault("sim", "cut", "link", 0.5))
    return Settings(faults, sample=3, realtime_factor=0.0, client_timeout_s=150.0)
