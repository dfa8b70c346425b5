"""The atomic writes (flexsat_gym.util.files) and the guarded YAML file reader
(flexsat_gym.util.yaml_io.read_yaml_file) that the agents and the command line use."""

from __future__ import annotations

import json

import pytest

from flexsat_gym.util.files import atomic_write_bytes, atomic_write_json, atomic_write_text
from flexsat_gym.util.yaml_io import MAX_BYTES, YamlDoc, YamlFileError, read_yaml_file


def test_atomic_writes_replace_the_file_and_leave_no_temporary(tmp_path):
    f = tmp_path / "a.json"
    f.write_text("old")
    atomic_write_json(f, {"x": [1, 2]}, indent=1)
    assert json.loads(f.read_text()) == {"x": [1, 2]}
    atomic_write_text(f, "µ text")
    assert f.read_text(encoding="utf-8") == "µ text"
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.bin"]


def test_a_failed_atomic_write_keeps_the_old_file(tmp_path):
    f = tmp_path / "a.json"
    f.write_text("old")
    with pytest.raises(TypeError):
        atomic_write_json(f, {"x": object()})
    assert f.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_read_yaml_file_maps_keys_to_lines(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("a:\n  b: 1\n  c:\n    - 2\nd: x\n")
    doc = read_yaml_file(f)
    assert isinstance(doc, YamlDoc) and doc.data == {"a": {"b": 1, "c": [2]}, "d": "x"}
    assert doc.where("a", "b") == f"{f}:2"
    assert doc.where("d") == f"{f}:5"
    assert doc.where("a", "nope") == f"{f}:1"       # nearest parent with a line
    assert doc.where("zzz") == str(f)


@pytest.mark.parametrize("text, words", [
    ("a: 1\na: 2\n", ["duplicate key 'a'", ":2:"]),
    ("a: [1, 2\n", ["malformed YAML"]),
    ("- 1\n- 2\n", [":1: expected a mapping at the top level, found list"]),
])
def test_read_yaml_file_errors_name_the_file_and_line(tmp_path, text, words):
    f = tmp_path / "c.yaml"
    f.write_text(text)
    with pytest.raises(YamlFileError) as exc:
        read_yaml_file(f, mapping=True)
    assert str(exc.value).startswith(str(f)) and exc.value.path == f
    for w in words:
        assert w in str(exc.value)


def test_read_yaml_file_limits(tmp_path):
    assert read_yaml_file(_write(tmp_path / "e.yaml", b""), mapping=True).data == {}
    assert read_yaml_file(_write(tmp_path / "e.yaml", b"")).data is None
    with pytest.raises(YamlFileError, match="not a UTF-8 text file"):
        read_yaml_file(_write(tmp_path / "b.yaml", b"a: \xff\n"))
    with pytest.raises(YamlFileError, match=f"limited to {MAX_BYTES}"):
        read_yaml_file(_write(tmp_path / "big.yaml", b"#" * (MAX_BYTES + 1)))
    with pytest.raises(YamlFileError, match="cannot be read"):
        read_yaml_file(tmp_path / "missing.yaml")
    assert isinstance(YamlFileError("x", tmp_path), ValueError)


def _write(path, data: bytes):
    path.write_bytes(data)
    return path
