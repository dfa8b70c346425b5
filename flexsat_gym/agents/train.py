"""Training of an agent on a FlexSat env (what ``flexsat train`` runs): PPO, SAC, TD3
(stable-baselines3), RecurrentPPO, TQC (sb3-contrib) or ARS (:mod:`.ars`) through the native
batched vector env, with hyperparameters from ``configs/hyperparams/<algo>.yml``, into a run
folder written atomically."""

from __future__ import annotations

import csv
import os
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flexsat_gym.util.yaml_io import YamlFileError, read_yaml_file

from .algorithms import algo_class, check_algo
from .errors import AgentsError
from .evaluate import rollout
from .flexsat_envs import check_env_id
from .hyperparams import SCRIPT_KEYS, check_combination, resolve_hyperparams, schedule
from .metrics import aggregate, episode_metrics, root_strain_columns
from .outputs import atomic_dir, to_plain, write_json
from .policies import (
    NORMALIZER_FILE,
    ObsNormalizer,
    TrainedPolicy,
    expected_normalizer,
    load_model,
    load_normalizer,
    missing_normalizer,
    model_run_folder,
    normalizer_path,
    parse_policy_kwargs,
    restore_vec_normalize,
    run_config,
    save_normalizer,
)
from .progress import training_callback
from .run_info import command_line, hardware, versions
from .wrappers import agent_io_from_hyperparams

__all__ = ["TrainSpec", "train", "build_algo_kwargs", "make_callbacks", "save_model", "make_training",
           "run_hyperparams", "DEFAULT_POLICY", "EVAL_SEED", "TORCH_THREADS"]

#: the policy class when the hyperparameters name none
DEFAULT_POLICY = {"recurrent_ppo": "MlpLstmPolicy", "ars": "LinearPolicy"}

#: torch's intra-op threads during training: the networks are small (64-unit layers, minibatches of
#: a few thousand rows), so a second thread gains little and competes with the physics kernels,
#: which use every core for the vector env's step (see docs/speed.md)
TORCH_THREADS = 1

#: held-out evaluation seeds: episode i of every periodic evaluation uses EVAL_SEED + i
EVAL_SEED = 100_000


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class TrainSpec:
    """What :func:`train` runs: ``algo`` on ``env_id`` for ``timesteps`` env steps (None: the
    hyperparameters' ``n_timesteps``) with ``seed``, into the run folder ``out`` (``force``:
    replace it).  ``hyperparams``: overrides of ``hyperparams_file`` (default
    ``configs/hyperparams/<algo>.yml``); ``hp_resolved``: the hyperparameters in full, no file
    read (the main job's embedded defaults).  ``resume``: a checkpoint or run folder to continue
    from (``trust_pickle``: it may hold pickled files).  ``checkpoint_every`` (0: none),
    ``eval_every`` and ``eval_episodes``: checkpoints and the periodic evaluation.
    ``progress``: a progress bar; ``quiet``: no notes on stderr; ``progress_file``: report steps
    there for a :class:`~flexsat_gym.agents.progress.Board` (and stop, saving the run as
    interrupted, when the board asks)."""

    env_id: str
    algo: str
    timesteps: int | None
    seed: int
    out: str | os.PathLike
    hyperparams: dict | None = None
    hyperparams_file: str | os.PathLike | None = None
    resume: str | os.PathLike | None = None
    checkpoint_every: int = 50_000
    eval_every: int = 25_000
    eval_episodes: int = 8
    progress: bool = True
    force: bool = False
    quiet: bool = False
    hp_resolved: dict | None = None
    progress_file: str | os.PathLike | None = None
    trust_pickle: bool = False

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, expected: str, found) -> None:
            if not ok:
                raise AgentsError(f"TrainSpec.{field}: expected {expected}, found {found!r}")

        need(isinstance(self.env_id, str), "env_id", "an env id string", self.env_id)
        need(isinstance(self.algo, str), "algo", "an algorithm name", self.algo)
        need(self.timesteps is None or _is_int(self.timesteps), "timesteps", "an integer or None",
             self.timesteps)
        need(_is_int(self.seed), "seed", "an integer", self.seed)
        need(isinstance(self.out, (str, os.PathLike)), "out", "a folder path", self.out)
        for name in ("hyperparams", "hp_resolved"):
            v = getattr(self, name)
            need(v is None or isinstance(v, dict), name, "a mapping or None", v)
        for name in ("checkpoint_every", "eval_every", "eval_episodes"):
            need(_is_int(getattr(self, name)), name, "an integer", getattr(self, name))
        for name in ("eval_every", "eval_episodes"):
            if getattr(self, name) < 1:
                raise AgentsError(f"--{name.replace('_', '-')}: expected >= 1")
        if self.checkpoint_every < 0:
            raise AgentsError(f"--checkpoint-every: expected >= 0 (0: no checkpoints), found {self.checkpoint_every}")
        for name in ("progress", "force", "quiet", "trust_pickle"):
            need(isinstance(getattr(self, name), bool), name, "true or false", getattr(self, name))


