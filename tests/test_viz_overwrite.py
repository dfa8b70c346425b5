"""The viz commands never overwrite an existing file without --force; with --force only a file
of the kind they write (a rerun recording, a PNG screenshot) is replaced. Empty paths are
errors. Each bad case is one error line, exit status 2, no traceback."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("rerun")

from flexsat_gym.cli import main  # noqa: E402


def _run(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:       # argparse's errors
        return exc.code


def _one_line_error(capsys, rc, *words) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error" in lines[0], err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


VIZ = ["viz", "FlexSat-Vibration-v0", "--max-steps", "3"]


@pytest.mark.parametrize("force", [False, True])
def test_viz_never_overwrites_another_file(tmp_path, capsys, force):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    rc = _run([*VIZ, "--out", str(notes), *(["--force"] if force else [])])
    _one_line_error(capsys, rc, "--out", "notes.txt")
    assert notes.read_text() == "my notes\n"


def test_viz_force_replaces_a_recording_only(tmp_path, capsys):
    rec = tmp_path / "rec.rrd"
    assert _run([*VIZ, "--out", str(rec)]) == 0
    first = rec.read_bytes()
    assert first.startswith(b"RRF")
    capsys.readouterr()
    assert _run([*VIZ, "--out", str(rec), "--seed", "5"]) == 2      # exists, no --force
    _one_line_error(capsys, 2, "--force")
    assert rec.read_bytes() == first
    assert _run([*VIZ, "--out", str(rec), "--seed", "5", "--force"]) == 0
    assert rec.read_bytes() != first and rec.read_bytes().startswith(b"RRF")
    fake = tmp_path / "fake.rrd"          # named .rrd, not a recording: never replaced
    fake.write_bytes(b"PK\x03\x04 not a recording")
    capsys.readouterr()
    rc = _run([*VIZ, "--out", str(fake), "--force"])
    _one_line_error(capsys, rc, "not a rerun recording")
    assert fake.read_bytes() == b"PK\x03\x04 not a recording"


def test_viz_force_never_follows_a_link(tmp_path, capsys):
    rec = tmp_path / "rec.rrd"
    assert _run([*VIZ, "--out", str(rec)]) == 0
    link = tmp_path / "link.rrd"
    os.symlink(rec, link)
    first = rec.read_bytes()
    capsys.readouterr()
    rc = _run([*VIZ, "--out", str(link), "--force", "--seed", "3"])
    _one_line_error(capsys, rc, "link.rrd")
    assert rec.read_bytes() == first


def test_viz_default_out_is_not_overwritten(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    default = tmp_path / "flexsat_FlexSat-Vibration-v0_zero_seed0.rrd"
    assert not default.exists()
    assert _run(VIZ) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert len(written) == 1
    path = tmp_path / written[0]
    path.write_text("replaced by the user\n")
    capsys.readouterr()
    rc = _run(VIZ)
    _one_line_error(capsys, rc, "--force")
    assert path.read_text() == "replaced by the user\n"


@pytest.mark.parametrize("argv, word", [
    ([*VIZ, "--out", ""], "expected a file name"),
    ([*VIZ, "--out", "  "], "expected a file name"),
    ([*VIZ, "--policy", ""], "expected a model file or a policy name"),
    (["replay", ""], "expected a file name"),
])
def test_empty_paths_are_errors(argv, word, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, _run(argv), word)
    assert list(tmp_path.iterdir()) == []


def test_screenshots_never_overwrite_without_force(tmp_path, capsys, monkeypatch):
    from flexsat_gym.viz import screenshots

    def no_recording(*a, **k):
        raise AssertionError("recorded although a file it would write exists")

    monkeypatch.setattr(screenshots, "record_task", no_recording)
    png = tmp_path / "viz_slew.png"
    png.write_text("not an image\n")
    for kw in ({}, {"force": True}):
        try:
            rc = screenshots.take_screenshots(["slew"], tmp_path, lambda n, e: None, **kw)
        except TypeError:                # no force keyword at all
            rc = screenshots.take_screenshots(["slew"], tmp_path, lambda n, e: None)
        _one_line_error(capsys, rc, "viz_slew.png")
        assert png.read_text() == "not an image\n"
    png.write_bytes(b"\x89PNG\r\n\x1a\n an earlier screenshot")
    with pytest.raises(AssertionError, match="recorded"):      # --force: a PNG is replaced
        screenshots.take_screenshots(["slew"], tmp_path, lambda n, e: None, force=True)
    capsys.readouterr()
    rc = screenshots.take_screenshots(["slew"], "", lambda n, e: None)
    _one_line_error(capsys, rc, "--out")
