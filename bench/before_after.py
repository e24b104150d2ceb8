"""Benchmarks of two revisions side by side, run back to back on one machine: this checkout and
another revision checked out into a temporary git worktree (its code found through PYTHONPATH, so
a revision with another import layout runs too).

    python bench/before_after.py --base REV [--bench "bench_grid_action.py --actions 60" ...]

Each benchmark runs in the base revision, then here (``--rounds`` times each), so a machine that
speeds up or slows down shows as a spread, not as a difference between the revisions. A benchmark
writes its own section of docs/benchmarks.md in the tree it runs in: the base's into its
temporary worktree (discarded), this checkout's into this checkout's, so the committed sections
are today's code's. Both outputs go to ``docs/benchmarks_before_after.md`` (``--out``) with the
commands, revisions and wall times.
"""

import argparse
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lfp_baxter.core.atomic_files import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BENCHES = ("bench_grid_action.py --actions 60", "bench_policy_step.py", "bench_zenoh_overhead.py",
                   "bench_recording.py", "bench_puck_locator.py")


def _revision(tree: Path) -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree, capture_output=True, text=True,
                          check=True).stdout.strip()


def _sections(path: Path) -> dict[str, list[str]]:
    """The benchmarks' sections of an earlier page (title line -> its lines), in their order."""
    found: dict[str, list[str]] = {}
    if path.exists():
        title = None
        for line in path.read_text().splitlines():
            if line.startswith("## "):
                title, found[line] = line, []
            elif title is not None and (found[title] or line):
                found[title].append(line)
    return found


def run_bench(tree: Path, bench: str, timeout_s: float) -> tuple[float, int, str]:
    """One benchmark in one tree: (wall seconds, exit status, its output)."""
    script, *options = shlex.split(bench)
    env = {**os.environ, "PYTHONPATH": str(tree), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    start = time.monotonic()
    try:
        done = subprocess.run([sys.executable, str(tree / "bench" / script), *options], cwd=tree,
                              env=env, capture_output=True, text=True, timeout=timeout_s)
        status, output = done.returncode, done.stdout + done.stderr
    except subprocess.TimeoutExpired as expired:
        status, output = 124, f"timed out after {timeout_s:.0f} s\n{expired.stdout or ''}"
    return time.monotonic() - start, status, output


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the revision to compare against (e.g. a commit)")
    parser.add_argument("--bench", action="append", help="a benchmark script in bench/ and its options "
                        f"(default: {', '.join(DEFAULT_BENCHES)})")
    parser.add_argument("--rounds", type=int, default=1, help="base, here: this many times each")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds a benchmark may take")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks_before_after.md")
    args = parser.parse_args()
    benches = args.bench or list(DEFAULT_BENCHES)
    with tempfile.TemporaryDirectory(prefix="before-after-") as scratch:
        base_tree = Path(scratch) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), args.base], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            trees = {"base": base_tree, "here": ROOT}
            revisions = {name: _revision(tree) for name, tree in trees.items()}
            sections = []
            for bench in benches:
                runs = []
                for round_ in range(args.rounds):
                    for name, tree in trees.items():
                        print(f"before_after: {bench} in {name} ({revisions[name]}), round {round_ + 1}", flush=True)
                        wall, status, output = run_bench(tree, bench, args.timeout)
                        print(f"before_after:   {wall:.1f} s, exit {status}", flush=True)
                        runs.append((name, round_, wall, status, output))
                sections.append((bench, runs))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, capture_output=True)
    header = ["# Benchmarks before and after a change, back to back", "",
              f"Written by `python bench/before_after.py --base {args.base}` (base {revisions['base']}), on "
              f"{os.cpu_count()} cores; each benchmark ran base first, then here (`here` names this checkout's "
              "commit; uncommitted changes, if any, ran too). A later run of some benchmarks replaces their "
              "sections only.", ""]
    kept = _sections(args.out)
    for bench, runs in sections:
        body = []
        for name, round_, wall, status, output in runs:
            body += [f"### {name} ({revisions[name]}), round {round_ + 1}: {wall:.1f} s wall, exit {status}", "",
                     "```", output.strip()[-4000:], "```", ""]
        kept[f"## `python bench/{bench}`"] = body
    lines = header + [line for title, body in kept.items() for line in (title, "", *body)]
    write_text_atomic(args.out, "\n".join(lines))
    print(f"before_after: wrote {args.out}")
    return 0 if all(status == 0 for _, runs in sections for *_, status, _ in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
