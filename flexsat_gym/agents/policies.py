"""Loading trained policies — the one place that reads model files, used by ``flexsat
evaluate``, ``flexsat viz``, the benchmark report and ``flexsat train --resume``.

A trained policy is the SB3 model **plus** what was around it in training: the observation
normalisation statistics (``vecnormalize.npz``) and the action transform (``action_scale``,
``residual`` baseline, from the run's ``config.yaml``).  :class:`TrainedPolicy` applies all of
them, so every consumer sees the same policy.

**Nothing executes from a file you were sent** (unless you say so):

* SB3 stores some entries of ``model.zip`` as cloudpickle blobs (``:serialized:`` in its
  ``data`` JSON).  :func:`load_model` never unpickles them: it supplies every such entry through
  SB3's ``custom_objects`` from safe sources (the policy class of the algorithm, matched by the
  names in the readable part of the entry; the spaces from the readable shape/dtype/bounds; the
  schedules and a ``policy_kwargs`` holding an ``activation_fn`` class from the run's plain-YAML
  hyperparameters, else from the readable constant or keys and activation name).  An entry it
  cannot supply is an error.  Network weights are read by torch with ``weights_only=True``.
* Normalisation statistics are plain arrays in ``.npz`` (read with ``allow_pickle=False``).
  SB3's own ``vecnormalize.pkl`` (a pickle) is read only with ``trust_pickle=True``
  (``--trust-pickle``), with a warning.
* ``policy_kwargs`` strings in zoo style (``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``)
  are parsed, not evaluated: literals, ``dict(...)`` and torch activation names only.
"""

from __future__ import annotations

import ast
import inspect
import json
import os
import pickle
import re
import shlex
import sys
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from flexsat_gym.control import make_baseline
from flexsat_gym.envs.episodes import policy_name
from flexsat_gym.util.run_folder import MARKER, is_run_folder
from flexsat_gym.util.yaml_io import YamlFileError, read_yaml_file

from .algorithms import ALGO_ALIASES, ALGOS, algo_class
from .errors import AgentsError, suggest
from .hyperparams import check_run_config, schedule
from .policy_names import BASELINE_POLICIES, PRIVILEGED_POLICIES
from .wrappers import FrameStacker, agent_io_from_hyperparams, augmented_space, estimate_size, extra_dims

__all__ = [
    "TrainedPolicy", "ObsNormalizer", "load_trained", "load_model", "model_algo",
    "normalizer_path", "save_normalizer", "load_normalizer", "restore_vec_normalize",
    "parse_policy_kwargs", "ACTIVATIONS", "NORMALIZER_FILE", "resolve_policy", "is_model_path",
    "check_spaces", "policy_observation_space", "model_run_folder", "run_config", "run_config_file",
    "declared_normalize", "missing_normalizer", "MAX_DATA_BYTES", "MAX_PTH_BYTES", "MAX_OTHER_BYTES",
    "MAX_MODEL_BYTES", "MAX_SPACE_ELEMENTS",
]

#: normalisation statistics of a run (plain arrays)
NORMALIZER_FILE = "vecnormalize.npz"

#: activation names accepted in policy_kwargs (``activation_fn: tanh`` or ``nn.Tanh``)
ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus",
               "Identity")


# --------------------------------------------------------------------------- policy_kwargs
def _activation(name: str):
    import torch.nn as nn  # the train extra

    key = {a.lower(): a for a in ACTIVATIONS}.get(str(name).lower().replace("_", ""))
    if key is None:
        raise AgentsError(f"policy_kwargs.activation_fn {name!r}: expected one of "
                          f"{', '.join(a.lower() for a in ACTIVATIONS)} (or nn.<Name>)")
    return getattr(nn, key)


