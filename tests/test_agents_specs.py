"""The typed inputs of the agents (TrainSpec, EvalSpec, MainJobSpec), the one policy resolver and
the name registries the command line is built from."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat_gym.agents.errors import AgentsError
from flexsat_gym.agents.evaluate import EvalSpec
from flexsat_gym.agents.flexsat_envs import make_vec
from flexsat_gym.agents.main_job import MainJobSpec
from flexsat_gym.agents.policies import resolve_policy
from flexsat_gym.agents.policy_names import (
    BASELINE_POLICIES,
    NON_PRIVILEGED_CLASSICAL,
    PRIVILEGED_POLICIES,
)
from flexsat_gym.agents.train import TrainSpec
from flexsat_gym.envs.episodes import policy_name

ENV = "FlexSat-Vibration-v0"


@pytest.mark.parametrize("kw, words", [
    ({"seed": 1.5}, ["TrainSpec.seed", "an integer", "1.5"]),
    ({"timesteps": "many"}, ["TrainSpec.timesteps", "'many'"]),
    ({"hyperparams": [1]}, ["TrainSpec.hyperparams", "a mapping"]),
    ({"eval_every": 0}, ["--eval-every: expected >= 1"]),
    ({"checkpoint_every": -1}, ["--checkpoint-every: expected >= 0", "found -1"]),
    ({"progress": "yes"}, ["TrainSpec.progress", "true or false"]),
])
def test_train_spec_rejects_bad_values_naming_the_field(tmp_path, kw, words):
    args = {"env_id": ENV, "algo": "ppo", "timesteps": 10, "seed": 0, "out": tmp_path / "o", **kw}
    with pytest.raises(AgentsError) as exc:
        TrainSpec(**args)
    for w in words:
        assert w in str(exc.value)
    assert TrainSpec(ENV, "ppo", None, 0, tmp_path / "o").timesteps is None


@pytest.mark.parametrize("kw, words", [
    ({"episodes": 0}, ["--episodes: expected >= 1, found 0"]),
    ({"seed": "0"}, ["EvalSpec.seed", "an integer"]),
    ({"pointing_tol": float("nan")}, ["EvalSpec.pointing_tol", "a finite number > 0"]),
    ({"energy_tol": -1.0}, ["EvalSpec.energy_tol", "-1.0"]),
    ({"rerun_episodes": 0}, ["EvalSpec.rerun_episodes", ">= 1"]),
    ({"algo": "dqn"}, ["EvalSpec.algo", "'dqn'"]),
    ({"env_kwargs": "x"}, ["EvalSpec.env_kwargs", "a mapping"]),
])
def test_eval_spec_rejects_bad_values_naming_the_field(kw, words):
    with pytest.raises(AgentsError) as exc:
        EvalSpec(ENV, "pd", **kw)
    for w in words:
        assert w in str(exc.value)


def test_main_job_spec_checks_its_budgets():
    with pytest.raises(AgentsError, match="--timesteps and --episodes: expected >= 1"):
        MainJobSpec(timesteps=0)
    with pytest.raises(AgentsError, match="--ars-timesteps: expected >= 0"):
        MainJobSpec(ars_timesteps=-1)


def test_policy_names_come_from_the_control_registry():
    from flexsat_gym.control import BASELINES
    from flexsat_gym.control.oracle import PRIVILEGED

    assert BASELINE_POLICIES == tuple(BASELINES) and PRIVILEGED_POLICIES == tuple(PRIVILEGED)
    assert NON_PRIVILEGED_CLASSICAL == ("pd", "lqg", "shaped", "mpc")


def test_resolve_policy_names_baselines_and_suggests_for_typos():
    venv = make_vec(ENV, 2, {"max_episode_steps": 5})
    env = make_vec(ENV, 1, {"max_episode_steps": 5})
    try:
        for name in BASELINE_POLICIES:
            pol, label = resolve_policy(name, venv)
            assert label == name
            action, _ = pol.predict(venv.reset(seed=0)[0])
            assert np.asarray(action).shape == (2, 3) and np.all(np.abs(action) <= 1.0)
        same, label = resolve_policy(pol, env)
        assert same is pol and label == policy_name(pol) == BASELINE_POLICIES[-1]   # an object: its label
        with pytest.raises(AgentsError, match="unknown policy 'lqgg'.*did you mean 'lqg'.*no such model file"):
            resolve_policy("lqgg", venv)
    finally:
        venv.close()
        env.close()


def test_algorithm_registry_resolves_every_algorithm():
    pytest.importorskip("sb3_contrib")
    from flexsat_gym.agents.algorithms import ALGOS, algo_class, check_algo

    for name in ALGOS:
        assert hasattr(algo_class(name), "learn"), name
    assert algo_class("ars").__name__ == "PairedARS"
    assert check_algo("PPO_LSTM") == "recurrent_ppo"
    with pytest.raises(AgentsError, match="did you mean 'td3'"):
        check_algo("td4")
