"""FlexSat env configuration: presets, YAML loading, validation errors (field, expected, found,
file:line), kwargs overrides."""

from __future__ import annotations

import pathlib

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401
from flexsat_gym.dynamics import HybridModel, default_spacecraft, kane_spacecraft
from flexsat_gym.envs import ConfigError, FlexSatEnv, env_presets, load_config, spacecraft_presets

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "flexsat_gym" / "configs"


def test_presets_listed_from_the_one_configs_folder():
    assert {"default", "kane", "two_arrays_antenna"} <= set(spacecraft_presets())
    assert "slew_randomized" in env_presets()
    assert (ROOT / "configs").resolve() == PKG          # the checkout's configs/ is the package's
    assert set(spacecraft_presets()) == {p.stem for p in (PKG / "spacecraft").glob("*.yaml")}
    assert set(env_presets()) == {p.stem for p in (PKG / "env").glob("*.yaml")}


def test_default_preset_is_the_dynamics_default_spacecraft():
    cfg = load_config(task="slew")
    m1 = HybridModel(cfg.spacecraft.to_spacecraft())
    m2 = HybridModel(default_spacecraft())
    np.testing.assert_allclose(m1.natural_frequencies(), m2.natural_frequencies(), rtol=1e-12)
    np.testing.assert_allclose(m1.inv.Mee, m2.inv.Mee, rtol=1e-12, atol=1e-15)
    k = load_config(spacecraft="kane").spacecraft.to_spacecraft()
    np.testing.assert_allclose(HybridModel(k).inv.K, HybridModel(kane_spacecraft()).inv.K,
                               rtol=1e-12)


@pytest.mark.parametrize("name", ["two_arrays_antenna", "kane"])
def test_env_on_every_spacecraft_preset(name):
    env = FlexSatEnv(task="disturbance", spacecraft=name)
    obs, _ = env.reset(seed=0)
    n_app = len(env.model.spacecraft.appendages)
    assert obs.shape == (3 + 3 + 4 * n_app + 3,)
    for _ in range(3):
        obs, r, *_ = env.step(np.ones(3))
    assert np.isfinite(obs).all() and np.isfinite(r)


