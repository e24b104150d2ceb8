"""The fault-injection suite: faults landed mid-carry on evaluations through the ROS chain and the
sim chain, and what each evaluation recorded.

    MUJOCO_GL=egl python bench/fault_suite.py [--short] [--chain ros|sim] [--only TEXT] [--out results.json]

For each fault of ``bench/faults/scenarios.py`` (``--short``: the tests' few), on a chain started
once (``bench/faults/chain.py``; whatever a fault left down is started again before the next):
an ``lfp evaluate --driver zenoh://...`` through the chain's link proxy, the fault landed in its
first carry and ended (``bench/faults/inject.py``), the evaluation waited for, and judged
(``bench/faults/judge.py``): what it recorded, whether it went on by itself, how long until the
next command succeeded, every start exactly once. Writes the results JSON (atomically) and the
"Faults the robot side recovers from" section of docs/hardware.md (with ``--only``, only with
``--update``: those faults replaced in the results already there). Run it
alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.faults.chain import Chain, RosChain, SimChain, lfp_command  # noqa: E402
from bench.faults.inject import land  # noqa: E402
from bench.faults.judge import Verdict, judge  # noqa: E402
from bench.faults.logged_process import LoggedProcess  # noqa: E402
from bench.faults.scenarios import Fault, Settings, full_settings, short_settings  # noqa: E402
from bench.faults.table import SECTION, render  # noqa: E402
from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.core.atomic_files import write_json_atomic  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import ROOT  # noqa: E402

__all__ = ["evaluation_client", "main", "run_fault", "run_suite"]

MODELS = ROOT / "docs" / "results" / "models"
HARDWARE_MD = ROOT / "docs" / "hardware.md"
CHAINS = {"ros": RosChain, "sim": SimChain}


def say(text: str) -> None:
    print(f"fault-suite: {text}", file=sys.stderr, flush=True)


def evaluation_client(chain: Chain, settings: Settings, out: Path, log_path: Path) -> LoggedProcess:
    """``lfp evaluate`` through ``chain`` into ``out`` (started again, it resumes what it finished)."""
    return LoggedProcess("client", lfp_command(
        "evaluate", "--models", str(MODELS), "--out", str(out), "--task", settings.task, "--mode", settings.mode,
        "--sample", str(settings.sample), "--threads", "1", "--driver", chain.url),
        log_path, env={**os.environ, "PYTHONUNBUFFERED": "1"}, cwd=ROOT)


def run_fault(fault: Fault, chain: Chain, settings: Settings, folder: Path) -> Verdict:
    """One evaluation through ``chain`` with ``fault`` landed in it, judged."""
    restarted = chain.ensure_up()
    if restarted:
        say(f"  started again first: {', '.join(restarted)}")
    out = folder / "evaluation"
    client = evaluation_client(chain, settings, out, folder / "client.log")
    armed = time.time()
    client.start()
    landed = land(fault, chain, client, armed, timeout_s=settings.client_timeout_s / 2)
    say(f"  landed {'in a carry' if landed.in_carry else 'outside a carry' if landed.in_carry is False else 'with no carry'}"
        f", ended after {landed.ended - landed.started:.1f} s; waiting for the evaluation")
    hung = False
    deadline = time.monotonic() + settings.client_timeout_s
    while client.alive and time.monotonic() < deadline:
        time.sleep(0.2)
    if client.alive:
        hung = True
        client.kill()
    exit_code = None if hung else client.proc.returncode
    return judge(fault, landed, out, settings.task, settings.mode, chain.bridge, exit_code, hung)


def run_suite(settings: Settings, folder: Path, chains=("ros", "sim"), only: str | None = None) -> list[dict]:
    faults = [f for f in settings.faults if f.chain in chains and (only is None or only in f.name)]
    verdicts: list[dict] = []
    done = 0
    for name in chains:
        mine = [f for f in faults if f.chain == name]
        if not mine:
            continue
        say(f"starting the {name} chain")
        with CHAINS[name](folder / f"{name}-chain", settings.realtime_factor) as chain:
            previous = None
            for fault in mine:
                if previous is not None and not previous.went_on:
                    say("  the last run stopped: the puck put back first")
                    chain.reset_scene()
                done += 1
                say(f"[{done}/{len(faults)}] {name}: {fault.name}")
                started = time.monotonic()
                verdict = run_fault(fault, chain, settings, folder / f"{done:02d}-{name}-{fault.kind}-{fault.target}")
                verdicts.append(verdict.to_dict())
                previous = verdict
                say(f"  {'ok' if verdict.passed else 'NOT MET'}: recorded {verdict.recorded}; went on "
                    f"{verdict.went_on}; recovery {verdict.recovery_s} s; lost {len(verdict.lost)}, twice "
                    f"{len(verdict.twice)} ({time.monotonic() - started:.0f} s)")
    return verdicts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--short", action="store_true", help="the tests' settings: a few faults, short drops")
    parser.add_argument("--chain", action="append", choices=tuple(CHAINS), help="only this chain (repeatable)")
    parser.add_argument("--only", metavar="TEXT", help="only the faults whose name holds TEXT (docs written only with --update)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "fault_suite.json",
                        help="the results JSON (default: docs/results/fault_suite.json)")
    parser.add_argument("--realtime-factor", type=float, help="the simulation's pace instead of the settings' "
                        "(1 in the full settings, 0 in the short ones)")
    parser.add_argument("--keep", type=Path, help="keep the logs and evaluations in this folder (default: removed)")
    parser.add_argument("--update", action="store_true", help="replace the faults run (with --only) in the results "
                        "JSON already at --out, and write the docs from the whole")
    parser.add_argument("--render", action="store_true", help="only write the docs' table from the results at --out")
    parser.add_argument("--no-docs", action="store_true", help="do not write docs/hardware.md")
    args = parser.parse_args(argv)
    if args.render:
        results = json.loads(args.out.read_text())
        write_section(SECTION, render(results["faults"], results["command"], results["machine"]), HARDWARE_MD)
        return 0
    settings = short_settings() if args.short else full_settings()
    if args.realtime_factor is not None:
        settings = dataclasses.replace(settings, realtime_factor=args.realtime_factor)
    folder = Path(args.keep or tempfile.mkdtemp(prefix="fault-suite-"))
    folder.mkdir(parents=True, exist_ok=True)
    say(f"logs in {folder}")
    try:
        verdicts = run_suite(settings, folder, tuple(args.chain or CHAINS), args.only)
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)
    command = "python bench/fault_suite.py" + (" --short" if args.short else "") + (
        f" --realtime-factor {args.realtime_factor:g}" if args.realtime_factor is not None else "")
    if args.update and args.out.exists():
        previous = json.loads(args.out.read_text())
        ran = {(v["fault"]["chain"], v["fault"]["kind"], v["fault"]["target"], v["fault"]["seconds"]): v for v in verdicts}
        verdicts = [ran.pop((v["fault"]["chain"], v["fault"]["kind"], v["fault"]["target"], v["fault"]["seconds"]), v)
                    for v in previous["faults"]] + list(ran.values())
        command = previous["command"] + f" (then --only {args.only!r} --update)"
    write_json_atomic(args.out, {"command": command, "machine": machine(), "settings": {
        "task": settings.task, "mode": settings.mode, "sample": settings.sample,
        "realtime_factor": settings.realtime_factor}, "faults": verdicts})
    if not args.no_docs and (args.update or not args.only):
        write_section(SECTION, render(verdicts, command, machine()), HARDWARE_MD)
    met = sum(v["passed"] for v in verdicts)
    say(f"{met} of {len(verdicts)} faults met the goals; results in {args.out}")
    print(json.dumps({"faults": len(verdicts), "met": met}))
    return 0 if met == len(verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
