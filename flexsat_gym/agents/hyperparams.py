"""Hyperparameters of ``flexsat train``: the YAML files in rl-baselines3-zoo's shape
(``configs/hyperparams/<algo>.yml``: a ``default`` section and one per env id) with file:line
errors, the ``--hyperparams KEY:VALUE`` overrides, and zoo's ``lin_<x>`` schedules."""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Any

from flexsat_gym.util.resources import config_path
from flexsat_gym.util.yaml_io import YamlError, YamlFileError, read_yaml_file
from flexsat_gym.util.yaml_io import load as load_yaml

from .algorithms import algo_class
from .errors import AgentsError, suggest
from .flexsat_envs import flexsat_env_ids

__all__ = ["SCRIPT_KEYS", "hyperparams_file", "algo_params", "parse_overrides", "read_config",
           "resolve_hyperparams",
           "schedule"]

#: hyperparameter keys handled by the scripts rather than passed to the SB3 algorithm
SCRIPT_KEYS = {
    "n_envs": "number of parallel envs of the native batched vector env",
    "n_timesteps": "default training budget [env steps] when --timesteps is not given",
    "policy": "SB3 policy class name (MlpPolicy)",
    "normalize": "VecNormalize: true/false or a mapping of its arguments (norm_obs, norm_reward, ...)",
    "env_kwargs": "keyword arguments of gym.make for the training env (sensors, reward, ...)",
    "eval_env_kwargs": "keyword arguments of gym.make for the evaluation env (default: env_kwargs)",
    "noise_type": "off-policy exploration noise: normal or ornstein-uhlenbeck",
    "noise_std": "std of the exploration noise (fraction of the action range)",
    "action_scale": "the env receives action_scale x the policy's action (agents.wrappers)",
    "residual": "residual policy learning on a baseline: env action = baseline + action_scale x policy",
    "time_feature": "append 1 - t/T to the observation (sb3-contrib's TimeFeatureWrapper; T the env's step "
                    "limit, or the integer given; agents.wrappers)",
    "residual_steps": "with residual: the correction acts in the first N steps of an episode only",
    "observe_base": "with residual: append the baseline's command to the observation",
    "observe_estimate": "with residual: lqg: append the LQG's state estimate, actuator copy and command clip "
                        "to the observation (scaled; from the env's sensors only)",
    "observe_sensors": "false: with observe_estimate, the policy observes the estimate, not the raw sensor channels",
    "frame_stack": "stack the last N observations (SB3 VecFrameStack, after VecNormalize, as rl-zoo3)",
}


def hyperparams_file(algo: str, path: str | os.PathLike | None = None) -> Path:
    """``path``, else ``configs/hyperparams/<algo>.yml`` of the working directory, the checkout or
    the installed package."""
    if path is not None:
        return Path(path)
    f = config_path(Path("configs") / "hyperparams" / f"{algo}.yml")
    if f.exists():
        return f
    raise AgentsError(f"no hyperparameter file configs/hyperparams/{algo}.yml here, in the checkout or "
                      f"in the installed package; pass --hyperparams-file PATH")


def algo_params(algo: str) -> set[str]:
    """The keyword arguments of the algorithm's class a hyperparameter file may set."""
    out: set[str] = set()
    for c in algo_class(algo).__mro__:     # a subclass passing **kwargs on: its bases' too
        if "__init__" not in vars(c):
            continue
        params = inspect.signature(c.__init__).parameters
        out |= {p for p, v in params.items() if v.kind not in (v.VAR_KEYWORD, v.VAR_POSITIONAL)}
        if not any(v.kind is v.VAR_KEYWORD for v in params.values()):
            break
    # env_id, env_kwargs and io_hyperparams of agents.ars come from the run, not from a file
    return out - {"self", "env", "policy", "env_id", "env_kwargs", "io_hyperparams"}


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["learning_rate:3e-4", "n_steps:256"]`` -> dict (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition(":")
        key = key.strip()
        if not sep or not key:
            raise AgentsError(f"--hyperparams {item!r}: expected KEY:VALUE (e.g. learning_rate:3e-4)")
        try:
            out[key] = load_yaml(value)[0] if value.strip() else None
        except YamlError as exc:
            raise AgentsError(f"--hyperparams {item!r}: the value is not valid YAML ({exc})") from None
    return out


def read_config(path: str | os.PathLike):
    """A YAML mapping file of the agents (:class:`~flexsat_gym.util.yaml_io.YamlDoc`); its
    problems are AgentsErrors."""
    try:
        return read_yaml_file(path, mapping=True)
    except YamlFileError as exc:
        raise AgentsError(str(exc)) from None


def resolve_hyperparams(algo: str, env_id: str, path=None, overrides: dict | None = None) -> dict[str, Any]:
    """``default`` merged with the ``env_id`` section (and the command-line overrides), every key
    checked against the SB3 algorithm's arguments and :data:`SCRIPT_KEYS`."""
    f = read_config(hyperparams_file(algo, path))
    allowed = algo_params(algo) | set(SCRIPT_KEYS)
    for section, body in f.data.items():
        if body is None:
            continue
        if not isinstance(body, dict):
            raise AgentsError(f"{f.where(section)}: section {section!r}: expected a mapping of "
                              f"hyperparameters, found {type(body).__name__}")
        if section != "default" and section not in flexsat_env_ids():
            options = ["default", *flexsat_env_ids()]
            raise AgentsError(f"{f.where(section)}: {suggest(str(section), options, 'section')}")
        for key in body:
            if key not in allowed:
                what = algo.upper() + " hyperparameter"
                raise AgentsError(f"{f.where(section, key)}: {suggest(str(key), sorted(allowed), what)}")
    hp = dict(f.data.get("default") or {})
    hp.update(f.data.get(env_id) or {})
    for key, value in (overrides or {}).items():
        if key not in allowed:
            raise AgentsError(f"--hyperparams: {suggest(key, sorted(allowed), algo.upper() + ' hyperparameter')}")
        hp[key] = value
    hp["_source"] = str(f.path)
    return hp


def schedule(value):
    """zoo's ``lin_3e-4`` (linear decay to 0) or a number."""
    if isinstance(value, str) and value.startswith("lin_"):
        v0 = float(value[4:])
        return lambda progress: progress * v0
    return value
