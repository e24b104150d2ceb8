"""A folder option that names a file is refused in one line, before any work (no traceback); so is
an output folder holding what the command would overwrite and did not write
(``lfp_baxter.core.output_folder``), and what each command wrote is its own."""

import json
from pathlib import Path

import pytest

from lfp_baxter.core.output_folder import MARK, OutputFolderError, check_output_folder
from lfp_baxter.lfp.app.cli import main


@pytest.mark.parametrize("argv", [
    ["collect", "--out", "{file}"],
    ["train", "--data", "{tmp}", "--out", "{file}"],
    ["evaluate", "--models", "{tmp}", "--out", "{file}"],
    ["reproduce", "--out", "{file}"],
    ["reproduce", "--out", "{tmp}/run", "--data", "{file}"],
    ["calibrate", "--out", "{file}"],
])
def test_a_folder_option_naming_a_file_is_refused_in_one_line(tmp_path, capsys, argv):
    taken = tmp_path / "taken.txt"
    taken.write_text("not a folder")
    argv = [a.format(file=taken, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    option = argv[argv.index(str(taken)) - 1]
    assert err == f"lfp {argv[0]}: error: {option} {taken} is a file, not a folder\n"
    assert taken.read_text() == "not a folder" and sorted(p.name for p in tmp_path.iterdir()) == ["taken.txt"]


def test_a_folder_under_a_file_names_the_file(tmp_path, capsys):
    taken = tmp_path / "taken.txt"
    taken.write_text("not a folder")
    assert main(["collect", "--out", str(taken / "data")]) == 2
    assert capsys.readouterr().err == (f"lfp collect: error: --out {taken / 'data'}: {taken} is a file, "
                                       "not a folder\n")


def _first_episode() -> str:
    from lfp_baxter.lfp.tasks.catalogue import TASKS, all_episodes

    return next(iter(all_episodes(list(TASKS.values())))).name


@pytest.mark.parametrize("argv, foreign", [
    (["evaluate", "--models", "{tmp}", "--out", "{out}"], "summary.json"),
    (["evaluate", "--models", "{tmp}", "--out", "{out}"], "trajectories-pushpull-sequence.jsonl"),  # a log with no spec
    (["robustness", "--models", "{tmp}", "--out", "{out}"], "results.json"),
    (["train", "--data", "{tmp}", "--out", "{out}"], "notes.json"),
    (["collect", "--out", "{out}"], "{episode}/frame_0000.png"),
    (["reproduce", "--out", "{out}"], "report.md"),
    (["calibrate", "--out", "{out}"], "notes.txt"),  # the calibration replaces its folder whole
])
def test_a_file_in_the_out_folder_the_command_did_not_write_is_refused_by_name_before_anything_runs(
        tmp_path, capsys, argv, foreign):
    out = tmp_path / "out"
    path = out / foreign.format(episode=_first_episode())
    path.parent.mkdir(parents=True)
    path.write_text("someone else's")
    argv = [a.format(tmp=tmp_path, out=out) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    entry = out / path.relative_to(out).parts[0]
    lost = "lost (lfp calibrate replaces the folder whole)" if argv[0] == "calibrate" else "overwritten"
    assert err.startswith(f"lfp {argv[0]}: error: --out {out}: {entry} would be {lost}, and it is not "
                          f"lfp {argv[0]}'s") and err.count("\n") == 1
    assert path.read_text() == "someone else's" and not (out / MARK).exists()


def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def test_what_each_command_wrote_before_folders_were_marked_is_its_own(tmp_path):
    from lfp_baxter.lfp.app.cli.collect import collect_output
    from lfp_baxter.lfp.app.cli.evaluate import EVALUATE_OUTPUT, ROBUSTNESS_OUTPUT
    from lfp_baxter.lfp.app.cli.reproduce import reproduce_output
    from lfp_baxter.lfp.app.cli.train import TRAIN_OUTPUT

    evaluation = tmp_path / "eval"
    _write_json(evaluation / "trajectories-pushpull-single.spec.json",
                {"version": 2, "task": "pushpull", "mode": "single", "starts": []})
    (evaluation / "trajectories-pushpull-single.jsonl").write_text("")
    (evaluation / "heatmap-pushpull-single.png").write_bytes(b"\x89PNG")
    _write_json(evaluation / "summary.json", {"metric": "mse", "tasks": {}})
    models = tmp_path / "models"
    (models / "expert").mkdir(parents=True)  # a folder train never writes: kept, not checked
    _write_json(models / "expert-pushpull.json", {"metadata": {}})
    for name in ("expert-pushpull.safetensors", "expert-pushpull.loss.png", "room.npz"):
        (models / name).write_bytes(b"PK" if name == "room.npz" else b"x")
    _write_json(models / "expert-pushpull.history.json", [])
    _write_json(models / "training.json", {})
    data = tmp_path / "data"
    _write_json(data / "e1" / "manifest.json", {"name": "e1", "frames": []})
    (data / ".partial-e2-x1y2").mkdir()
    robustness = tmp_path / "robustness"
    _write_json(robustness / "results.json", {"setup": {}, "perturbations": {}, "groups": {}})
    (robustness / "pictures").mkdir()
    run = tmp_path / "run"
    _write_json(run / "metrics.json", {"tasks": {}, "timing_s": {}})
    (run / "models").mkdir()
    for folder, layout in ((evaluation, EVALUATE_OUTPUT), (models, TRAIN_OUTPUT), (data, collect_output(["e1", "e2"])),
                           (robustness, ROBUSTNESS_OUTPUT), (run, reproduce_output(True))):
        check_output_folder(folder, layout)
    # and one thing more of the same names, not theirs, is refused
    (models / "expert-other.loss.png").write_bytes(b"x")  # no checkpoint beside it
    (data / "e2").mkdir()  # no manifest
    for folder, layout, named in ((models, TRAIN_OUTPUT, "expert-other.loss.png"), (data, collect_output(["e2"]), "e2")):
        with pytest.raises(OutputFolderError, match=f"{folder / named} would be overwritten"):
            check_output_folder(folder, layout)
