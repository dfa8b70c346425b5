"""Hyperparameters of ``flexsat train``: the YAML files in rl-baselines3-zoo's shape
(``configs/hyperparams/<algo>.yml``: a ``default`` section and one per env id) with file:line
errors, the ``--hyperparams KEY:VALUE`` overrides, and zoo's ``lin_<x>`` schedules.

Numbers are read the way users write them: PyYAML (YAML 1.1) reads ``1e-3`` or ``3e4`` (no
dot) as strings, so an unquoted scalar that reads as a number in scientific notation is a float
here (:func:`numbers`).  :func:`check_hyperparams` checks the type and range of every value a
run uses (the script keys, and the algorithm's arguments by the type of their defaults), and
:func:`check_run_config` a run folder's ``config.yaml``; their problems are AgentsErrors naming
the key."""

from __future__ import annotations

import inspect
import math
import os
import re
from pathlib import Path
from typing import Any

from flexsat_gym.util.resources import config_path
from flexsat_gym.util.yaml_io import YamlError, YamlFileError, read_yaml_file
from flexsat_gym.util.yaml_io import load as load_yaml

from .algorithms import ALGO_ALIASES, ALGOS, algo_class
from .errors import AgentsError, suggest
from .flexsat_envs import flexsat_env_ids
from .policy_names import BASELINE_POLICIES

__all__ = ["SCRIPT_KEYS", "hyperparams_file", "algo_params", "parse_overrides", "read_config",
           "resolve_hyperparams", "numbers", "check_hyperparams", "check_combination", "check_run_config",
           "schedule", "OFF_POLICY"]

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
    "action_increments": "the policy commands the torque rate: the agent integrates its action, at most the env's "
                         "rate limit (true) or the rate given [N m/s], and observes the command (agents.wrappers)",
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


def _algo_defaults(algo: str) -> dict[str, Any]:
    """{keyword argument: default} of the algorithm's class (a subclass passing **kwargs on:
    its bases' too; the first class that names an argument wins)."""
    out: dict[str, Any] = {}
    for c in algo_class(algo).__mro__:
        if "__init__" not in vars(c):
            continue
        params = inspect.signature(c.__init__).parameters
        for p, v in params.items():
            if v.kind not in (v.VAR_KEYWORD, v.VAR_POSITIONAL):
                out.setdefault(p, v.default)
        if not any(v.kind is v.VAR_KEYWORD for v in params.values()):
            break
    # env_id, env_kwargs and io_hyperparams of agents.ars come from the run, not from a file
    for p in ("self", "env", "policy", "env_id", "env_kwargs", "io_hyperparams"):
        out.pop(p, None)
    return out


def algo_params(algo: str) -> set[str]:
    """The keyword arguments of the algorithm's class a hyperparameter file may set."""
    return set(_algo_defaults(algo))


#: a number as users write it, with or without a dot or an exponent (YAML 1.2's float syntax)
_NUMBER = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?")


def numbers(value: Any) -> Any:
    """``value`` with every string that reads as a number (``1e-3``, ``3e4``, ``-2.5E+2``, which
    YAML 1.1 leaves strings) a float, in nested mappings and lists too; ints stay ints."""
    if isinstance(value, str) and _NUMBER.fullmatch(value.strip()) and any(c in value for c in ".eE"):
        return float(value)
    if isinstance(value, dict):
        return {k: numbers(v) for k, v in value.items()}
    if isinstance(value, list):
        return [numbers(v) for v in value]
    return value


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["learning_rate:3e-4", "n_steps:256"]`` -> dict (values parsed as YAML, numbers as
    :func:`numbers` reads them; a quoted value stays a string)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition(":")
        key = key.strip()
        if not sep or not key:
            raise AgentsError(f"--hyperparams {item!r}: expected KEY:VALUE (e.g. learning_rate:3e-4)")
        try:
            v = load_yaml(value)[0] if value.strip() else None
        except YamlError as exc:
            raise AgentsError(f"--hyperparams {key}: the value is not valid YAML ({exc})") from None
        out[key] = v if value.strip()[:1] in ("'", '"') else numbers(v)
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
    hp: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for section in ("default", env_id):
        for key, value in (f.data.get(section) or {}).items():
            hp[key], origin[key] = numbers(value), f"{f.where(section, key)}"
    for key, value in (overrides or {}).items():
        if key not in allowed:
            raise AgentsError(f"--hyperparams: {suggest(key, sorted(allowed), algo.upper() + ' hyperparameter')}")
        hp[key], origin[key] = numbers(value), "--hyperparams"
    check_hyperparams(algo, hp, origin.get)
    check_combination(algo, hp, origin.get)
    hp["_source"] = str(f.path)
    return hp


