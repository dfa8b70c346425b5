"""Run folders (flexsat_gym.util.run_folder): a command replaces only a folder it wrote, never
the working directory, its parents, $HOME or /, never through a symbolic link, and never a
folder another command is writing or has written meanwhile; config names cannot leave --out."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from flexsat_gym.util import run_folder
from flexsat_gym.util.run_folder import MARKER, RunFolderError, check_name, child, claim, is_run_folder


def _make_run(out: Path, text: str = "1") -> None:
    with claim(out) as tmp:
        (tmp / "result.txt").write_text(text)


def test_a_claimed_folder_holds_the_results_and_the_marker(tmp_path):
    out = tmp_path / "run"
    _make_run(out)
    assert (out / "result.txt").read_text() == "1"
    assert is_run_folder(out) and (out / MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]     # no partial folder, no lock left


def test_force_replaces_a_run_folder_of_this_package(tmp_path):
    out = tmp_path / "run"
    _make_run(out, "old")
    with claim(out, force=True) as tmp:
        (tmp / "result.txt").write_text("new")
    assert (out / "result.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_existing_folder_needs_force(tmp_path):
    out = tmp_path / "run"
    _make_run(out)
    with pytest.raises(RunFolderError, match="exists; choose another --out or pass --force"):
        _make_run(out)


def test_force_never_replaces_a_folder_this_package_did_not_write(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "precious.txt").write_text("keep")
    with pytest.raises(RunFolderError, match="not a run folder of this package"):
        with claim(out, force=True):
            pass
    assert (out / "precious.txt").read_text() == "keep"


@pytest.mark.parametrize("where", ["", ".", "..", "cwd-parent-of-parent", "home", "/"])
def test_force_never_replaces_the_cwd_its_parents_home_or_root(tmp_path, monkeypatch, where):
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    (cwd / MARKER).write_text("{}")          # even a marked one
    (tmp_path / "a" / MARKER).write_text("{}")
    monkeypatch.chdir(cwd)
    home = tmp_path / "home"
    home.mkdir()
    (home / MARKER).write_text("{}")
    monkeypatch.setenv("HOME", str(home))
    out = {"cwd-parent-of-parent": str(tmp_path), "home": str(home)}.get(where, where)
    with pytest.raises(RunFolderError):
        run_folder.check_out(out, force=True)
    assert (cwd / MARKER).exists() and (home / MARKER).exists()


def test_a_symbolic_link_is_refused_before_any_work(tmp_path):
    target = tmp_path / "target"
    _make_run(target)
    link = tmp_path / "link"
    link.symlink_to(target)
    worked = []
    with pytest.raises(RunFolderError, match="symbolic link"):
        with claim(link, force=True):
            worked.append(1)
    assert worked == [] and (target / "result.txt").exists()


def test_a_second_command_on_the_same_out_stops_at_once(tmp_path):
    out = tmp_path / "run"
    with claim(out) as tmp:
        (tmp / "result.txt").write_text("first")
        with pytest.raises(RunFolderError, match="being written by another flexsat command"):
            with claim(out):
                pass
    assert (out / "result.txt").read_text() == "first"


def test_a_folder_that_appears_while_working_is_not_deleted_without_force(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RunFolderError, match="exists"):
        with claim(out) as tmp:
            (tmp / "result.txt").write_text("late")
            out.mkdir()                                 # another process finished first
            (out / "result.txt").write_text("early")
    assert (out / "result.txt").read_text() == "early"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_an_error_leaves_nothing_behind(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyError):
        with claim(out) as tmp:
            (tmp / "half.txt").write_text("x")
            raise KeyError("boom")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["p/../../../victim", "..", ".", "a/b", "", "x y", 5, None, "a\\b"])
def test_config_names_are_identifiers(name):
    with pytest.raises(ValueError, match="expected a name of letters"):
        check_name(name, "agents[0].name")


def test_child_stays_inside_its_folder(tmp_path):
    assert child(tmp_path, "ppo_s0") == tmp_path / "ppo_s0"
    with pytest.raises(ValueError):
        child(tmp_path, "..", "victim")
    assert not os.path.exists(tmp_path.parent / "victim")
