"""The learning core's ablation: one row per variant of the predictors, same data and seed.

    python bench/ablation.py --data DATA --out DIR [--seed 0] [--jobs 2] [--executor local|ray]
                             [--evaluate ROW ...]
                             [--success-from ROW METRICS] [--publish docs/results/ablation.md]

Each row changes one thing on the row before it, from the PredNet the project started with (the
paper's recipe as the CPU allowed it) to the default of ``lfp reproduce`` (``lfp_baxter.lfp.app.reproduce.FULL``).
Every predictor is trained by ``lfp train`` (worker processes, one thread each) into DIR; rows
that share a predictor's recipe share its checkpoint, and a rerun keeps every checkpoint that
still matches (so copying a reproduction's ``models/`` into ``DIR/predictors/default`` spares
the last row's training when data and seed are the same). For each row it reports every
predictor's validation ratio and the per-prediction check of ``lfp reproduce`` (P nearest the
expert's true outcome, Q(a) nearest its own, the first single-image action under each metric);
``--evaluate`` also runs Algorithm 1 from every start of both tasks in both modes under both
metrics through the sim, for the rows named (by their index or key).

``--executor ray`` runs every training and evaluation as a task of the Ray cluster at
``RAY_ADDRESS`` (else of a one-node instance), as ``lfp reproduce --executor ray`` does; DIR and
DATA must then be on a path every node sees.

Writes DIR/ablation.json and DIR/ablation.md (and ``--publish``es the table).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from dataclasses import dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.report import machine, publish  # noqa: E402
from lfp_baxter.core.atomic_files import write_json_atomic  # noqa: E402
from lfp_baxter.lfp.evaluation.evaluate import summarise  # noqa: E402
from lfp_baxter.lfp.prednet import read_sidecar  # noqa: E402
from lfp_baxter.lfp.app.reproduce import (  # noqa: E402
    FULL,
    Recipe,
    ReproduceConfig,
    _evaluate_jobs,
    _evaluation_runs,
    _evaluation_dir,
    cell_images,
    prediction_check,
)
from lfp_baxter.lfp.training.sequences import PREDICTORS, is_expert  # noqa: E402
from lfp_baxter.lfp.tasks.catalogue import TASKS  # noqa: E402
from lfp_baxter.lfp.training.predictor import TrainConfig  # noqa: E402
from lfp_baxter.lfp.evaluation.trajectory import TrajectoryResult  # noqa: E402
from lfp_baxter.lfp.app.cli.experimental import experimental_command  # noqa: E402
from lfp_baxter.lfp.runtime.job_graph import EXECUTORS, Job, run_jobs  # noqa: E402


@dataclass(frozen=True)
class Variant:
    key: str  # a folder name
    title: str  # what this row changes
    expert: Recipe
    actions: Recipe
    human_arm: str


def _faithful(epochs: int = 80) -> Recipe:
    """The predictors of the committed run before this work: (3, 16, 32), nt = 5, 80 epochs."""
    model = replace(FULL.recipes["up"].model, stack_sizes=(3, 16, 32), r_stack_sizes=(3, 16, 32),
                    coordinate_channels=False, top_dilation=1)
    return Recipe(model, TrainConfig(max_epochs=epochs, patience_epochs=40, drop_at_fraction=0.9), 5)


def variants() -> list[Variant]:
    faithful = _faithful()
    coordinates = replace(faithful, model=replace(faithful.model, coordinate_channels=True))
    dilated = replace(coordinates, model=replace(coordinates.model, top_dilation=2))
    weighted = replace(coordinates, schedule=replace(coordinates.schedule, first_step_weight=4.0, change_weight=10.0))
    default_expert = FULL.recipes[next(iter(TASKS))]
    default_actions = FULL.recipes["up"]
    return [
        Variant("faithful", "faithful PredNet (3, 16, 32), nt = 5, 80 epochs at 1e-3, the human's frames as recorded "
                "(the project's previous default)", faithful, faithful, "keep"),
        Variant("coordinates", "+ coordinate channels (experts)", coordinates, faithful, "keep"),
        Variant("dilation", "+ coordinates and the top layer dilated 2 (experts; a receptive-field remedy)",
                dilated, faithful, "keep"),
        Variant("remove", "+ coordinates, human arm `remove`: the frames with the hand withdrawn only",
                coordinates, faithful, "remove"),
        Variant("both", "+ coordinates, human arm `both`: the recorded frames and those with the hand withdrawn",
                coordinates, faithful, "both"),
        Variant("weighted", "+ loss weights: the first prediction 4x, the changed pixels 10x", weighted, faithful,
                "both"),
        Variant("schedule", "+ learning rate 3e-3, 60 epochs: the default's experts", default_expert, faithful,
                FULL.human_arm),
        Variant("default", "+ action predictors for one step: nt = 2, (3, 8, 16), 3e-3 (the default, "
                "`lfp reproduce`)", default_expert, default_actions, FULL.human_arm),
    ]


def _recipe_key(recipe: Recipe, human_arm: str | None) -> str:
    """A folder name per distinct recipe (and, for experts, human-arm option)."""
    text = json.dumps({"recipe": recipe.to_dict(), "human_arm": human_arm}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def _checkpoints(out: Path, variant: Variant) -> dict[str, Path]:
    folders = {"expert": out / "predictors" / f"experts-{_recipe_key(variant.expert, variant.human_arm)}",
               "actions": out / "predictors" / f"actions-{_recipe_key(variant.actions, None)}"}
    return {name: folders["expert" if is_expert(name) else "actions"] / f"{name}.safetensors" for name in PREDICTORS}


def _train_jobs(data: Path, out: Path, rows: list[Variant], seed: int, threads: int) -> list[Job]:
    jobs: dict[str, Job] = {}
    for variant in rows:
        for name, checkpoint in _checkpoints(out, variant).items():
            recipe = variant.expert if is_expert(name) else variant.actions
            label = f"train {name} ({checkpoint.parent.name})"
            if label not in jobs:
                # the experimental train: --human-arm keep|remove and --top-dilation are the ablation's
                jobs[label] = Job(label, experimental_command(
                    "train", "--data", str(data), "--out", str(checkpoint.parent), "--predictors", name,
                    *recipe.train_arguments(), "--human-arm", variant.human_arm if is_expert(name) else "keep",
                    "--seed", str(seed), "--threads", str(threads)), checkpoint.with_suffix(".log"))
    # The longest first, so the two workers end together.
    return sorted(jobs.values(), key=lambda j: -int(j.command[j.command.index("--epochs") + 1])
                  * int(j.command[j.command.index("--window") + 1]))


def _evaluate(out: Path, variant: Variant, seed: int, jobs: int, executor: str = "local") -> dict:
    models = out / "rows" / variant.key / "models"
    models.mkdir(parents=True, exist_ok=True)
    for name, checkpoint in _checkpoints(out, variant).items():
        for suffix in (".safetensors", ".json"):
            shutil.copyfile(checkpoint.with_suffix(suffix), models / f"{name}{suffix}")
    config = ReproduceConfig(recipes={n: variant.expert if is_expert(n) else variant.actions for n in PREDICTORS},
                             human_arm=variant.human_arm, seed=seed, jobs=jobs)
    evaluations = _evaluate_jobs(models, out / "rows" / variant.key, config, None)
    run_jobs(evaluations, jobs, 1, executor=executor)
    success = {}
    for metric, _ in _evaluation_runs(config):
        results = [TrajectoryResult.from_dict(json.loads(line))
                   for path in sorted(_evaluation_dir(out / "rows" / variant.key, metric).glob("*/trajectories-*.jsonl"))
                   for line in path.read_text().splitlines()]
        summary = summarise(results)
        success[metric] = {task: {mode: summary[task][mode]["success_rate"] for mode in ("sequence", "single")}
                           | {"no_deviation": summary[task]["sequence"]["no_deviation_rate"]} for task in TASKS}
    return success


def _success_from_metrics(path: Path, variant: Variant, seed: int) -> dict:
    """A row's success from a reproduction's metrics.json, refused unless it ran this row's recipes
    with this seed."""
    metrics = json.loads(path.read_text())
    config = metrics["config"]
    asked = {n: (variant.expert if is_expert(n) else variant.actions).to_dict() for n in PREDICTORS}
    if config["recipes"] != asked or config["human_arm"] != variant.human_arm or config["seed"] != seed:
        raise SystemExit(f"{path}: its recipes, human-arm option or seed ({config['seed']}) are not "
                         f"row {variant.key!r}'s with seed {seed}")
    by_metric = {config["metric"]: metrics["tasks"], **metrics.get("metric_comparison", {})}
    return {metric: {task: {mode: tasks[task][mode]["success_rate"] for mode in ("sequence", "single")}
                     | {"no_deviation": tasks[task]["sequence"]["no_deviation_rate"]} for task in TASKS}
            for metric, tasks in by_metric.items()}


def _pct(value) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def table(rows: list[dict]) -> str:
    metrics = ("mse-minus-change", "mse")
    head = ["#", "variant", *(f"ratio {n}" for n in PREDICTORS),
            *(f"P nearest {t}" for t in TASKS),
            *(f"first action {t} `{m}`" for t in TASKS for m in metrics),
            *(f"success {t} seq / single `{m}`" for t in TASKS for m in metrics)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for index, row in enumerate(rows, 1):
        check, success = row["check"], row.get("success")
        cells = [str(index), row["title"], *(f"{row['ratios'][n]:.3f}" for n in PREDICTORS),
                 *(_pct(check[t]["expert_nearest_true_outcome"]) for t in TASKS),
                 *(_pct(check[t]["first_action_correct"][m]) for t in TASKS for m in metrics)]
        for t in TASKS:
            for m in metrics:
                s = (success or {}).get(m, {}).get(t)
                cells.append("-" if s is None else f"{_pct(s['sequence'])} / {_pct(s['single'])}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="episodes (lfp collect)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2, help="trainings and evaluations at a time")
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local: worker processes here (default); ray: tasks of the Ray cluster at RAY_ADDRESS, "
                             "else of a one-node instance")
    parser.add_argument("--rows", nargs="+", help="only these rows (index or key); default all")
    parser.add_argument("--evaluate", nargs="+", default=[], help="rows (index or key) to run Algorithm 1 for")
    parser.add_argument("--publish", type=Path, help="also write the table here")
    parser.add_argument("--success-from", nargs=2, metavar=("ROW", "METRICS"), action="append", default=[],
                        help="take a row's success from an `lfp reproduce` metrics.json whose checkpoints are "
                             "that row's (same data, seed and recipes), instead of evaluating it again")
    args = parser.parse_args()
    all_rows = variants()

    def pick(names):
        return [v for i, v in enumerate(all_rows, 1) if str(i) in names or v.key in names]

    rows = pick(args.rows) if args.rows else all_rows
    args.out.mkdir(parents=True, exist_ok=True)
    run_jobs(_train_jobs(args.data, args.out, rows, args.seed, 1), args.jobs, 1, executor=args.executor)
    height, width = FULL.view_size
    images = cell_images("sim", height, width)
    results_path = args.out / "ablation.json"
    previous = {r["key"]: r for r in json.loads(results_path.read_text())["rows"]} if results_path.exists() else {}
    reference = {key: Path(path) for key, path in args.success_from}
    out_rows = []
    for variant in rows:
        checkpoints = _checkpoints(args.out, variant)
        ratios = {n: read_sidecar(p)["metadata"]["metrics"]["ratio"] for n, p in checkpoints.items()}
        row = {"key": variant.key, "title": variant.title, "human_arm": variant.human_arm,
               "expert": variant.expert.to_dict(), "actions": variant.actions.to_dict(),
               "ratios": ratios, "check": prediction_check(checkpoints, images)}
        if variant in pick(args.evaluate):
            row["success"] = _evaluate(args.out, variant, args.seed, args.jobs, args.executor)
        elif variant.key in reference:
            row["success"] = _success_from_metrics(reference[variant.key], variant, args.seed)
        elif variant.key in previous and "success" in previous[variant.key] \
                and previous[variant.key]["expert"] == row["expert"] and previous[variant.key]["actions"] == row["actions"]:
            row["success"] = previous[variant.key]["success"]
        out_rows.append(row)
        print(json.dumps({"row": variant.key, "check": {t: row["check"][t]["expert_nearest_true_outcome"] for t in TASKS}}),
              flush=True)
    merged = {**previous, **{r["key"]: r for r in out_rows}}
    ordered = [merged[v.key] for v in all_rows if v.key in merged]
    write_json_atomic(args.out / "ablation.json", {"seed": args.seed, "data": str(args.data), "rows": ordered})
    text = (f"Command: `python bench/ablation.py --data DATA --out DIR --seed {args.seed}` ({machine()}, CPU). "
            "Ratios: validation MSE / copy-last MSE. P nearest, first action: % of each task's starts, single "
            "image, against the simulator's true images. Success: % of every start, sequence / single image.\n\n"
            + table(ordered) + "\n")
    publish(text, args.out / "ablation.md", args.publish)
    return 0


if __name__ == "__main__":
    sys.exit(main())