def build_algo_kwargs(algo: str, hp: dict, n_actions: int) -> dict:
    """The keyword arguments of the algorithm's class from the run's hyperparameters."""
    kw = {k: v for k, v in hp.items() if k not in SCRIPT_KEYS and not k.startswith("_")}
    for k in ("learning_rate", "clip_range", "delta_std"):
        if k in kw:
            kw[k] = schedule(kw[k])
    if "policy_kwargs" in kw:
        kw["policy_kwargs"] = parse_policy_kwargs(kw["policy_kwargs"])
    if "train_freq" in kw and isinstance(kw["train_freq"], list):
        kw["train_freq"] = tuple(kw["train_freq"])
    if algo in ("td3", "sac", "tqc") and hp.get("noise_type"):
        from stable_baselines3.common.noise import (  # the train extra
            NormalActionNoise,
            OrnsteinUhlenbeckActionNoise,
        )

        std = float(hp.get("noise_std", 0.1)) * np.ones(n_actions)
        cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(hp["noise_type"])
        if cls is None:
            raise AgentsError(f"noise_type {hp['noise_type']!r}: expected normal or ornstein-uhlenbeck")
        kw["action_noise"] = cls(mean=np.zeros(n_actions), sigma=std)
    return kw


def _progress_bar_available() -> bool:
    try:
        import rich  # noqa: F401  (optional: SB3's progress bar)
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def _tensorboard_available() -> bool:
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401  (optional: TensorBoard logs)
    except ImportError:
        return False
    return True


EVAL_LOG_COLUMNS = ["timesteps", "wall_time_s", "mean_return", "std_return", "mean_settling_time_s",
                    "settled_fraction", "rms_pointing_error_rad"]


