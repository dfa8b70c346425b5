"""The RL ecosystem for real, each tool with its own current release (issue 10, failures 1-3,
6, 7): rl-zoo3 train + enjoy with the shipped config, sb3-contrib RecurrentPPO, TorchRL
GymEnv + check_env_specs, a CleanRL-style PPO loop on the native vector env with gymnasium's
vector wrappers.  RLlib (which pins gymnasium 1.2.2) is in test_integration_rllib.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from _need import need

import flexsat_gym  # noqa: F401
from flexsat_gym.envs import REWARD_TERMS

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[1]
ENV = "FlexSat-Vibration-v0"


def test_rl_zoo3_train_and_enjoy_with_the_shipped_config(tmp_path):
    need("rl_zoo3", "pip install flexsat-gym[ecosystem]")
    common = ["--algo", "ppo", "--env", ENV, "--gym-packages", "flexsat_gym"]
    train = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", *common, "-conf",
         str(ROOT / "configs" / "hyperparams" / "ppo.yml"), "-n", "256", "--seed", "0",
         "--log-folder", str(tmp_path), "--eval-freq", "-1", "--hyperparams", "n_envs:2",
         "n_steps:64", "batch_size:64", "n_epochs:1"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert train.returncode == 0, train.stdout[-2000:] + train.stderr[-3000:]
    run, = (tmp_path / "ppo").glob(f"{ENV}_*")
    assert (run / f"{ENV}.zip").exists() and (run / ENV / "vecnormalize.pkl").exists()
    enjoy = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.enjoy", *common, "-f", str(tmp_path), "-n", "30",
         "--no-render", "--deterministic"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert enjoy.returncode == 0, enjoy.stdout[-2000:] + enjoy.stderr[-3000:]


def test_sb3_contrib_recurrent_ppo_on_the_native_vector_env():
    need("sb3_contrib", "pip install flexsat-gym[ecosystem]")
    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecMonitor

    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    torch.set_num_threads(1)
    venv = VecMonitor(make_sb3_vec_env(ENV, n_envs=2, seed=0, max_episode_steps=40))
    model = RecurrentPPO("MlpLstmPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0,
                         policy_kwargs={"lstm_hidden_size": 16, "net_arch": [16]},
                         device="cpu").learn(128)
    obs = venv.reset()
    state, start = None, np.ones(2, dtype=bool)
    for _ in range(5):
        act, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, _, start, _ = venv.step(act)
    assert act.shape == (2, 3) and np.all(np.abs(act) <= 1) and state[0].shape[-1] == 16
    assert len(model.ep_info_buffer) >= 2      # episodes of 40 steps ended during learn()


def test_torchrl_gym_env_passes_check_env_specs():
    need("torchrl", "pip install flexsat-gym[ecosystem]")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(ENV)              # probes frameskip: needs Python's TypeError
    check_env_specs(env, seed=0)
    assert tuple(env.rollout(5)["next", "reward"].shape) == (5, 1)
    env.close()


def test_torchrl_gym_env_with_num_envs_reads_the_flat_info():
    """``GymEnv(id, num_envs=N)``: TorchRL builds a gymnasium ``AsyncVectorEnv`` (spawned
    workers: the ``flexsat_gym:`` prefix imports the package there) and types every info key;
    the flat info layout is what its reader can type (nested dicts and strings it cannot)."""
    need("torchrl", "pip install flexsat-gym[ecosystem]")
    import torch
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv("flexsat_gym:" + ENV, num_envs=2, info_format="flat", max_episode_steps=4)
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(10, break_when_any_done=False)
        nxt = td["next"]
        assert tuple(nxt["reward"].shape) == (2, 10, 1)
        assert int(nxt["truncated"].sum()) == 4              # steps 4 and 8 of both envs
        # TorchRL 0.15 blanks the "next" observation and infos of an ending step of gymnasium
        # 1.x's next-step autoreset (Pendulum-v1 alike): compare the reward terms elsewhere
        live = ~nxt["done"][..., 0].numpy()
        terms = sum(nxt[f"reward_{k}"] for k in REWARD_TERMS).numpy()
        np.testing.assert_allclose(terms[live], nxt["reward"][..., 0].numpy()[live],
                                   rtol=1e-5, atol=1e-6)    # reward is float32 in TorchRL
        assert np.abs(terms[live]).min() > 1e-3             # the terms are really there
        assert nxt["reason_code"].dtype == torch.int64 and bool((nxt["reason_code"] == 0).all())
        assert bool((nxt["physics_hub_inertia_scale"][torch.as_tensor(live)] == 1.0).all())
    finally:
        env.close()


def test_torchrl_on_the_native_vector_env_in_disabled_autoreset_mode():
    """TorchRL's preferred batched form: no autoreset, partial resets through reset_mask."""
    need("torchrl", "pip install flexsat-gym[ecosystem]")
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    venv = gym.make_vec(ENV, num_envs=2, vectorization_mode="vector_entry_point",
                        autoreset_mode="disabled", max_episode_steps=4)
    env = GymWrapper(venv)
    check_env_specs(env, seed=0)
    td = env.rollout(10, break_when_any_done=False)      # episodes end and are reset inside
    assert tuple(td["next", "reward"].shape) == (2, 10, 1)
    assert int(td["next", "done"].sum()) == 4             # steps 4 and 8 of both envs
    env.close()


