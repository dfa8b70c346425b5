"""Every bad command-line input is one line on stderr, exit status 2, no traceback, and nothing
half-written is left behind (issue cases C1–C8, S9–S12; see docs/reliability.md)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from flexsat_gym.cli import main

UNWRITABLE = "/proc/flexsat_test_out"   # /proc refuses new files, even for root


def _one_line_error(capsys, rc, *words) -> str:
    """rc is 2; stderr is exactly one line, without a traceback, containing ``words``."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error" in lines[0], err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _no_leftovers(folder: Path, keep=()) -> None:
    left = sorted(p.name for p in folder.iterdir() if p.name not in keep)
    assert left == [], left


def _evaluate(*extra):
    return main(["evaluate", "FlexSat-Vibration-v0", "--policy", "zero", "--episodes", "1", "--no-plots",
                 *extra])


# --------------------------------------------------------------------------- C1
def test_c1_binary_config_names_the_file(tmp_path, capsys):
    bad = tmp_path / "binary.yaml"
    bad.write_bytes(bytes(range(128, 256)) * 3)
    rc = _evaluate("--out", str(tmp_path / "o"), "--env-config", str(bad))
    _one_line_error(capsys, rc, "binary.yaml", "UTF-8")
    _no_leftovers(tmp_path, keep=("binary.yaml",))


def test_c1_binary_hyperparameter_file(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    bad = tmp_path / "hp.yml"
    bad.write_bytes(b"\xff\xfe\x00garbage\x80")
    rc = main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "10", "--out",
               str(tmp_path / "o"), "--hyperparams-file", str(bad)])
    _one_line_error(capsys, rc, "hp.yml", "UTF-8")
    _no_leftovers(tmp_path, keep=("hp.yml",))


# --------------------------------------------------------------------------- C2, C3
def test_c2_out_in_an_unwritable_place(capsys):
    rc = _evaluate("--out", UNWRITABLE)
    _one_line_error(capsys, rc, "--out", UNWRITABLE)