# --------------------------------------------------------------------------- value checks
def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _count(lo: int):
    return lambda v: None if _is_int(v) and v >= lo else f"an integer >= {lo}"


def _number(lo: float = -math.inf, hi: float = math.inf, above: bool = False):
    what = f"a number {'>' if above else '>='} {lo:g}" if hi == math.inf else f"a number in [{lo:g}, {hi:g}]"
    return lambda v: None if _is_num(v) and (v > lo if above else v >= lo) and v <= hi else what


def _optional(check):
    return lambda v: None if v is None else check(v)


def _flag(v):
    return None if isinstance(v, bool) else "true or false"


def _kwargs(v):
    return None if v is None or (isinstance(v, dict) and all(isinstance(k, str) for k in v)) \
        else "a mapping of keyword arguments"


def _schedule_value(v):
    if isinstance(v, str) and v.startswith("lin_") and _is_num(numbers(v[4:])) and numbers(v[4:]) > 0:
        return None
    return None if _is_num(v) and v > 0 else "a number > 0 or a schedule lin_<number>"


#: what the value of each script key must be (None when it is fine)
_NORMALIZE_ARGS = {"training": _flag, "norm_obs": _flag, "norm_reward": _flag, "clip_obs": _number(0, above=True),
                   "clip_reward": _number(0, above=True), "gamma": _number(0, 1), "epsilon": _number(0, above=True)}


def _normalize(v):
    if isinstance(v, bool):
        return None
    if not isinstance(v, dict):
        return "true/false or a mapping of VecNormalize arguments"
    for k, x in v.items():
        check = _NORMALIZE_ARGS.get(k)
        if check is None:
            return f"VecNormalize arguments ({', '.join(_NORMALIZE_ARGS)}), not {k!r}"
        if check(x):
            return f"{k}: {check(x)}"
    if v.get("norm_obs", True) is False:    # the saved statistics and the loader need observation ones
        return "norm_obs: true (observation statistics are what a run saves and reloads; for no " \
               "normalisation at all use normalize: false), not false"
    return None


def _time_feature(v):
    return None if isinstance(v, bool) or (_is_int(v) and v >= 1) else "true/false or a horizon in steps >= 1"


def _whole(v):
    return None if _is_num(v) and float(v).is_integer() and v >= 1 else "an integer >= 1"


_SCRIPT_CHECKS = {
    "n_envs": _count(1), "n_timesteps": _whole, "normalize": _normalize,
    "env_kwargs": _kwargs, "eval_env_kwargs": _kwargs,
    "noise_type": lambda v: None if v in (None, "normal", "ornstein-uhlenbeck") else "normal or ornstein-uhlenbeck",
    "noise_std": _number(0), "action_scale": _number(0, above=True), "time_feature": _time_feature,
    "residual": lambda v: None if v in (None, False) or v in BASELINE_POLICIES
    else f"false or a baseline ({', '.join(BASELINE_POLICIES)})",
    "residual_steps": _optional(_count(1)), "observe_base": _flag, "observe_estimate": _flag,
    "observe_sensors": _flag, "frame_stack": _optional(_count(1)),
    "action_increments": lambda v: None if isinstance(v, bool) or (_is_num(v) and v > 0)
    else "true/false or a rate limit in N m/s > 0",
}

