"""What a recorder logs from a FlexSat env: one sample from an env's ``info``
(:func:`sample_from_info`, :func:`env_sample`) and the recording's description of the env
(:func:`env_meta`, :func:`recorder_limits`). Shared by :func:`~flexsat_gym.viz.record_rollouts`,
the recording wrappers and ``render_mode="rerun"``."""

from __future__ import annotations

import numpy as np

__all__ = ["has_time", "sample_from_info", "env_sample", "env_meta", "recorder_limits"]


def has_time(info: dict) -> bool:
    """True when ``info`` carries the sim time (``time``, ``t`` or ``sim_time``)."""
    return any(info.get(k) is not None for k in ("time", "t", "sim_time"))


def _first(info: dict, *keys):
    for k in keys:
        if k in info and info[k] is not None:
            return info[k]
    return None


def sample_from_info(obs, info: dict, action=None, t: float | None = None,
                     unwrapped=None) -> dict:
    """Keyword arguments of :meth:`RerunRecorder.log_step` for one FlexSat sample, from its
    ``info`` (``state``, ``time``, ``torque``, ``target_attitude``, ``reward_terms``, ``strain``,
    ``disturbance_torque``, ``elastic_energy``, and with thrusters ``thruster_on_time`` and
    ``propellant_used``, passed on in ``extras``); missing ones are taken from ``unwrapped`` (the
    env) when given."""
    u = unwrapped
    x = _first(info, "state")
    if x is None and u is not None:
        x = u.state
    if x is None:
        raise ValueError("FlexSat sample: expected the true state in info['state']")
    if t is None:
        t = _first(info, "time", "t", "sim_time")
    if t is None:
        raise ValueError("FlexSat sample: expected the sim time in info['time']")
    torque = _first(info, "torque")
    target = _first(info, "target_attitude", "target_quaternion")
    if target is None and u is not None:
        target = getattr(u, "target_attitude", None)
    extras = {}
    if action is not None:
        extras["action"] = np.asarray(action, dtype=float)
    for key in ("disturbance_torque", "elastic_energy"):
        if info.get(key) is not None:
            extras[key] = np.asarray(info[key], dtype=float)
    if info.get("strain") is not None:
        extras["strain_gauges"] = np.asarray(info["strain"], dtype=float)
    for key in ("thruster_on_time", "propellant_used"):     # thrusters: plumes, plots/propellant
        if info.get(key) is not None:
            extras[key] = np.asarray(info[key], dtype=float)
    return dict(t=float(t), x=np.asarray(x, dtype=float), torque=torque, observation=obs,
                reward_terms=info.get("reward_terms"), target_quaternion=target,
                extras=extras or None)


def env_sample(env, obs, info: dict, action=None, t: float | None = None) -> dict:
    """:func:`sample_from_info` for a single env (missing items from ``env.unwrapped``)."""
    return sample_from_info(obs, info, action, t, unwrapped=env.unwrapped)


def env_meta(env) -> dict:
    """Recorder arguments describing an env: ``env_id``, ``task``, ``observation_layout``,
    ``series_names`` (strain-gauge labels), ``strain_limit`` (``reward.max_strain`` [m/m], None
    when the env has none)."""
    u = env.unwrapped
    spec = getattr(env, "spec", None) or getattr(u, "spec", None)
    cfg = getattr(u, "config", None)
    task = getattr(getattr(cfg, "task", None), "kind", None)
    layout = None
    if callable(getattr(u, "observation_layout", None)):
        layout = u.observation_layout()
    names = {}
    if layout and "strain" in layout:
        names["strain_gauges"] = list(layout["strain"].labels)
    limit = getattr(getattr(cfg, "reward", None), "max_strain", None)
    return {"env_id": getattr(spec, "id", None), "task": task, "observation_layout": layout,
            "series_names": names, "strain_limit": limit}


def recorder_limits(meta: dict) -> dict:
    """``{"strain_limit": ...}`` for :class:`RerunRecorder` from :func:`env_meta` (empty when the
    env names no structural limit: the recorder's default applies)."""
    return {} if meta.get("strain_limit") is None else {"strain_limit": float(meta["strain_limit"])}
