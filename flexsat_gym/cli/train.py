"""``flexsat train``: the command line of :func:`flexsat_gym.agents.train.train`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flexsat_gym.agents.algorithms import ALGOS, check_algo
from flexsat_gym.agents.errors import AgentsError
from flexsat_gym.agents.flexsat_envs import check_env_id
from flexsat_gym.agents.hyperparams import parse_overrides
from flexsat_gym.agents.train import TrainSpec, train

from .parsers import Command

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "run", "COMMAND", "add_commands", "main"]

HELP = f"train an agent ({', '.join(ALGOS)}) on a FlexSat env"

DESCRIPTION = """\
Train an agent on a FlexSat env: ppo, sac, td3 (stable-baselines3), recurrent_ppo (an LSTM
policy; rl-zoo3's name ppo_lstm is accepted), tqc (sb3-contrib) or ars (sb3-contrib's ARS with
paired, batched episodes), stepping the native batched vector env (n_envs from the
hyperparameters) through the SB3 adapter.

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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", metavar="ENV_ID", help="FlexSat env id, e.g. FlexSat-Vibration-v0")
    p.add_argument("--algo", required=True, metavar="ALGO",
                   help="ppo, sac, td3 (stable-baselines3), recurrent_ppo (alias ppo_lstm), tqc or ars "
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
    """``flexsat train``: train, then print the summary line."""
    for name in ("eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            raise AgentsError(f"--{name.replace('_', '-')}: expected >= 1")
    check_env_id(args.env_id)
    check_algo(args.algo)
    spec = TrainSpec(args.env_id, args.algo, args.timesteps, args.seed, args.out,
                     hyperparams=parse_overrides(args.hyperparams), hyperparams_file=args.hyperparams_file,
                     resume=args.resume, checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
                     eval_episodes=args.eval_episodes, progress=not args.no_progress, force=args.force,
                     trust_pickle=args.trust_pickle)
    try:
        r = train(spec)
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


COMMAND = Command("train", HELP, DESCRIPTION, add_arguments, run, extra="train")
add_commands = COMMAND.add_to
#: ``agents/train.py``: the command on its own
main = COMMAND.main
