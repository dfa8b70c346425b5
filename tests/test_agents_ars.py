"""``--algo ars`` (flexsat_gym.agents.ars: sb3-contrib's ARS with paired, batched episodes) and
the ``observe_estimate`` features it learns on (the LQG's estimate, from the sensors only)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sb3_contrib")
th = pytest.importorskip("torch")

from flexsat_gym.agents.evaluate import rollout  # noqa: E402
from flexsat_gym.agents.flexsat_envs import make_vec  # noqa: E402
from flexsat_gym.agents.wrappers import AgentIO, AgentIOSpec  # noqa: E402

ENV = "FlexSat-VibrationRateLimited-v0"
SHORT = {"max_episode_steps": 25}
IO = {"residual": "lqg", "observe_base": True, "observe_estimate": True}


def _model(io=IO, n_delta=2, n_eval_episodes=2, seed=3):
    from flexsat_gym.agents.ars import PairedARS
    from flexsat_gym.agents.sb3_vec_env import AgentIOVecEnv
    from flexsat_gym.agents.wrappers import agent_io_from_hyperparams
    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(ENV, n_envs=1, seed=seed, **SHORT)
    venv = AgentIOVecEnv(venv, agent_io_from_hyperparams(io, venv.unwrapped, 25))
    return PairedARS("LinearPolicy", venv, env_id=ENV, env_kwargs=SHORT, io_hyperparams=io,
                     n_delta=n_delta, n_eval_episodes=n_eval_episodes, delta_std=0.01,
                     learning_rate=0.01, seed=seed, device="cpu")


def test_candidates_share_their_episodes_and_zero_is_the_lqg():
    """Two candidates with the same weights get bit-identical returns on every paired episode
    (common random numbers: the same seeds, sensor noise included); the zero policy's returns are
    the LQG's own, episode for episode, as `flexsat evaluate --policy lqg` measures them; a
    perturbed candidate differs."""
    m = _model()
    n = m.n_params
    w = th.as_tensor(np.random.default_rng(0).normal(0.0, 0.05, n), dtype=th.float32)
    seeds = np.array([123, 456, 789])
    R, L = m.candidate_returns(th.stack([w, w, th.zeros(n)]), seeds)
    assert R.shape == (3, 3) and (L == 25).all()
    assert np.array_equal(R[0], R[1])
    lqg = [sum(t.reward) for s in seeds for t in rollout(ENV, "lqg", 1, seed=int(s), env_kwargs=SHORT)[0]]
    np.testing.assert_allclose(R[2], lqg, rtol=1e-12, atol=0)
    assert np.abs(R[0] - R[2]).max() > 1e-6
    # the next iteration reuses the batch: nothing of the last one carries over
    R2, _ = m.candidate_returns(th.stack([th.zeros(n), w, w]), seeds)
    assert np.array_equal(R2[0], R[2]) and np.array_equal(R2[1], R[0]) and np.array_equal(R2[2], R[0])
    m.close_batch()


def test_batched_linear_policies_act_as_the_saved_policy():
    """The batched product of the evaluation (weights read from the parameter vector) gives the
    action that the policy's own ``predict`` gives (clipped to [-1, 1]) for the same weights."""
    m = _model()
    rng = np.random.default_rng(1)
    w = th.as_tensor(rng.normal(0.0, 0.3, m.n_params), dtype=th.float32)
    W, b = m._linear_maps(th.stack([w]))
    th.nn.utils.vector_to_parameters(w, m.policy.parameters())
    obs = rng.normal(0.0, 2.0, (5, m.observation_space.shape[0])).astype(np.float32)
    a, _ = m.policy.predict(obs, deterministic=True)
    np.testing.assert_allclose(np.clip(obs @ W[0].T + b[0], -1, 1), a, atol=1e-5)


def test_an_iteration_moves_the_policy_towards_the_better_candidate(tmp_path):
    """`flexsat train --algo ars` runs, writes a model that `flexsat evaluate` loads with its
    transforms (observation = sensors + LQG command + the LQG's estimate), and the ARS update
    moved the weights off zero; the periodic evaluation wrote its points."""
    from flexsat_gym.agents.policies import load_trained
    from flexsat_gym.agents.train import TrainSpec, train

    out = tmp_path / "ars"
    hp = {**IO, "n_delta": 2, "n_top": 1, "n_eval_episodes": 2, "env_kwargs": SHORT,
          "delta_std": 0.01, "learning_rate": 0.01}
    run = train(TrainSpec(ENV, "ars", 2 * 2 * 2 * 25 * 3, 0, out, hyperparams=hp, progress=False, quiet=True,
                eval_every=200, eval_episodes=2, checkpoint_every=0))
    assert run["status"] == "completed" and run["total_timesteps"] == 600
    pol = load_trained(out / "model.zip")
    assert pol.algo == "ars" and pol.label == "ars+residual_lqg(x1)+base_obs+estimate"
    venv = make_vec(ENV, 1, SHORT)
    io = AgentIO(AgentIOSpec(1.0, "lqg", observe_base=True, observe_estimate=True), venv)
    assert pol.model.observation_space.shape == (venv.single_observation_space.shape[0] + 3 + io.n_estimate,)
    w = th.nn.utils.parameters_to_vector(pol.model.policy.parameters()).detach().numpy()
    assert np.abs(w).max() > 1e-4
    trajs, _, _ = rollout(ENV, str(out / "model.zip"), 2, seed=7, env_kwargs=SHORT)
    assert all(np.isfinite(t.reward).all() and len(t.reward) == 25 for t in trajs)
    rows = (out / "eval_log.csv").read_text().splitlines()
    assert len(rows) >= 3      # header, periodic points, the final one


