"""Model files the one loader (flexsat_gym.agents.policies) refuses with one line: a model whose
run declares normalisation but whose statistics file is missing, a config that is not the model's
own run's, checkpoints saved as one unit with their statistics, and crafted model.zip / .npz files
that declare huge members, spaces or networks (refused before anything large is inflated or
built)."""

from __future__ import annotations

import io
import json
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from flexsat_gym.agents.errors import AgentsError  # noqa: E402
from flexsat_gym.agents.policies import MAX_DATA_BYTES, load_normalizer, load_trained  # noqa: E402
from flexsat_gym.cli import main  # noqa: E402
from flexsat_gym.util.run_folder import MARKER  # noqa: E402

ENV = "FlexSat-Vibration-v0"
TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
        "normalize": {"norm_obs": True, "norm_reward": False}}


def _train(out: Path, **kw):
    import torch

    from flexsat_gym.agents.train import TrainSpec, train

    torch.set_num_threads(1)
    args = dict(hyperparams=TINY, checkpoint_every=128, eval_every=10**6, eval_episodes=1,
                progress=False, quiet=True)
    args.update(kw)
    return train(TrainSpec(ENV, "ppo", 256, 0, out, **args))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A tiny PPO run with observation normalisation and checkpoints."""
    out = tmp_path_factory.mktemp("model_files") / "run"
    _train(out)
    return out


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


def _evaluate(policy, tmp_path, capsys) -> tuple[int, list[str]]:
    capsys.readouterr()
    rc = main(["evaluate", ENV, "--policy", str(policy), "--episodes", "1", "--out",
               str(tmp_path / "ev"), "--no-plots"])
    return rc, capsys.readouterr().err.strip().splitlines()


def _one_error(rc, err, *words):
    assert rc == 2, err
    assert len(err) == 1 and "Traceback" not in err[0], err
    for w in words:
        assert w in err[0], err


# --------------------------------------------------------------------------- normalisation
def test_a_model_without_the_statistics_its_run_declares_is_an_error(run_dir, tmp_path, capsys):
    run = _copy(run_dir, tmp_path)
    (run / "vecnormalize.npz").unlink()
    with pytest.raises(AgentsError, match=r"vecnormalize\.npz is missing.*config\.yaml declares normalize"):
        load_trained(run / "model.zip")
    _one_error(*_evaluate(run / "model.zip", tmp_path, capsys), "vecnormalize.npz", "config.yaml")


def test_a_checkpoint_without_its_statistics_is_an_error(run_dir, tmp_path):
    run = _copy(run_dir, tmp_path)
    ckpt = sorted((run / "checkpoints").glob("rl_model_*_steps.zip"))[0]
    assert load_trained(ckpt).normalizer is not None      # inside a marked run folder: its config
    for f in (run / "checkpoints").glob("rl_model_vecnormalize_*.npz"):
        f.unlink()
    with pytest.raises(AgentsError, match=r"rl_model_vecnormalize_\d+_steps\.npz is missing"):
        load_trained(ckpt)


def test_checkpoints_and_model_are_saved_after_their_statistics(tmp_path, monkeypatch):
    """The statistics are written first, the model file last (under a temporary name, renamed):
    a model file never exists without its statistics."""
    from flexsat_gym.agents import train as train_mod

    def expected_normalizer(z: Path) -> Path:
        stem = z.stem.replace("rl_model_", "rl_model_vecnormalize_") if z.stem.startswith("rl_model_") \
            else "vecnormalize"
        return z.with_name(stem + ".npz")

    real = train_mod.save_normalizer
    zips_seen = []

    def save(vn, path):      # before the statistics are written, no model file may lack them
        zips_seen.extend(z for z in Path(path).parent.glob("*.zip") if not expected_normalizer(z).exists())
        return real(vn, path)

    monkeypatch.setattr(train_mod, "save_normalizer", save)
    _train(tmp_path / "run")
    assert zips_seen == []
    run = tmp_path / "run"
    zips = [*run.glob("*.zip"), *(run / "checkpoints").glob("*.zip")]
    assert len(zips) == 3 and all(expected_normalizer(z).exists() for z in zips)
    assert not [f for f in run.rglob(".*") if f.name != MARKER]     # no temporary names left

    def failing(vn, path):
        raise OSError("disk full")

    monkeypatch.setattr(train_mod, "save_normalizer", failing)
    model = train_mod.load_model(zips[0], "ppo")

    class _VN:        # what save_model asks of the model
        pass

    model.get_vec_normalize_env = lambda: _VN()
    with pytest.raises(OSError, match="disk full"):
        train_mod.save_model(model, tmp_path / "x" / "model.zip", tmp_path / "x" / "vecnormalize.npz")
    assert not list((tmp_path / "x").iterdir())      # no model file without its statistics


def test_resume_refuses_a_checkpoint_without_its_statistics(run_dir, tmp_path, capsys):
    run = _copy(run_dir, tmp_path)
    ckpt = sorted((run / "checkpoints").glob("rl_model_*_steps.zip"))[0]
    for f in (run / "checkpoints").glob("*.npz"):
        f.unlink()
    capsys.readouterr()
    rc = main(["train", ENV, "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path / "r2"),
               "--resume", str(ckpt), "--hyperparams", "n_envs:2", "n_steps:64", "batch_size:64",
               "n_epochs:1", "--no-progress", "--checkpoint-every", "0"])
    _one_error(rc, capsys.readouterr().err.strip().splitlines(), "--resume", "npz is missing")
    assert not (tmp_path / "r2").exists()


def test_resume_through_the_api_refuses_missing_statistics(run_dir, tmp_path):
    """The checkpoint's run declares normalisation, or (a bare model) this run's hyperparameters
    do: either way resuming without the statistics is refused, and no folder is written."""
    run = _copy(run_dir, tmp_path)
    (run / "vecnormalize.npz").unlink()
    with pytest.raises(AgentsError, match=r"--resume .*vecnormalize\.npz is missing.*config\.yaml declares"):
        _train(tmp_path / "r2", resume=run, checkpoint_every=0, hyperparams={**TINY, "normalize": False})
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(run / "model.zip", bare / "model.zip")
    with pytest.raises(AgentsError, match=r"this run's hyperparameters declare normalize"):
        _train(tmp_path / "r3", resume=bare / "model.zip", checkpoint_every=0)
    assert not (tmp_path / "r2").exists() and not (tmp_path / "r3").exists()


# --------------------------------------------------------------------------- run folders
def test_a_config_one_folder_up_is_not_applied(run_dir, tmp_path):
    up = tmp_path / "up"
    (up / "Downloads").mkdir(parents=True)
    (up / MARKER).write_text("{}\n")
    (up / "config.yaml").write_text("algo: ppo\nhyperparams: {action_scale: 0.05, normalize: true}\n")
    shutil.copy(run_dir / "model.zip", up / "Downloads" / "model.zip")
    pol = load_trained(up / "Downloads" / "model.zip")
    assert pol.label == "ppo" and pol.normalizer is None    # a bare model, as SB3 saved it


def test_a_config_beside_a_model_in_an_unmarked_folder_is_an_error(run_dir, tmp_path, capsys):
    run = _copy(run_dir, tmp_path)
    (run / MARKER).unlink()
    with pytest.raises(AgentsError, match="not a marked run folder"):
        load_trained(run / "model.zip")
    _one_error(*_evaluate(run, tmp_path, capsys), "not a marked run folder", MARKER)
    (run / MARKER).write_text("{}\n")         # marking it, as the message says, restores it
    assert load_trained(run / "model.zip").normalizer is not None


@pytest.mark.parametrize("bad", ["algo: 5", "hyperparams: {residual: [1]}",
                                 "hyperparams: {learning_rate: {a: 1}}"])
def test_a_bogus_run_config_is_one_line(run_dir, tmp_path, capsys, bad):
    run = _copy(run_dir, tmp_path)
    text = (run / "config.yaml").read_text()
    key = bad.split(":")[0]
    kept = "\n".join(ln for ln in text.splitlines() if not ln.startswith(key + ":"))
    (run / "config.yaml").write_text(kept + "\n" + bad + "\n")
    _one_error(*_evaluate(run, tmp_path, capsys), "config.yaml")


# --------------------------------------------------------------------------- crafted zips
def _rewrite(src: Path, dst: Path, **members) -> Path:
    """``src`` with some members replaced (bytes, or a ``data`` dict)."""
    with zipfile.ZipFile(src) as z:
        old = {n: z.read(n) for n in z.namelist()}
    for k, v in members.items():
        old[k] = json.dumps(v).encode() if isinstance(v, dict) else v
    dst.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in old.items():
            z.writestr(k, v)
    return dst


def _data(run_dir: Path) -> dict:
    with zipfile.ZipFile(run_dir / "model.zip") as z:
        return json.loads(z.read("data"))


def test_a_member_declaring_a_huge_size_is_refused_before_inflating(run_dir, tmp_path, capsys):
    dst = tmp_path / "bomb" / "model.zip"
    dst.parent.mkdir()
    with zipfile.ZipFile(run_dir / "model.zip") as z:
        members = {n: z.read(n) for n in z.namelist()}
    data = members["data"] + b" " * (MAX_DATA_BYTES + 1)      # valid JSON, compresses to little
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(k, data if k == "data" else v)
    assert dst.stat().st_size < MAX_DATA_BYTES // 10
    t0 = time.perf_counter()
    with pytest.raises(AgentsError, match=r"'data' declares \d+ bytes"):
        load_trained(dst, "ppo")
    assert time.perf_counter() - t0 < 5
    _one_error(*_evaluate(dst, tmp_path, capsys), "'data'", "declares")


def test_a_net_arch_that_does_not_fit_the_weights_fails_fast(run_dir, tmp_path, capsys):
    data = _data(run_dir)
    data["policy_kwargs"] = {**(data.get("policy_kwargs") or {}), "net_arch": [6000, 6000]}
    dst = _rewrite(run_dir / "model.zip", tmp_path / "arch" / "model.zip", data=data)
    t0 = time.perf_counter()
    with pytest.raises(AgentsError, match=r"net_arch \[6000, 6000\] does not match the saved weights"):
        load_trained(dst, "ppo")
    assert time.perf_counter() - t0 < 5
    _one_error(*_evaluate(dst, tmp_path, capsys), "net_arch")


@pytest.mark.parametrize("key, value", [("lstm_hidden_size", 100_000), ("n_critics", 10**6)])
def test_other_network_sizes_that_do_not_fit_the_weights_fail_fast(run_dir, tmp_path, key, value):
    data = _data(run_dir)
    data["policy_kwargs"] = {**(data.get("policy_kwargs") or {}), key: value}
    dst = _rewrite(run_dir / "model.zip", tmp_path / "arch" / "model.zip", data=data)
    t0 = time.perf_counter()
    with pytest.raises(AgentsError, match=rf"policy_kwargs\.{key} {value} does not match the saved weights"):
        load_trained(dst, "ppo")
    assert time.perf_counter() - t0 < 5


@pytest.mark.parametrize("entry, value, words", [
    ("dtype", "bogus", ["observation_space.dtype", "bogus"]),
    ("dtype", "object", ["observation_space.dtype"]),
    ("_shape", 5, ["observation_space._shape", "5"]),
    ("_shape", ["a"], ["observation_space._shape"]),
    ("_shape", [10**6, 10**6], ["observation_space._shape", "elements"]),
])
def test_a_bogus_space_entry_is_one_line(run_dir, tmp_path, capsys, entry, value, words):
    data = _data(run_dir)
    data["observation_space"][entry] = value
    dst = _rewrite(run_dir / "model.zip", tmp_path / "space" / "model.zip", data=data)
    with pytest.raises(AgentsError, match=words[0].replace(".", r"\.")):
        load_trained(dst, "ppo")
    from flexsat_gym.agents.policies import load_model

    with pytest.raises(AgentsError, match=words[0].replace(".", r"\.")):
        load_model(dst, "ppo")           # no env to compare with: the entry alone is read
    _one_error(*_evaluate(dst, tmp_path, capsys), *words)


# --------------------------------------------------------------------------- crafted npz
def _npz(run_dir: Path, dst: Path, **arrays) -> Path:
    with np.load(run_dir / "vecnormalize.npz") as z:
        out = {k: z[k] for k in z.files}
    out.update(arrays)
    with open(dst, "wb") as f:
        np.savez(f, **out)
    return dst


def _huge_npz(run_dir: Path, dst: Path) -> Path:
    """obs_mean's header declares 10**12 elements (its data is absent)."""
    with np.load(run_dir / "vecnormalize.npz") as z:
        out = {k: z[k] for k in z.files}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    with zipfile.ZipFile(dst, "w") as z:
        for k, v in out.items():
            if k == "obs_mean":
                z.writestr("obs_mean.npy", buf.getvalue())      # magic and header, no data
            else:
                b = io.BytesIO()
                np.save(b, v)
                z.writestr(f"{k}.npy", b.getvalue())
    return dst