#: algorithm arguments with a range beyond their default's type
_ALGO_CHECKS = {
    **{k: _schedule_value for k in ("learning_rate", "clip_range", "delta_std")},
    "clip_range_vf": _optional(_schedule_value),
    **{k: _count(1) for k in ("n_steps", "batch_size", "n_epochs", "buffer_size", "n_delta", "n_top",
                              "n_eval_episodes", "n_critics", "n_quantiles", "target_update_interval",
                              "policy_delay")},
    "learning_starts": _count(0), **{k: _number(0, 1) for k in ("gamma", "gae_lambda", "tau")},
    "gradient_steps": lambda v: None if _is_int(v) and (v >= 1 or v == -1) else "an integer >= 1 or -1",
    "train_freq": lambda v: None if (_is_int(v) and v >= 1) or (
        isinstance(v, (list, tuple)) and len(v) == 2 and _is_int(v[0]) and v[0] >= 1
        and v[1] in ("step", "episode")) else "an integer >= 1 or [N, step|episode]",
    "ent_coef": lambda v: None if _is_num(v) or (isinstance(v, str) and (
        v == "auto" or (v.startswith("auto_") and _is_num(numbers(v[5:]))))) else "a number, auto or auto_<number>",
}


def _net_arch(v):
    layers = lambda x: isinstance(x, list) and all(_is_int(n) and n >= 1 for n in x)  # noqa: E731
    if layers(v) or (isinstance(v, dict) and all(layers(x) for x in v.values())):
        return None
    return "a list of layer sizes >= 1 (or a mapping pi/vf/qf -> such lists)"


def _policy_kwargs(v):
    if v is None or isinstance(v, str):     # a zoo-style string is parsed (and checked) later
        return None
    if not isinstance(v, dict):
        return "a mapping (e.g. {net_arch: [64, 64]})"
    return None if "net_arch" not in v else (lambda e: e and f"net_arch: {e}")(_net_arch(v["net_arch"]))


def _by_default(default: Any):
    """The check of an algorithm argument from the type of its default."""
    if isinstance(default, bool):
        return _flag
    if _is_int(default):
        return lambda v: None if _is_int(v) else "an integer"
    if isinstance(default, float):
        return lambda v: None if _is_num(v) else "a finite number"
    return lambda v: None


def _policy_check(algo: str):
    names = sorted(n for n in getattr(algo_class(algo), "policy_aliases", {})
                   if "Cnn" not in n and "MultiInput" not in n)   # FlexSat observations are flat vectors
    return lambda v: None if not names or v in names else f"one of {', '.join(names)}"


