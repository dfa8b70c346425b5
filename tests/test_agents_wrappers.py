"""Agent-side observation/action transforms (flexsat_gym.agents.wrappers): the time feature,
the residual's base command as an observation, frame stacking with VecFrameStack's semantics,
and the same pipeline in training (VecEnv wrappers) and evaluation (TrainedPolicy)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from flexsat_gym.agents.sb3_vec_env import AgentIOVecEnv  # noqa: E402
from flexsat_gym.agents.wrappers import AgentIO, AgentIOSpec, FrameStacker  # noqa: E402

ENV = "FlexSat-VibrationActuator-v0"


def _sb3_venv(n=3, steps=None):
    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    kw = {} if steps is None else {"max_episode_steps": steps}
    return make_sb3_vec_env(ENV, n_envs=n, seed=4, **kw)


def test_time_feature_and_base_command_through_episode_ends():
    """1 - t/T: 1 at every reset, falling by 1/T per step, 0 in the terminal observation; the
    base command is the LQG's own command for that observation (an independent LQG on the same
    observations), and a zero policy action gives the env exactly the LQG command."""
    from flexsat_gym.control import make_baseline

    T = 7
    venv = _sb3_venv(3, T)
    io = AgentIO(AgentIOSpec(0.1, "lqg", time_feature=True, observe_base=True), venv.unwrapped, max_steps=T)
    w = AgentIOVecEnv(venv, io)
    ref = make_baseline("lqg", venv.unwrapped)
    assert w.observation_space.shape == (venv.observation_space.shape[0] + 4,)
    obs = w.reset()
    n = venv.observation_space.shape[0]
    state, start = None, np.ones(3, dtype=bool)
    for k in range(2 * T + 2):
        t = k % T
        np.testing.assert_allclose(obs[:, n], 1.0 - t / T, atol=1e-7)
        cmd, state = ref.predict(obs[:, :n], state=state, episode_start=start)
        np.testing.assert_allclose(obs[:, n + 1:], cmd, atol=1e-7)
        np.testing.assert_array_equal(io.act(np.zeros((3, 3))), cmd.astype(np.float32))
        np.testing.assert_allclose(io.act(np.full((3, 3), 0.5)), np.clip(cmd + 0.05, -1, 1), atol=1e-6)
        obs, _, done, infos = w.step(np.zeros((3, 3), dtype=np.float32))
        start = np.asarray(done, dtype=bool)
        if t == T - 1:
            assert start.all()
            for i in range(3):
                term = infos[i]["terminal_observation"]
                assert term.shape == (n + 4,) and abs(term[n]) < 1e-7     # 1 - T/T
        else:
            assert not start.any()


def test_frame_stacker_matches_vec_frame_stack():
    """Against SB3's own stacking (what VecFrameStack trains with), across episode ends."""
    from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

    venv = _sb3_venv(2, 5)
    ref = StackedObservations(2, 3, venv.observation_space)
    mine = FrameStacker(3)
    raw = venv.reset()
    np.testing.assert_array_equal(mine(raw, np.ones(2, bool)), ref.reset(raw))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(12):
        venv.step_async(rng.uniform(-1, 1, (2, 3)).astype(np.float32))
        raw, _, done, infos = venv.step_wait()
        ends += int(done.any())
        expected, _ = ref.update(raw, done, infos)
        np.testing.assert_array_equal(mine(raw, done), expected)
    assert ends >= 2
    with pytest.raises(ValueError, match="frame_stack"):
        FrameStacker(0)


def test_observe_base_needs_a_residual():
    venv = _sb3_venv(1)
    with pytest.raises(ValueError, match="observe_base"):
        AgentIO(AgentIOSpec(1.0, None, observe_base=True), venv.unwrapped)
    with pytest.raises(ValueError, match="time_feature"):
        AgentIO(AgentIOSpec(1.0, None, time_feature=True), venv.unwrapped, max_steps=None)


def test_training_and_evaluation_see_the_same_policy(tmp_path, capsys):
    """A residual run with the time feature, the base command and 2 stacked frames: the
    training's own final evaluation (live VecEnv pipeline) and `flexsat evaluate` of the saved
    run (TrainedPolicy pipeline) give the same return on the same episodes; a bad frame_stack
    is an error."""
    from flexsat_gym.cli import main

    out = tmp_path / "run"
    hp = ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1", "residual:lqg", "action_scale:0.5",
          "time_feature:true", "observe_base:true", "frame_stack:2", "policy_kwargs:{log_std_init: 0.0}"]
    assert main(["train", ENV, "--algo", "ppo", "--timesteps", "256", "--seed", "3", "--out", str(out),
                 "--hyperparams", *hp, "--eval-every", "128", "--eval-episodes", "2", "--checkpoint-every", "0",
                 "--no-progress"]) == 0, capsys.readouterr().err
    run = json.loads((out / "run.json").read_text())
    ev = tmp_path / "ev"
    assert main(["evaluate", ENV, "--policy", str(out), "--episodes", "2", "--seed", "100000", "--out", str(ev),
                 "--no-plots", "--no-normalize"]) == 0, capsys.readouterr().err
    m = json.loads((ev / "metrics.json").read_text())
    assert m["policy"] == "ppo+residual_lqg(x0.5)+base_obs+time+stack2"
    assert abs(m["mean_return"] - run["final_eval"]["mean_return"]) <= 1e-9 * abs(m["mean_return"])
    assert main(["train", ENV, "--algo", "ppo", "--timesteps", "64", "--out", str(tmp_path / "bad"),
                 "--hyperparams", "n_envs:2", "n_steps:32", "batch_size:32", "frame_stack:0",
                 "--no-progress"]) == 2
    assert "frame_stack" in capsys.readouterr().err


def test_ppo_lstm_is_rl_zoo_name_for_recurrent_ppo():
    from flexsat_gym.agents.algorithms import algo_class, check_algo

    assert check_algo("ppo_lstm") == "recurrent_ppo" == check_algo("RECURRENT_PPO")
    assert algo_class("recurrent_ppo").__name__ == "RecurrentPPO"
    assert algo_class("tqc").__name__ == "TQC"