def _literal(node: ast.AST, where: str):
    """A Python literal, ``dict(k=v, ...)`` or ``nn.<Activation>`` (also ``th.nn.``/
    ``torch.nn.``) from a parsed expression; anything else is an error."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool,
                                                                  type(None))):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        v = _literal(node.operand, where)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return -v
    if isinstance(node, (ast.List, ast.Tuple)):
        vals = [_literal(e, where) for e in node.elts]
        return vals if isinstance(node, ast.List) else tuple(vals)
    if isinstance(node, ast.Dict) and None not in node.keys:
        return {_literal(k, where): _literal(v, where) for k, v in zip(node.keys, node.values,
                                                                       strict=True)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
            node.func.id == "dict" and not node.args and all(k.arg for k in node.keywords):
        return {k.arg: _literal(k.value, where) for k in node.keywords}
    if isinstance(node, ast.Attribute):
        parts, n = [node.attr], node.value
        while isinstance(n, ast.Attribute):
            parts.append(n.attr)
            n = n.value
        if isinstance(n, ast.Name):
            prefix = ".".join([n.id, *reversed(parts[1:])])
            if prefix in ("nn", "th.nn", "torch.nn") and node.attr in ACTIVATIONS:
                return _activation(node.attr)
    raise AgentsError(f"{where}: {ast.unparse(node)!r} is not allowed (plain values, dict(...) "
                      f"and nn.<{'|'.join(ACTIVATIONS)}> only; nothing is evaluated)")


def parse_policy_kwargs(value: Any, where: str = "policy_kwargs") -> dict | None:
    """``policy_kwargs`` from plain YAML values (a mapping; ``activation_fn`` a name such as
    ``tanh``) or from a zoo-style string, parsed without ``eval``."""
    if value is None:
        return None
    if isinstance(value, str):
        try:
            tree = ast.parse(value.strip(), mode="eval")
        except SyntaxError as exc:
            raise AgentsError(f"{where} {value!r}: cannot be read ({exc.msg})") from None
        value = _literal(tree.body, where)
    if not isinstance(value, dict):
        raise AgentsError(f"{where}: expected a mapping (e.g. {{net_arch: [64, 64], "
                          f"activation_fn: tanh}}), found {value!r}")
    out = dict(value)
    act = out.get("activation_fn")
    if isinstance(act, str):
        out["activation_fn"] = _activation(act.removeprefix("nn."))
    return out


# --------------------------------------------------------------------------- normaliser IO
class ObsNormalizer:
    """Frozen observation statistics of VecNormalize (what a policy needs to act)."""

    def __init__(self, mean, var, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 norm_obs: bool = True) -> None:
        self.mean, self.var = np.asarray(mean, dtype=np.float64), np.asarray(var, np.float64)
        self.clip_obs, self.epsilon, self.norm_obs = float(clip_obs), float(epsilon), bool(norm_obs)

    @classmethod
    def from_vec_normalize(cls, vn) -> ObsNormalizer:
        return cls(vn.obs_rms.mean.copy(), vn.obs_rms.var.copy(), vn.clip_obs, vn.epsilon,
                   vn.norm_obs)

    def normalize_obs(self, obs):
        if not self.norm_obs:
            return obs
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon),
                       -self.clip_obs, self.clip_obs)


_NORM_SETTINGS = ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward")


def save_normalizer(vn, path: str | os.PathLike) -> Path:
    """VecNormalize's statistics and settings as plain arrays (``.npz``, no pickle)."""
    path = Path(path)
    arrays = {"obs_mean": vn.obs_rms.mean, "obs_var": vn.obs_rms.var,
              "obs_count": np.float64(vn.obs_rms.count),
              "ret_mean": np.asarray(vn.ret_rms.mean), "ret_var": np.asarray(vn.ret_rms.var),
              "ret_count": np.float64(vn.ret_rms.count)}
    arrays.update({k: np.asarray(getattr(vn, k)) for k in _NORM_SETTINGS})
    with open(path, "wb") as f:      # np.savez would append .npz to a name without it
        np.savez(f, **arrays)
    return path


