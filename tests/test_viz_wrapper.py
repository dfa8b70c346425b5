"""RecordEpisodes (selective per-episode files, vector sub-env) and record_rollouts."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("rerun")

from flexsat_gym.dynamics import HybridModel, kane_spacecraft  # noqa: E402
from flexsat_gym.viz import RecordEpisodes, read_rrd, record_rollouts, record_sub_env  # noqa: E402

N_STEPS = 8


class _StandIn(gym.Env):
    """The FlexSat env interface the viz code relies on (model, info['state'], reward_terms),
    so these tests run whether or not flexsat_gym.envs is there."""

    metadata = {"render_modes": []}

    def __init__(self):
        self.model = HybridModel(kane_spacecraft())
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        w = self.np_random.uniform(-0.01, 0.01, 3)
        self.x, self.n = self.model.state(omega=w), 0
        return self.x[self.model.sl_omega].copy(), {"state": self.x.copy(), "t": 0.0}

    def step(self, action):
        tau = 0.5 * np.clip(np.asarray(action, float), -1, 1)
        self.x = self.model.step(self.x, tau)
        self.n += 1
        w = self.x[self.model.sl_omega]
        terms = {"rate": -float(w @ w), "effort": -float(tau @ tau)}
        info = {"state": self.x.copy(), "t": self.n * self.model.dt, "reward_terms": terms,
                "torque": tau}
        return w.copy(), sum(terms.values()), False, self.n >= N_STEPS, info


def _run(env, episodes, seed=0):
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        done = False
        while not done:
            *_, term, trunc, _ = env.step(np.array([0.2, 0.0, 1.0]))
            done = term or trunc


def test_every_k_th_episode_one_file_each(tmp_path):
    env = RecordEpisodes(_StandIn(), tmp_path, every=2, name_prefix="standin", policy="const")
    _run(env, 5)
    env.close()
    assert [p.name for p in env.recorded_paths] == [
        "standin-episode-0.rrd", "standin-episode-2.rrd", "standin-episode-4.rrd"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in
                                                                 env.recorded_paths)
    data = read_rrd(env.recorded_paths[1])
    t, w = data.column("/plots/body_rates", "Scalars:scalars")
    assert len(t) == N_STEPS + 1                    # the reset sample and every step
    np.testing.assert_allclose(t, np.arange(N_STEPS + 1) * 0.05, atol=1e-9)
    assert data.properties["seed"] == 2 and data.properties["policy"] == "const"
    _, tau = data.column("/plots/torque", "Scalars:scalars")
    np.testing.assert_allclose(tau, np.tile([0.1, 0.0, 0.5], (N_STEPS, 1)), atol=1e-12)
    # the recorded episode is the env's own trajectory: replay it and compare the rates
    ref = _StandIn()
    ref.reset(seed=2)
    rates = [ref.x[ref.model.sl_omega]]
    for _ in range(N_STEPS):
        ref.step(np.array([0.2, 0.0, 1.0]))
        rates.append(ref.x[ref.model.sl_omega])
    np.testing.assert_allclose(w, np.degrees(rates), rtol=1e-12, atol=1e-14)
    assert {"/plots/reward/rate", "/plots/reward/effort"} <= data.entity_paths


def test_episode_list_and_validation(tmp_path):
    env = RecordEpisodes(_StandIn(), tmp_path, episodes=[1], name_prefix="x")
    _run(env, 3)
    env.close()
    assert [p.name for p in env.recorded_paths] == ["x-episode-1.rrd"]
    with pytest.raises(ValueError, match="at most one"):
        RecordEpisodes(_StandIn(), tmp_path, every=2, episodes=[1])
    with pytest.raises(ValueError, match="every"):
        RecordEpisodes(_StandIn(), tmp_path, every=0)
    with pytest.raises(ValueError, match="FlexSat env"):
        RecordEpisodes(gym.make("CartPole-v1"), tmp_path)


def test_one_sub_env_of_a_vector_env(tmp_path):
    fns = record_sub_env([_StandIn] * 3, tmp_path, index=1, every=1, name_prefix="sub")
    venv = gym.vector.SyncVectorEnv(fns)
    venv.reset(seed=10)
    for _ in range(N_STEPS + 2):                    # past one autoreset
        venv.step(np.zeros((3, 3), np.float32))
    venv.close()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files[0] == "sub-episode-0.rrd" and all(f.startswith("sub-") for f in files)
    data = read_rrd(tmp_path / "sub-episode-0.rrd")
    assert data.properties["seed"] == 11             # sub-env 1 of a vector env seeded 10
    assert len(data.column("/plots/body_rates", "Scalars:scalars")[0]) == N_STEPS + 1


class _Zero:
    """No torque (a policy object for record_rollouts, named "zero")."""

    name = "zero"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(3, np.float32), state


def test_record_rollouts_episodes_end_to_end(tmp_path):
    out = tmp_path / "roll.rrd"
    res = record_rollouts(_StandIn(), _Zero(), episodes=2, seed=4, out=out)
    assert res["lengths"] == [N_STEPS, N_STEPS] and res["policy"] == "zero"
    data = read_rrd(out)
    t, _ = data.column("/plots/body_rates", "Scalars:scalars")
    n = N_STEPS + 1
    assert len(t) == 2 * n
    np.testing.assert_allclose(t[n:], t[n - 1] + 0.05 + t[:n], atol=1e-9)
    _, text = data.column("/events", "TextLog:text")
    assert [m[0].split(":")[0] for m in text] == [
        "episode 0 start (seed 4)", "episode 0 end", "episode 1 start (seed 5)", "episode 1 end"]


def test_record_rollouts_takes_a_policy_object_and_options(tmp_path):
    from flexsat_gym.viz import RolloutOptions

    with pytest.raises(TypeError, match="expected an object with predict"):
        record_rollouts(_StandIn(), "zero", out=tmp_path / "a.rrd")
    with pytest.raises(ValueError, match="episodes: expected >= 1"):
        RolloutOptions(episodes=0)
    with pytest.raises(TypeError, match="not both"):
        record_rollouts(_StandIn(), _Zero(), RolloutOptions(), seed=1)
    assert not (tmp_path / "a.rrd").exists()
    opts = RolloutOptions(seed=7, max_steps=3, out=tmp_path / "b.rrd")
    res = record_rollouts(_StandIn(), _Zero(), opts, name="none at all")
    assert res["lengths"] == [3] and res["policy"] == "none at all"
    assert read_rrd(tmp_path / "b.rrd").properties["seed"] == 7


def test_record_rollouts_logs_what_the_policy_returns(tmp_path):
    class _Const:
        label = "const"

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.array([0.0, 0.0, 1.0], np.float32), state

    res = record_rollouts(_StandIn(), _Const(), out=tmp_path / "c.rrd")
    assert res["policy"] == "const" and res["lengths"] == [N_STEPS]
    _, tau = read_rrd(tmp_path / "c.rrd").column("/plots/torque", "Scalars:scalars")
    np.testing.assert_allclose(tau[-1], [0.0, 0.0, 0.5])


def test_wrapper_options_object_or_keywords(tmp_path):
    from flexsat_gym.viz.wrapper import EpisodeRecordingOptions

    opts = EpisodeRecordingOptions(every=2, name_prefix="opt")
    env = RecordEpisodes(_StandIn(), tmp_path, opts)
    _run(env, 3)
    env.close()
    assert [p.name for p in env.recorded_paths] == ["opt-episode-0.rrd", "opt-episode-2.rrd"]
    with pytest.raises(TypeError, match="not both"):
        RecordEpisodes(_StandIn(), tmp_path, opts, every=3)
    with pytest.raises(ValueError, match="exaggeration"):
        RecordEpisodes(_StandIn(), tmp_path, exaggeration=-1.0)
