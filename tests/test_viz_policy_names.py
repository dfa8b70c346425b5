"""Recordings name a policy object by its label/name attribute (else its type)."""

from flexsat_gym.envs.episodes import policy_name


class _Labelled:
    label = "ppo+residual_pd(x0.05)"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs, state


class _Named:
    name = "lqr"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs, state


class _Plain:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs, state


def test_policy_objects_are_named_by_label_then_name_then_type():
    assert policy_name(_Labelled()) == "ppo+residual_pd(x0.05)"
    assert policy_name(_Named()) == "lqr"
    assert policy_name(_Plain()) == "_Plain"


def test_resolve_policy_keeps_objects_and_their_names():
    from flexsat_gym.agents.policies import resolve_policy

    obj = _Labelled()
    assert resolve_policy(obj, env=None) == (obj, "ppo+residual_pd(x0.05)")
    assert resolve_policy(_Named(), env=None)[1] == "lqr"
    assert resolve_policy(_Plain(), env=None)[1] == "_Plain"


def test_resolve_policy_names_baselines_and_rejects_the_unknown(tmp_path):
    import gymnasium as gym
    import numpy as np
    import pytest

    import flexsat_gym  # noqa: F401
    from flexsat_gym.agents.errors import AgentsError
    from flexsat_gym.agents.policies import resolve_policy
    from flexsat_gym.control import PDController, ZeroController

    env = gym.make("FlexSat-Slew-v0")
    zero, name = resolve_policy("zero", env)
    assert isinstance(zero, ZeroController) and name == "zero"
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(zero.predict(obs)[0], np.zeros(3, np.float32))
    pd, name = resolve_policy("pd", env)
    assert isinstance(pd, PDController) and name == "pd"
    with pytest.raises(AgentsError, match=r"unknown policy 'nonsense'; expected one of: zero, pd, lqr, "
                                          r"lqg, shaped, mpc, oracle, PATH/model.zip"):
        resolve_policy("nonsense", env)
    with pytest.raises(AgentsError, match="no such model file"):
        resolve_policy(str(tmp_path / "missing.zip"), env)