def load_normalizer(path: str | os.PathLike, trust_pickle: bool = False) -> dict:
    """The statistics saved by :func:`save_normalizer` as a dict of arrays; a ``.pkl`` (SB3's
    pickled VecNormalize) only with ``trust_pickle``, with a warning."""
    p = Path(path)
    if p.suffix == ".pkl":
        if not trust_pickle:
            raise AgentsError(f"{p}: normalisation statistics stored as a pickle, which can run "
                              f"code when loaded; if you trust this file, pass --trust-pickle")
        warnings.warn(f"unpickling {p} (--trust-pickle): this runs any code the file holds",
                      stacklevel=2)
        from stable_baselines3.common.vec_env import VecNormalize  # the train extra

        try:
            with open(p, "rb") as f:
                vn = pickle.load(f)  # noqa: S301  (explicitly trusted)
        except Exception as exc:  # noqa: BLE001  (truncated, corrupt, ...)
            raise AgentsError(f"{p}: cannot be read as pickled statistics ({exc})") from None
        if not isinstance(vn, VecNormalize):
            raise AgentsError(f"{p}: expected a pickled VecNormalize, found "
                              f"{type(vn).__name__}")
        return {"obs_mean": vn.obs_rms.mean, "obs_var": vn.obs_rms.var,
                "obs_count": vn.obs_rms.count, "ret_mean": vn.ret_rms.mean,
                "ret_var": vn.ret_rms.var, "ret_count": vn.ret_rms.count,
                **{k: getattr(vn, k) for k in _NORM_SETTINGS}}
    try:
        _check_npz(p)
        with np.load(p, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise AgentsError(f"{p}: not a normalisation-statistics file ({_one_line(exc)})") from None
    missing = [k for k in ("obs_mean", "obs_var", *_NORM_SETTINGS) if k not in out]
    if missing:
        raise AgentsError(f"{p}: normalisation statistics lack {', '.join(missing)}")
    _check_stats(out, p)
    return out


def _check_npz(p: Path) -> None:
    """AgentsError when a member of the ``.npz`` declares more bytes or elements than a
    statistics file holds (read from the zip directory and the array headers: nothing is
    allocated)."""
    with zipfile.ZipFile(p) as z:
        for info in z.infolist():
            if info.file_size > MAX_DATA_BYTES:
                raise AgentsError(f"{p}: its entry {info.filename!r} declares {info.file_size} bytes, "
                                  f"more than the {MAX_DATA_BYTES} a statistics file may hold")
            with z.open(info) as f:
                version = np.lib.format.read_magic(f)
                shape = _npy_shape(f, version)
            if int(np.prod([float(n) for n in shape])) > MAX_SPACE_ELEMENTS:
                raise AgentsError(f"{p}: its entry {info.filename.removesuffix('.npy')!r} declares the "
                                  f"shape {shape}, more than {MAX_SPACE_ELEMENTS} elements")


def _npy_shape(f, version) -> tuple:
    reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    return tuple(reader(f)[0])


def _check_stats(stats: dict, p: Path) -> None:
    """AgentsError naming the entry unless the statistics are a 1-D float mean and variance of
    one size and scalar settings."""
    for k in ("obs_mean", "obs_var"):
        a = stats[k]
        if a.ndim != 1 or a.size == 0 or a.dtype.kind not in "fiu":
            raise AgentsError(f"{p}: its entry {k!r}: expected a 1-D array of numbers, found shape "
                              f"{a.shape} of {a.dtype}")
    if stats["obs_mean"].shape != stats["obs_var"].shape:
        raise AgentsError(f"{p}: its entries 'obs_mean' {stats['obs_mean'].shape} and 'obs_var' "
                          f"{stats['obs_var'].shape}: expected one shape")
    for k in (*_NORM_SETTINGS, "obs_count", "ret_count"):
        if k in stats and (stats[k].ndim != 0 or stats[k].dtype.kind not in "fiub"):
            raise AgentsError(f"{p}: its entry {k!r}: expected a single number, found shape "
                              f"{stats[k].shape} of {stats[k].dtype}")


def _obs_normalizer(stats: dict) -> ObsNormalizer:
    return ObsNormalizer(stats["obs_mean"], stats["obs_var"], float(stats["clip_obs"]),
                         float(stats["epsilon"]), bool(stats["norm_obs"]))


def restore_vec_normalize(venv, stats: dict):
    """A training ``VecNormalize`` around ``venv`` with the saved statistics (for --resume)."""
    from stable_baselines3.common.vec_env import VecNormalize  # the train extra

    vn = VecNormalize(venv, training=True, **{k: (bool(stats[k]) if k.startswith("norm_")
                                                  else float(stats[k])) for k in _NORM_SETTINGS})
    if tuple(np.shape(stats["obs_mean"])) != tuple(vn.obs_rms.mean.shape):
        raise AgentsError(f"normalisation statistics of shape {np.shape(stats['obs_mean'])} do "
                          f"not fit observations of shape {vn.obs_rms.mean.shape}: "
                          f"observation-space mismatch")
    vn.obs_rms.mean, vn.obs_rms.var = np.array(stats["obs_mean"]), np.array(stats["obs_var"])
    vn.obs_rms.count = float(stats["obs_count"])
    vn.ret_rms.mean, vn.ret_rms.var = np.array(stats["ret_mean"]), np.array(stats["ret_var"])
    vn.ret_rms.count = float(stats["ret_count"])
    return vn


def normalizer_path(model_path: Path) -> Path | None:
    """The statistics belonging to a model: ``vecnormalize.npz`` beside ``model.zip``,
    ``rl_model_vecnormalize_<N>_steps.npz`` beside a checkpoint ``rl_model_<N>_steps.zip``;
    else the ``.pkl`` of an older run (read only with ``trust_pickle``)."""
    stem = model_path.stem
    if stem.startswith("rl_model_"):
        base = model_path.with_name("rl_model_vecnormalize_" + stem[len("rl_model_"):])
    else:
        base = model_path.with_name("vecnormalize")
    for suffix in (".npz", ".pkl"):
        if base.with_suffix(suffix).exists():
            return base.with_suffix(suffix)
    return None


# --------------------------------------------------------------------------- SB3 models
#: the most bytes a model.zip member may declare (uncompressed) before any is inflated: the
#: ``data`` JSON, each ``*.pth`` (weights, optimizer state), every other member; and all together
MAX_DATA_BYTES = 10 * 2**20
MAX_PTH_BYTES = 512 * 2**20
MAX_OTHER_BYTES = 2**20
MAX_MODEL_BYTES = 2 * 2**30
#: the most elements a space of a model (or an array of a statistics file) may declare
MAX_SPACE_ELEMENTS = 10**6
#: the floating dtypes a model's Box space may declare
BOX_DTYPES = ("float16", "float32", "float64")


def _member_bound(name: str) -> int:
    if name == "data":
        return MAX_DATA_BYTES
    return MAX_PTH_BYTES if name.endswith(".pth") else MAX_OTHER_BYTES


def _check_members(z: zipfile.ZipFile, path: Path) -> None:
    """AgentsError when a member of the model.zip declares more bytes than its bound (read from
    the zip's directory: nothing is inflated)."""
    total = 0
    for info in z.infolist():
        bound = _member_bound(info.filename)
        if info.file_size > bound:
            raise AgentsError(f"policy {str(path)!r}: its member {info.filename!r} declares "
                              f"{info.file_size} bytes, more than the {bound} a model file may hold")
        total += info.file_size
    if total > MAX_MODEL_BYTES:
        raise AgentsError(f"policy {str(path)!r}: its members declare {total} bytes in all, more "
                          f"than the {MAX_MODEL_BYTES} a model file may hold")


def _zip_data(path: Path) -> dict:
    try:
        with zipfile.ZipFile(path) as z:
            _check_members(z, path)
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, RecursionError, zipfile.BadZipFile) as exc:
        raise AgentsError(f"policy {str(path)!r}: not a Stable-Baselines3 model file "
                          f"({_one_line(exc)})") from None
    if not isinstance(data, dict):
        raise AgentsError(f"policy {str(path)!r}: not a Stable-Baselines3 model file")
    return data


def _one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line, at most ``limit`` characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[:limit] + "..."


def model_algo(path: str | os.PathLike) -> str | None:
    """``ppo``, ``sac``, ``td3``, ``recurrent_ppo``, ``tqc`` or ``ars``: the algorithm that saved a
    model, from the readable part of its ``data`` JSON (None when it cannot be told)."""
    try:
        data = _zip_data(Path(path))
    except AgentsError:
        return None
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    if module.startswith("sb3_contrib.ppo_recurrent."):
        return "recurrent_ppo"
    if module.startswith("sb3_contrib.ars."):
        return "ars"
    for name in ("sac", "td3", "tqc"):
        if f".{name}." in module:
            return name
    if "clip_range" in data and "common.policies" in module:
        return "ppo"
    return None


