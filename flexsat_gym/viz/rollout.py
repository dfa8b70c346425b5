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
           "env_sample", "make_env"]

#: Baseline controllers by name (implemented in ``flexsat_gym.control``).
BASELINES = ("pd", "lqr", "lqg", "shaped")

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
    or an object with ``predict`` (returned as is)."""
    if hasattr(spec, "predict"):
        return spec, type(spec).__name__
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
        return make_baseline(s, env), s
    p = Path(s)
    if p.exists() or p.with_suffix(".zip").exists():
        return load_sb3(p, algo, env), p.stem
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


def _first(info: dict, *keys):
    for k in keys:
        if k in info and info[k] is not None:
            return info[k]
    return None


def env_sample(env, obs, info: dict, action=None, t: float | None = None) -> dict:
    """Keyword arguments of :meth:`RerunRecorder.log_step` for one env sample: the true state
    (``info["state"]``), the sim time, the applied torque, the target attitude and the reward
    terms, taken from ``info`` or the unwrapped env."""
    u = env.unwrapped
    x = _first(info, "state")
    if x is None:
        x = getattr(u, "state", None)
    if t is None:
        t = _first(info, "t", "time", "sim_time")
        if t is None:
            t = getattr(u, "t", getattr(u, "time", None))
    torque = _first(info, "torque", "applied_torque")
    if torque is None:
        torque = getattr(u, "last_torque", getattr(u, "torque", None))
        if callable(torque):
            torque = None
    target = _first(info, "target_quaternion", "q_target")
    if target is None:
        target = getattr(u, "target_quaternion", None)
    return dict(t=float(t), x=np.asarray(x, dtype=float), torque=torque, observation=obs,
                reward_terms=info.get("reward_terms"), target_quaternion=target,
                extras=None if action is None else {"action": np.asarray(action, float)})


def _env_meta(env) -> dict:
    u = env.unwrapped
    spec = getattr(u, "spec", None) or getattr(env, "spec", None)
    task = getattr(u, "task", None)
    if task is not None and not isinstance(task, str):
        task = getattr(task, "name", None) or type(task).__name__
    cfg = getattr(u, "config", None)
    if task is None and cfg is not None:
        task = getattr(cfg, "task_name", None) or getattr(getattr(cfg, "task", None), "name",
                                                           None)
    return {"env_id": getattr(spec, "id", None), "task": task,
            "boresight": getattr(u, "boresight", None)}


def record_rollouts(env, policy="zero", *, episodes: int = 1, seed: int | None = 0,
                    out: str | Path | None = None, spawn: bool = False,
                    exaggeration: float = DEFAULT_EXAGGERATION, algo: str | None = None,
                    max_steps: int | None = None, deterministic: bool = True,
                    env_kwargs: dict | None = None, recorder=None) -> dict:
    """Run ``policy`` for ``episodes`` episodes and record them in one recording.

    Args:
        env: an env id (made with ``gymnasium.make(env, **env_kwargs)``) or an env.
        policy: see :func:`resolve_policy`.
        seed: reset seed of the first episode (episode i uses ``seed + i``); None: unseeded.
        out: the ``.rrd`` file; spawn: stream to a new viewer (both allowed).
        recorder: an existing :class:`RerunRecorder` to log into (then out/spawn are ignored).

    Returns:
        ``{"path", "returns", "lengths", "policy"}``.
    """
    from .recorder import RerunRecorder

    if episodes < 1:
        raise ValueError(f"record_rollouts episodes: expected >= 1, found {episodes}")
    own_env = isinstance(env, str)
    if own_env:
        env = make_env(env, **(env_kwargs or {}))
    try:
        pol, pname = resolve_policy(policy, env, algo=algo)
        meta = _env_meta(env)
        rec = recorder
        if rec is None:
            kw = {}
            if meta["boresight"] is not None:
                kw["boresight"] = meta["boresight"]
            rec = RerunRecorder(env.unwrapped.model, env_id=meta["env_id"], task=meta["task"],
                                seed=seed, policy=pname, path=out, spawn=spawn,
                                exaggeration=exaggeration, **kw)
        returns, lengths = [], []
        try:
            for ep in range(episodes):
                s = None if seed is None else int(seed) + ep
                obs, info = env.reset(seed=s)
                rec.start_episode(seed=s)
                rec.log_step(**env_sample(env, obs, info, t=0.0 if "t" not in info else None))
                state, start, ret, n = None, True, 0.0, 0
                while True:
                    action, state = pol.predict(obs, state=state, episode_start=start,
                                                deterministic=deterministic)
                    start = False
                    obs, reward, term, trunc, info = env.step(action)
                    ret += float(reward)
                    n += 1
                    if "t" not in info and "time" not in info:
                        info = {**info, "t": n * env.unwrapped.model.dt}
                    rec.log_step(**env_sample(env, obs, info, action))
                    if term or trunc or (max_steps is not None and n >= max_steps):
                        break
                rec.end_episode(reward=f"{ret:.4g}", terminated=bool(term))
                returns.append(ret)
                lengths.append(n)
        finally:
            if recorder is None:
                rec.close()
        return {"path": rec.path, "returns": returns, "lengths": lengths, "policy": pname}
    finally:
        if own_env:
            env.close()