def test_yaml_path_and_kwargs_override(tmp_path):
    p = tmp_path / "my.yaml"
    p.write_text("task:\n  kind: slew\n  angle_range_deg: [20, 30]\nactuator:\n"
                 "  max_torque: 2.0\nspacecraft: kane\n")
    cfg = load_config(str(p), actuator={"delay_steps": 2})
    assert cfg.task.angle_range_deg == (20.0, 30.0)
    assert cfg.actuator.max_torque == (2.0, 2.0, 2.0) and cfg.actuator.delay_steps == 2
    assert cfg.spacecraft.name == "kane"
    env = gym.make("FlexSat-Slew-v0", config=str(p))
    assert env.unwrapped.config.task.angle_range_deg == (20.0, 30.0)
    with pytest.raises(ConfigError, match=r"task: the config's task 'slew' conflicts with the "
                                          r"requested task 'vibration'.*\(my\.yaml:1\)"):
        gym.make("FlexSat-Vibration-v0", config=str(p))
    env = gym.make("FlexSat-Slew-v0", task={"kind": "slew", "axis": "random"},
                   sensors={"noise": False, "strain_stations": [0.0]})
    u = env.unwrapped
    assert u.config.task.axis == "random" and u.config.sensors.noise is False
    assert u.observation_layout()["strain"].size == 4
    assert u.observation_layout()["gyro"].noise_std.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("kwargs,match", [
    ({"actuator": {"max_torque": -1.0}},
     r"actuator\.max_torque\[0\]: expected a finite number > 0.0 \[N m\], found -1.0"),
    ({"sensors": {"gyro_noise": 1.0}}, r"sensors\.gyro_noise: unknown key; expected one of"),
    ({"task": {"kind": "slew", "axis": "w"}}, r"task\.axis: expected one of 'x'.*found 'w'"),
    ({"task": "docking"}, r"task.*expected one of 'vibration', 'slew', 'disturbance'"),
    ({"sensors": {"sensors": ["gyro", "lidar"]}}, r"sensors\.sensors\[1\]: expected one of"),
    ({"spacecraft": {"appendages": [{"length": 0.0}]}},
     r"spacecraft\.appendages\[0\]\.length: expected a finite number > 0.0 \[m\], found 0.0"),
    ({"spacecraft": {"appendages": [{"bending_axis": [1, 0, 0]}]}},
     r"spacecraft\.appendages\[0\]\.bending_axis: expected a direction orthogonal"),
    ({"spacecraft": "no_such_preset"}, r"spacecraft: expected a preset name"),
    ({"randomization": {"bending_stiffness_scale": [1.2, 0.8]}},
     r"randomization\.bending_stiffness_scale: expected a pair \[low, high\] with low <= high"),
    ({"dt": 0.0}, r"dt: expected a finite number > 0.0"),
    ({"reward": {"vibration": "energy"}}, r"reward\.vibration: expected one of 'modal_energy'"),
])
def test_bad_configs_name_field_expected_found(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        load_config(**kwargs)
    with pytest.raises(ValueError, match=match):     # ConfigError is a ValueError
        gym.make("FlexSat-Slew-v0", **kwargs)


def test_yaml_errors_carry_file_and_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("task: slew\nactuator:\n  max_torque: 1.0\n  lag: 0.1\n")
    with pytest.raises(ConfigError, match=r"actuator\.lag: unknown key.*\(bad\.yaml:4\)"):
        load_config(str(p))
    p.write_text("task: slew\nreward:\n  pointing_weight: 1.0\n\n  max_strain: -3\n")
    with pytest.raises(ConfigError, match=r"reward\.max_strain: expected .* found -3 "
                                          r"\(bad\.yaml:5\)"):
        load_config(str(p))
    p.write_text("task: [unclosed\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_config(str(p))
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(str(tmp_path / "missing.yaml"))


def test_env_config_round_trips_through_dict():
    cfg = load_config("slew_randomized")
    assert load_config(cfg.to_dict()) == cfg
    assert load_config(cfg) == cfg


def test_spacecraft_config_is_the_dynamics_schema_and_default():
    """The YAML keys of a spacecraft are the dynamics' field names; the Python defaults, the
    shipped default preset and dynamics.default_spacecraft() are one spacecraft."""
    from dataclasses import asdict, fields

    from flexsat_gym.dynamics import Appendage, Hub
    from flexsat_gym.envs.config import AppendageConfig, HubConfig, SpacecraftConfig, load_spacecraft

    assert [f.name for f in fields(HubConfig)] == [f.name for f in fields(Hub)]
    assert [f.name for f in fields(AppendageConfig)] == [f.name for f in fields(Appendage)]
    derived = SpacecraftConfig.from_spacecraft(default_spacecraft())
    assert asdict(SpacecraftConfig()) == asdict(derived)
    assert asdict(load_spacecraft("default")) == asdict(SpacecraftConfig())
    assert AppendageConfig().name == "appendage" and HubConfig().mass == default_spacecraft().hub.mass
    with pytest.raises(ValueError, match="not a uniform beam"):
        AppendageConfig.from_appendage(Appendage(length=2.0, mass_per_length=lambda s: 1.0 + s,
                                                 bending_stiffness=(1.0, 1.0)))


@pytest.mark.parametrize("key", ["spacecraft", "config"])
def test_a_file_that_is_no_mapping_is_named_without_echoing_its_contents(tmp_path, key):
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET_TOKEN=abc123\n")
    kwargs = {"spacecraft": str(secret)} if key == "spacecraft" else {"config": str(secret)}
    with pytest.raises(ConfigError, match=r"secret.txt'?: expected a YAML mapping of settings, found a str") as e:
        load_config(**kwargs)
    assert "SECRET" not in str(e.value) and "abc123" not in str(e.value)