def _names_in(entry: dict) -> set[str]:
    """Class names in the readable reprs of a serialised class (``<function X.f at ...>``)."""
    return set(re.findall(r"<function (\w+)\.", " ".join(str(v) for v in entry.values())))


def _safe_class(entry: dict, candidates, key: str, path: Path):
    names = _names_in(entry)
    module = entry.get("__module__")
    for c in candidates:
        if c.__module__ == module and c.__name__ in names:
            return c
    raise AgentsError(f"policy {str(path)!r}: its {key} ({module}, {sorted(names) or '?'}) is "
                      f"not one this loader can supply without unpickling; if you trust the "
                      f"file, pass --trust-pickle")


def _space_shape(entry: dict, key: str, path: Path) -> tuple[int, ...]:
    """The declared ``_shape`` of a space entry: a non-empty list of positive integers with at
    most :data:`MAX_SPACE_ELEMENTS` elements in all."""
    shape = entry.get("_shape")
    ok = isinstance(shape, list) and shape and all(isinstance(n, int) and not isinstance(n, bool)
                                                   and n > 0 for n in shape)
    if not ok:
        raise AgentsError(f"policy {str(path)!r}: its {key}._shape: expected a list of positive "
                          f"integers, found {str(shape)[:80]!r}")
    if int(np.prod([float(n) for n in shape])) > MAX_SPACE_ELEMENTS:
        raise AgentsError(f"policy {str(path)!r}: its {key}._shape {tuple(shape)} has more than "
                          f"{MAX_SPACE_ELEMENTS} elements")
    return tuple(shape)


def _box(entry: dict, key: str, path: Path, given=None):
    """The space of a model's ``key`` entry without unpickling: a ``Box`` (bounds read from the
    entry's text, or the env's ``given`` space of the same shape) or a ``MultiBinary`` (on/off
    thruster actions: its shape is all there is)."""
    if "gymnasium.spaces.multi_binary.MultiBinary" in str(entry.get(":type:", "")) and "_shape" in entry:
        shape = _space_shape(entry, key, path)
        if given is not None and (not isinstance(given, spaces.MultiBinary) or tuple(given.shape) != shape):
            raise AgentsError(f"policy {str(path)!r}: the model's {key} is MultiBinary{shape}, the "
                              f"env's {given}: use it on the env it was trained on")
        return spaces.MultiBinary(shape[0] if len(shape) == 1 else list(shape))
    if "gymnasium.spaces.box.Box" not in str(entry.get(":type:", "")) or "_shape" not in entry:
        raise AgentsError(f"policy {str(path)!r}: {key} is not a Box or MultiBinary space; only "
                          f"those are loaded without unpickling (or pass --trust-pickle)")
    shape = _space_shape(entry, key, path)
    dtype = entry.get("dtype", "float32")
    if dtype not in BOX_DTYPES:
        raise AgentsError(f"policy {str(path)!r}: its {key}.dtype: expected one of "
                          f"{', '.join(BOX_DTYPES)}, found {str(dtype)[:40]!r}")
    dtype = np.dtype(dtype)
    if given is not None:
        if tuple(given.shape) != shape:
            raise AgentsError(f"policy {str(path)!r}: the model's {key} has shape {shape}, the "
                              f"env's {tuple(given.shape)}: {key.replace('_', '-')} mismatch; "
                              f"use it on the env (and sensor settings) it was trained on")
        return given
    bounds = []
    for b in ("low", "high"):
        text = str(entry.get(b, "")).replace("[", " ").replace("]", " ")
        try:
            v = np.array(text.split(), dtype=float)
        except ValueError:
            v = np.zeros(0)
        if v.size not in (1, int(np.prod(shape))):
            raise AgentsError(f"policy {str(path)!r}: cannot read the bounds of its {key}")
        bounds.append(v.reshape(shape).astype(dtype) if v.size > 1 else float(v[0]))
    return spaces.Box(bounds[0], bounds[1], shape, dtype)


def _constant(entry: dict, key: str, path: Path) -> float:
    m = re.search(r"ConstantSchedule\(val=([-+0-9.eE]+)\)", " ".join(map(str, entry.values())))
    if m is None:
        raise AgentsError(f"policy {str(path)!r}: its {key} is a schedule that cannot be read "
                          f"without unpickling; if you trust the file, pass --trust-pickle")
    return float(m.group(1))


