"""Smoke training runs (a few hundred steps) through the real CLI: artefacts, reload, resume,
Ctrl-C, observation-space mismatch, a tiny benchmark."""

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from flexsat_gym.cli import main  # noqa: E402

TINY = {
    "ppo": ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"],
    "sac": ["n_envs:2", "learning_starts:64", "batch_size:32", "gradient_steps:1", "buffer_size:2000"],
    "td3": ["n_envs:2", "learning_starts:64", "batch_size:32", "gradient_steps:1", "buffer_size:2000"],
    "recurrent_ppo": ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1",
                      "policy_kwargs:{net_arch: [16], lstm_hidden_size: 8}"],
    "tqc": ["n_envs:2", "learning_starts:64", "batch_size:32", "gradient_steps:1", "buffer_size:2000",
            "policy_kwargs:{net_arch: [32, 32], n_critics: 2, n_quantiles: 5}", "top_quantiles_to_drop_per_net:1"],
}
ARTEFACTS = ("model.zip", "vecnormalize.npz", "config.yaml", "command.txt", "run.json", "eval_log.csv",
             "monitor.csv", "logs/progress.csv")


def _train(out, algo="ppo", steps=256, extra=(), env="FlexSat-Vibration-v0"):
    return main(["train", env, "--algo", algo, "--timesteps", str(steps), "--seed", "1", "--out", str(out),
                 "--hyperparams", *TINY[algo], *extra, "--eval-every", "128", "--eval-episodes", "1",
                 "--checkpoint-every", "128", "--no-progress"])


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "recurrent_ppo", "tqc"])
def test_smoke_training_writes_and_reloads(algo, tmp_path, capsys):
    out = tmp_path / f"{algo}_run"
    assert _train(out, algo) == 0, capsys.readouterr().err
    for f in ARTEFACTS:
        assert (out / f).exists(), f
    assert list((out / "checkpoints").glob("rl_model_*_steps.zip"))
    assert list((out / "checkpoints").glob("rl_model_vecnormalize_*_steps.npz"))
    run = json.loads((out / "run.json").read_text())
    assert run["algo"] == algo and run["seed"] == 1 and run["status"] == "completed"
    assert run["trained_timesteps"] >= 256 and run["wall_time_s"] > 0 and "CPU" in run["hardware"]
    cmd = (out / "command.txt").read_text()
    assert cmd.startswith(f"flexsat train FlexSat-Vibration-v0 --algo {algo} --timesteps 256 --seed 1 --out {out}")
    assert "n_envs:2" in cmd and "# process command line:" in cmd
    assert len((out / "eval_log.csv").read_text().strip().splitlines()) >= 3     # header + >= 2 points
    assert not list(tmp_path.glob(".*partial*"))
    ev = tmp_path / f"{algo}_eval"
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", str(out / "model.zip"), "--episodes", "2",
                 "--out", str(ev), "--no-plots"]) == 0
    m = json.loads((ev / "metrics.json").read_text())
    assert m["policy"] == algo and m["episodes"] == 2
    # a checkpoint evaluates too (its own normalisation statistics)
    ckpt = sorted((out / "checkpoints").glob("rl_model_*_steps.zip"))[0]
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", str(ckpt), "--episodes", "1",
                 "--out", str(tmp_path / "ckpt_eval"), "--no-plots"]) == 0