@pytest.mark.parametrize("case, words", [
    ("0d_mean", ["'obs_mean'", "1-D"]),
    ("array_clip", ["'clip_obs'", "single number"]),
    ("huge", ["'obs_mean'", "elements"]),
])
def test_a_bogus_statistics_file_is_one_line(run_dir, tmp_path, capsys, case, words):
    run = _copy(run_dir, tmp_path)
    npz = run / "vecnormalize.npz"
    if case == "0d_mean":
        _npz(run_dir, npz, obs_mean=np.float64(0.0))
    elif case == "array_clip":
        _npz(run_dir, npz, clip_obs=np.ones(3))
    else:
        _huge_npz(run_dir, npz)
    t0 = time.perf_counter()
    with pytest.raises(AgentsError, match=words[0]):
        load_normalizer(npz)
    assert time.perf_counter() - t0 < 5
    _one_error(*_evaluate(run, tmp_path, capsys), *words)


def test_an_on_off_thruster_model_loads_without_unpickling(tmp_path):
    """A PPO model of FlexSat-ThrusterVibration-v0 (a MultiBinary action space) loads with the
    safe loader and acts exactly as the pickled load of the same file."""
    import gymnasium as gym
    import torch

    from flexsat_gym.agents.train import TrainSpec, train

    torch.set_num_threads(1)
    out = tmp_path / "thr"
    train(TrainSpec("FlexSat-ThrusterVibration-v0", "ppo", 256, 0, out, hyperparams=TINY,
                    checkpoint_every=0, eval_every=10**6, eval_episodes=1, progress=False, quiet=True))
    env = gym.make("FlexSat-ThrusterVibration-v0")
    safe = load_trained(out, env=env)
    trusted = load_trained(out, env=env, trust_pickle=True)
    assert isinstance(safe.model.action_space, gym.spaces.MultiBinary)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        a, _ = safe.predict(obs, deterministic=True)
        b, _ = trusted.predict(obs, deterministic=True)
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