def _custom_objects(data: dict, algo: str, path: Path, hyperparams: dict, obs_space,
                    act_space) -> dict:
    """A safe value for every serialised entry of the zip's ``data`` (see the module doc)."""
    from stable_baselines3.common import buffers  # the train extra
    from stable_baselines3.common.utils import FloatSchedule

    cls = algo_class(algo)
    out: dict[str, Any] = {}
    for key, entry in data.items():
        if not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        if key == "policy_class":
            out[key] = _safe_class(entry, set(cls.policy_aliases.values()), key, path)
        elif key in ("rollout_buffer_class", "replay_buffer_class"):
            out[key] = _safe_class(entry, [buffers.RolloutBuffer, buffers.ReplayBuffer,
                                           buffers.DictRolloutBuffer, buffers.DictReplayBuffer],
                                   key, path)
        elif key == "observation_space":
            out[key] = _box(entry, key, path, obs_space)
        elif key == "action_space":
            out[key] = _box(entry, key, path, act_space)
        elif key in ("learning_rate", "clip_range", "clip_range_vf", "lr_schedule"):
            name = "learning_rate" if key == "lr_schedule" else key
            if name in hyperparams:
                v = schedule(hyperparams[name])
            else:
                v = _constant(entry, key, path)
            out[key] = FloatSchedule(v) if key in ("lr_schedule", "clip_range",
                                                   "clip_range_vf") else v
        elif key == "train_freq":       # SB3 converts an int or (n, unit) itself
            v = hyperparams.get(key, inspect.signature(cls.__init__).parameters[key].default)
            out[key] = tuple(v) if isinstance(v, list) else v
        elif key == "target_entropy":   # TQC stores its numpy scalar pickled
            v = hyperparams.get(key, "auto")
            if v == "auto":   # the algorithm's own rule: -dim(action space)
                v = -float(np.prod(_space_shape(data.get("action_space") or {}, "action_space", path)))
            out[key] = float(v)
        elif key == "policy_kwargs":    # pickled by SB3 when it holds a class (activation_fn)
            out[key] = _policy_kwargs(entry, hyperparams, path)
        elif key in ("_last_obs", "_last_original_obs", "_last_episode_starts",
                     "ep_info_buffer", "ep_success_buffer", "action_noise"):
            out[key] = None     # training-loop state: rebuilt by learn(); noise from the run
        else:
            raise AgentsError(f"policy {str(path)!r}: its entry {key!r} holds a pickled object "
                              f"this loader does not supply; if you trust the file, pass "
                              f"--trust-pickle")
    return out


