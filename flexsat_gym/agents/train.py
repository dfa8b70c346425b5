"""``flexsat train``: PPO, SAC, TD3 (stable-baselines3), RecurrentPPO or TQC (sb3-contrib) on a
FlexSat env through the native batched vector env, with hyperparameters from
``configs/hyperparams/<algo>.yml``."""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .common import (
    AgentsError,
    algo_class,
    atomic_dir,
    check_algo,
    check_env_id,
    command_line,
    hardware,
    parse_overrides,
    resolve_hyperparams,
    schedule,
    versions,
    write_json,
)
from .policies import (
    NORMALIZER_FILE,
    ObsNormalizer,
    load_model,
    load_normalizer,
    normalizer_path,
    parse_policy_kwargs,
    restore_vec_normalize,
    save_normalizer,
)

DESCRIPTION = """\
Train an agent on a FlexSat env: ppo, sac, td3 (stable-baselines3), recurrent_ppo (an LSTM
policy; rl-zoo3's name ppo_lstm is accepted) or tqc (sb3-contrib), stepping the native batched
vector env (n_envs from the hyperparameters) through the SB3 adapter.

Hyperparameters: configs/hyperparams/<algo>.yml (rl-baselines3-zoo shape: a `default` section
and one section per env id, merged in that order), then --hyperparams KEY:VALUE overrides (values
are YAML). Besides the arguments of the algorithm, the keys n_envs, n_timesteps, policy,
normalize (VecNormalize of observations and rewards; saved with the model), frame_stack (the
last N observations, SB3's VecFrameStack after VecNormalize, as rl-zoo3), env_kwargs,
eval_env_kwargs, noise_type and noise_std are understood, and the agent-side transforms
(flexsat_gym.agents.wrappers; applied the same way by `flexsat evaluate`): action_scale,
residual (residual learning on a baseline: env action = baseline + action_scale x policy),
residual_steps (the residual acts in the first N steps only), observe_base (the baseline's
command in the observation), time_feature (1 - t/T in the observation). Unknown keys are errors
(file:line).

The run folder --out (written as a hidden .partial folder beside it and renamed at the end;
removed if the run fails) holds:
  model.zip            the final model            vecnormalize.npz  normalisation statistics
  config.yaml          resolved hyperparameters   command.txt       the command line
  run.json             algo, env, seed, budget, wall time, hardware, versions, status
  checkpoints/         rl_model_<N>_steps.zip (+ rl_model_vecnormalize_<N>_steps.npz)
  eval_log.csv         periodic deterministic evaluation on fixed seeds (the learning curve)
  monitor.csv          training episodes (VecMonitor)
  logs/                progress.csv and TensorBoard events (`tensorboard --logdir DIR/logs`)

Ctrl-C stops training, saves the model and statistics, and finishes the folder
(run.json status "interrupted", exit status 130). --resume CKPT continues from a checkpoint
(.zip) or a run folder for --timesteps more steps, into a new --out (off-policy algorithms start
with an empty replay buffer).

examples:
  flexsat train FlexSat-Vibration-v0 --algo ppo --timesteps 500000 --seed 0 --out runs/ppo_vib
  flexsat train FlexSat-Slew-v0 --algo sac --timesteps 100000 --seed 1 --out runs/sac_slew \\
      --hyperparams learning_rate:1e-3 batch_size:512
  flexsat train FlexSat-Vibration-v0 --algo ppo --timesteps 200000 --seed 0 --out runs/ppo_vib2 \\
      --resume runs/ppo_vib/checkpoints/rl_model_400000_steps.zip
"""

#: the policy class when the hyperparameters name none
DEFAULT_POLICY = {"recurrent_ppo": "MlpLstmPolicy", "ars": "LinearPolicy"}

#: held-out evaluation seeds: episode i of every periodic evaluation uses EVAL_SEED + i
EVAL_SEED = 100_000


def build_algo_kwargs(algo: str, hp: dict, n_actions: int) -> dict:
    from .common import SCRIPT_KEYS

    kw = {k: v for k, v in hp.items() if k not in SCRIPT_KEYS and not k.startswith("_")}
    for k in ("learning_rate", "clip_range", "delta_std"):
        if k in kw:
            kw[k] = schedule(kw[k])
    if "policy_kwargs" in kw:
        kw["policy_kwargs"] = parse_policy_kwargs(kw["policy_kwargs"])
    if "train_freq" in kw and isinstance(kw["train_freq"], list):
        kw["train_freq"] = tuple(kw["train_freq"])
    if algo in ("td3", "sac", "tqc") and hp.get("noise_type"):
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        std = float(hp.get("noise_std", 0.1)) * np.ones(n_actions)
        cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(hp["noise_type"])
        if cls is None:
            raise AgentsError(f"noise_type {hp['noise_type']!r}: expected normal or ornstein-uhlenbeck")
        kw["action_noise"] = cls(mean=np.zeros(n_actions), sigma=std)
    return kw


