"""The batched training path: hyperparameters the algorithm would ignore are errors (one line on
the command line), the shipped PPO defaults train from the native vector env and load back,
and ``flexsat bench --part train`` (its argument errors, and a tiny run printing its rows; no
timing is asserted)."""

from __future__ import annotations

import json
import math
import re
import shutil
import zipfile

import pytest
from _need import need

from flexsat_gym.agents.errors import AgentsError
from flexsat_gym.agents.hyperparams import check_combination, resolve_hyperparams
from flexsat_gym.cli import main

ENV = "FlexSat-VibrationRateLimited-v0"


@pytest.mark.parametrize("algo, hp, words", [
    ("ppo", {"noise_type": "normal"}, ["noise_type", "ppo", "ignore"]),
    ("ars", {"noise_std": 0.1}, ["noise_std", "ars"]),
    ("sac", {"noise_std": 0.1}, ["noise_std", "noise_type"]),
    ("ppo", {"n_envs": 2, "n_steps": 16, "batch_size": 64}, ["batch_size", "<= n_steps x n_envs = 32", "64"]),
    ("recurrent_ppo", {"n_envs": 1, "n_steps": 1}, ["n_steps x n_envs", ">= 2"]),
])
def test_values_the_algorithm_would_ignore_are_errors(algo, hp, words):
    with pytest.raises(AgentsError) as exc:
        check_combination(algo, hp)
    for w in words:
        assert w in str(exc.value)


def test_values_it_uses_pass():
    check_combination("ppo", {"n_envs": 2, "n_steps": 16, "batch_size": 32})
    check_combination("td3", {"noise_type": "normal", "noise_std": 0.1})
    check_combination("sac", {})


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc", "recurrent_ppo", "ars"])
def test_shipped_files_are_consistent_for_every_env(algo):
    need("stable_baselines3")
    from flexsat_gym.agents.flexsat_envs import flexsat_env_ids

    for env_id in flexsat_env_ids():
        hp = resolve_hyperparams(algo, env_id)      # runs check_combination
        assert hp["n_envs"] >= 1


@pytest.mark.parametrize("override, word", [
    (["noise_type:normal"], "noise_type"),
    (["n_envs:2", "n_steps:16", "batch_size:64"], "batch_size"),
])
def test_train_cli_one_line(tmp_path, capsys, override, word):
    need("stable_baselines3")
    rc = main(["train", ENV, "--algo", "ppo", "--timesteps", "64", "--no-progress", "--out", str(tmp_path / "o"),
               "--hyperparams", *override])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and err.startswith("flexsat train: error:") and word in err
    assert not (tmp_path / "o").exists()


def test_default_ppo_trains_on_the_batched_env_and_loads(tmp_path, capsys):
    """The shipped ppo.yml (many envs, short rollouts, large minibatches): one update, then the
    model loads through agents.policies and acts."""
    need("stable_baselines3")
    import numpy as np
    import torch

    from flexsat_gym.agents.policies import load_trained
    from flexsat_gym.agents.train import TrainSpec, train

    hp = resolve_hyperparams("ppo", ENV)
    one = hp["n_envs"] * hp["n_steps"]
    assert hp["n_envs"] >= 256 and hp["batch_size"] >= 1024     # the batched settings
    r = train(TrainSpec(ENV, "ppo", one, 0, tmp_path / "run", hyperparams={"n_epochs": 1}, progress=False,
                        quiet=True, checkpoint_every=0, eval_every=10**9, eval_episodes=1))
    assert r["n_envs"] == hp["n_envs"] and r["trained_timesteps"] == one
    assert math.isfinite(r["final_eval"]["mean_return"])
    import gymnasium as gym

    env = gym.make(ENV)
    pol = load_trained(tmp_path / "run", env=env)
    obs, _ = env.reset(seed=0)
    act, _ = pol.predict(obs)
    assert np.all(np.isfinite(act)) and np.shape(act) == (3,) and np.all(np.abs(act) <= 1)
    # moved out of its run folder: SB3 pickled policy_kwargs (a ReLU class); the loader reads
    # the entry's readable keys and activation name instead, and acts the same
    bare = tmp_path / "bare"
    bare.mkdir()
    for name in ("model.zip", "vecnormalize.npz"):
        shutil.copy(tmp_path / "run" / name, bare / name)
    moved = load_trained(bare / "model.zip", "ppo", env=env)
    assert isinstance(moved.model.policy.mlp_extractor.policy_net[1], torch.nn.ReLU)
    np.testing.assert_allclose(moved.predict(obs)[0], act, rtol=0, atol=1e-6)
    env.close()


def test_an_unknown_class_in_policy_kwargs_is_refused(tmp_path):
    """A readable ``activation_fn`` that names no known activation (or another object) is not
    guessed: one error naming the key."""
    need("stable_baselines3")
    from flexsat_gym.agents.policies import load_model

    z = tmp_path / "m.zip"
    data = {"policy_kwargs": {":type:": "<class 'dict'>", ":serialized:": "gARLAC4=", "net_arch": [8],
                              "activation_fn": "<class 'os.system'>"}}
    with zipfile.ZipFile(z, "w") as f:
        f.writestr("data", json.dumps(data))
    with pytest.raises(AgentsError, match=r"policy_kwargs\.activation_fn"):
        load_model(z, "ppo")


@pytest.mark.parametrize("args, word", [
    ("--algos foo", "--algos"), ("--algos ars", "--algos"), ("--env FlexSat-Nope-v0", "--env"),
    ("--utd 0", "--utd"), ("--utd x", "--utd"), ("--updates 0", "--updates"), ("--seconds nan", "--seconds"),
    ("--bogus", "unrecognized"), ("'", "--train-args"), ("--offpolicy-envs 0", "--offpolicy-envs"),
])
def test_bench_train_args_one_line(capsys, args, word):
    rc = main(["bench", "--part", "train", f"--train-args={args}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and err.startswith("flexsat bench: error:") and word in err


def test_bench_train_tiny_run_prints_every_row(capsys):
    """A very short run: the rows are there with positive, finite rates and ratios."""
    need("stable_baselines3")
    need("sb3_contrib")
    rc = main(["bench", "--part", "train", "--train-args",
               "--algos ppo tqc --offpolicy-envs 8 --utd 1/8 --updates 1 --seconds 0 --chunk 8 --peer-steps 64 "
               "--no-zoo-pendulum"])
    out = capsys.readouterr().out
    assert rc == 0
    rows = [line for line in out.splitlines() if line.startswith("| ") and "---" not in line][1:]
    names = [r.split(" | ")[0] for r in rows]
    assert len(rows) == 4, out
    assert "ppo.yml" in names[1] and "TQC, 1 env" in names[2] and "(UTD 1/8)" in names[3]
    for r in rows[1:]:
        cells = r.strip("| ").split(" | ")
        rate, ratio = float(cells[1].replace(",", "")), float(cells[4])
        assert rate > 0 and math.isfinite(rate) and ratio > 0
    assert re.search(r"load average \(1, 5, 15 min\) [0-9.]+ [0-9.]+ [0-9.]+", out)
