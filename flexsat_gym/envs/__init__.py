"""Gymnasium environments of flexsat_gym (see :class:`FlexSatEnv` for the full description).

Registered on ``import flexsat_gym``::

    FlexSat-Vibration-v0   FlexSat-Slew-v0   FlexSat-Disturbance-v0
    FlexSat-VibrationActuator-v0   FlexSat-VibrationRateLimited-v0
    FlexSat-VibrationActuatorRandomized-v0   FlexSat-VibrationRateLimitedRandomized-v0
    FlexSat-WheelSlew-v0   FlexSat-ThrusterVibration-v0   FlexSat-ThrusterSlew-v0

(VibrationActuator, VibrationRateLimited, VibrationActuatorRandomized,
VibrationRateLimitedRandomized: the Vibration task with actuator dynamics, the last two with a
structure randomised per episode; WheelSlew: a 30-45 deg slew about z with reaction wheels whose momentum
limit binds; ThrusterVibration, ThrusterSlew: the vibration and slew tasks flown with on/off
thrusters, propellant in the reward; the env presets of :data:`ENV_PRESETS`; see docs/benchmark.md)

each with a ``vector_entry_point`` (:class:`FlexSatVectorEnv`); the stable-baselines3 adapter is
:class:`flexsat_gym.envs.sb3.FlexSatSB3VecEnv` (imported on demand: it needs the ``train``
extra).  The names below are imported lazily, so that registering the ids stays cheap.
"""

from __future__ import annotations

import importlib

__all__ = [
    "FlexSatEnv", "FlexSatVectorEnv", "register_envs", "ENV_IDS", "ENV_PRESETS", "REWARD_TERMS",
    "EnvConfig", "SpacecraftConfig", "HubConfig", "AppendageConfig", "VibrationTaskConfig",
    "SlewTaskConfig", "DisturbanceTaskConfig", "SensorConfig", "ActuatorConfig", "RewardConfig",
    "RandomizationConfig", "ConfigError", "load_config", "default_config", "load_spacecraft",
    "spacecraft_presets", "env_presets",
]

#: id -> (task, max_episode_steps, reward_threshold).  The thresholds sit at the mean return of
#: the classical full-state LQR baseline (flexsat_gym.control, default settings, over 16
#: episodes: Vibration -6.2, Slew -98, Disturbance -4.2; zero torque: -33, -435, -107), rounded
#: towards easier: an agent above them matches classical control.
ENV_IDS = {
    "FlexSat-Vibration-v0": ("vibration", 600, -10.0),
    "FlexSat-Slew-v0": ("slew", 1000, -120.0),
    "FlexSat-Disturbance-v0": ("disturbance", 600, -5.0),
    # benchmark tasks with actuator dynamics: thresholds at the mean return of the
    # actuator-aware lqg baseline (10 episodes from seed 1000), rounded towards easier
    "FlexSat-VibrationActuator-v0": ("vibration", 600, -16.0),
    "FlexSat-VibrationRateLimited-v0": ("vibration", 600, -300.0),
    "FlexSat-VibrationActuatorRandomized-v0": ("vibration", 600, -16.0),
    # VibrationRateLimited's actuator and a wider structural randomisation: threshold at the
    # mean return of the actuator-aware lqg baseline (6 episodes from seed 1000: -273.6),
    # rounded towards easier
    "FlexSat-VibrationRateLimitedRandomized-v0": ("vibration", 600, -300.0),
    # reaction wheels with a null-space bias momentum (configs/env/wheel_slew.yaml): threshold
    # at the mean return of the best classical baseline, shaped with wheel allocation (5
    # episodes from seed 0: -3458; pd -3883, zero torque -7479), rounded towards easier
    "FlexSat-WheelSlew-v0": ("slew", 2000, -3500.0),
    # on/off thrusters (configs/env/thruster_vibration.yaml): threshold at the mean return of
    # the lqg baseline through allocation and PWPF modulation (4 episodes from seed 1000:
    # -253.1; mpc -256.1, pd -416.4, zero thrust -344.8), rounded towards easier
    "FlexSat-ThrusterVibration-v0": ("vibration", 600, -300.0),
    # the slew with on/off thrusters (configs/env/thruster_slew.yaml): threshold at the mean
    # return of the best classical baseline, the lqg through allocation and PWPF modulation
    # (20 episodes from seed 1000: -243.3; shaped -245.1, pd -344.7, zero thrust -466.0),
    # rounded towards easier
    "FlexSat-ThrusterSlew-v0": ("slew", 1000, -250.0),
}

#: id -> env preset (configs/env/<name>.yaml) that the
#: id is registered with
ENV_PRESETS = {
    "FlexSat-VibrationActuator-v0": "vibration_realistic_actuator",
    "FlexSat-VibrationRateLimited-v0": "vibration_rate_limited",
    "FlexSat-VibrationActuatorRandomized-v0": "vibration_actuator_randomized",
    "FlexSat-VibrationRateLimitedRandomized-v0": "vibration_rate_limited_randomized",
    "FlexSat-WheelSlew-v0": "wheel_slew",
    "FlexSat-ThrusterVibration-v0": "thruster_vibration",
    "FlexSat-ThrusterSlew-v0": "thruster_slew",
}

_LAZY = {"FlexSatEnv": "env", "FlexSatVectorEnv": "vector", "REWARD_TERMS": "rewards"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    if name in __all__:
        return getattr(importlib.import_module(".config", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register_envs() -> None:
    """Register the FlexSat ids with gymnasium (idempotent); see :data:`ENV_IDS`.  The
    ``reward_threshold`` holds for the default settings only."""
    from gymnasium.envs.registration import register, registry

    for env_id, (task, steps, threshold) in ENV_IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point="flexsat_gym.envs.env:FlexSatEnv",
                 vector_entry_point="flexsat_gym.envs.vector:FlexSatVectorEnv",
                 max_episode_steps=steps, reward_threshold=threshold,
                 kwargs={"task": task, **({"config": ENV_PRESETS[env_id]} if env_id in ENV_PRESETS
                                          else {})})
