"""One fault landed mid-carry on a running evaluation, and ended.

How a fault is timed to land while the arm carries the puck:

* a topic drop on the ROS chain: the stand-in times it itself (``in_carry:0.3 drop_for:TOPIC:S``,
  0.3 s of robot time into the first carry after the evaluation starts): exact;
* anything else on the ROS chain: the stand-in says ``baxter-sim: carry started``; the fault
  lands ``CARRY_DELAY_S`` of wall time after that line (a carry at real time takes ~1 s);
* on the sim chain (no stand-in): the bridge's log says ``executing pick_place`` as a grid action
  begins; the fault lands ``SIM_CARRY_DELAY_S`` later, when the sim's pick-and-place carries.

``Landed.in_carry`` says whether it did: no ``carry ended`` (ROS) or no end of that pick-and-place
(sim) came between the carry's start and the fault.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from bench.faults.chain import CARRY_STARTED, Chain
from bench.faults.logged_process import LoggedProcess
from bench.faults.scenarios import Fault

__all__ = ["CARRY_DELAY_S", "Landed", "land"]

CARRY_DELAY_S = 0.3
SIM_CARRY_DELAY_S = 0.8  # into a pick-and-place of ~1.9 s at real time: the puck in the gripper
_CARRY_ENDED = "baxter-sim: carry ended"
_SIM_ACTION = "executing pick_place"


@dataclass(frozen=True)
class Landed:
    started: float  # wall time the fault began
    ended: float  # wall time it ended (the topic restored, the process up again, the link restored)
    in_carry: bool | None  # None: no carry came to land in (the fault landed anyway, at the timeout)

    def to_dict(self) -> dict:
        return asdict(self)


def land(fault: Fault, chain: Chain, client: LoggedProcess, armed_at: float, timeout_s: float = 60.0) -> Landed:
    """Land ``fault`` in the first carry since ``armed_at`` (wall time) and end it; ``client``: the
    evaluation (``lfp evaluate``), started again with the same arguments after ``kill client``."""
    if fault.kind == "drop":
        return _drop(fault, chain, armed_at, timeout_s)
    carry_log, marker, delay = ((chain.stand_in, CARRY_STARTED, CARRY_DELAY_S) if chain.name == "ros"
                                else (chain.bridge, _SIM_ACTION, SIM_CARRY_DELAY_S * (chain.realtime_factor > 0)))
    carry = carry_log.wait_for(marker, armed_at, timeout_s)
    if carry is not None:
        time.sleep(max(0.0, carry + delay - time.time()))
    started = time.time()
    if fault.kind == "cut":
        chain.proxy.cut()
        time.sleep(fault.seconds)
        chain.proxy.restore()
    else:
        process = client if fault.target == "client" else chain.processes[fault.target]
        if fault.kind == "pause":
            process.pause()
            time.sleep(fault.seconds)
            process.resume()
        else:
            process.kill()
            time.sleep(fault.seconds)
            if fault.target == "client":
                # The arm held the puck where the client left it (the bridge's watchdog stopped it):
                # whoever starts the evaluation again puts the puck back, as on a real robot.
                chain.reset_scene()
                process.start()
            else:
                chain.start_role(fault.target)
    ended = time.time()
    return Landed(started, ended, None if carry is None else _in_carry(chain, carry, started))


def _drop(fault: Fault, chain: Chain, armed_at: float, timeout_s: float) -> Landed:
    chain.stand_in.tell(f"in_carry:{CARRY_DELAY_S:g} drop_for:{fault.target}:{fault.seconds:g}")
    started = chain.stand_in.wait_for(f"in carry: drop_for:{fault.target}", armed_at, timeout_s)
    in_carry = started is not None
    if not in_carry:  # no carry came: drop it now, so that the run still meets the fault
        chain.stand_in.tell(f"drop_for:{fault.target}:{fault.seconds:g}")
        started = time.time()
    time.sleep(max(0.0, started + fault.seconds - time.time()))
    return Landed(started, started + fault.seconds, True if in_carry else None)


def _in_carry(chain: Chain, carry: float, fault_at: float) -> bool:
    if chain.name == "ros":
        lines = chain.stand_in.lines_since(carry)
        return not any(_CARRY_ENDED in line for when, line in lines if when <= fault_at)
    lines = chain.bridge.lines_since(carry)
    return not any(line.rstrip().endswith(("succeeded", "failed", "stopped", "aborted")) and "pick_place" in line
                   for when, line in lines if when <= fault_at)
