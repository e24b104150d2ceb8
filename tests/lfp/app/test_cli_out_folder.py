"""A folder option that names a file is refused in one line, before any work (no traceback)."""

import pytest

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