def test_cleanrl_style_ppo_loop_with_gymnasium_vector_wrappers():
    """CleanRL's ppo_continuous_action structure on the native vector env."""
    import torch
    from gymnasium.wrappers import vector as vw
    from torch import nn

    torch.set_num_threads(1)
    torch.manual_seed(0)
    n, steps, T = 4, 32, 40
    envs = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=T)
    envs = vw.RecordEpisodeStatistics(envs)
    envs = vw.ClipAction(envs)
    envs = vw.NormalizeObservation(envs)
    envs = vw.TransformObservation(envs, lambda o: np.clip(o, -10, 10), envs.observation_space)
    envs = vw.NormalizeReward(envs, gamma=0.99)
    envs = vw.TransformReward(envs, lambda r: np.clip(r, -10, 10))
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    actor = nn.Sequential(nn.Linear(obs_dim, 32), nn.Tanh(), nn.Linear(32, act_dim))
    critic = nn.Sequential(nn.Linear(obs_dim, 32), nn.Tanh(), nn.Linear(32, 1))
    logstd = nn.Parameter(torch.zeros(act_dim))
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters(), logstd], lr=3e-4)
    obs, _ = envs.reset(seed=0)
    episodes = []
    for _ in range(3):                      # iterations: rollout, GAE, one PPO epoch
        buf = {k: [] for k in ("obs", "act", "logp", "rew", "done", "val")}
        for _ in range(steps):
            o = torch.as_tensor(obs, dtype=torch.float32)
            with torch.no_grad():
                dist = torch.distributions.Normal(actor(o), logstd.exp())
                a = dist.sample()
                buf["logp"].append(dist.log_prob(a).sum(-1))
                buf["val"].append(critic(o).squeeze(-1))
            obs, r, te, tr, info = envs.step(a.numpy())
            buf["obs"].append(o)
            buf["act"].append(a)
            buf["rew"].append(torch.as_tensor(r, dtype=torch.float32))
            buf["done"].append(torch.as_tensor(te | tr, dtype=torch.float32))
            if "episode" in info:
                episodes += list(info["episode"]["r"][info["_episode"]])
        with torch.no_grad():
            nxt = critic(torch.as_tensor(obs, dtype=torch.float32)).squeeze(-1)
        adv, last = torch.zeros(steps, n), torch.zeros(n)
        for t in reversed(range(steps)):
            v1 = nxt if t == steps - 1 else buf["val"][t + 1]
            nonterm = 1.0 - buf["done"][t]
            delta = buf["rew"][t] + 0.99 * v1 * nonterm - buf["val"][t]
            last = delta + 0.99 * 0.95 * nonterm * last
            adv[t] = last
        ret = adv + torch.stack(buf["val"])
        o, a = torch.stack(buf["obs"]).flatten(0, 1), torch.stack(buf["act"]).flatten(0, 1)
        dist = torch.distributions.Normal(actor(o), logstd.exp())
        ratio = (dist.log_prob(a).sum(-1) - torch.stack(buf["logp"]).flatten()).exp()
        A = adv.flatten()
        A = (A - A.mean()) / (A.std() + 1e-8)
        pg = -torch.min(ratio * A, ratio.clamp(0.8, 1.2) * A).mean()
        vloss = ((critic(o).squeeze(-1) - ret.flatten()) ** 2).mean()
        loss = pg + 0.5 * vloss
        opt.zero_grad()
        loss.backward()
        opt.step()
        assert torch.isfinite(loss)
    # RecordEpisodeStatistics saw every env finish its 40-step episodes (96 steps each)
    assert len(episodes) >= 2 * n and all(np.isfinite(episodes))
    envs.close()
