"""Shared pieces of the agents scripts: name checks with suggestions, hyperparameter YAML (in
rl-baselines3-zoo's shape) with file:line errors, run folders written atomically, hardware."""

from __future__ import annotations

import difflib
import json
import os
import platform
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flexsat_gym.util.files import check_writable  # noqa: F401  (re-exported for the scripts)
from flexsat_gym.util.resources import config_path
from flexsat_gym.util.yaml_io import ConfigFileError, YamlError, read_text
from flexsat_gym.util.yaml_io import load as load_yaml

#: algorithms of `flexsat train` (stable-baselines3; recurrent_ppo, tqc and ars from sb3-contrib,
#: ars with paired, batched episodes: agents.ars)
ALGOS = ("ppo", "sac", "td3", "recurrent_ppo", "tqc", "ars")
#: rl-baselines3-zoo's names for the same algorithms
ALGO_ALIASES = {"ppo_lstm": "recurrent_ppo"}
BASELINE_POLICIES = ("zero", "pd", "lqr", "lqg", "shaped")
#: privileged reference policies (flexsat_gym.control.oracle): the 100 of the normalised score,
#: never ranked as controllers
PRIVILEGED_POLICIES = ("oracle",)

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


class AgentsError(Exception):
    """A user error of the agents scripts: printed without a traceback, exit status 2."""


def suggest(name: str, options, what: str) -> str:
    """'unknown X 'name'; expected one of ...; did you mean '...'?'"""
    options = list(options)
    hint = difflib.get_close_matches(name, options, n=1, cutoff=0.5)
    if not hint:
        low = {o.lower(): o for o in options}
        hint = difflib.get_close_matches(name.lower(), list(low), n=1, cutoff=0.5)
        hint = [low[h] for h in hint]
    msg = f"unknown {what} {name!r}; expected one of: {', '.join(options)}"
    return msg + (f" — did you mean {hint[0]!r}?" if hint else "")


def flexsat_env_ids() -> list[str]:
    import gymnasium as gym

    import flexsat_gym  # noqa: F401  (registers the ids)

    return sorted(k for k in gym.registry if k.startswith("FlexSat-"))


def check_env_id(env_id: str) -> str:
    import gymnasium as gym

    ids = flexsat_env_ids()
    if env_id in ids:
        return env_id
    if env_id in gym.registry:
        raise AgentsError(f"env id {env_id!r} is registered but is not a FlexSat env; the agents "
                          f"scripts drive FlexSat envs: {', '.join(ids)}")
    raise AgentsError(suggest(env_id, ids, "env id"))


def check_algo(algo: str) -> str:
    a = str(algo).lower()
    a = ALGO_ALIASES.get(a, a)
    if a not in ALGOS:
        raise AgentsError(suggest(str(algo), ALGOS, "algorithm"))
    return a


# --------------------------------------------------------------------------- YAML with lines
class YamlFile:
    """A loaded YAML mapping with ``where(*keys)`` -> ``'file:line'`` for error messages."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        try:
            text = read_text(self.path)
        except ConfigFileError as exc:
            raise AgentsError(str(exc)) from None
        try:
            data, lines = load_yaml(text)
        except YamlError as exc:
            raise AgentsError(f"{self.path}{f':{exc.line}' if exc.line else ''}: "
                              f"{'malformed YAML: ' if exc.syntax else ''}{exc.detail}") from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise AgentsError(f"{self.path}:1: expected a mapping at the top level, found "
                              f"{type(data).__name__}")
        self.data = data
        self.lines = lines

    def where(self, *keys) -> str:
        path = tuple(str(k) for k in keys)
        while path and path not in self.lines:
            path = path[:-1]
        line = self.lines.get(path)
        return f"{self.path}:{line}" if line else str(self.path)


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


def _algo_params(algo: str) -> set[str]:
    import inspect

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


def algo_class(algo: str):
    import stable_baselines3 as sb3

    if algo in ("recurrent_ppo", "tqc", "ars"):
        try:
            import sb3_contrib
        except ImportError:
            raise AgentsError(f"--algo {algo}: needs sb3-contrib (pip install 'flexsat-gym[train]')") from None
        if algo == "ars":
            from .ars import PairedARS

            return PairedARS
        return {"recurrent_ppo": sb3_contrib.RecurrentPPO, "tqc": sb3_contrib.TQC}[algo]
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["learning_rate:3e-4", "n_steps:256"]`` -> dict (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition(":")
        key = key.strip()
        if not sep or not key:
            raise AgentsError(f"--hyperparams {item!r}: expected KEY:VALUE (e.g. learning_rate:3e-4)")
        try:
            out[key] = yaml.safe_load(value) if value.strip() else None
        except yaml.YAMLError as exc:
            raise AgentsError(f"--hyperparams {item!r}: the value is not valid YAML ({exc})") from None
    return out


def resolve_hyperparams(algo: str, env_id: str, path=None, overrides: dict | None = None) -> dict[str, Any]:
    """``default`` merged with the ``env_id`` section (and the command-line overrides), every key
    checked against the SB3 algorithm's arguments and :data:`SCRIPT_KEYS`."""
    f = YamlFile(hyperparams_file(algo, path))
    allowed = _algo_params(algo) | set(SCRIPT_KEYS)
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


# --------------------------------------------------------------------------- run folders
@contextmanager
def atomic_dir(out: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; on success it replaces ``out``, on error it is
    removed (nothing half-written is left)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise AgentsError(f"--out {str(out)!r} is a file, not a folder; choose another --out")
    if out.exists() and not force:
        raise AgentsError(f"output folder {str(out)!r} exists; choose another --out or pass --force")
    check_writable(out, "--out")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)


def write_json(path: str | os.PathLike, data: Any) -> None:
    Path(path).write_text(json.dumps(to_plain(data), indent=2, allow_nan=False) + "\n", encoding="utf-8")


def to_plain(v):
    if isinstance(v, dict):
        return {str(k): to_plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return to_plain(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if np.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


def hardware() -> str:
    """One line: CPU model, cores usable, torch threads."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return f"{cpu}, {cores} CPU cores, Python {platform.python_version()}"


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for mod in ("flexsat_gym", "numpy", "gymnasium", "stable_baselines3", "torch"):
        try:
            out[mod] = getattr(__import__(mod), "__version__", "?")
        except ImportError:
            pass
    return out


def command_line() -> str:
    import shlex

    return " ".join(shlex.quote(a) for a in [Path(sys.argv[0]).name, *sys.argv[1:]])


def git_state() -> str:
    """``<commit>`` of the checkout, with ``+ uncommitted changes in ...`` when the package is
    modified (so that results name the code that produced them); '' outside a checkout."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "flexsat_gym"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return ""
    if not head:
        return ""
    files = sorted({ln[3:].strip() for ln in dirty if ln.strip() and ln[:2].strip() == "M"})
    return head + (f" + uncommitted changes in {', '.join(files)}" if files else "")