def _progress_bar_available() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return True


def _tensorboard_available() -> bool:
    try:
        from torch.utils.tensorboard import SummaryWriter  # noqa: F401
    except ImportError:
        return False
    return True


def make_callbacks(tmp: Path, hp: dict, n_envs: int, checkpoint_every: int, eval_every: int, eval_episodes: int,
                   env_id: str, eval_env_kwargs: dict, t_start: float, quiet: bool):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    from .evaluate import rollout
    from .policies import TrainedPolicy
    from .metrics import aggregate, episode_metrics, root_strain_columns


    class EvalLog(BaseCallback):
        """Deterministic evaluation on fixed seeds every ``eval_every`` steps -> eval_log.csv."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0
            self.path = tmp / "eval_log.csv"
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(["timesteps", "wall_time_s", "mean_return", "std_return",
                                        "mean_settling_time_s", "settled_fraction", "rms_pointing_error_rad"])

        def _on_training_start(self) -> None:
            self.next_at = self.model.num_timesteps + eval_every

        def _on_step(self) -> bool:
            if self.model.num_timesteps >= self.next_at:
                self.next_at += eval_every
                self.evaluate()
            return True

        def evaluate(self) -> dict:
            vn = self.model.get_vec_normalize_env()
            norm = ObsNormalizer.from_vec_normalize(vn) if vn is not None else None
            pol = TrainedPolicy(self.model, norm, "", io=hp)
            trajs, _, labels = rollout(env_id, pol, eval_episodes, EVAL_SEED, eval_env_kwargs)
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

    class Checkpoint(CheckpointCallback):
        """SB3's checkpoints, with the normalisation statistics as plain arrays (no pickle)."""

        def _on_step(self) -> bool:
            due = self.n_calls % self.save_freq == 0
            ok = super()._on_step()
            vn = self.model.get_vec_normalize_env()
            if due and vn is not None:
                save_normalizer(vn, self._checkpoint_path("vecnormalize_", extension="npz"))
            return ok

    cbs = [EvalLog()]
    if checkpoint_every > 0:
        cbs.insert(0, Checkpoint(save_freq=max(checkpoint_every // n_envs, 1),
                                 save_path=str(tmp / "checkpoints")))
    return cbs


def train(env_id: str, algo: str, timesteps: int | None, seed: int, out: str | os.PathLike, *,
          hyperparams: dict | None = None, hyperparams_file: str | None = None, resume: str | None = None,
          checkpoint_every: int = 50_000, eval_every: int = 25_000, eval_episodes: int = 8,
          progress: bool = True, force: bool = False, quiet: bool = False,
          hp_resolved: dict | None = None, progress_file: str | None = None,
          trust_pickle: bool = False) -> dict:
    """Train and write the run folder (see ``flexsat train --help``); returns run.json's dict.
    ``hp_resolved`` bypasses the YAML files (used by the main job's embedded defaults);
    ``progress_file``: report steps there for a :class:`~flexsat_gym.agents.progress.Board`
    (and stop, saving the run as interrupted, when the board asks); ``trust_pickle``: --resume
    may read pickled files (an older run's vecnormalize.pkl)."""
    import torch

    env_id = check_env_id(env_id)
    algo = check_algo(algo)
    if hp_resolved is not None:
        hp = dict(hp_resolved)
        hp.update(hyperparams or {})
        hp.setdefault("_source", "embedded defaults")
    else:
        hp = resolve_hyperparams(algo, env_id, hyperparams_file, hyperparams)
    if timesteps is None:
        timesteps = int(hp.get("n_timesteps", 0)) or None
    if timesteps is None or timesteps < 1:
        raise AgentsError("--timesteps: expected an integer >= 1 (or n_timesteps in the hyperparameters)")
    torch.set_num_threads(1)
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from flexsat_gym.envs.sb3 import make_sb3_vec_env

    n_envs = int(hp.get("n_envs", 8))
    env_kwargs = dict(hp.get("env_kwargs") or {})
    eval_env_kwargs = dict(hp["eval_env_kwargs"] or {}) if "eval_env_kwargs" in hp else dict(env_kwargs)
    if checkpoint_every < 0:
        raise AgentsError(f"--checkpoint-every: expected >= 0 (0: no checkpoints), found {checkpoint_every}")
    resume_path = _resume_path(resume) if resume else None
    if resume_path is not None:
        _check_resume_env(resume, resume_path, env_id)
    out = Path(out)
    with atomic_dir(out, force=force) as tmp:
        try:
            venv = make_sb3_vec_env(env_id, n_envs=n_envs, seed=seed, **env_kwargs)
        except (ValueError, TypeError) as exc:
            raise AgentsError(f"{env_id}: invalid env_kwargs {env_kwargs}: {exc}") from None
        from .wrappers import AgentIOVecEnv, agent_io_from_hyperparams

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
            if npath is not None:
                try:
                    venv = restore_vec_normalize(venv, load_normalizer(npath, trust_pickle))
                except AgentsError as exc:
                    raise AgentsError(f"--resume {resume}: {exc}") from None
        elif norm:
            nkw = dict(norm) if isinstance(norm, dict) else {}
            nkw.setdefault("gamma", float(hp.get("gamma", 0.99)))
            venv = VecNormalize(venv, **nkw)
        n_stack = 1 if hp.get("frame_stack") is None else hp["frame_stack"]
        if isinstance(n_stack, bool) or not isinstance(n_stack, int) or n_stack < 1:
            raise AgentsError(f"frame_stack: expected an integer >= 1, found {n_stack!r}")
        if n_stack > 1:      # after VecNormalize, as rl-baselines3-zoo stacks
            from stable_baselines3.common.vec_env import VecFrameStack

            venv = VecFrameStack(venv, n_stack)
        cls = algo_class(algo)
        kw = build_algo_kwargs(algo, hp, venv.action_space.shape[0])
        if algo == "ars":    # its paired, batched episodes are built from these (agents.ars)
            kw.update(env_id=env_id, env_kwargs=env_kwargs,
                      io_hyperparams={k: v for k, v in hp.items() if not k.startswith("_")})
        policy = hp.get("policy", DEFAULT_POLICY.get(algo, "MlpPolicy"))
        try:
            if resume_path is not None:
                try:
                    model = load_model(resume_path, algo, env=venv, hyperparams=hp,
                                       trust_pickle=trust_pickle)
                except AgentsError as exc:
                    raise AgentsError(f"--resume {resume}: {exc}") from None
                if "action_noise" in kw:
                    model.action_noise = kw["action_noise"]
            else:
                model = cls(policy, venv, seed=seed, device="cpu", verbose=0, **kw)
        except TypeError as exc:
            raise AgentsError(f"{algo.upper()} hyperparameters ({hp['_source']}): {exc}") from None
        except ValueError as exc:
            raise AgentsError(f"--resume {resume}: {exc}") from None
        from stable_baselines3.common.logger import configure

        tb = _tensorboard_available()
        model.set_logger(configure(str(tmp / "logs"), ["csv", "tensorboard"] if tb else ["csv"]))
        resolved = {"env_id": env_id, "algo": algo, "seed": seed, "timesteps": timesteps,
                    "hyperparams_source": hp.get("_source"), "resume": str(resume_path) if resume_path else None,
                    "hyperparams": {k: v for k, v in hp.items() if not k.startswith("_")}}
        (tmp / "config.yaml").write_text(yaml.safe_dump(_plain_yaml(resolved), sort_keys=False))
        (tmp / "command.txt").write_text(_equivalent_command(env_id, algo, timesteps, seed, out, hyperparams,
                                                             hyperparams_file, resume) +
                                         f"\n# process command line: {command_line()}\n")
        t0 = time.perf_counter()
        cbs = make_callbacks(tmp, hp, n_envs, checkpoint_every, eval_every, eval_episodes, env_id, eval_env_kwargs,
                             t0, quiet)
        if progress_file is not None:
            from .progress import training_callback

            cbs.insert(0, training_callback(progress_file, out.name, timesteps))
        bar = progress and _progress_bar_available()
        if progress and not bar and not quiet:
            print("flexsat train: no progress bar (install tqdm and rich)", file=sys.stderr)
        if not tb and not quiet:
            print("flexsat train: tensorboard is not installed: no TensorBoard logs (progress.csv only)",
                  file=sys.stderr)
        status = "completed"
        steps0 = model.num_timesteps
        try:
            model.learn(timesteps, callback=cbs, progress_bar=bar, reset_num_timesteps=resume_path is None)
        except KeyboardInterrupt:
            status = "interrupted"
            if not quiet:
                print(f"\nflexsat train: interrupted at {model.num_timesteps} steps; saving the model",
                      file=sys.stderr)
        wall = time.perf_counter() - t0
        if status == "completed":
            cbs[-1].evaluate()       # final point of the learning curve
        model.save(str(tmp / "model.zip"))
        if model.get_vec_normalize_env() is not None:    # under VecFrameStack too
            save_normalizer(model.get_vec_normalize_env(), tmp / NORMALIZER_FILE)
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


def _equivalent_command(env_id, algo, timesteps, seed, out, overrides, hp_file, resume) -> str:
    import shlex

    parts = ["flexsat", "train", env_id, "--algo", algo, "--timesteps", str(timesteps), "--seed", str(seed),
             "--out", str(out)]
    if hp_file:
        parts += ["--hyperparams-file", str(hp_file)]
    if overrides:
        def val(v):
            return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()

        parts += ["--hyperparams"] + [f"{k}:{val(v)}" for k, v in overrides.items()]
    if resume:
        parts += ["--resume", str(resume)]
    return " ".join(shlex.quote(p) for p in parts)


def _plain_yaml(v: Any):
    from .common import to_plain

    v = to_plain(v)
    if isinstance(v, dict):
        return {k: _plain_yaml(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain_yaml(x) for x in v]
    if callable(v):
        return repr(v)
    return v


def _resume_path(resume: str) -> Path:
    p = Path(resume)
    if p.is_dir():
        p = p / "model.zip"
    if not p.exists():
        raise AgentsError(f"--resume {resume!r}: no such checkpoint (expected a .zip or a run folder)")
    return p


def _check_resume_env(resume: str, path: Path, env_id: str) -> None:
    """The checkpoint's run folder (its own or the one above ``checkpoints/``) names the env it
    was trained on (run.json or config.yaml); another env is an error naming both."""
    for folder in (path.parent, path.parent.parent):
        for name in ("run.json", "config.yaml"):
            f = folder / name
            if not f.is_file():
                continue
            try:
                data = yaml.safe_load(f.read_text(encoding="utf-8"))   # JSON is YAML
            except (OSError, UnicodeDecodeError, yaml.YAMLError):
                continue
            trained = data.get("env_id") if isinstance(data, dict) else None
            if isinstance(trained, str) and trained != env_id:
                raise AgentsError(f"--resume {resume}: the checkpoint was trained on {trained}, this run is on "
                                  f"{env_id}; resume on {trained} or train a new model")
            if trained:
                return


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", metavar="ENV_ID", help="FlexSat env id, e.g. FlexSat-Vibration-v0")
    p.add_argument("--algo", required=True, metavar="ALGO",
                   help="ppo, sac, td3 (stable-baselines3), recurrent_ppo (alias ppo_lstm) or tqc "
                        "(sb3-contrib)")
    p.add_argument("--timesteps", type=int, default=None, metavar="N",
                   help="training budget in env steps (default: n_timesteps of the hyperparameters)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the algorithm and the envs (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="the run folder (must not exist unless --force)")
    p.add_argument("--hyperparams", nargs="+", default=None, metavar="KEY:VALUE",
                   help="override hyperparameters (values are YAML), e.g. learning_rate:3e-4 n_steps:256 "
                        "'policy_kwargs:{net_arch: [64, 64]}'")
    p.add_argument("--hyperparams-file", default=None, metavar="YAML",
                   help="hyperparameter file (default configs/hyperparams/<algo>.yml)")
    p.add_argument("--resume", default=None, metavar="CKPT",
                   help="continue from a checkpoint .zip (its VecNormalize statistics beside it) or a run folder")
    p.add_argument("--checkpoint-every", type=int, default=50_000, metavar="N",
                   help="save a checkpoint every N steps (0: none; default 50000)")
    p.add_argument("--eval-every", type=int, default=25_000, metavar="N",
                   help="evaluate (deterministic, fixed seeds) every N steps (default 25000)")
    p.add_argument("--eval-episodes", type=int, default=8, metavar="N", help="episodes per evaluation (default 8)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument("--trust-pickle", action="store_true",
                   help="--resume may load pickled files (an older run's vecnormalize.pkl): they "
                        "can run code; only for files you trust")


def run(args: argparse.Namespace) -> int:
    for name in ("eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            raise AgentsError(f"--{name.replace('_', '-')}: expected >= 1")
    check_env_id(args.env_id)
    check_algo(args.algo)
    try:
        r = train(args.env_id, args.algo, args.timesteps, args.seed, args.out,
                  hyperparams=parse_overrides(args.hyperparams), hyperparams_file=args.hyperparams_file,
                  resume=args.resume, checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                  eval_episodes=args.eval_episodes, progress=not args.no_progress, force=args.force,
                  trust_pickle=args.trust_pickle)
    except KeyboardInterrupt as exc:
        if exc.args == (str(Path(args.out)),):   # raised by train() after the folder was written
            print(f"flexsat train: saved the interrupted run in {args.out}", file=sys.stderr)
        else:
            kept = " (the existing folder is left as it was)" if Path(args.out).exists() else ""
            print(f"flexsat train: interrupted before anything was saved; {args.out} was not written{kept}",
                  file=sys.stderr)
        return 130
    fe = r.get("final_eval") or {}
    print(f"{r['env_id']} {r['algo']} seed {r['seed']}: {r['trained_timesteps']} steps in {r['wall_time_s']:.1f} s "
          f"({r['steps_per_s']:.0f} steps/s); final evaluation return {fe.get('mean_return', float('nan')):.2f}")
    print(f"wrote {args.out}/model.zip")
    return 0


