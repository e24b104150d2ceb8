import pytest

from lfp_baxter.core.json_files import read_json_object


class Problem(ValueError):
    pass


def test_a_json_object_is_read(tmp_path):
    path = tmp_path / "a.json"
    path.write_text('{"format_version": 2, "names": ["up"]}')
    assert read_json_object(path, Problem) == {"format_version": 2, "names": ["up"]}


@pytest.mark.parametrize("text, why", [("{not json", "unreadable: Expecting property name"), ("[1, 2]", "not a JSON object"),
                                       (b"\xff\xfe", "unreadable: 'utf-8' codec")])
def test_what_is_not_a_json_object_is_one_error_naming_the_file(tmp_path, text, why):
    path = tmp_path / "a.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(Problem, match=f"^{path}: {why}"):
        read_json_object(path, Problem)
    with pytest.raises(Problem, match=f"^the manifest: {why}"):
        read_json_object(path, Problem, "the manifest")


def test_a_missing_file_is_unreadable(tmp_path):
    with pytest.raises(Problem, match="unreadable: .*No such file"):
        read_json_object(tmp_path / "missing.json", Problem)
