"""The one policy loader (flexsat_gym.agents.policies): `flexsat viz` and `flexsat evaluate`
run the same trained policy (issue 10, failure 8), and nothing executes from a file a user was
sent (issue 11, P1-P4): every crafted file below would run `touch MARKER` if unpickled or
evaluated."""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from flexsat_gym.agents.errors import AgentsError  # noqa: E402
from flexsat_gym.agents.policies import load_trained, parse_policy_kwargs  # noqa: E402

ENV = "FlexSat-Vibration-v0"


class _Payload:
    """Unpickling it runs a shell command (the classic pickle attack)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _evil_pickle(marker: Path) -> bytes:
    return pickle.dumps(_Payload(marker))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A tiny PPO run with observation normalisation and a residual PD transform."""
    import torch

    from flexsat_gym.agents.train import TrainSpec, train

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("policies") / "ppo_run"
    train(TrainSpec(ENV, "ppo", 256, 0, out, hyperparams={
        "n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "residual": "pd",
        "action_scale": 0.2, "normalize": {"norm_obs": True, "norm_reward": True}},
        checkpoint_every=128, eval_every=10**6, eval_episodes=1, progress=False, quiet=True))
    return out


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


def test_the_run_holds_plain_statistics(run_dir):
    assert (run_dir / "vecnormalize.npz").exists()
    assert not list(run_dir.rglob("*.pkl"))
    assert list((run_dir / "checkpoints").glob("rl_model_vecnormalize_*_steps.npz"))
    pol = load_trained(run_dir)
    assert pol.label == "ppo+residual_pd(x0.2)" and pol.normalizer is not None
    assert np.all(pol.normalizer.var > 0) and not np.allclose(pol.normalizer.mean, 0)


def test_viz_and_evaluate_give_the_same_return(run_dir):
    pytest.importorskip("rerun")
    from flexsat_gym.agents.evaluate import EvalSpec, evaluate
    from flexsat_gym.agents.policies import resolve_policy
    from flexsat_gym.viz.rollout import make_env, record_rollouts

    seed = 1000
    m = evaluate(EvalSpec(ENV, str(run_dir / "model.zip"), episodes=1, seed=seed))
    env = make_env(ENV)
    pol, name = resolve_policy(str(run_dir / "model.zip"), env)
    v = record_rollouts(env, pol, name=name, episodes=1, seed=seed,
                        out=str(run_dir.parent / "viz.rrd"))
    assert v["lengths"] == [600]
    # float32 observations, same physics: the same return to 1e-4 relative; without the
    # normaliser or the residual transform, viz returned a different policy's return
    np.testing.assert_allclose(v["returns"][0], m["mean_return"], rtol=1e-4)
    plain = evaluate(EvalSpec(ENV, _strip_transform(run_dir), episodes=1, seed=seed))
    assert abs(plain["mean_return"] - m["mean_return"]) > 1e-3 * abs(m["mean_return"])


def _strip_transform(run_dir: Path) -> str:
    """The same model without its run folder (no statistics, no transform)."""
    bare = run_dir.parent / "bare"
    bare.mkdir(exist_ok=True)
    shutil.copy(run_dir / "model.zip", bare / "model.zip")
    return str(bare / "model.zip")


# ---------------------------------------------------------------- P1: vecnormalize.pkl
def test_p1_pickled_statistics_are_not_loaded(run_dir, tmp_path):
    from flexsat_gym.agents.evaluate import EvalSpec, evaluate

    run = _copy(run_dir, tmp_path)
    (run / "vecnormalize.npz").unlink()
    marker = tmp_path / "P1_ran"
    (run / "vecnormalize.pkl").write_bytes(_evil_pickle(marker))
    with pytest.raises(AgentsError, match="--trust-pickle"):
        evaluate(EvalSpec(ENV, str(run), episodes=1, seed=0))
    assert not marker.exists()
    with pytest.warns(UserWarning, match="trust-pickle"), pytest.raises(AgentsError):
        evaluate(EvalSpec(ENV, str(run), episodes=1, seed=0, trust_pickle=True))   # the flag unpickles
    assert marker.exists()


# ---------------------------------------------------------------- P2: :serialized: entries
def _rewrite_data(src: Path, dst: Path, edit) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.namelist():
            raw = zin.read(item)
            if item == "data":
                data = json.loads(raw)
                edit(data)
                raw = json.dumps(data).encode()
            zout.writestr(item, raw)


