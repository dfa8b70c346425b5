"""Run a policy or baseline on a FlexSat env and record it: what ``flexsat viz`` (and
``evaluate --rerun``) use.

Policies (:func:`resolve_policy`): ``zero`` (no torque), the baselines ``pd``, ``lqr``, ``lqg``,
``shaped`` (through ``flexsat_gym.control.make_baseline(name, env)``), or the path of a saved
Stable-Baselines3 model (``.zip``). Every policy has the SB3 interface
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .recorder import DEFAULT_EXAGGERATION

__all__ = ["BASELINES", "ZeroPolicy", "resolve_policy", "load_sb3", "record_rollouts",
           "env_sample", "sample_from_info", "env_meta", "recorder_limits", "make_env"]

#: Baseline controllers by name (implemented in ``flexsat_gym.control``; ``oracle`` is the
#: privileged reference of flexsat_gym.control.oracle, built by the same factory).
BASELINES = ("pd", "lqr", "lqg", "shaped", "oracle")

_SB3_ALGOS = ("PPO", "SAC", "TD3", "A2C", "DDPG")


class ZeroPolicy:
    """Always the zero action (no torque): the free response of the spacecraft."""

    def __init__(self, action_space) -> None:
        self.action_space = action_space

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros(self.action_space.shape, dtype=self.action_space.dtype), state


def _sb3_algo_name(path: Path) -> str | None:
    """The SB3 algorithm that saved ``path`` (from the zip's ``data`` metadata), if evident."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    for name in ("sac", "td3", "ddpg", "dqn"):
        if f".{name}." in module:
            return "TD3" if name == "ddpg" and "clip_range" in data else name.upper()
    if "clip_range" in data:
        return "PPO"
    if "common.policies" in module:
        return "A2C"
    return None


def load_sb3(path: str | Path, algo: str | None = None, env=None):
    """Load a saved Stable-Baselines3 model; ``algo`` (PPO, SAC, ...) or read from the file."""
    p = Path(path)
    if not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:
        raise ImportError("loading a saved policy needs stable-baselines3: install "
                          "flexsat-gym[train]") from exc
    name = (algo or _sb3_algo_name(p) or "").upper()
    if name not in _SB3_ALGOS:
        raise ValueError(f"policy {str(path)!r}: cannot tell which SB3 algorithm saved it; "
                         f"pass --algo (one of {', '.join(_SB3_ALGOS)})")
    return getattr(sb3, name).load(str(p), env=None, device="cpu")


def resolve_policy(spec, env, *, algo: str | None = None) -> tuple[Any, str]:
    """``(policy, name)`` for a policy spec: ``"zero"``, a baseline name, a saved SB3 model path,
    or an object with ``predict`` (returned as is, named by its ``label`` or ``name`` attribute
    when it has one, else by its type)."""
    if hasattr(spec, "predict"):
        label = getattr(spec, "label", None) or getattr(spec, "name", None)
        return spec, str(label) if isinstance(label, str) and label else type(spec).__name__
    s = str(spec)
    if s == "zero":
        return ZeroPolicy(env.action_space), "zero"
    if s in BASELINES:
        try:
            from flexsat_gym.control import make_baseline
        except ImportError as exc:
            raise ValueError(
                f"policy {s!r}: the baselines need flexsat_gym.control.make_baseline, which is "
                f"not available in this installation ({exc}); use 'zero' or a saved model path"
            ) from exc
        pol = make_baseline(s, env)
        return pol, str(getattr(pol, "label", s)) if s == "oracle" else s   # "oracle (privileged)"
    p = Path(s)
    if p.exists() or p.with_suffix(".zip").exists():
        # the one loader of trained policies (safe; normalisation and action transform applied)
        from flexsat_gym.agents.errors import AgentsError
        from flexsat_gym.agents.policies import load_trained

        try:
            return load_trained(p, algo, env=env), p.stem
        except AgentsError as exc:
            raise ValueError(str(exc)) from None
    raise ValueError(f"policy {s!r}: expected 'zero', one of {', '.join(BASELINES)}, or the path "
                     f"of a saved Stable-Baselines3 model (no such file)")


def make_env(env_id: str, **kwargs):
    """``gymnasium.make(env_id, **kwargs)`` after importing flexsat_gym (and its envs), so that
    a bare ``FlexSat-...`` id is registered."""
    import importlib

    import gymnasium as gym

    if ":" not in env_id:
        importlib.import_module("flexsat_gym")
        try:
            importlib.import_module("flexsat_gym.envs")
        except ModuleNotFoundError as exc:
            if exc.name not in ("flexsat_gym.envs",):
                raise
    return gym.make(env_id, **kwargs)


def _has_time(info: dict) -> bool:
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
    ``disturbance_torque``, ``elastic_energy``); missing ones are taken from ``unwrapped`` (the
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


def record_rollouts(env, policy="zero", *, episodes: int = 1, seed: int | None = 0,
                    out: str | Path | None = None, spawn: bool = False,
                    exaggeration: float | str = DEFAULT_EXAGGERATION, algo: str | None = None,
                    max_steps: int | None = None, deterministic: bool = True,
                    env_kwargs: dict | None = None, recorder=None, progress: bool = False) -> dict:
    """Run ``policy`` for ``episodes`` episodes and record them in one recording.

    Args:
        env: an env id (made with ``gymnasium.make(env, **env_kwargs)``) or an env.
        policy: see :func:`resolve_policy`.
        seed: reset seed of the first episode (episode i uses ``seed + i``); None: unseeded.
        out: the ``.rrd`` file; spawn: stream to a new viewer (both allowed).
        exaggeration: ``"auto"`` (per episode, see :mod:`flexsat_gym.viz.scene`) or a number.
        recorder: an existing :class:`RerunRecorder` to log into (then out/spawn are ignored).
        progress: show the steps recorded on stderr (for recordings longer than two seconds).

    Returns:
        ``{"path", "returns", "lengths", "policy", "exaggerations", "peak_times", "dt"}``:
        ``peak_times`` [s] of the largest tip deflection, from each episode's start.
    """
    from flexsat_gym.util.progress import Meter

    from .recorder import RerunRecorder

    if episodes < 1:
        raise ValueError(f"record_rollouts episodes: expected >= 1, found {episodes}")
    own_env = isinstance(env, str)
    if own_env:
        env = make_env(env, **(env_kwargs or {}))
    try:
        pol, pname = resolve_policy(policy, env, algo=algo)
        meta = env_meta(env)
        rec = recorder
        if rec is None:
            rec = RerunRecorder(env.unwrapped.model, env_id=meta["env_id"], task=meta["task"],
                                seed=seed, policy=pname, path=out, spawn=spawn,
                                exaggeration=exaggeration,
                                observation_layout=meta["observation_layout"],
                                **recorder_limits(meta))
            rec.series_names.update(meta["series_names"])
        returns, lengths, offsets = [], [], []
        limit = max_steps or (env.spec.max_episode_steps if env.spec is not None else None) or 1
        meter = Meter(f"recording {meta['env_id']} ({episodes} episode(s))", episodes * limit,
                      quiet_s=2.0 if progress else float("inf"))
        try:
            for ep in range(episodes):
                s = None if seed is None else int(seed) + ep
                obs, info = env.reset(seed=s)
                rec.start_episode(seed=s)
                offsets.append(rec.episode_offset)
                rec.log_step(**env_sample(env, obs, info, t=None if _has_time(info) else 0.0))
                state, start, ret, n = None, True, 0.0, 0
                while True:
                    action, state = pol.predict(obs, state=state, episode_start=start,
                                                deterministic=deterministic)
                    start = False
                    obs, reward, term, trunc, info = env.step(action)
                    ret += float(reward)
                    n += 1
                    t = None if _has_time(info) else n * float(env.unwrapped.model.dt)
                    rec.log_step(**env_sample(env, obs, info, action, t=t))
                    meter.update()
                    if term or trunc or (max_steps is not None and n >= max_steps):
                        break
                rec.end_episode(reward=f"{ret:.4g}", terminated=bool(term))
                returns.append(ret)
                lengths.append(n)
        finally:
            meter.close()
            if recorder is None:
                rec.close()
        return {"path": rec.path, "returns": returns, "lengths": lengths, "policy": pname,
                "exaggerations": list(rec.exaggerations[-len(lengths):]),
                "peak_times": [t - o for t, o in zip(rec.peak_times[-len(lengths):],
                                                      offsets, strict=True)],
                "dt": float(env.unwrapped.model.dt)}
    finally:
        if own_env:
            env.close()
