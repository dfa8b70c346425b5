"""No command deletes or hides a file the user did not ask to replace (issue 22, items 2–6):
``--force`` replaces only a run folder this package wrote (its marker inside), never the working
directory, its parents, $HOME or /, never through a symbolic link; a folder being written by
another command stops the second one; config names cannot leave ``--out``; a recording is never
written inside the folder that replaces itself. Each case is one error line, exit status 2, and
leaves every file where it was."""

from __future__ import annotations

import pytest

from flexsat_gym.cli import main
from flexsat_gym.util.run_folder import MARKER, claim


def _one_line(capsys, rc, *words) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _evaluate(out, *extra):
    try:
        return main(["evaluate", "FlexSat-Vibration-v0", "--policy", "zero", "--episodes", "1", "--no-plots",
                     "--out", str(out), *extra])
    except SystemExit as exc:   # refused by the argument parser (an empty value): one line too
        return exc.code


@pytest.mark.parametrize("out", ["", ".", ".."])
def test_force_never_empties_the_working_directory_or_its_parent(tmp_path, monkeypatch, capsys, out):
    cwd = tmp_path / "work"
    cwd.mkdir()
    (cwd / "notes.txt").write_text("mine")
    (tmp_path / "other.txt").write_text("mine too")
    monkeypatch.chdir(cwd)
    _one_line(capsys, _evaluate(out, "--force"), "--out")
    assert (cwd / "notes.txt").read_text() == "mine" and (tmp_path / "other.txt").read_text() == "mine too"


def test_train_force_never_empties_the_working_directory(tmp_path, monkeypatch, capsys):
    pytest.importorskip("stable_baselines3")
    (tmp_path / "notes.txt").write_text("mine")
    monkeypatch.chdir(tmp_path)
    rc = main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out", ".", "--force",
               "--no-progress"])
    _one_line(capsys, rc, "working directory")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_force_replaces_only_a_folder_this_package_wrote(tmp_path, capsys):
    out = tmp_path / "results"
    out.mkdir()
    (out / "precious.txt").write_text("keep")
    _one_line(capsys, _evaluate(out, "--force"), "not a run folder", MARKER)
    assert (out / "precious.txt").read_text() == "keep"


def test_a_symbolic_link_is_refused_before_the_work(tmp_path, capsys):
    target = tmp_path / "target"
    target.mkdir()
    (target / MARKER).write_text("{}")
    (target / "old.txt").write_text("old")
    link = tmp_path / "link"
    link.symlink_to(target)
    _one_line(capsys, _evaluate(link, "--force"), "symbolic link")
    assert (target / "old.txt").read_text() == "old" and link.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]   # no partial folder


def test_a_second_command_on_a_folder_being_written_stops(tmp_path, capsys):
    out = tmp_path / "run"
    with claim(out) as tmp:
        (tmp / "first.txt").write_text("first")
        _one_line(capsys, _evaluate(out), "being written by another flexsat command")
    assert (out / "first.txt").read_text() == "first"


def test_the_recording_is_not_written_inside_the_folder_that_replaces_itself(tmp_path, capsys):
    out = tmp_path / "eval"
    _one_line(capsys, _evaluate(out, "--rerun", str(out / "rec.rrd")), "inside --out")
    assert not out.exists()


@pytest.mark.parametrize("name", ["p/../../../victim", "..", "a b"])
def test_benchmark_agent_names_cannot_leave_out(tmp_path, capsys, name):
    victim = tmp_path / "victim_s0"
    victim.mkdir()
    (victim / "precious.txt").write_text("keep")
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(f"agents:\n  {name!r}: {{algo: ppo}}\nseeds: [0]\n"
                   f"tasks:\n  FlexSat-Vibration-v0: {{timesteps: 64, baselines: [zero]}}\n")
    rc = main(["benchmark", "--config", str(cfg), "--out", str(tmp_path / "b" / "c" / "d")])
    _one_line(capsys, rc, "expected a name of letters")
    assert (victim / "precious.txt").read_text() == "keep"
    assert not (tmp_path / "b").exists()


def test_benchmark_never_adds_to_a_folder_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "precious.txt").write_text("keep")
    cfg = tmp_path / "bench.yaml"
    cfg.write_text("agents: [ppo]\nseeds: [0]\ntasks:\n  FlexSat-Vibration-v0: {timesteps: 0, baselines: [zero]}\n")
    _one_line(capsys, main(["benchmark", "--config", str(cfg), "--out", str(out)]), "not a run folder")
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