@pytest.mark.parametrize("where", ["policy_class", "observation_space", "extra_entry"])
def test_p2_crafted_model_entries_do_not_run(run_dir, tmp_path, where):
    from flexsat_gym.agents.evaluate import EvalSpec, evaluate
    from flexsat_gym.agents.policies import resolve_policy

    run = _copy(run_dir, tmp_path)
    marker = tmp_path / "P2_ran"
    blob = base64.b64encode(_evil_pickle(marker)).decode()

    def edit(data):
        if where == "extra_entry":
            data["evil"] = {":type:": "<class 'object'>", ":serialized:": blob}
        else:
            data[where][":serialized:"] = blob     # readable part unchanged: looks genuine

    _rewrite_data(run_dir / "model.zip", run / "model.zip", edit)
    if where == "extra_entry":
        with pytest.raises(AgentsError, match="'evil' holds a pickled object"):
            evaluate(EvalSpec(ENV, str(run), episodes=1, seed=0))
        import gymnasium as gym

        with pytest.raises(AgentsError, match="pickled object"):
            resolve_policy(str(run / "model.zip"), gym.make(ENV))
    else:   # the entry is supplied from a safe source: the model loads and acts
        m = evaluate(EvalSpec(ENV, str(run), episodes=1, seed=0))
        assert np.isfinite(m["mean_return"])
    assert not marker.exists()


# ---------------------------------------------------------------- P3: --resume
def test_p3_resume_does_not_unpickle_the_checkpoint_normaliser(run_dir, tmp_path):
    from flexsat_gym.agents.train import TrainSpec, train

    run = _copy(run_dir, tmp_path)
    ckpt = sorted((run / "checkpoints").glob("rl_model_*_steps.zip"))[-1]
    steps = ckpt.stem.split("_")[2]
    npz = run / "checkpoints" / f"rl_model_vecnormalize_{steps}_steps.npz"
    npz.unlink()
    marker = tmp_path / "P3_ran"
    npz.with_suffix(".pkl").write_bytes(_evil_pickle(marker))
    kw = dict(hyperparams={"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
              checkpoint_every=0, eval_every=10**6, eval_episodes=1, progress=False, quiet=True)
    with pytest.raises(AgentsError, match="--trust-pickle"):
        train(TrainSpec(ENV, "ppo", 128, 0, tmp_path / "resumed", resume=str(ckpt), **kw))
    assert not marker.exists() and not (tmp_path / "resumed").exists()
    npz.with_suffix(".pkl").unlink()
    shutil.copy(run_dir / "checkpoints" / npz.name, npz)   # the plain statistics: resumes
    r = train(TrainSpec(ENV, "ppo", 128, 0, tmp_path / "resumed", resume=str(ckpt), **kw))
    assert r["total_timesteps"] >= int(steps) + 128


# ---------------------------------------------------------------- P4: policy_kwargs
ESCAPE = ('[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == "_wrap_close"]'
          '[0].__init__.__globals__["system"]("touch {marker}")')


def test_p4_policy_kwargs_are_parsed_not_evaluated(tmp_path):
    import torch.nn as nn

    from flexsat_gym.agents.train import TrainSpec, train

    marker = tmp_path / "P4_ran"
    hp_file = tmp_path / "ppo.yml"
    hp_file.write_text("default:\n  n_envs: 2\n  n_steps: 64\n  batch_size: 64\n"
                       f"  policy_kwargs: '{ESCAPE.format(marker=marker)}'\n")
    with pytest.raises(AgentsError, match="not allowed"):
        train(TrainSpec(ENV, "ppo", 128, 0, tmp_path / "out", hyperparams_file=str(hp_file),
              checkpoint_every=0, eval_every=10**6, eval_episodes=1, progress=False, quiet=True))
    assert not marker.exists() and not (tmp_path / "out").exists()
    # what the zoo writes, and plain YAML, both read without eval
    assert parse_policy_kwargs("dict(net_arch=[64, 64], activation_fn=nn.Tanh, "
                               "log_std_init=-1.0)") == \
        {"net_arch": [64, 64], "activation_fn": nn.Tanh, "log_std_init": -1.0}
    assert parse_policy_kwargs({"net_arch": {"pi": [32], "vf": [32]}, "activation_fn": "relu"}) \
        == {"net_arch": {"pi": [32], "vf": [32]}, "activation_fn": nn.ReLU}
    for bad in ("__import__('os')", "dict(f=open('x'))", "nn.Module", "lambda: 0"):
        with pytest.raises(AgentsError, match="not allowed"):
            parse_policy_kwargs(bad)