def _short(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def check_hyperparams(algo: str, hp: dict, where=None) -> None:
    """AgentsError ``"WHERE: KEY: expected ..., found ..."`` unless every value of ``hp`` has the
    type and range the run needs (``where(key)``: where the key was set; default
    ``"hyperparameters"``).  Keys starting with ``_`` are bookkeeping and not checked."""
    defaults = _algo_defaults(algo)
    for key, value in hp.items():
        if str(key).startswith("_"):
            continue
        check = _SCRIPT_CHECKS.get(key) or _ALGO_CHECKS.get(key)
        if key == "policy":
            check = _policy_check(algo)
        elif key == "policy_kwargs":
            check = _policy_kwargs
        elif check is None and key in defaults:
            check = _by_default(defaults[key])
        problem = check(value) if check is not None else None
        if algo in ("ppo", "recurrent_ppo") and key == "batch_size" and problem is None and value < 2:
            problem = "an integer >= 2 (PPO normalises advantages over a batch)"
        if problem:
            place = where(key) if where is not None else "hyperparameters"
            raise AgentsError(f"{place}: {key}: expected {problem}, found {_short(value)}")


#: the algorithms that learn from a replay buffer (noise_type and noise_std apply to them only)
OFF_POLICY = ("sac", "td3", "tqc")


def check_combination(algo: str, hp: dict, where=None) -> None:
    """AgentsError ``"WHERE: KEY: ..."`` for values the algorithm would not use as written,
    which would otherwise be dropped without a word: ``noise_type``/``noise_std`` on an
    on-policy algorithm, ``noise_std`` without ``noise_type``; for PPO, a rollout
    (``n_steps x n_envs``) of fewer than two steps or smaller than ``batch_size`` (SB3 would
    train on the whole rollout as one minibatch).  Defaults are SB3's (``n_steps`` 2048,
    ``batch_size`` 64) and ``n_envs`` 8 when a key is absent."""
    place = (lambda key: where(key) or "hyperparameters") if where is not None else (lambda key: "hyperparameters")
    noise = [k for k in ("noise_type", "noise_std") if hp.get(k) is not None]
    if noise and algo not in OFF_POLICY:
        raise AgentsError(f"{place(noise[0])}: {noise[0]}: {algo} explores by its own policy's noise and "
                          f"would ignore it (exploration noise is for {', '.join(OFF_POLICY)}); remove it")
    if hp.get("noise_std") is not None and not hp.get("noise_type"):
        raise AgentsError(f"{place('noise_std')}: noise_std: without noise_type no noise is added; set "
                          f"noise_type (normal or ornstein-uhlenbeck) or remove noise_std")
    if algo not in ("ppo", "recurrent_ppo"):
        return
    n_envs = hp.get("n_envs", 8)
    rollout = hp.get("n_steps", 2048) * n_envs
    key = "n_steps" if "n_steps" in hp else "n_envs"
    if rollout < 2:
        raise AgentsError(f"{place(key)}: n_steps x n_envs: expected >= 2 (a rollout of one step cannot "
                          f"be trained on), found {rollout}")
    if hp.get("batch_size", 64) > rollout:
        raise AgentsError(f"{place('batch_size')}: batch_size: expected <= n_steps x n_envs = {rollout} "
                          f"(a minibatch cannot be larger than the rollout), found {hp.get('batch_size', 64)}")


def check_run_config(run: Any, where: str = "config.yaml") -> dict:
    """A run folder's ``config.yaml`` (what ``flexsat train`` wrote) checked: a mapping whose
    ``algo`` (when given) is an algorithm name, ``env_id`` a string and ``hyperparams`` a
    mapping of valid values (:func:`check_hyperparams`); AgentsError naming the key otherwise.
    Returns ``run``."""
    if not isinstance(run, dict):
        raise AgentsError(f"{where}: expected a mapping, found {type(run).__name__}")
    algo = run.get("algo")
    if algo is not None and (not isinstance(algo, str) or ALGO_ALIASES.get(algo.lower(), algo.lower()) not in ALGOS):
        raise AgentsError(f"{where}: algo: expected one of {', '.join(ALGOS)}, found {_short(algo)}")
    if run.get("env_id") is not None and not isinstance(run["env_id"], str):
        raise AgentsError(f"{where}: env_id: expected an env id, found {_short(run['env_id'])}")
    hp = run.get("hyperparams")
    if hp is not None and not isinstance(hp, dict):
        raise AgentsError(f"{where}: hyperparams: expected a mapping, found {type(hp).__name__}")
    if hp:
        name = ALGO_ALIASES.get(algo.lower(), algo.lower()) if algo else None
        if name is None:
            for key in ("residual", "learning_rate", *_SCRIPT_CHECKS):   # what any algorithm's run reads
                problem = (_SCRIPT_CHECKS.get(key) or _ALGO_CHECKS[key])(hp[key]) if key in hp else None
                if problem:
                    raise AgentsError(f"{where}: hyperparams: {key}: expected {problem}, found {_short(hp[key])}")
        else:
            check_hyperparams(name, hp, lambda key: f"{where}: hyperparams")
    return run


def schedule(value):
    """zoo's ``lin_3e-4`` (linear decay to 0) or a number."""
    if isinstance(value, str) and value.startswith("lin_"):
        v0 = float(value[4:])
        return lambda progress: progress * v0
    return value