#: how SB3 writes a torch activation class in the readable part of a serialised entry
_ACTIVATION_REPR = re.compile(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>")


def _policy_kwargs(entry: dict, hyperparams: dict, path: Path) -> dict:
    """``policy_kwargs`` of a model whose entry SB3 pickled: the run's own value when its config
    gives one, else the entry's readable part, where an ``activation_fn`` is the name of one
    of :data:`ACTIVATIONS`; anything else unreadable is an error."""
    if hyperparams.get("policy_kwargs") is not None:
        return parse_policy_kwargs(hyperparams["policy_kwargs"])
    out = {}
    for k, v in entry.items():
        if k.startswith(":"):
            continue
        m = _ACTIVATION_REPR.fullmatch(v) if k == "activation_fn" and isinstance(v, str) else None
        if m is not None and m.group(1) in ACTIVATIONS:
            v = _activation(m.group(1))
        elif isinstance(v, str) and v.startswith("<"):
            raise AgentsError(f"policy {str(path)!r}: its policy_kwargs.{k} {v[:60]!r} is a pickled object "
                              f"this loader does not supply; if you trust the file, pass --trust-pickle")
        out[k] = v
    return out


def _saved_weights(path: Path) -> dict:
    """``policy.pth`` of a model.zip: its tensors (read by torch with ``weights_only=True``)."""
    import io

    import torch  # the train extra

    try:
        with zipfile.ZipFile(path) as z:
            if "policy.pth" not in z.namelist():
                return {}
            state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001  (corrupt member, not a state dict, ...)
        raise AgentsError(f"policy {str(path)!r}: its policy.pth cannot be read as network weights "
                          f"({_one_line(exc)})") from None
    if not isinstance(state, dict):
        raise AgentsError(f"policy {str(path)!r}: its policy.pth holds no network weights")
    return state


def _layer_chains(state: dict) -> list[list[int]]:
    """The output widths of each chain of linear layers in a state dict (``prefix.<i>.weight``
    with 2-D weights, in layer order)."""
    chains: dict[str, dict[int, int]] = {}
    for key, t in state.items():
        m = re.fullmatch(r"(.*)\.(\d+)\.weight", str(key))
        if m and getattr(t, "ndim", 0) == 2:
            chains.setdefault(m.group(1), {})[int(m.group(2))] = int(t.shape[0])
    return [[w for _, w in sorted(c.items())] for c in chains.values()]


def _check_net_arch(data: dict, path: Path) -> None:
    """AgentsError, before any network is built, when a hidden-layer list of the model's
    ``policy_kwargs.net_arch`` matches no chain of saved linear layers (a network that could
    not take the saved weights, however large it would be)."""
    kwargs = data.get("policy_kwargs")
    if not isinstance(kwargs, dict) or not {"net_arch", "lstm_hidden_size", "n_critics"} & set(kwargs):
        return
    arch = kwargs.get("net_arch") or []
    lists = list(arch.values()) if isinstance(arch, dict) else [arch]
    if not all(isinstance(a, list) and all(isinstance(n, int) and not isinstance(n, bool) for n in a)
               for a in lists):
        raise AgentsError(f"policy {str(path)!r}: its policy_kwargs.net_arch: expected a list of layer "
                          f"widths (or a mapping of such lists), found {str(arch)[:80]!r}")
    state = _saved_weights(path)
    chains = _layer_chains(state)
    for a in lists:
        if a and not any(c[:len(a)] == a for c in chains):
            raise AgentsError(f"policy {str(path)!r}: its policy_kwargs.net_arch {a} does not match "
                              f"the saved weights (layers of widths {sorted(chains)[:4]}); the model "
                              f"file is inconsistent")
    _check_sizes(kwargs, state, len(chains), path)


def _check_sizes(kwargs: dict, state: dict, n_chains: int, path: Path) -> None:
    """The other sizes of ``policy_kwargs`` that scale a network: ``lstm_hidden_size`` must be
    a saved LSTM's, ``n_critics`` at most the saved chains of layers."""
    h = kwargs.get("lstm_hidden_size")
    if h is not None:
        saved = {int(t.shape[1]) for k, t in state.items() if str(k).endswith("weight_hh_l0")
                 and getattr(t, "ndim", 0) == 2}
        if h not in saved:
            raise AgentsError(f"policy {str(path)!r}: its policy_kwargs.lstm_hidden_size {str(h)[:20]} does "
                              f"not match the saved weights (LSTMs of size {sorted(saved)}); the model file "
                              f"is inconsistent")
    n = kwargs.get("n_critics")
    if n is not None and not (isinstance(n, int) and 1 <= n <= n_chains):
        raise AgentsError(f"policy {str(path)!r}: its policy_kwargs.n_critics {str(n)[:20]} does not match "
                          f"the saved weights ({n_chains} chains of layers); the model file is inconsistent")


def load_model(path: str | os.PathLike, algo: str, *, env=None, obs_space=None, act_space=None,
               hyperparams: dict | None = None, trust_pickle: bool = False, device: str = "cpu"):
    """An SB3 model loaded without unpickling anything (see the module doc); ``env`` (for
    resuming training) or ``obs_space``/``act_space`` are checked against the model's.
    ``trust_pickle``: SB3's own loader (it unpickles), with a warning."""
    p = Path(path)
    cls = algo_class(algo)
    if trust_pickle:
        warnings.warn(f"loading {p} with --trust-pickle: SB3 unpickles the objects it holds",
                      stacklevel=2)
        custom = {}
        _zip_data(p)        # the declared sizes are checked all the same
    else:
        if env is not None:
            obs_space, act_space = env.observation_space, env.action_space
        data = _zip_data(p)
        custom = _custom_objects(data, algo, p, hyperparams or {}, obs_space, act_space)
        _check_net_arch({**data, **custom}, p)
    try:
        return cls.load(str(p), env=env, device=device, custom_objects=custom)
    except AgentsError:
        raise
    except Exception as exc:  # noqa: BLE001  (corrupt zip, wrong algorithm, ...)
        raise AgentsError(f"policy {str(p)!r}: cannot be loaded as a {algo.upper()} model "
                          f"({_one_line(exc)})") from None


# --------------------------------------------------------------------------- policies
#: hyperparameters that shape a trained policy's inputs and outputs (agents.wrappers)
IO_KEYS = ("action_scale", "residual", "time_feature", "observe_base", "frame_stack",
           "residual_steps", "observe_estimate", "observe_sensors", "action_increments")


class TrainedPolicy:
    """A saved SB3 model with its observation statistics, observation augmentation, frame
    stacking and action transform: the policy as it acted in training.  ``io`` holds the run's
    :data:`IO_KEYS` hyperparameters.  ``bind(env)`` before ``predict`` (a residual needs the
    env, a time feature its step limit)."""

    def __init__(self, model, normalizer=None, algo: str = "", env_id: str | None = None,
                 io: dict | None = None) -> None:
        self.model, self.normalizer, self.algo, self.env_id = model, normalizer, algo, env_id
        self.observation_space = model.observation_space
        io = dict(io or {})
        self.io_spec = {k: io[k] for k in IO_KEYS if io.get(k) not in (None, False)}
        if io.get("observe_sensors") is False:
            self.io_spec["observe_sensors"] = False
        self.io_spec["action_scale"] = float(io.get("action_scale", 1.0))
        self._io = None
        self._stack = None

    @property
    def label(self) -> str:
        """``ppo``, or ``ppo+residual_lqg(x0.1)`` for a residual policy (``+time``: time
        feature, ``+base_obs``: it observes the base command, ``+stack4``: 4 stacked frames)."""
        spec = self.io_spec
        scale, residual = spec["action_scale"], spec.get("residual")
        name = self.algo
        if residual:
            name += f"+residual_{residual}(x{scale:g}"
            name += f", first {spec['residual_steps']} steps)" if spec.get("residual_steps") else ")"
        elif scale != 1.0:
            name += f"(x{scale:g})"
        if spec.get("observe_base"):
            name += "+base_obs"
        if spec.get("observe_estimate"):
            name += "+estimate" if spec.get("observe_sensors", True) else "+estimate_only"
        if spec.get("action_increments"):
            name += "+increments"
        if spec.get("time_feature"):
            name += "+time"
        if int(spec.get("frame_stack") or 1) > 1:
            name += f"+stack{int(spec['frame_stack'])}"
        return name

    @property
    def needs_bind(self) -> bool:
        return bool(self.io_spec.get("residual") or self.io_spec.get("time_feature")
                    or self.io_spec.get("action_increments") or self.io_spec["action_scale"] != 1.0)

    def bind(self, env) -> TrainedPolicy:
        """Attach the env (single or vector): needed by a residual policy's base controller
        and by the time feature (the env's step limit)."""
        self._io = agent_io_from_hyperparams(self.io_spec, env, _max_steps(env)) \
            if self.needs_bind else None
        n = int(self.io_spec.get("frame_stack") or 1)
        self._stack = FrameStacker(n) if n > 1 else None
        return self

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        raw = np.asarray(obs, dtype=np.float32)
        if self._io is None and self.needs_bind:
            raise RuntimeError("TrainedPolicy: call bind(env) first (the policy transforms "
                               "its observations or actions)")
        single = raw.ndim == 1
        R = raw[None] if single else raw
        if episode_start is None:
            start = np.full(len(R), state is None)
        else:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
        o = self._io.observe(R, start) if self._io is not None else R
        if self.normalizer is not None:
            o = self.normalizer.normalize_obs(o).astype(np.float32)
        if self._stack is not None:
            o = self._stack(o, start)
        action, state = self.model.predict(o[0] if single else o, state=state,
                                           episode_start=episode_start,
                                           deterministic=deterministic)
        if self._io is not None:
            a = np.asarray(action).reshape(len(R), -1)
            action = self._io.act(a)
            action = action[0] if single else action
        return action, state


def policy_observation_space(space, io: dict | None, env=None):
    """The observation space the policy network sees for an env observation ``space``: with
    the time feature, base command and base estimate of ``io`` appended, times
    ``frame_stack`` (``env``: needed with ``observe_estimate``, whose size depends on it)."""
    io = io or {}
    if io.get("observe_estimate") and env is None:
        raise ValueError("observe_estimate: the observation size depends on the env; pass env")
    n = estimate_size(io, env) if io.get("observe_estimate") else 0
    return augmented_space(space, extra_dims(io, n), int(io.get("frame_stack") or 1), n_estimate=n,
                           sensors=io.get("observe_sensors", True) is not False)


def _max_steps(env) -> int | None:
    """The step limit of a FlexSat env (single or vector), for the time feature."""
    base = getattr(env, "unwrapped", env)
    for obj in (env, base):
        for attr in ("max_episode_steps", "_max_episode_steps"):
            v = getattr(obj, attr, None)
            if isinstance(v, (int, np.integer)) and v > 0:
                return int(v)
        spec = getattr(obj, "spec", None)
        if spec is not None and getattr(spec, "max_episode_steps", None):
            return int(spec.max_episode_steps)
    return None


#: the folder inside a run folder that holds its checkpoints
CHECKPOINTS = "checkpoints"


def model_run_folder(model_path: str | os.PathLike) -> Path | None:
    """The run folder a model file belongs to: the marked folder
    (:data:`flexsat_gym.util.run_folder.MARKER`) that holds it, or that holds the
    ``checkpoints/`` folder holding it; None for a bare model.  No other folder is looked at.
    A folder there that holds a ``config.yaml`` but no marker (a run of an older version, or a
    config that is not this model's) is an AgentsError saying how to mark it."""
    p = Path(model_path)
    folder = p.parent
    if folder.name == CHECKPOINTS and not is_run_folder(folder) and not (folder / "config.yaml").exists():
        folder = folder.parent
    if is_run_folder(folder):
        return folder
    if (folder / "config.yaml").exists():
        raise AgentsError(f"policy {str(p)!r}: {str(folder)!r} holds a config.yaml but is not a marked run "
                          f"folder (no {MARKER}), so it is not applied; if it is the run that saved this "
                          f"model, mark it (touch {shlex.quote(str(folder / MARKER))}), else move the model "
                          f"out of it to load it bare")
    return None


def run_config_file(model_path: str | os.PathLike) -> Path | None:
    """The ``config.yaml`` of the run a model belongs to (:func:`model_run_folder`), or None."""
    folder = model_run_folder(model_path)
    if folder is None or not (folder / "config.yaml").exists():
        return None
    return folder / "config.yaml"


def run_config(model_path: str | os.PathLike) -> dict:
    """The ``config.yaml`` of the run a model belongs to (:func:`model_run_folder`), or {} for a
    bare model; AgentsError naming the file when it cannot be read or is not a mapping."""
    cfg = run_config_file(model_path)
    if cfg is None:
        return {}
    try:
        run = read_yaml_file(cfg).data
    except YamlFileError as exc:
        raise AgentsError(f"policy {str(model_path)!r}: its run's {exc}") from None
    if not isinstance(run, dict):
        raise AgentsError(f"policy {str(model_path)!r}: its run's {cfg}: expected a mapping")
    return check_run_config(run, str(cfg))


def declared_normalize(run: dict) -> bool:
    """Whether a run's config declares observation normalisation (``hyperparams.normalize``,
    true as :func:`flexsat_gym.agents.train.train` reads it)."""
    hp = run.get("hyperparams")
    return isinstance(hp, dict) and bool(hp.get("normalize"))


def expected_normalizer(model_path: Path) -> Path:
    """The plain statistics file that belongs to a model (see :func:`normalizer_path`)."""
    stem = model_path.stem
    if stem.startswith("rl_model_"):
        return model_path.with_name("rl_model_vecnormalize_" + stem[len("rl_model_"):] + ".npz")
    return model_path.with_name(NORMALIZER_FILE)


def missing_normalizer(model_path: Path, run: dict) -> str | None:
    """Why the model cannot be used as its run trained it (its statistics file is missing while
    the run's config declares normalisation), or None."""
    if normalizer_path(model_path) is not None or not declared_normalize(run):
        return None
    return (f"{expected_normalizer(model_path)} is missing, but the run's config "
            f"{run_config_file(model_path)} declares normalize: {run['hyperparams']['normalize']}; "
            f"copy the statistics file beside the model")


def model_file(path: str | os.PathLike) -> Path:
    """``model.zip`` of a run folder, ``X`` or ``X.zip``; AgentsError when there is none."""
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    if not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.is_file():
        raise AgentsError(f"policy {str(path)!r}: no such model file; expected a model.zip of a "
                          f"`flexsat train` run or one of {', '.join(BASELINE_POLICIES)}")
    return p


def load_trained(path: str | os.PathLike, algo: str | None = None, *, env=None,
                 trust_pickle: bool = False) -> TrainedPolicy:
    """The trained policy of a model file or run folder: model (loaded safely), normalisation
    statistics and action transform; bound to ``env`` when given (its spaces are checked)."""
    p = model_file(path)
    _zip_data(p)        # a file that is no readable model (or declares huge members) says so first
    run = run_config(p)
    name = (algo or run.get("algo") or model_algo(p) or "").lower()
    name = ALGO_ALIASES.get(name, name)
    if name not in ALGOS:
        raise AgentsError(f"policy {str(p)!r}: cannot tell which algorithm saved it; pass "
                          f"--algo {'|'.join(ALGOS)}")
    hp = run.get("hyperparams") if isinstance(run.get("hyperparams"), dict) else {}
    obs_space = act_space = None
    if env is not None:
        obs_space = policy_observation_space(
            getattr(env, "single_observation_space", env.observation_space), hp, env)
        act_space = getattr(env, "single_action_space", env.action_space)
    model = load_model(p, name, obs_space=obs_space, act_space=act_space, hyperparams=hp,
                       trust_pickle=trust_pickle)
    norm = None
    missing = missing_normalizer(p, run)
    if missing is not None:
        raise AgentsError(f"policy {str(p)!r}: {missing}")
    npath = normalizer_path(p)
    if npath is not None:
        norm = _obs_normalizer(load_normalizer(npath, trust_pickle))
        n_stack = int(hp.get("frame_stack") or 1)   # statistics are of one (unstacked) frame
        if (norm.mean.shape[0] * n_stack,) != tuple(model.observation_space.shape):
            raise AgentsError(f"{npath}: statistics of shape {norm.mean.shape} do not fit the "
                              f"model's observations {tuple(model.observation_space.shape)}")
    pol = TrainedPolicy(model, norm, name, run.get("env_id"), io=hp)
    return pol.bind(env) if env is not None else pol


# --------------------------------------------------------------------------- policy specs
def is_model_path(spec: Any) -> bool:
    """Whether a policy spec names a model file or run folder (rather than a baseline)."""
    s = str(spec)
    return s.endswith(".zip") or Path(s).exists() or Path(s + ".zip").exists()


def _env_id(env) -> str:
    spec = getattr(env, "spec", None) or getattr(getattr(env, "unwrapped", env), "spec", None)
    return str(getattr(spec, "id", None) or "the env")


def check_spaces(policy: TrainedPolicy, env) -> None:
    """AgentsError unless the model's observation and action shapes fit ``env`` (single or vector
    env) with the policy's observation augmentation."""
    env_id = _env_id(env)
    ms, ma = policy.model.observation_space, policy.model.action_space
    obs_space = policy_observation_space(getattr(env, "single_observation_space", env.observation_space),
                                         policy.io_spec, env)
    act_space = getattr(env, "single_action_space", env.action_space)
    if tuple(ms.shape) != tuple(obs_space.shape):
        other = f" (trained on {policy.env_id})" if policy.env_id else ""
        raise AgentsError(f"the model{other} expects observations of shape {tuple(ms.shape)}, but {env_id} "
                          f"with these settings gives {tuple(obs_space.shape)}: observation-space mismatch; "
                          f"evaluate it on the env (and sensor settings) it was trained on")
    if tuple(ma.shape) != tuple(act_space.shape):
        raise AgentsError(f"the model's actions have shape {tuple(ma.shape)}, {env_id} expects "
                          f"{tuple(act_space.shape)}")


def resolve_policy(spec: Any, env, *, algo: str | None = None,
                   options: dict | None = None) -> tuple[Any, str]:
    """``(policy, name)`` for a policy spec on ``env`` (single or vector FlexSat env): a baseline
    name (those of :data:`flexsat_gym.control.BASELINES`; ``options``: its keyword options), the
    privileged ``oracle``, the path of a saved model (a ``model.zip`` or its run folder;
    ``algo``: its algorithm when the run does not say), or an object with ``predict`` (a
    :class:`TrainedPolicy` is checked against ``env`` and bound to it).  Anything else is an
    AgentsError suggesting the nearest name; so is an option the baseline does not take."""
    if hasattr(spec, "predict"):
        if isinstance(spec, TrainedPolicy):
            env_id = _env_id(env)
            check_spaces(spec, env)
            spec.bind(env)
            if spec.env_id and spec.env_id != env_id:
                print(f"flexsat evaluate: note: the model was trained on {spec.env_id}, "
                      f"evaluating on {env_id}", file=sys.stderr)
        return spec, policy_name(spec)
    s = str(spec)
    if s in BASELINE_POLICIES or s in PRIVILEGED_POLICIES:
        try:
            return make_baseline(s, env, **(options or {})), s
        except (ValueError, TypeError) as exc:   # TypeError: an option it does not take
            if isinstance(exc, TypeError) and not options:
                raise
            raise AgentsError(f"{'policy' if s in PRIVILEGED_POLICIES else 'baseline'} {s!r} on "
                              f"{_env_id(env)}: {exc}") from None
    if is_model_path(s):
        return resolve_policy(load_trained(s, algo, env=env), env)
    raise AgentsError(suggest(s, [*BASELINE_POLICIES, *PRIVILEGED_POLICIES, "PATH/model.zip"], "policy") +
                      " (no such model file)")
