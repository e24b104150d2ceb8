"""A soak: evaluations through the ROS chain for ``--minutes``, with faults drawn at random
(seeded) from the fault suite's list, while every process's threads, open files, children and
memory are sampled.

    MUJOCO_GL=egl python bench/soak.py [--minutes 30] [--seed 0] [--every-s 45]

The chain (``bench/faults/chain.py``: rosmaster, the stand-in, the Baxter bridge) runs
``lfp evaluate`` over every start of pushpull, then movetopos (single-image mode, then sequence),
one evaluation after the other until the time is up; a fault lands in a carry about every
``--every-s`` seconds (``bench/faults/inject.py``; what a fault leaves down is started again
before the next). Judged: every start scored exactly once (an evaluation stopped at the end
counts the starts it reached); nothing leaked (``bench/faults/resources.py``: threads, open
files and children flat; RSS slope and spread); no process of the chain left behind. Writes its
JSON (atomically) and the "Soak through the ROS chain" section of docs/hardware.md.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.faults.chain import RosChain, lfp_command  # noqa: E402
from bench.faults.inject import land  # noqa: E402
from bench.faults.judge import handed_back, read_evaluation  # noqa: E402
from bench.faults.logged_process import LoggedProcess  # noqa: E402
from bench.faults.process_stats import process_stats  # noqa: E402
from bench.faults.resources import summarise_samples  # noqa: E402
from bench.faults.scenarios import scenarios  # noqa: E402
from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.atomic_files import write_json_atomic  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import ROOT  # noqa: E402

MODELS = ROOT / "docs" / "results" / "models"
HARDWARE_MD = ROOT / "docs" / "hardware.md"
SECTION = "Soak through the ROS chain"
EVALUATIONS = (("pushpull", "single"), ("movetopos", "single"), ("pushpull", "sequence"), ("movetopos", "sequence"))


def say(text: str) -> None:
    print(f"soak: {text}", file=sys.stderr, flush=True)


def _client(chain: RosChain, task: str, mode: str, out: Path, folder: Path) -> LoggedProcess:
    return LoggedProcess("client", lfp_command("evaluate", "--models", str(MODELS), "--out", str(out), "--task", task,
                                               "--mode", mode, "--threads", "1", "--driver", chain.url),
                         folder / f"client-{task}-{mode}.log", env={**os.environ, "PYTHONUNBUFFERED": "1"}, cwd=ROOT)


def _judge_evaluation(out: Path, task: str, mode: str, finished: bool) -> dict:
    """Starts scored once, twice, and lost (a start before the last one scored that never was)."""
    starts, lines = read_evaluation(out, task, mode)
    counts = Counter(tuple(line["start"]) for line in lines)
    reached = max((starts.index(list(s)) for s in counts if list(s) in starts), default=-1)
    expected = starts if finished else starts[:reached + 1]
    return {"task": task, "mode": mode, "finished": finished, "starts": len(starts), "scored": len(lines),
            "lost": [s for s in expected if counts[tuple(s)] == 0], "twice": [list(s) for s, n in counts.items() if n > 1],
            "failed": sum(1 for line in lines if line.get("error")),
            "handed_back": sum(handed_back(line) for line in lines)}


class Sampler:
    """Every ``period_s``: each role's process stats (the client's too) into ``samples``."""

    def __init__(self, chain: RosChain, client_of, period_s: float) -> None:
        self.chain, self.client_of, self.period_s = chain, client_of, period_s
        self.samples: list[dict] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="soak-sampler", daemon=True)

    def start(self) -> Sampler:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            processes = {**self.chain.processes, "client": self.client_of()}
            for role, process in processes.items():
                stats = process_stats(process.pid) if process is not None and process.alive else None
                if stats is not None:
                    self.samples.append({"t": time.time(), "role": role, "pid": process.pid, **stats.to_dict()})


def soak(minutes: float, seed: int, every_s: float, realtime_factor: float, sample_every_s: float,
         folder: Path) -> dict:
    rng = random.Random(seed)
    faults = scenarios("ros")
    drawn: list[dict] = []
    evaluations: list[dict] = []
    stops: list[dict] = []  # evaluations that stopped and were run again
    state = {"client": None}
    chain = RosChain(folder / "chain", realtime_factor).start()
    sampler = Sampler(chain, lambda: state["client"], sample_every_s).start()
    end = time.monotonic() + minutes * 60
    next_fault = time.monotonic() + rng.uniform(0.5, 1.5) * every_s
    plan = iter(EVALUATIONS * 10)
    current = None
    try:
        while time.monotonic() < end:
            client = state["client"]
            if client is not None and not client.alive and client.proc.returncode != 0:
                # It stopped (a robot that did not recover in time): the operator puts the puck
                # back and runs it again, which resumes what it finished.
                stops.append({"evaluation": f"{current[1]} {current[2]}", "exit": client.proc.returncode,
                              "why": _last_error(client)})
                say(f"  it stopped ({stops[-1]['why'][:200]}): the puck put back, the evaluation run again")
                chain.reset_scene()
                client.start()
            elif client is None or not client.alive:
                if current is not None:  # the last one finished: judged, the next begins
                    evaluations.append(_judge_evaluation(*current, finished=True))
                    say(f"evaluation {current[1]} {current[2]}: {_brief(evaluations[-1])}")
                task, mode = next(plan)
                out = folder / f"evaluation-{len(evaluations):02d}-{task}-{mode}"
                current = (out, task, mode)
                state["client"] = client = _client(chain, task, mode, out, folder)
                client.start()
                say(f"evaluating {task} {mode} ({(end - time.monotonic()) / 60:.1f} min left)")
            if time.monotonic() >= next_fault:
                fault = rng.choice(faults)
                restarted = chain.ensure_up()
                say(f"fault {len(drawn) + 1}: {fault.name}" + (f" (first started again: {restarted})" if restarted else ""))
                landed = land(fault, chain, client, time.time(), timeout_s=60.0)
                drawn.append({"fault": fault.to_dict(), "landed": landed.to_dict()})
                next_fault = time.monotonic() + rng.uniform(0.5, 1.5) * every_s
            time.sleep(0.5)
        client = state["client"]
        if client is not None:
            client.stop()
            evaluations.append(_judge_evaluation(*current, finished=False))
            say(f"evaluation {current[1]} {current[2]}, stopped at the end: {_brief(evaluations[-1])}")
    finally:
        sampler.stop()
        pids = [p.pid for p in [*chain.processes.values(), state["client"]] if p is not None and p.pid is not None]
        chain.close()
    time.sleep(1.0)
    left_behind = [pid for pid in pids if Path(f"/proc/{pid}").exists() and _not_zombie(pid)]
    return {"minutes": minutes, "seed": seed, "every_s": every_s, "realtime_factor": realtime_factor,
            "faults": drawn, "evaluations": evaluations, "stops": stops, "resources": summarise_samples(sampler.samples),
            "left_behind": left_behind, "samples": sampler.samples,
            "scored": sum(e["scored"] for e in evaluations), "lost": sum(len(e["lost"]) for e in evaluations),
            "twice": sum(len(e["twice"]) for e in evaluations)}


def _last_error(client: LoggedProcess) -> str:
    lines = [line.strip() for _, line in client.lines[-20:] if "error" in line]
    return lines[-1] if lines else "no error said"


def _brief(evaluation: dict) -> str:
    return json.dumps({**evaluation, "lost": len(evaluation["lost"]), "twice": len(evaluation["twice"])})


def _not_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def render(result: dict, command: str) -> str:
    rows = ["| process | lives | longest life s | threads warm→last (max) | open fds warm→last (max) | "
            "children warm→last | RSS MB warm→last | RSS slope MB/h | RSS max-min MB |", "|---|---|---|---|---|---|---|---|---|"]
    for role, f in result["resources"].items():
        rows.append(f"| {role} | {f['lives']} | {f['seconds']:.0f} | {f['threads']['warm']}→{f['threads']['last']} "
                    f"({f['threads']['max']}) | {f['open_fds']['warm']}→{f['open_fds']['last']} ({f['open_fds']['max']}) | "
                    f"{f['children']['warm']}→{f['children']['last']} | {f['rss_mb']['warm']}→{f['rss_mb']['last']} | "
                    f"{f['rss_mb']['slope_mb_per_hour']} | {f['rss_mb']['max_minus_min']} |")
    kinds = Counter(d["fault"]["name"] for d in result["faults"])
    failed = sum(e["failed"] for e in result["evaluations"])
    handed = sum(e["handed_back"] for e in result["evaluations"])
    return "\n".join([
        f"Measured with `{command}` on {machine()}: {result['minutes']:g} minutes of `lfp evaluate` through the ROS "
        f"chain at realtime factor {result['realtime_factor']:g}, {len(result['faults'])} faults drawn (seed "
        f"{result['seed']}): " + ", ".join(f"{name} ×{n}" for name, n in sorted(kinds.items())) + ".", "",
        f"Starts scored: {result['scored']} over {len(result['evaluations'])} evaluations; lost {result['lost']}, "
        f"scored twice {result['twice']}; failed {failed}, handed back {handed}; evaluations that stopped (the robot "
        f"did not recover in time) and were run again, resuming: {len(result['stops'])}.", "",
        *[f"* {s['evaluation']}: {s['why'][:300]}" for s in result["stops"]], *([""] if result["stops"] else []),
        f"Processes of the chain left behind after it closed: {len(result['left_behind'])}.", "",
        "Each process's longest life (a killed one starts a new life), from its first sample a minute in:", "", *rows])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every-s", type=float, default=45.0, help="mean seconds between faults (default 45)")
    parser.add_argument("--realtime-factor", type=float, default=1.0, help="the simulation's pace (default 1: a robot's)")
    parser.add_argument("--sample-every-s", type=float, default=5.0, help="seconds between resource samples")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "soak.json")
    parser.add_argument("--keep", type=Path, help="keep the logs and evaluations here (default: removed)")
    parser.add_argument("--no-docs", action="store_true", help="do not write docs/hardware.md")
    args = parser.parse_args(argv)
    for name in ("minutes", "every_s", "sample_every_s"):
        if not getattr(args, name) > 0:
            parser.error(f"--{name.replace('_', '-')} must be > 0")
    folder = Path(args.keep or tempfile.mkdtemp(prefix="soak-"))
    folder.mkdir(parents=True, exist_ok=True)
    say(f"logs in {folder}")
    try:
        result = soak(args.minutes, args.seed, args.every_s, args.realtime_factor, args.sample_every_s, folder)
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)
    command = f"python bench/soak.py --minutes {args.minutes:g} --seed {args.seed}"
    write_json_atomic(args.out, {"command": command, "machine": machine(), **result})
    if not args.no_docs:
        write_section(SECTION, render(result, command), HARDWARE_MD)
    ok = result["lost"] == 0 and result["twice"] == 0 and not result["left_behind"]
    say(f"{'ok' if ok else 'NOT MET'}: {result['scored']} starts scored, lost {result['lost']}, twice {result['twice']}, "
        f"{len(result['left_behind'])} processes left behind; {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
