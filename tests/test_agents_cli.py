"""`flexsat train|evaluate|benchmark|run --help` and the bad-input errors (no training here)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from flexsat_gym.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("cmd, words", [
    ("train", ["--algo", "--timesteps", "--hyperparams", "--resume", "vecnormalize.npz", "Ctrl-C"]),
    ("evaluate", ["--policy", "--episodes", "metrics.json", "--pointing-tol-deg", "--energy-tol-j", "--rerun"]),
    ("benchmark", ["--config", "results.md", "learning_curves"]),
    ("run", ["--timesteps", "report", "15 minutes"]),
])
def test_help(cmd, words, capsys):
    with pytest.raises(SystemExit) as exc:
        main([cmd, "--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    for w in words:
        assert w in out, (cmd, w)


@pytest.mark.parametrize("script", ["train", "evaluate", "benchmark"])
def test_scripts_help(script):
    r = subprocess.run([sys.executable, str(ROOT / "agents" / f"{script}.py"), "--help"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"flexsat {script}" in r.stdout


def _err(capsys):
    return " ".join(capsys.readouterr().err.split())


def test_unknown_env_id(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "FlexSat-Vibraton-v0", "--algo", "ppo", "--timesteps", "10", "--out", str(out)]) == 2
    err = _err(capsys)
    assert "unknown env id 'FlexSat-Vibraton-v0'" in err and "did you mean 'FlexSat-Vibration-v0'" in err
    assert main(["evaluate", "FlexSat-Slw-v0", "--policy", "pd", "--out", str(out)]) == 2
    assert "did you mean 'FlexSat-Slew-v0'" in _err(capsys)
    assert main(["train", "CartPole-v1", "--algo", "ppo", "--out", str(out)]) == 2
    assert "not a FlexSat env" in _err(capsys)
    assert list(tmp_path.iterdir()) == []


def test_unknown_algo_and_policy(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppp", "--timesteps", "10", "--out", str(out)]) == 2
    assert "unknown algorithm 'ppp'" in (e := _err(capsys)) and "did you mean 'ppo'" in e
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", "lqgg", "--out", str(out)]) == 2
    assert "did you mean 'lqg'" in _err(capsys)
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", str(tmp_path / "nope.zip"), "--out", str(out)]) == 2
    assert "no such model file" in _err(capsys)
    assert list(tmp_path.iterdir()) == []


def test_malformed_hyperparams_file(tmp_path, capsys):
    f = tmp_path / "ppo.yml"
    f.write_text("default:\n  n_envs: 4\n  gamma: [0.99\n")
    out = tmp_path / "run"
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "10", "--out", str(out),
                 "--hyperparams-file", str(f)]) == 2
    err = _err(capsys)
    assert f"{f}:" in err and "malformed YAML" in err
    assert not out.exists()


def test_unknown_hyperparameter_names_file_and_line(tmp_path, capsys):
    f = tmp_path / "ppo.yml"
    f.write_text("default:\n  n_envs: 4\n\nFlexSat-Vibration-v0:\n  learning_rat: 1.0e-3\n")
    out = tmp_path / "run"
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "10", "--out", str(out),
                 "--hyperparams-file", str(f)]) == 2
    err = _err(capsys)
    assert f"{f}:5" in err and "learning_rat" in err and "did you mean 'learning_rate'" in err
    f.write_text("default:\n  n_envs: 4\nFlexSat-Vibraton-v0:\n  gamma: 0.9\n")
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--out", str(out), "--hyperparams-file",
                 str(f)]) == 2
    assert f"{f}:3" in (e := _err(capsys)) and "did you mean 'FlexSat-Vibration-v0'" in e
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "10", "--out", str(out),
                 "--hyperparams", "n_stepz:64"]) == 2
    assert "did you mean 'n_steps'" in _err(capsys)
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "10", "--out", str(out),
                 "--hyperparams", "n_steps"]) == 2
    assert "expected KEY:VALUE" in _err(capsys)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["ppo.yml"]


def test_repository_hyperparameter_files_are_valid():
    from flexsat_gym.agents.flexsat_envs import flexsat_env_ids
    from flexsat_gym.agents.hyperparams import resolve_hyperparams

    for algo in ("ppo", "sac", "td3", "recurrent_ppo", "tqc", "ars"):
        for env_id in flexsat_env_ids():
            hp = resolve_hyperparams(algo, env_id, ROOT / "configs" / "hyperparams" / f"{algo}.yml")
            assert hp["n_envs"] >= 1 and hp["n_timesteps"] >= 1


def test_benchmark_config_errors(tmp_path, capsys):
    f = tmp_path / "bench.yaml"
    f.write_text("agents: [ppo]\nseeds: [0]\ntasks:\n  FlexSat-Vibration-v0:\n    timestep: 100\n")
    out = tmp_path / "b"
    assert main(["benchmark", "--config", str(f), "--out", str(out)]) == 2
    assert f"{f}:5" in (e := _err(capsys)) and "did you mean 'timesteps'" in e
    f.write_text("agents: [ppo, dqn]\ntasks:\n  FlexSat-Vibration-v0: {timesteps: 10}\n")
    assert main(["benchmark", "--config", str(f), "--out", str(out)]) == 2
    assert "unknown algorithm 'dqn'" in _err(capsys)
    f.write_text("tasks: {FlexSat-Vibration-v0: {timesteps: 10}\n")
    assert main(["benchmark", "--config", str(f), "--out", str(out)]) == 2
    assert "malformed YAML" in _err(capsys)
    f.write_text("tasks:\n  FlexSat-Vibration-v0:\n    baselines: [pd, lqrr]\n")
    assert main(["benchmark", "--config", str(f), "--out", str(out)]) == 2
    assert "did you mean 'lqr'" in _err(capsys)
    assert not out.exists()


def test_repository_benchmark_config_is_valid():
    from flexsat_gym.agents.benchmark import load_benchmark_config

    cfg = load_benchmark_config(ROOT / "configs" / "benchmark.yaml")
    assert set(cfg["tasks"]) == {"FlexSat-VibrationRateLimited-v0", "FlexSat-Slew-v0",
                                 "FlexSat-VibrationRateLimitedRandomized-v0", "FlexSat-ThrusterVibration-v0",
                                 "FlexSat-ThrusterSlew-v0"}
    for classical_only in ("FlexSat-Slew-v0", "FlexSat-ThrusterVibration-v0", "FlexSat-ThrusterSlew-v0"):
        assert not any(cfg["tasks"][classical_only]["timesteps"].values())
    learned = cfg["tasks"]["FlexSat-VibrationRateLimitedRandomized-v0"]["timesteps"]
    assert {k for k, v in learned.items() if v} == {"ars_residual_lqg"}
    assert all("lqg" in t["baselines"] for t in cfg["tasks"].values()) and len(cfg["seeds"]) >= 3


def test_baselines_through_evaluate(tmp_path, capsys):
    for task, policy in (("FlexSat-Vibration-v0", "zero"), ("FlexSat-Vibration-v0", "pd"),
                         ("FlexSat-Vibration-v0", "lqr"), ("FlexSat-Vibration-v0", "lqg"),
                         ("FlexSat-Slew-v0", "shaped")):
        out = tmp_path / f"{task}_{policy}"
        assert main(["evaluate", task, "--policy", policy, "--episodes", "2", "--seed", "3", "--out", str(out),
                     "--no-plots" if policy != "pd" else "--force", "--no-normalize"]) == 0, _err(capsys)
        m = json.loads((out / "metrics.json").read_text())
        for k in ("mean_return", "std_return", "episodes", "mean_settling_time_s", "rms_pointing_error_rad",
                  "peak_root_strain", "rms_torque_nm", "per_episode"):
            assert k in m
        assert m["episodes"] == 2 and len(m["per_episode"]) == 2
        assert [r["seed"] for r in m["per_episode"]] == [3, 4]
        assert (out / "episodes.csv").exists() and (out / "timeseries.npz").exists()
        if policy == "zero":
            assert m["rms_torque_nm"] == 0.0
        if policy == "pd":
            assert (out / "timeseries.png").stat().st_size > 1000
    # the LQR baseline is better than no control (the vibration task is damped by it)
    zero = json.loads((tmp_path / "FlexSat-Vibration-v0_zero" / "metrics.json").read_text())
    lqr = json.loads((tmp_path / "FlexSat-Vibration-v0_lqr" / "metrics.json").read_text())
    assert lqr["mean_return"] > zero["mean_return"]
    # existing folder without --force: error, nothing changed
    out = tmp_path / "FlexSat-Vibration-v0_zero"
    before = (out / "metrics.json").read_text()
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", "zero", "--episodes", "1", "--out", str(out)]) == 2
    assert "exists" in _err(capsys) and (out / "metrics.json").read_text() == before


def test_evaluate_matches_the_single_env():
    """Episode i of evaluate (batched) is the single env reset with seed S+i."""
    import gymnasium as gym

    from flexsat_gym.agents.evaluate import EvalSpec, evaluate
    from flexsat_gym.control import make_baseline

    m = evaluate(EvalSpec("FlexSat-Vibration-v0", "pd", episodes=2, seed=7, normalize=False))
    env = gym.make("FlexSat-Vibration-v0")
    pol = make_baseline("pd", env)
    obs, _ = env.reset(seed=8)
    ret, done, start = 0.0, False, True
    while not done:
        a, _ = pol.predict(obs, episode_start=start)
        start = False
        obs, r, te, tr, _ = env.step(a)
        ret += r
        done = te or tr
    assert m["per_episode"][1]["return"] == pytest.approx(ret, rel=1e-6)
