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


RATE_ENV = "FlexSat-VibrationRateLimited-v0"     # 0.5 N m/s rate limit, dt 0.05 s, 1 N m bound


def test_increment_bound_is_rate_limit_times_step_over_torque_bound():
    """0.5 N m/s x 0.05 s / 1 N m = 0.025 per step, for the single and the vector env; a rate
    given in N m/s overrides it; an env without a rate limit needs one."""
    import gymnasium as gym

    from flexsat_gym.agents.wrappers import increment_bound
    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    single = gym.make(RATE_ENV)
    vec = make_sb3_vec_env(RATE_ENV, n_envs=2, seed=0).unwrapped
    np.testing.assert_allclose(increment_bound(single), [0.025] * 3, rtol=1e-6)
    np.testing.assert_allclose(increment_bound(vec), [0.025] * 3, rtol=1e-6)
    np.testing.assert_allclose(increment_bound(vec, 2.0), [0.1] * 3, rtol=1e-6)
    with pytest.raises(ValueError, match="rate limit"):
        increment_bound(gym.make("FlexSat-Vibration-v0"))


def test_action_increments_integrate_clip_and_reset_on_episode_start():
    """A known action sequence: the command is the clipped running sum of s·a·r·dt/T_max (here
    r = 20 N m/s, s = 0.5: 0.5 per step), the env receives it (its previous-action channel
    reports it back, a second method), the observation holds it, the terminal observation holds
    the last episode's command and every episode starts from 0."""
    T = 4
    venv = make_sb3_vec_env_rate(2, T)
    io = AgentIO(AgentIOSpec(0.5, action_increments=20.0), venv.unwrapped)
    w = AgentIOVecEnv(venv, io)
    n = venv.observation_space.shape[0]
    assert w.observation_space.shape == (n + 3,)
    obs = w.reset()
    np.testing.assert_array_equal(obs[:, n:], 0.0)
    actions = np.array([[1.0, -1.0, 0.5], [1.0, -0.2, 0.5], [1.0, 1.0, -0.5], [-1.0, 1.0, -0.5]], np.float32)
    # channel 0 clips at 1 on the third step, so the fourth goes down from 1, not from 1.5
    expected = np.array([[0.5, -0.5, 0.25], [1.0, -0.6, 0.5], [1.0, -0.1, 0.25], [0.5, 0.4, 0.0]])
    for _episode in range(2):
        for k in range(T):
            a = np.stack([actions[k], -actions[k]])       # env 1 mirrors env 0
            obs, _, done, infos = w.step(a)
            want = np.stack([expected[k], -expected[k]])
            sent = infos[0]["terminal_observation"][14:17] if done[0] else obs[0, 14:17]
            np.testing.assert_allclose(sent, want[0], atol=1e-6)          # the env's own report
            if k < T - 1:
                np.testing.assert_allclose(obs[:, n:], want, atol=1e-6)
            else:
                assert done.all()
                for i in range(2):
                    np.testing.assert_allclose(infos[i]["terminal_observation"][n:], want[i], atol=1e-6)
                np.testing.assert_array_equal(obs[:, n:], 0.0)            # reset


def make_sb3_vec_env_rate(n, steps):
    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    return make_sb3_vec_env(RATE_ENV, n_envs=n, seed=1, max_episode_steps=steps)


def test_action_increments_single_env_matches_vector_env():
    """One AgentIO per single env (TrainedPolicy's path for one env) integrates like one
    batched AgentIO on a vector env, episode starts included; out-of-range actions clip to 1."""
    import gymnasium as gym

    singles = [AgentIO(AgentIOSpec(action_increments=True), gym.make(RATE_ENV)) for _ in range(3)]
    batch = AgentIO(AgentIOSpec(action_increments=True), make_sb3_vec_env_rate(3, 10).unwrapped)
    rng = np.random.default_rng(2)
    raw = np.zeros((3, 17), np.float32)
    total = np.zeros((3, 3))
    for k in range(30):
        a = rng.uniform(-1.5, 1.5, (3, 3)).astype(np.float32)
        start = np.array([k % 12 == 0, k % 7 == 0, k == 0])
        total[start] = 0.0
        total = np.clip(total + 0.025 * np.clip(a, -1, 1), -1, 1)
        batch.observe(raw, start)
        out_b = batch.act(a)
        np.testing.assert_allclose(out_b, total, atol=1e-6)
        for i, io in enumerate(singles):
            io.observe(raw[i:i + 1], start[i:i + 1])
            np.testing.assert_allclose(io.act(a[i:i + 1])[0], out_b[i], atol=1e-7)


def test_action_increments_settings_are_checked():
    venv = make_sb3_vec_env_rate(1, 5)
    with pytest.raises(ValueError, match="action_increments"):
        AgentIO(AgentIOSpec(1.0, "lqg", action_increments=True), venv.unwrapped)
    with pytest.raises(ValueError, match="action_increments"):
        AgentIOSpec(action_increments=-1.0)
    from flexsat_gym.agents.errors import AgentsError
    from flexsat_gym.agents.hyperparams import check_hyperparams

    with pytest.raises(AgentsError, match="action_increments: expected"):
        check_hyperparams("ppo", {"action_increments": "yes"})
    check_hyperparams("ppo", {"action_increments": 0.25})


def test_action_increments_round_trip_through_save_and_load(tmp_path, capsys):
    """The training's final evaluation (AgentIOVecEnv) and `flexsat evaluate` of the saved run
    (TrainedPolicy from config.yaml) give the same return: the option is saved and reloaded."""
    from flexsat_gym.cli import main

    out = tmp_path / "run"
    hp = ["n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1", "action_increments:true",
          "time_feature:true", "policy_kwargs:{log_std_init: 0.0}"]
    assert main(["train", RATE_ENV, "--algo", "ppo", "--timesteps", "128", "--seed", "3", "--out", str(out),
                 "--hyperparams", *hp, "--eval-every", "128", "--eval-episodes", "2", "--checkpoint-every", "0",
                 "--no-progress"]) == 0, capsys.readouterr().err
    run = json.loads((out / "run.json").read_text())
    ev = tmp_path / "ev"
    assert main(["evaluate", RATE_ENV, "--policy", str(out), "--episodes", "2", "--seed", "100000", "--out", str(ev),
                 "--no-plots", "--no-normalize"]) == 0, capsys.readouterr().err
    m = json.loads((ev / "metrics.json").read_text())
    assert m["policy"] == "ppo+increments+time"
    assert abs(m["mean_return"] - run["final_eval"]["mean_return"]) <= 1e-9 * abs(m["mean_return"])
