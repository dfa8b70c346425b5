"""The total elastic coordinates of a spacecraft are bounded (MAX_ELASTIC_COORDINATES): building
a model grows with the cube of that total, so an over-bound spacecraft is refused at
validation, at once, naming the field; the largest allowed one is accepted."""

import dataclasses
import time

import gymnasium as gym
import pytest

import flexsat_gym  # noqa: F401  (registers the envs)
from flexsat_gym.dynamics import MAX_ELASTIC_COORDINATES, Spacecraft, default_spacecraft
from flexsat_gym.envs.config import ConfigError, SpacecraftConfig, load_spacecraft

MODES = 12   # the most modes a configured appendage may have


def _apps(n_app, n_modes):
    wing = default_spacecraft().appendages[0]
    return [dataclasses.replace(wing, n_modes=n_modes, name=f"a{i}") for i in range(n_app)]


def test_bound_is_a_whole_number_of_largest_appendages():
    assert MAX_ELASTIC_COORDINATES % (2 * MODES) == 0


def test_dynamics_spacecraft_over_the_bound_is_refused_fast():
    n_app = MAX_ELASTIC_COORDINATES // (2 * MODES) + 1
    hub = default_spacecraft().hub
    apps = _apps(n_app, MODES)
    t = time.perf_counter()
    with pytest.raises(ValueError, match=rf"^Spacecraft\.appendages: {2 * MODES * n_app} elastic "
                       rf"coordinates \(sum of 2 x n_modes per appendage\); at most "
                       rf"{MAX_ELASTIC_COORDINATES}"):
        Spacecraft(hub=hub, appendages=apps)
    assert time.perf_counter() - t < 1.0


def test_dynamics_spacecraft_at_the_bound_is_accepted():
    craft = Spacecraft(hub=default_spacecraft().hub,
                       appendages=_apps(MAX_ELASTIC_COORDINATES // (2 * MODES), MODES))
    assert craft.n_elastic == MAX_ELASTIC_COORDINATES


def _config_apps(n_app):
    wing = load_spacecraft("default").appendages[0]
    return [dict(n_modes=MODES, name=f"a{i}", root=list(wing.root), axis=list(wing.axis),
                 bending_axis=list(wing.bending_axis)) for i in range(n_app)]


@pytest.mark.parametrize("n_app", [MAX_ELASTIC_COORDINATES // (2 * MODES) + 1, 40])
def test_env_config_over_the_bound_is_one_config_error_before_any_model(n_app):
    t = time.perf_counter()
    with pytest.raises(ConfigError, match=rf"^spacecraft\.appendages: {2 * MODES * n_app} elastic "
                       rf"coordinates .*at most {MAX_ELASTIC_COORDINATES}"):
        gym.make("FlexSat-Vibration-v0", spacecraft={"appendages": _config_apps(n_app)})
    assert time.perf_counter() - t < 1.0


def test_env_config_dataclass_over_the_bound_names_the_field():
    base = load_spacecraft("default")
    apps = tuple(dataclasses.replace(base.appendages[0], n_modes=MODES) for _ in range(5))
    with pytest.raises(ValueError, match=r"^appendages: 120 elastic coordinates"):
        dataclasses.replace(base, appendages=apps)


def test_env_config_at_the_bound_is_accepted():
    base = load_spacecraft("default")
    apps = tuple(dataclasses.replace(base.appendages[0], n_modes=MODES, name=f"a{i}")
                 for i in range(MAX_ELASTIC_COORDINATES // (2 * MODES)))
    cfg = dataclasses.replace(base, appendages=apps)
    assert isinstance(cfg, SpacecraftConfig)
    assert cfg.to_spacecraft().n_elastic == MAX_ELASTIC_COORDINATES