def test_ars_hyperparameters_are_checked():
    """sb3-contrib's ARS arguments pass (through the subclass's **kwargs), a misspelt one is an
    error naming it, and the run-supplied env_id is not a hyperparameter."""
    from flexsat_gym.agents.errors import AgentsError
    from flexsat_gym.agents.hyperparams import resolve_hyperparams

    hp = resolve_hyperparams("ars", ENV, None, {"n_delta": 4, "n_top": 2, "delta_std": 0.01})
    assert hp["n_delta"] == 4 and hp["policy"] == "LinearPolicy"
    with pytest.raises(AgentsError, match="n_deltas.*did you mean 'n_delta'"):
        resolve_hyperparams("ars", ENV, None, {"n_deltas": 4})
    with pytest.raises(AgentsError, match="env_id"):
        resolve_hyperparams("ars", ENV, None, {"env_id": ENV})


def test_estimate_features_are_scaled_and_from_the_lqg():
    """The estimate features are the LQG's own state, scaled by fixed positive scales: the
    clip deficit is exactly zero on a command the torque bound and the rate limit leave alone
    (and nonzero where the rate limit clips), the lag-state group equals the LQG's actuator copy,
    and the same episode gives the same features (no hidden randomness)."""
    venv = make_vec(ENV, 4, SHORT)
    io = AgentIO(AgentIOSpec(1.0, "lqg", observe_base=True, observe_estimate=True), venv)
    base = io.base
    sizes = base.feature_sizes()
    scales = base.feature_scales()
    assert len(scales) == io.n_estimate == sum(sizes.values()) and (scales > 0).all() and np.isfinite(scales).all()
    off = np.cumsum([0, *sizes.values()])
    g = dict(zip(sizes, zip(off[:-1], off[1:], strict=True), strict=True))

    def episode():
        raw, _ = venv.reset(seed=[5, 6, 7, 8])
        start = np.ones(4, bool)
        feats = []
        for _ in range(25):
            o = io.observe(raw, start)
            start[:] = False
            feats.append((o, io.state))
            raw, *_ = venv.step(io.act(np.zeros((4, 3), np.float32)))
        return feats

    a, b = episode(), episode()
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a, b, strict=True))
    n0 = venv.single_observation_space.shape[0] + 3
    clipped = free = 0
    for o, st in a:
        f = o[:, n0:].astype(float) * scales
        lo, hi = g["lag_torque"]
        np.testing.assert_allclose(f[:, lo:hi], st.before.torque, rtol=1e-6, atol=1e-9)
        lo, hi = g["clip_deficit"]
        d = f[:, lo:hi]
        z = st.z[:, :base.dm.nz]
        s = np.concatenate([z, st.before.torque, st.before.buffer.reshape(4, -1)], axis=1)
        lin = -s @ base.K.T
        same = np.isclose(lin, st.cmd, rtol=0, atol=1e-12)
        free += same.sum()
        clipped += (~same).sum()
        np.testing.assert_allclose(d[same], 0.0, atol=1e-9)
        np.testing.assert_allclose(d[~same], (lin - st.cmd)[~same], rtol=1e-5, atol=1e-9)
    assert clipped > 0 and free > 0
    with pytest.raises(ValueError, match="observe_estimate"):
        AgentIO(AgentIOSpec(1.0, "pd", observe_estimate=True), venv)


def test_observe_sensors_false_leaves_only_the_additions():
    """Without the raw channels the policy sees [base command, estimate] and nothing else: the
    training wrapper's space, the loader's space and the observation agree; asking for no
    sensors and no estimate is an error naming the key."""
    from flexsat_gym.agents.policies import policy_observation_space

    venv = make_vec(ENV, 2, SHORT)
    hp = {**IO, "observe_sensors": False}
    io = AgentIO(AgentIOSpec(1.0, "lqg", observe_base=True, observe_estimate=True, observe_sensors=False), venv)
    full = AgentIO(AgentIOSpec(1.0, "lqg", observe_base=True, observe_estimate=True), venv)
    raw, _ = venv.reset(seed=[1, 2])
    o, f = io.observe(raw, np.ones(2, bool)), full.observe(raw, np.ones(2, bool))
    n = venv.single_observation_space.shape[0]
    assert o.shape == (2, 3 + io.n_estimate) and np.array_equal(o, f[:, n:])
    space = policy_observation_space(venv.single_observation_space, hp, venv)
    assert space.shape == io.observation_space(venv.single_observation_space).shape == (3 + io.n_estimate,)
    with pytest.raises(ValueError, match="observe_sensors"):
        AgentIO(AgentIOSpec(1.0, "lqg", observe_base=True, observe_sensors=False), venv)


def test_feature_scales_are_never_tiny():
    """No group gets a scale far below the others (a tiny scale turns a small weight into a
    large gain): on a task that starts with elastic energy each group's scale is its closed-loop
    RMS, within 1e-9 of the largest; on a task that starts at rest (Disturbance: the prior is
    zero) every scale is 1, not the 1e-20 the zero prior would give."""
    import gymnasium as gym

    from flexsat_gym.control import make_baseline

    for env_id in (ENV, "FlexSat-Disturbance-v0"):
        s = make_baseline("lqg", gym.make(env_id)).feature_scales()
        assert np.isfinite(s).all() and s.min() >= 1e-9 * s.max(), env_id
    rl = make_baseline("lqg", gym.make(ENV)).feature_scales()
    assert rl.min() < 1e-2 and rl.max() == 1.0      # real RMS values (rad, m, N m), signs at 1
    assert np.array_equal(make_baseline("lqg", gym.make("FlexSat-Disturbance-v0")).feature_scales(),
                          np.ones_like(s))
