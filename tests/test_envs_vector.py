"""FlexSat vector env: equivalence with N single envs, autoreset modes, determinism (also across
processes), the SB3 adapter."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401
from flexsat_gym.envs import FlexSatEnv, FlexSatVectorEnv

STEPS = 25


def _actions(n, steps, seed=7):
    return np.random.default_rng(seed).uniform(-1.2, 1.2, (steps, n, 3)).astype(np.float32)


def _rollout_single(env_id, seed, actions, max_steps, **kw):
    env = gym.make(env_id, max_episode_steps=max_steps, **kw)
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "rew": [], "term": [], "trunc": [], "state": [info["state"]]}
    done = False
    for a in actions:
        if done:                       # next-step autoreset: the reset observation, reward 0
            obs, info = env.reset()
            r, te, tr = 0.0, False, False
        else:
            obs, r, te, tr, info = env.step(a)
        done = te or tr
        for k, v in (("obs", obs), ("rew", r), ("term", te), ("trunc", tr),
                     ("state", info["state"])):
            out[k].append(v)
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("env_id,kw", [
    ("FlexSat-Slew-v0", {}),
    ("FlexSat-Disturbance-v0", {"actuator": {"delay_steps": 1, "lag_time_constant": 0.1}}),
    ("FlexSat-Vibration-v0", {"randomization": {"enabled": True, "pool_size": 3}}),
])
def test_vector_env_equals_single_envs(env_id, kw):
    n, max_steps = 4, 10          # episodes end inside the rollout: autoreset is exercised
    acts = _actions(n, STEPS)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=max_steps, **kw)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=100)
    vobs, vrew, vterm, vtrunc, vstate = [obs], [], [], [], [info["state"]]
    for a in acts:
        obs, r, te, tr, info = venv.step(a)
        vobs.append(obs)
        vrew.append(r)
        vterm.append(te)
        vtrunc.append(tr)
        vstate.append(info["state"])
    for i in range(n):
        s = _rollout_single(env_id, 100 + i, acts[:, i], max_steps, **kw)
        np.testing.assert_allclose(np.array(vstate)[:, i], s["state"], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(np.array(vobs)[:, i], s["obs"], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.array(vrew)[:, i], s["rew"], rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(np.array(vterm)[:, i], s["term"])
        np.testing.assert_array_equal(np.array(vtrunc)[:, i], s["trunc"])
    assert np.array(vtrunc).any()


def test_same_step_autoreset_final_obs():
    n, max_steps = 3, 5
    venv = FlexSatVectorEnv(num_envs=n, task="slew", max_episode_steps=max_steps,
                            autoreset_mode="same_step")
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    single = FlexSatEnv(task="slew")
    single.reset(seed=1)
    a = np.full((n, 3), 0.5, np.float32)
    for _ in range(max_steps):
        obs, r, te, tr, info = venv.step(a)
        sobs, *_ = single.step(a[1])
    assert tr.all() and info["_final_obs"].all()
    np.testing.assert_allclose(info["final_obs"][1], sobs, rtol=1e-5, atol=1e-6)
    sobs, _ = single.reset()
    np.testing.assert_allclose(obs[1], sobs, rtol=1e-5, atol=1e-6)   # already the new episode
    assert info["final_info"]["reason"][1] == "" and info["final_info"]["_reason"].all()


def test_vector_bad_actions_raise():
    venv = FlexSatVectorEnv(num_envs=2, task="slew")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        venv.step(np.zeros(3))
    with pytest.raises(ValueError, match="action"):
        venv.step(np.array([[0, 0, 0], [np.nan, 0, 0]]))


@pytest.mark.parametrize("env_id", ["FlexSat-Vibration-v0", "FlexSat-Disturbance-v0"])
def test_seeded_determinism_bit_for_bit(env_id):
    def run():
        env = gym.make(env_id)
        obs, _ = env.reset(seed=42)
        out = [obs]
        for a in _actions(1, 80, seed=1)[:, 0]:
            out.append(env.step(a)[0])
        return np.array(out), env.unwrapped.state

    (o1, x1), (o2, x2) = run(), run()
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(x1, x2)
    env = gym.make(env_id)
    o3, _ = env.reset(seed=43)
    assert not np.array_equal(o3, o1[0])


_SCRIPT = """
import numpy as np, gymnasium as gym, flexsat_gym
env = gym.make("FlexSat-Disturbance-v0", randomization={"enabled": True, "pool_size": 3})
env.reset(seed=9)
a = np.random.default_rng(0).uniform(-1, 1, (70, 3))
for x in a:
    obs = env.step(x)[0]
