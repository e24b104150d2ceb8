"""``core/output_folder.py``: what is in an output folder and not its command's is never overwritten."""

import json

import pytest

from lfp_baxter.core.output_folder import (MARK, OutputFolderError, OutputLayout, check_output_folder,
                                           claim_output_folder, json_has_keys, mark_output_folder)

LAYOUT = OutputLayout("lfp thing", ("log-*.jsonl", "summary.json"),
                      lambda path: path.name == "summary.json" and json_has_keys(path, "thing"))


def test_a_new_or_empty_folder_is_claimed_and_marked(tmp_path):
    for folder in (tmp_path / "new" / "deep", tmp_path):
        assert claim_output_folder(folder, LAYOUT) == folder
        assert json.loads((folder / MARK).read_text()) == {"command": "lfp thing"}


def test_a_file_it_would_write_and_did_not_is_refused_by_name_and_left_as_it_is(tmp_path):
    (tmp_path / "log-a.jsonl").write_text("my own notes\n")
    (tmp_path / "notes.txt").write_text("kept: lfp thing never writes it")
    with pytest.raises(OutputFolderError) as refused:
        claim_output_folder(tmp_path, LAYOUT)
    message = str(refused.value)
    assert message.startswith(f"--out {tmp_path}: {tmp_path / 'log-a.jsonl'} would be overwritten, and it is not "
                              "lfp thing's (the folder has no .lfp-output.json")
    assert f"""echo '{{"command": "lfp thing"}}' > {tmp_path / MARK}""" in message
    assert (tmp_path / "log-a.jsonl").read_text() == "my own notes\n" and not (tmp_path / MARK).exists()
    assert isinstance(refused.value, ValueError)  # the CLI's one-line error, exit 2


def test_many_foreign_files_are_named_up_to_five_and_counted(tmp_path):
    for k in range(7):
        (tmp_path / f"log-{k}.jsonl").write_text("x")
    with pytest.raises(OutputFolderError, match=r"log-4.jsonl and 2 more would be overwritten, and they are not"):
        check_output_folder(tmp_path, LAYOUT, option="--folder")


def test_a_file_it_recognises_by_its_content_is_its_own(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"thing": 1}))
    check_output_folder(tmp_path, LAYOUT)
    (tmp_path / "summary.json").write_text("{not json")  # a recogniser that cannot read it: not its own
    with pytest.raises(OutputFolderError, match="summary.json would be overwritten"):
        check_output_folder(tmp_path, LAYOUT)


def test_a_folder_it_marked_is_its_own_whatever_is_there(tmp_path):
    mark_output_folder(tmp_path, LAYOUT)
    (tmp_path / "log-a.jsonl").write_text("written by lfp thing before")
    check_output_folder(tmp_path, LAYOUT)


def test_another_commands_folder_or_a_broken_mark_is_refused(tmp_path):
    mark_output_folder(tmp_path, OutputLayout("lfp other", ("other.json",)))
    with pytest.raises(OutputFolderError, match=r"the folder is lfp other's \(.*\.lfp-output\.json\), not lfp thing's"):
        check_output_folder(tmp_path, LAYOUT)
    (tmp_path / MARK).write_text("[1]")
    with pytest.raises(OutputFolderError, match=r"is not an output folder's mark \(TypeError"):
        check_output_folder(tmp_path, LAYOUT)


def test_a_file_where_the_folder_would_be_is_refused(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("x")
    with pytest.raises(OutputFolderError, match=f"--out {taken} is a file, not a folder"):
        check_output_folder(taken, LAYOUT)
    with pytest.raises(OutputFolderError, match=f"--out {taken / 'sub'}: {taken} is a file, not a folder"):
        check_output_folder(taken / "sub", LAYOUT)
    check_output_folder(None, LAYOUT)  # no folder asked for: nothing to check


def test_json_has_keys(tmp_path):
    path = tmp_path / "a.json"
    assert not json_has_keys(path)
    path.write_text('{"a": 1, "b": 2}')
    assert json_has_keys(path) and json_has_keys(path, "a", "b") and not json_has_keys(path, "c")
    path.write_text("[]")
    assert not json_has_keys(path)


def test_a_command_that_replaces_its_folder_whole_names_what_would_be_lost_and_leaves_no_mark(tmp_path):
    whole = OutputLayout("lfp whole", ("*",), lambda path: path.name == "pose.yaml")
    (tmp_path / "pose.yaml").write_text("x")
    check_output_folder(tmp_path, whole)
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(OutputFolderError, match=r"notes.txt would be lost \(lfp whole replaces the folder whole\), "
                                                r"and it is not lfp whole's: move it away or give another --out$"):
        check_output_folder(tmp_path, whole)
    with pytest.raises(ValueError, match="a mark would go with it"):
        mark_output_folder(tmp_path, whole)