def test_resume_residual_and_observation_mismatch(tmp_path, capsys):
    out = tmp_path / "res"
    assert _train(out, extra=["residual:pd", "action_scale:0.2"]) == 0
    ckpt = sorted((out / "checkpoints").glob("rl_model_*_steps.zip"))[-1]
    out2 = tmp_path / "res2"
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "128", "--out", str(out2),
                 "--resume", str(ckpt), "--hyperparams", *TINY["ppo"], "residual:pd", "action_scale:0.2",
                 "--eval-every", "128", "--eval-episodes", "1", "--no-progress"]) == 0
    run = json.loads((out2 / "run.json").read_text())
    assert run["resume"] == str(ckpt) and run["total_timesteps"] > run["trained_timesteps"]
    # the residual policy on PD: a fresh policy adds little to PD, so it is close to PD's return
    ev = tmp_path / "ev"
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", str(out2), "--episodes", "2", "--out", str(ev),
                 "--no-plots"]) == 0
    assert json.loads((ev / "metrics.json").read_text())["policy"] == "ppo+residual_pd(x0.2)"
    zero = tmp_path / "zero"
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", "zero", "--episodes", "2", "--out", str(zero),
                 "--no-plots"]) == 0
    assert json.loads((ev / "metrics.json").read_text())["mean_return"] > \
        json.loads((zero / "metrics.json").read_text())["mean_return"]
    capsys.readouterr()
    # a model trained with another observation layout (true state appended) on the default env
    other = tmp_path / "full_state"
    assert _train(other, steps=128, extra=["env_kwargs:{sensors: {include_true_state: true}}"]) == 0
    bad = tmp_path / "bad"
    assert main(["evaluate", "FlexSat-Vibration-v0", "--policy", str(other / "model.zip"), "--episodes", "1",
                 "--out", str(bad)]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert "observation-space mismatch" in err and not bad.exists()
    assert main(["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--out",
                 str(tmp_path / "bad2"), "--resume", str(other), "--hyperparams", *TINY["ppo"]]) == 2
    assert "mismatch" in capsys.readouterr().err
    assert not (tmp_path / "bad2").exists() and not list(tmp_path.glob(".*partial*"))


def test_ctrl_c_saves_the_model(tmp_path, monkeypatch, capsys):
    from stable_baselines3 import PPO

    original = PPO.learn

    def learn(self, total_timesteps, callback=None, **kw):
        original(self, 64, callback=callback, **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(PPO, "learn", learn)
    out = tmp_path / "int"
    assert _train(out, steps=10_000) == 130
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "interrupted" and (out / "model.zip").exists() and (out / "vecnormalize.npz").exists()
    assert "interrupted" in capsys.readouterr().err


def test_failed_run_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "fail"
    assert _train(out, extra=["env_kwargs:{sensors: {nonsense: 1}}"]) == 2
    assert "env_kwargs" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_tiny_benchmark(tmp_path, capsys):
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(
        "agents:\n  ppo: {algo: ppo, eval_every: 128}\nseeds: [0]\n"
        "tasks:\n  FlexSat-Vibration-v0:\n    timesteps: {ppo: 128}\n    baselines: [zero, pd]\n"
        "eval: {episodes: 1, seed: 5}\ntrain: {eval_episodes: 1}\n"
        "hyperparams: {ppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 1}}\njobs: 1\n")
    out = tmp_path / "bench"
    assert main(["benchmark", "--config", str(cfg), "--out", str(out)]) == 0, capsys.readouterr().err
    md = (out / "results.md").read_text()
    assert "| vibration | ppo |" in md and "| vibration | pd |" in md and "CPU cores" in md
    assert (out / "learning_curves_vibration.png").exists()
    res = json.loads((out / "results.json").read_text())
    assert {r["policy"] for r in res["results"]} == {"ppo", "zero", "pd", "oracle"}
    # every row is normalised on the same episode: zero = 0, the oracle = 100, privileged
    by = {r["policy"]: r["metrics"] for r in res["results"]}
    assert by["zero"]["normalized_score"] == 0.0 and abs(by["oracle"]["normalized_score"] - 100.0) < 1e-9
    assert by["oracle"]["privileged"] is True and by["pd"]["privileged"] is False
    assert by["ppo"]["oracle_return"] == by["pd"]["oracle_return"] == by["oracle"]["mean_return"]
    assert "| vibration | oracle (privileged" in md
    # the statistics: pd is the fair bar; one training seed gives no interval, and says so
    st = res["statistics"]["tasks"]["FlexSat-Vibration-v0"]
    assert st["fair_bar"]["policy"] == "pd" and st["policies"]["ppo"]["note"] == "interval needs ≥ 2 seeds"
    assert "interval needs ≥ 2 seeds" in md and "fair bar `pd`" in md
    assert by["ppo"]["policy_ms_per_step"]["mean"] > 0 and (out / "performance_profile_vibration.png").exists()
    assert [r["from_scratch"] for r in res["results"] if r["policy"] in ("ppo", "pd")] == [True, False]
    assert all((Path(r["run"]) / "model.zip").exists() for r in res["results"] if r["seed"] is not None)
    # a second call reuses the completed run
    assert main(["benchmark", "--config", str(cfg), "--out", str(out)]) == 0


def test_main_job_small_budget(tmp_path, capsys):
    """`flexsat run` (the README's first command) end to end with a tiny budget."""
    out = tmp_path / "main"
    assert main(["run", "--timesteps", "64", "--ars-timesteps", "1", "--seeds", "0", "--episodes", "1",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"report: {out / 'report.md'}" in printed
    md = (out / "report.md").read_text()
    task = "vibrationratelimited"
    assert "ppo, ars_residual_lqg on FlexSat-VibrationRateLimited-v0" in md and f"| {task} | pd |" in md
    assert "**`ars_residual_lqg`** (1 steps per seed" in md and "- `ars_residual_lqg` " in md
    assert (out / "runs" / f"{task}_ars_residual_lqg_s0" / "model.zip").exists()
    assert f"| {task} | lqg |" in md and f"| {task} | oracle (privileged" in md
    assert "Normalised score" in md and "actuator-aware LQG" in md and str(tmp_path / ".main") not in md
    assert (out / "learning_curves_vibrationratelimited.png").exists()
    assert (out / "eval" / "vibrationratelimited_ppo_s0" / "timeseries.png").exists()
    assert not list(tmp_path.glob(".*partial*"))