def test_c3_out_is_an_existing_file_even_with_force(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep me")
    rc = _evaluate("--out", str(f), "--force")
    _one_line_error(capsys, rc, "is a file")
    assert f.read_text() == "keep me"
    _no_leftovers(tmp_path, keep=("afile",))


def test_c3_train_refuses_before_training(tmp_path, capsys, monkeypatch):
    """The check comes before any work: training would raise here."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    def boom(*a, **k):
        raise AssertionError("training started")

    monkeypatch.setattr(PPO, "learn", boom)
    f = tmp_path / "afile"
    f.write_text("")
    rc = main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out", str(f),
               "--force", "--no-progress"])
    _one_line_error(capsys, rc, "is a file")
    _no_leftovers(tmp_path, keep=("afile",))


# --------------------------------------------------------------------------- C4
def test_c4_corrupt_normaliser_beside_a_model(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "run"
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--seed", "0",
                 "--out", str(run), "--hyperparams", "n_envs:2", "n_steps:32", "batch_size:32", "n_epochs:1",
                 "normalize:true", "--eval-every", "64", "--eval-episodes", "1", "--checkpoint-every", "0",
                 "--no-progress"]) == 0
    capsys.readouterr()
    stats = [p for p in run.iterdir() if p.name.startswith("vecnormalize")]
    assert stats, sorted(p.name for p in run.iterdir())
    for p in stats:
        p.write_bytes(os.urandom(200))
    rc = main(["evaluate", "FlexSat-Vibration-v0", "--policy", str(run), "--episodes", "1",
               "--out", str(tmp_path / "ev"), "--no-plots"])
    _one_line_error(capsys, rc)
    assert not (tmp_path / "ev").exists() and not list(tmp_path.glob(".*partial*"))


# --------------------------------------------------------------------------- C5
def test_c5_unwritable_rerun_leaves_no_out_folder(tmp_path, capsys):
    pytest.importorskip("rerun")
    out = tmp_path / "o"
    rc = _evaluate("--out", str(out), "--rerun", UNWRITABLE + ".rrd")
    _one_line_error(capsys, rc, "--rerun")
    _no_leftovers(tmp_path)


def test_c5_rerun_onto_a_folder(tmp_path, capsys):
    (tmp_path / "dir.rrd").mkdir()
    rc = _evaluate("--out", str(tmp_path / "o"), "--rerun", str(tmp_path / "dir.rrd"))
    _one_line_error(capsys, rc, "is a folder")
    _no_leftovers(tmp_path, keep=("dir.rrd",))


# --------------------------------------------------------------------------- C6
@pytest.mark.parametrize("argv", [["envs", "FlexSat-Nope-v0"], ["viz", "FlexSat-Nope-v0", "--out", "X"]])
def test_c6_unknown_env_id(argv, tmp_path, capsys, monkeypatch):
    if argv[0] == "viz":
        pytest.importorskip("rerun")
        argv = [*argv[:-1], str(tmp_path / "x.rrd")]
    rc = main(argv)
    _one_line_error(capsys, rc, "FlexSat-Nope")
    _no_leftovers(tmp_path)


# --------------------------------------------------------------------------- C7
@pytest.mark.parametrize("where", ["unwritable", "folder"])
def test_c7_viz_out(where, tmp_path, capsys):
    pytest.importorskip("rerun")
    out = UNWRITABLE + ".rrd" if where == "unwritable" else str(tmp_path)
    rc = main(["viz", "FlexSat-Vibration-v0", "--max-steps", "2", "--out", out])
    _one_line_error(capsys, rc, "--out")
    _no_leftovers(tmp_path)


# --------------------------------------------------------------------------- C8, S10
def _recording(tmp_path) -> Path:
    pytest.importorskip("rerun")
    good = tmp_path / "good.rrd"
    assert main(["viz", "FlexSat-Vibration-v0", "--max-steps", "3", "--out", str(good)]) == 0
    return good


@pytest.mark.parametrize("kind", ["empty", "random", "truncated"])
@pytest.mark.parametrize("mode", ["--info", "--verify"])
def test_c8_s10_replay_of_a_broken_file(kind, mode, tmp_path, capsys):
    good = _recording(tmp_path)
    data = good.read_bytes()
    bad = tmp_path / f"{kind}.rrd"
    bad.write_bytes({"empty": b"", "random": os.urandom(1000), "truncated": data[: len(data) // 2]}[kind])
    capsys.readouterr()
    rc = main(["replay", str(bad), mode])
    _one_line_error(capsys, rc, bad.name)


def test_s10_verify_passes_a_good_file(tmp_path, capsys):
    good = _recording(tmp_path)
    capsys.readouterr()
    assert main(["replay", str(good), "--verify"]) == 0
    assert "verified" in capsys.readouterr().out


# --------------------------------------------------------------------------- S9
@pytest.mark.parametrize("flag, value", [("--pointing-tol-deg", "nan"), ("--pointing-tol-deg", "inf"),
                                         ("--energy-tol-j", "nan"), ("--energy-tol-j", "-1")])
def test_s9_nan_tolerances(flag, value, tmp_path, capsys):
    rc = _evaluate("--out", str(tmp_path / "o"), flag, value)
    _one_line_error(capsys, rc, flag)
    _no_leftovers(tmp_path)


# --------------------------------------------------------------------------- S11, S12
def test_s11_interrupt_before_the_first_save(tmp_path, capsys, monkeypatch):
    pytest.importorskip("stable_baselines3")
    import flexsat_gym.envs.sb3 as sb3

    def interrupted(*a, **k):   # Ctrl-C while the envs are being built
        raise KeyboardInterrupt

    monkeypatch.setattr(sb3, "make_sb3_vec_env", interrupted)
    out = tmp_path / "run"
    rc = main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out", str(out),
               "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 130 and "before anything was saved" in err and "saved the interrupted run" not in err, err
    _no_leftovers(tmp_path)


def test_s12_negative_checkpoint_interval(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    rc = main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out",
               str(tmp_path / "o"), "--checkpoint-every", "-1"])
    _one_line_error(capsys, rc, "--checkpoint-every")
    _no_leftovers(tmp_path)


def test_s12_resume_on_another_env_names_both(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "vib"
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out", str(run),
                 "--hyperparams", "n_envs:2", "n_steps:32", "batch_size:32", "n_epochs:1", "--eval-every", "64",
                 "--eval-episodes", "1", "--checkpoint-every", "32", "--no-progress"]) == 0
    assert json.loads((run / "run.json").read_text())["env_id"] == "FlexSat-Vibration-v0"
    capsys.readouterr()
    ckpt = sorted((run / "checkpoints").glob("rl_model_*_steps.zip"))[0]
    for resume in (run, ckpt):
        rc = main(["train", "FlexSat-Slew-v0", "--algo", "ppo", "--timesteps", "64", "--out",
                   str(tmp_path / "slew"), "--resume", str(resume), "--no-progress"])
        _one_line_error(capsys, rc, "FlexSat-Vibration-v0", "FlexSat-Slew-v0")
    _no_leftovers(tmp_path, keep=("vib",))


# --------------------------------------------------------------------------- other commands
@pytest.mark.parametrize("argv, word", [
    (["physics", "--duration", "nan"], "--duration"),
    (["physics", "--modes", "0"], "--modes"),
    (["envs", "FlexSat-Slew-v0", "--config", "/nonexistent/x.yaml"], "x.yaml"),
])
def test_other_bad_inputs(argv, word, capsys):
    rc = main(argv)
    _one_line_error(capsys, rc, word)


@pytest.mark.parametrize("argv, word", [
    (["evaluate", "FlexSat-Vibration-v0", "--policy", "zero", "--out", "o", "--seed", "x"], "--seed"),
    (["viz", "FlexSat-Vibration-v0", "--episodes", "0"], "--episodes"),
    (["run", "--seeds", "x"], "--seeds"),
    (["physics", "--nope"], "--nope"),
])
def test_argument_errors_are_one_line_too(argv, word, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    _one_line_error(capsys, exc.value.code, word, "--help")


def test_multi_line_library_messages_are_joined(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    rc = main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path / "o"),
               "--hyperparams", "learning_rate:[1"])
    _one_line_error(capsys, rc, "--hyperparams")