print(repr(env.unwrapped.state.tobytes().hex()), repr(obs.tobytes().hex()))
"""


def test_determinism_across_processes():
    outs = [subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True,
                           check=True, timeout=120).stdout for _ in range(2)]
    assert outs[0] == outs[1] and len(outs[0]) > 100


def test_sb3_adapter_trains_ppo():
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from flexsat_gym.envs.sb3 import FlexSatSB3VecEnv, make_sb3_vec_env

    torch.set_num_threads(1)
    venv = make_sb3_vec_env("FlexSat-Slew-v0", n_envs=4, seed=0, max_episode_steps=20)
    assert isinstance(venv, FlexSatSB3VecEnv)
    obs = venv.reset()
    assert obs.shape == (4, 17)
    _, _, dones, infos = venv.step(np.zeros((4, 3), np.float32))
    assert not dones.any()
    for _ in range(19):
        _, _, dones, infos = venv.step(np.zeros((4, 3), np.float32))
    assert dones.all() and infos[0]["TimeLimit.truncated"]
    assert infos[0]["terminal_observation"].shape == (17,)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        model = PPO("MlpPolicy", VecMonitor(venv), n_steps=16, batch_size=32, n_epochs=1,
                    seed=0, device="cpu")
        model.learn(128)
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (4, 3)


def test_direct_vector_env_truncates_at_the_registered_length():
    venv = FlexSatVectorEnv(num_envs=2, task="vibration")
    assert venv.max_episode_steps == 600
    assert FlexSatVectorEnv(num_envs=1, task="slew", max_episode_steps=None).max_episode_steps \
        is None
    with pytest.raises(ValueError, match="max_episode_steps"):
        FlexSatVectorEnv(num_envs=1, task="slew", max_episode_steps=0)


def test_sb3_adapter_honours_indices():
    pytest.importorskip("stable_baselines3")
    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("FlexSat-Slew-v0", n_envs=3, seed=0)
    venv.reset()
    for _ in range(3):
        venv.step(np.full((3, 3), 0.8, np.float32))
    x = np.array(venv.get_attr("state"))
    assert np.abs(x[:, venv.unwrapped.model.sl_omega]).max() > 0
    (obs0, info0), = venv.env_method("reset", indices=[0])
    after = np.array(venv.get_attr("state"))
    np.testing.assert_array_equal(after[1:], x[1:])              # envs 1, 2 untouched
    assert np.abs(after[0, venv.unwrapped.model.sl_omega]).max() == 0.0   # env 0 at rest
    assert obs0.shape == (17,) and "physics" in info0
    np.testing.assert_array_equal(venv.get_attr("state", indices=[2])[0], x[2])
    with pytest.raises(ValueError, match="share one configuration"):
        venv.set_attr("max_episode_steps", 5, indices=[1])
    assert venv.get_attr("max_episode_steps") == [1000] * 3
    venv.set_attr("max_episode_steps", 7)
    assert venv.get_attr("max_episode_steps", indices=1) == [7]
    with pytest.raises(IndexError, match="indices"):
        venv.get_attr("state", indices=[3])


def test_sb3_adapter_renders_for_vec_video_recorder(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("moviepy")
    from stable_baselines3.common.vec_env import VecVideoRecorder

    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("FlexSat-Slew-v0", n_envs=2, seed=0, render_mode="rgb_array")
    frames = venv.get_images()
    assert len(frames) == 2 and frames[0].ndim == 3 and frames[0].dtype == np.uint8
    rec = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda s: s == 0,
                           video_length=5, name_prefix="flexsat")
    rec.reset()
    for _ in range(6):
        rec.step(np.zeros((2, 3), np.float32))
    rec.close()
    videos = list(tmp_path.glob("flexsat*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
