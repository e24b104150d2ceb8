"""What ``--record`` costs: the same evaluation with and without a Rerun recording, in one run.

    MUJOCO_GL=egl python bench/bench_recording.py [--models DIR] [--starts 6] [--repeats 3]

Both tasks, sequence mode, ``--starts`` evenly spread starts each, the default sim (real arm
motion, arm removal), the default metric. With ``--models`` (a folder ``lfp train`` wrote) the
trained predictors choose; without, untrained networks of the default size (the same cost per
step; trajectories run to ``--max-steps`` more often). Passes alternate, unrecorded first, after
one warm-up pass; the figure is the median pass. The recorded and unrecorded trajectories must be
identical: a recording only watches.

Writes the "Recording overhead" section of docs/benchmarks.md. Goal: recorded <= 1.2x unrecorded.
Run it alone: the machine has 2 cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from bench.report import machine, write_section  # noqa: E402
from lfp_baxter.drivers.registry import open_driver  # noqa: E402
from lfp_baxter.lfp.evaluation.evaluate import evaluate  # noqa: E402
from lfp_baxter.core.grid import ACTIONS  # noqa: E402
from lfp_baxter.lfp.policy.action_selection import ActionPredictors, LfPPolicy  # noqa: E402
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig, load_checkpoint  # noqa: E402
from lfp_baxter.lfp.evaluation.loop_recording import LoopRecorder  # noqa: E402
from lfp_baxter.lfp.app.reproduce import DEFAULT_METRIC  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import TASKS  # noqa: E402
from lfp_baxter.lfp.observation.grid_view import GridView  # noqa: E402

GOAL = 1.2


def _networks(models: Path | None):
    if models is not None:
        actions = ActionPredictors([load_checkpoint(models / f"{a.value}.safetensors")[0] for a in ACTIONS])
        # an expert may be built otherwise than the action predictors (the recipes differ): no expect
        experts = {t: load_checkpoint(models / f"{t}.safetensors")[0] for t in TASKS}
        return experts, actions
    torch.manual_seed(0)
    config = PredNetConfig(channels=3, height=36, width=60, stack_sizes=(3, 16, 32), r_stack_sizes=(3, 16, 32))
    return {t: PredNet(config).eval() for t in TASKS}, ActionPredictors([PredNet(config).eval() for _ in ACTIONS])


def _one_pass(driver, policies, starts, max_steps, recorder=None):
    t0 = time.perf_counter()
    results = [r for name, policy in policies.items()
               for r in evaluate(driver, policy, TASKS[name], starts[name], max_steps, progress=False,
                                 recorder=recorder)]
    return time.perf_counter() - t0, results


def _choices(results) -> list:
    """What the policy did (scores differ in the last bits from pass to pass: the sim's clock and
    the arm's rest pose are never exactly the same twice)."""
    return [(r.start, r.visited, r.actions) for r in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, help="trained predictors (default: untrained, default size)")
    parser.add_argument("--starts", type=int, default=6, help="starts per task")
    parser.add_argument("--repeats", type=int, default=3, help="passes each way")
    parser.add_argument("--max-steps", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    experts, actions = _networks(args.models)
    starts = {n: t.starts[:: max(1, len(t.starts) // args.starts)][: args.starts] for n, t in TASKS.items()}
    plain_s, recorded_s, sizes, steps = [], [], [], None
    with open_driver("sim") as driver, tempfile.TemporaryDirectory() as scratch:
        view = GridView.from_camera(driver.describe()["camera"], actions.config.height, actions.config.width)
        policies = {n: LfPPolicy(experts[n], actions, view, mode="sequence", metric=DEFAULT_METRIC) for n in TASKS}
        _, reference = _one_pass(driver, policies, starts, args.max_steps)  # warm-up (retract cache, caches)
        steps = sum(r.steps for r in reference)
        for k in range(args.repeats):
            seconds, results = _one_pass(driver, policies, starts, args.max_steps)
            plain_s.append(seconds)
            path = Path(scratch) / f"pass{k}.rrd"
            with LoopRecorder.open(path, "bench", driver, metrics=(DEFAULT_METRIC,)) as recorder:
                seconds, recorded = _one_pass(driver, policies, starts, args.max_steps, recorder)
            recorded_s.append(seconds)  # the file is closed (flushed, renamed) outside the timing
            sizes.append(path.stat().st_size)
            if _choices(recorded) != _choices(reference) or _choices(results) != _choices(reference):
                raise SystemExit("the recorded pass chose differently from the unrecorded one")
    plain, recorded = statistics.median(plain_s), statistics.median(recorded_s)
    ratio = recorded / plain
    per_step_ms = (recorded - plain) / steps * 1000
    size_mb = statistics.median(sizes) / 1e6
    what = f"trained predictors from `{args.models}`" if args.models else "untrained networks of the default size"
    body = f"""
`MUJOCO_GL=egl python bench/bench_recording.py{' --models ' + str(args.models) if args.models else ''} --starts {args.starts} --repeats {args.repeats}` on {machine()}.

The same evaluation with and without `--record`, in one run: both tasks, sequence mode,
{args.starts} starts each, {what}, the default sim (real arm motion, arm removal), the default
metric, at most {args.max_steps} steps: {len(reference)} trajectories, {steps} steps per pass.
Passes alternate after a warm-up; medians of {args.repeats}. The recorded passes chose the same
actions and visited the same cells as the unrecorded ones.

| | wall time per pass | per step |
|---|---|---|
| without `--record` | {plain:.2f} s | {plain / steps * 1000:.1f} ms |
| with `--record` | {recorded:.2f} s | {recorded / steps * 1000:.1f} ms |
| ratio | **{ratio:.2f}x** (goal <= {GOAL}x) | +{per_step_ms:.1f} ms |

Recording size: {size_mb:.1f} MB for the pass, {size_mb * 1e3 / steps:.0f} kB per step (two JPEG frames at
640 x 480, six 36 x 60 PNG images, the arm at 15 Hz of simulated time), plus ~1.2 MB once for the
robot's simplified meshes.
"""
    write_section("Recording overhead", body)
    print(body)


if __name__ == "__main__":
    main()