def _eval_log_callback(tmp: Path, spec: TrainSpec, hp: dict, eval_env_kwargs: dict, t_start: float):
    """Deterministic evaluation on fixed seeds every ``spec.eval_every`` steps -> eval_log.csv."""
    from stable_baselines3.common.callbacks import BaseCallback  # the train extra

    class EvalLog(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0
            self.path = tmp / "eval_log.csv"
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(EVAL_LOG_COLUMNS)

        def _on_training_start(self) -> None:
            self.next_at = self.model.num_timesteps + spec.eval_every

        def _on_step(self) -> bool:
            if self.model.num_timesteps >= self.next_at:
                self.next_at += spec.eval_every
                self.evaluate()
            return True

        def evaluate(self) -> dict:
            vn = self.model.get_vec_normalize_env()
            norm = ObsNormalizer.from_vec_normalize(vn) if vn is not None else None
            pol = TrainedPolicy(self.model, norm, "", io=hp)
            trajs, _, labels = rollout(spec.env_id, pol, spec.eval_episodes, EVAL_SEED, eval_env_kwargs)
            cols = root_strain_columns(labels)
            m = aggregate([episode_metrics(tr, cols) for tr in trajs])
            with open(self.path, "a", newline="") as f:
                csv.writer(f).writerow([self.model.num_timesteps, f"{time.perf_counter() - t_start:.2f}",
                                        f"{m['mean_return']:.6g}", f"{m['std_return']:.6g}",
                                        "" if m["mean_settling_time_s"] is None else f"{m['mean_settling_time_s']:.4g}",
                                        f"{m['settled_fraction']:.3g}", f"{m['rms_pointing_error_rad']:.6g}"])
            self.logger.record("eval/mean_return", m["mean_return"])
            self.last = m
            return m

    return EvalLog()


def _checkpoint_callback(tmp: Path, every: int, n_envs: int):
    """SB3's checkpoints every ``every`` steps, with the normalisation statistics as plain arrays
    (no pickle)."""
    from stable_baselines3.common.callbacks import CheckpointCallback  # the train extra

    class Checkpoint(CheckpointCallback):
        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                save_model(self.model, Path(self._checkpoint_path(extension="zip")),
                           Path(self._checkpoint_path("vecnormalize_", extension="npz")))
            return True

    return Checkpoint(save_freq=max(every // n_envs, 1), save_path=str(tmp / "checkpoints"))


def save_model(model, zip_path: Path, npz_path: Path) -> None:
    """The model and its normalisation statistics as one unit: the statistics are written
    first, then the model under a temporary name renamed into place, so a model file never
    exists without the statistics it needs (a model without VecNormalize has none)."""
    vn = model.get_vec_normalize_env()      # under VecFrameStack too
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    if vn is not None:
        tmp = npz_path.with_name(f".{npz_path.name}.partial")
        save_normalizer(vn, tmp)
        os.replace(tmp, npz_path)
    tmp = zip_path.with_name(f".{zip_path.stem}.partial.zip")
    model.save(str(tmp))
    os.replace(tmp, zip_path)


def make_callbacks(tmp: Path, spec: TrainSpec, hp: dict, n_envs: int, eval_env_kwargs: dict, t_start: float):
    """The callbacks of a run: checkpoints (unless ``spec.checkpoint_every`` is 0), then the
    periodic evaluation (always last)."""
    cbs = [_eval_log_callback(tmp, spec, hp, eval_env_kwargs, t_start)]
    if spec.checkpoint_every > 0:
        cbs.insert(0, _checkpoint_callback(tmp, spec.checkpoint_every, n_envs))
    return cbs


def run_hyperparams(spec: TrainSpec, env_id: str, algo: str) -> tuple[dict, int]:
    """The run's hyperparameters (``spec.hp_resolved``, else the file's for ``env_id``, with
    ``spec.hyperparams`` over them) and its budget [env steps]."""
    if spec.hp_resolved is not None:
        hp = dict(spec.hp_resolved)
        hp.update(spec.hyperparams or {})
        hp.setdefault("_source", "embedded defaults")
        check_combination(algo, hp)
    else:
        hp = resolve_hyperparams(algo, env_id, spec.hyperparams_file, spec.hyperparams)
    timesteps = spec.timesteps
    if timesteps is None:
        timesteps = int(hp.get("n_timesteps", 0)) or None
    if timesteps is None or timesteps < 1:
        raise AgentsError("--timesteps: expected an integer >= 1 (or n_timesteps in the hyperparameters)")
    return hp, timesteps


def _training_env(spec: TrainSpec, env_id: str, hp: dict, tmp: Path, resume_path: Path | None):
    """The SB3 vector env of the run: native batched env, agent-side transforms, monitor,
    normalisation (restored on --resume) and frame stacking."""
    from stable_baselines3.common.vec_env import VecFrameStack, VecMonitor, VecNormalize  # the train extra

    from flexsat_gym.envs.sb3 import make_sb3_vec_env  # the train extra (SB3's VecEnv)

    from .sb3_vec_env import AgentIOVecEnv  # the train extra (SB3's VecEnv)

    env_kwargs = dict(hp.get("env_kwargs") or {})
    try:
        venv = make_sb3_vec_env(env_id, n_envs=int(hp.get("n_envs", 8)), seed=spec.seed, **env_kwargs)
    except (ValueError, TypeError) as exc:
        raise AgentsError(f"{env_id}: invalid env_kwargs {env_kwargs}: {exc}") from None
    try:
        io = agent_io_from_hyperparams(hp, venv.unwrapped, venv.unwrapped.max_episode_steps)
    except ValueError as exc:
        raise AgentsError(f"hyperparameters ({hp.get('_source')}): {exc}") from None
    if not io.identity:
        venv = AgentIOVecEnv(venv, io)
    venv = VecMonitor(venv, filename=str(tmp / "monitor.csv"))
    norm = hp.get("normalize", False)
    if resume_path is not None:
        npath = normalizer_path(resume_path)
        if npath is None:
            _check_resume_normalizer(spec, resume_path, norm)
        if npath is not None:
            try:
                venv = restore_vec_normalize(venv, load_normalizer(npath, spec.trust_pickle))
            except AgentsError as exc:
                raise AgentsError(f"--resume {spec.resume}: {exc}") from None
    elif norm:
        nkw = dict(norm) if isinstance(norm, dict) else {}
        nkw.setdefault("gamma", float(hp.get("gamma", 0.99)))
        venv = VecNormalize(venv, **nkw)
    n_stack = 1 if hp.get("frame_stack") is None else hp["frame_stack"]
    if isinstance(n_stack, bool) or not isinstance(n_stack, int) or n_stack < 1:
        raise AgentsError(f"frame_stack: expected an integer >= 1, found {n_stack!r}")
    if n_stack > 1:      # after VecNormalize, as rl-baselines3-zoo stacks
        venv = VecFrameStack(venv, n_stack)
    return venv


def _model(spec: TrainSpec, env_id: str, algo: str, hp: dict, venv, resume_path: Path | None):
    """A new model of ``algo`` on ``venv``, or the one of --resume."""
    kw = build_algo_kwargs(algo, hp, venv.action_space.shape[0])
    if algo == "ars":    # its paired, batched episodes are built from these (agents.ars)
        kw.update(env_id=env_id, env_kwargs=dict(hp.get("env_kwargs") or {}),
                  io_hyperparams={k: v for k, v in hp.items() if not k.startswith("_")})
    policy = hp.get("policy", DEFAULT_POLICY.get(algo, "MlpPolicy"))
    try:
        if resume_path is None:
            return algo_class(algo)(policy, venv, seed=spec.seed, device="cpu", verbose=0, **kw)
        try:
            model = load_model(resume_path, algo, env=venv, hyperparams=hp, trust_pickle=spec.trust_pickle)
        except AgentsError as exc:
            raise AgentsError(f"--resume {spec.resume}: {exc}") from None
        if "action_noise" in kw:
            model.action_noise = kw["action_noise"]
        return model
    except TypeError as exc:
        raise AgentsError(f"{algo.upper()} hyperparameters ({hp['_source']}): {exc}") from None
    except ValueError as exc:
        raise AgentsError(f"--resume {spec.resume}: {exc}") from None


def make_training(spec: TrainSpec, hp: dict, tmp: Path, resume_path: Path | None = None):
    """``(venv, model)`` of a run of ``spec.algo`` on ``spec.env_id`` with the resolved
    hyperparameters ``hp`` (:func:`run_hyperparams`): the SB3 vector env over the native batched
    env (agent-side transforms, ``VecMonitor`` writing ``tmp/monitor.csv``, normalisation, frame
    stacking) and a new model, or the one of ``resume_path``."""
    env_id, algo = check_env_id(spec.env_id), check_algo(spec.algo)
    venv = _training_env(spec, env_id, hp, tmp, resume_path)
    return venv, _model(spec, env_id, algo, hp, venv, resume_path)


def _write_config(tmp: Path, spec: TrainSpec, resolved: dict) -> None:
    """config.yaml (the resolved run) and command.txt (the equivalent command line)."""
    (tmp / "config.yaml").write_text(yaml.safe_dump(_plain_yaml(resolved), sort_keys=False))
    (tmp / "command.txt").write_text(_equivalent_command(spec, resolved) +
                                     f"\n# process command line: {command_line()}\n")


def _learn(model, spec: TrainSpec, cbs: list, timesteps: int, tb: bool, resumed: bool) -> str:
    """``model.learn``; returns the run's status: completed, or interrupted by Ctrl-C."""
    bar = spec.progress and _progress_bar_available()
    if spec.progress and not bar and not spec.quiet:
        print("flexsat train: no progress bar (install tqdm and rich)", file=sys.stderr)
    if not tb and not spec.quiet:
        print("flexsat train: tensorboard is not installed: no TensorBoard logs (progress.csv only)",
              file=sys.stderr)
    try:
        model.learn(timesteps, callback=cbs, progress_bar=bar, reset_num_timesteps=not resumed)
    except KeyboardInterrupt:
        if not spec.quiet:
            print(f"\nflexsat train: interrupted at {model.num_timesteps} steps; saving the model",
                  file=sys.stderr)
        return "interrupted"
    return "completed"


def train(spec: TrainSpec) -> dict:
    """Train and write the run folder (see ``flexsat train --help``); returns run.json's dict.
    A Ctrl-C saves the run with status "interrupted", then raises ``KeyboardInterrupt(out)``."""
    import torch  # the train extra

    env_id, algo = check_env_id(spec.env_id), check_algo(spec.algo)
    hp, timesteps = run_hyperparams(spec, env_id, algo)
    torch.set_num_threads(TORCH_THREADS)
    n_envs = int(hp.get("n_envs", 8))
    eval_env_kwargs = dict(hp["eval_env_kwargs"] or {}) if "eval_env_kwargs" in hp else dict(hp.get("env_kwargs") or {})
    resume_path = _resume_path(spec.resume) if spec.resume else None
    if resume_path is not None:
        _check_resume_env(spec.resume, resume_path, env_id)
    out = Path(spec.out)
    with atomic_dir(out, force=spec.force, command="train") as tmp:
        venv, model = make_training(spec, hp, tmp, resume_path)
        from stable_baselines3.common.logger import configure  # the train extra

        tb = _tensorboard_available()
        model.set_logger(configure(str(tmp / "logs"), ["csv", "tensorboard"] if tb else ["csv"]))
        resolved = {"env_id": env_id, "algo": algo, "seed": spec.seed, "timesteps": timesteps,
                    "hyperparams_source": hp.get("_source"), "resume": str(resume_path) if resume_path else None,
                    "hyperparams": {k: v for k, v in hp.items() if not k.startswith("_")}}
        _write_config(tmp, spec, resolved)
        t0 = time.perf_counter()
        cbs = make_callbacks(tmp, spec, hp, n_envs, eval_env_kwargs, t0)
        if spec.progress_file is not None:
            cbs.insert(0, training_callback(spec.progress_file, out.name, timesteps))
        steps0 = model.num_timesteps
        status = _learn(model, spec, cbs, timesteps, tb, resume_path is not None)
        wall = time.perf_counter() - t0
        if status == "completed":
            cbs[-1].evaluate()       # final point of the learning curve
        save_model(model, tmp / "model.zip", tmp / NORMALIZER_FILE)
        run = {**resolved, "status": status, "trained_timesteps": model.num_timesteps - steps0,
               "total_timesteps": model.num_timesteps, "wall_time_s": wall,
               "steps_per_s": (model.num_timesteps - steps0) / max(wall, 1e-9), "n_envs": n_envs,
               "hardware": hardware(), "torch_threads": torch.get_num_threads(), "versions": versions(),
               "tensorboard": tb, "final_eval": getattr(cbs[-1], "last", None), "out": str(out)}
        write_json(tmp / "run.json", run)
        venv.close()
    if status == "interrupted":
        raise KeyboardInterrupt(str(out))
    return run


def _equivalent_command(spec: TrainSpec, resolved: dict) -> str:
    """The ``flexsat train`` command line of this run."""
    parts = ["flexsat", "train", resolved["env_id"], "--algo", resolved["algo"], "--timesteps",
             str(resolved["timesteps"]), "--seed", str(spec.seed), "--out", str(Path(spec.out))]
    if spec.hyperparams_file:
        parts += ["--hyperparams-file", str(spec.hyperparams_file)]
    if spec.hyperparams:
        def val(v):
            return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()

        parts += ["--hyperparams"] + [f"{k}:{val(v)}" for k, v in spec.hyperparams.items()]
    if spec.resume:
        parts += ["--resume", str(spec.resume)]
    return " ".join(shlex.quote(p) for p in parts)


def _plain_yaml(v: Any):
    v = to_plain(v)
    if isinstance(v, dict):
        return {k: _plain_yaml(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain_yaml(x) for x in v]
    if callable(v):
        return repr(v)
    return v


def _resume_path(resume: str | os.PathLike) -> Path:
    p = Path(resume)
    if p.is_dir():
        p = p / "model.zip"
    if not p.exists():
        raise AgentsError(f"--resume {str(resume)!r}: no such checkpoint (expected a .zip or a run folder)")
    return p


def _check_resume_env(resume: str | os.PathLike, path: Path, env_id: str) -> None:
    """The checkpoint's run folder (:func:`~flexsat_gym.agents.policies.model_run_folder`: the
    marked folder holding it or its ``checkpoints/``) names the env it was trained on (run.json
    or config.yaml); another env is an error naming both."""
    try:
        folder = model_run_folder(path)
    except AgentsError as exc:
        raise AgentsError(f"--resume {resume}: {exc}") from None
    if folder is None:
        return
    for name in ("run.json", "config.yaml"):
        f = folder / name
        if not f.is_file():
            continue
        try:
            data = read_yaml_file(f).data   # JSON is YAML
        except YamlFileError:
            continue
        trained = data.get("env_id") if isinstance(data, dict) else None
        if isinstance(trained, str) and trained != env_id:
            raise AgentsError(f"--resume {resume}: the checkpoint was trained on {trained}, this run is on "
                              f"{env_id}; resume on {trained} or train a new model")
        if trained:
            return


def _check_resume_normalizer(spec: TrainSpec, path: Path, norm) -> None:
    """Resuming needs the checkpoint's statistics when its run's config, or this run's
    hyperparameters, declare normalisation: without them training would go on without
    VecNormalize while config.yaml says normalize. An error naming the missing file."""
    try:
        missing = missing_normalizer(path, run_config(path))
    except AgentsError as exc:
        raise AgentsError(f"--resume {spec.resume}: {exc}") from None
    if missing is None and norm:
        missing = (f"{expected_normalizer(path)} is missing, but this run's hyperparameters declare "
                   f"normalize: {norm}; copy the statistics file beside it, or pass "
                   f"--hyperparams normalize:false")
    if missing is not None:
        raise AgentsError(f"--resume {spec.resume}: {missing}")
