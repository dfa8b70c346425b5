"""``flexsat evaluate``: the command line of :func:`flexsat_gym.agents.evaluate.evaluate`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from flexsat_gym.agents.algorithms import ALGOS
from flexsat_gym.agents.errors import AgentsError
from flexsat_gym.agents.evaluate import EvalSpec, evaluate
from flexsat_gym.agents.metrics import ENERGY_TOL_J, POINTING_TOL_RAD
from flexsat_gym.agents.policy_names import BASELINE_POLICIES, PRIVILEGED_POLICIES

from .parsers import Command

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "env_kwargs_from", "run", "COMMAND", "add_commands", "main"]

HELP = "evaluate a saved model or a baseline controller: metrics, plots"

# the baseline names of the description, wrapped after the second
_FIRST, _REST = ", ".join(BASELINE_POLICIES[:2]), ", ".join(BASELINE_POLICIES[2:])

DESCRIPTION = f"""\
Evaluate a policy on a FlexSat environment: a saved Stable-Baselines3 model (the model.zip of a
`flexsat train` run, whose normalisation statistics and action transform are picked up from the
same folder; nothing pickled is loaded unless --trust-pickle), a classical baseline ({_FIRST},
{_REST}), or the privileged oracle (`oracle`: optimal control of the env's own reward
with the episode's true state, model and disturbances; a reference, not a controller), over N
seeded episodes (episode i is reset with seed S+i; domain randomisation off unless --randomize or
the env id has it).

Every metrics.json holds the normalised score of the same episodes,
  normalized_score = 100 (R - R_zero) / (R_oracle - R_zero),
with zero_return and oracle_return (the oracle's returns are cached per env configuration and
episode seed in $FLEXSAT_ORACLE_CACHE, default ~/.cache/flexsat_gym/oracle; --no-normalize skips
them, and normalized_score is null with the reason where the oracle cannot model the env).

Writes into --out (created atomically; nothing is left on error):
  metrics.json    mean_return, std_return, normalized_score, zero_return, oracle_return,
                  privileged (true for the oracle; its oracle_solve_time_s_per_episode),
                  policy_ms_per_step (mean, max: wall time of predict per env step); mpc's
                  mpc_fallbacks and mpc_solve_ms, episodes, mean_settling_time_s (null where no episode
                  settles), settled_fraction, final/rms/max pointing error [rad], peak and RMS
                  root strain [m/m], rms_torque_nm, control effort [N m s], and "per_episode" rows
  episodes.csv    the per-episode rows
  timeseries.npz  time, attitude error, elastic energy, strain, torque of every episode
  timeseries.png  pointing error, root strain and torque time histories of all episodes

Settling time: the first time after which the pointing error stays below --pointing-tol-deg AND
the elastic energy stays below --energy-tol-j for the rest of the episode (null if the episode
ends outside them).

examples:
  flexsat evaluate FlexSat-Vibration-v0 --policy lqr --episodes 10 --seed 0 --out runs/eval_lqr
  flexsat evaluate FlexSat-VibrationRateLimited-v0 --policy mpc --episodes 10 --seed 1000 \\
      --baseline-options mpc_horizon=300,mpc_replan_every=200 --out runs/eval_mpc_best_effort
  flexsat evaluate FlexSat-Vibration-v0 --policy runs/ppo_vib/model.zip --episodes 10 --seed 0 \\
      --out runs/eval_ppo --rerun runs/eval_ppo.rrd
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", metavar="ENV_ID", help="FlexSat env id, e.g. FlexSat-Vibration-v0")
    p.add_argument("--policy", required=True,
                   metavar="|".join(["DIR/model.zip", *BASELINE_POLICIES, *PRIVILEGED_POLICIES]),
                   help="a saved model (.zip of `flexsat train`, or its run folder), a baseline, or the "
                        "privileged oracle (needs the oracle extra: cvxpy, clarabel)")
    p.add_argument("--baseline-options", default=None, metavar="K=V,...",
                   help="options of a baseline given by name, e.g. mpc_horizon=300,mpc_replan_every=200 "
                        "(integers, numbers, true/false or words)")
    p.add_argument("--episodes", type=int, default=10, metavar="N", help="episodes (default 10)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="episode i is reset with seed S+i (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (must not exist unless --force)")
    p.add_argument("--algo", default=None, choices=ALGOS,
                   help="algorithm of a saved model (default: from its run.json or the file)")
    p.add_argument("--pointing-tol-deg", type=float, default=float(np.degrees(POINTING_TOL_RAD)), metavar="DEG",
                   help=f"settling: pointing tolerance [deg] (default {np.degrees(POINTING_TOL_RAD):g})")
    p.add_argument("--energy-tol-j", type=float, default=ENERGY_TOL_J, metavar="J",
                   help=f"settling: elastic-energy threshold [J] (default {ENERGY_TOL_J:g}, the reward's "
                        f"energy scale)")
    p.add_argument("--randomize", action="store_true", help="domain randomisation on (default off)")
    p.add_argument("--env-config", default=None, metavar="YAML",
                   help="env config file or preset (gym.make config=...), e.g. configs/env/...yaml")
    p.add_argument("--stochastic", action="store_true", help="sample actions (default: deterministic)")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also record the first episode(s) with rerun")
    p.add_argument("--rerun-episodes", type=int, default=1, metavar="N", help="episodes in the recording (default 1)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-normalize", action="store_true",
                   help="skip the normalised score (it runs zero torque and the privileged oracle on the "
                        "same episodes; the oracle's returns are cached)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument("--trust-pickle", action="store_true",
                   help="also load pickled files (an older run's vecnormalize.pkl, pickled model "
                        "entries): they can run code; only for files you trust")


def _value(text: str):
    """An option's value: an integer, a number, true/false, else the word itself."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text.strip()


def baseline_options(text: str | None) -> dict | None:
    """``"k=v,k2=v2"`` -> ``{"k": v, "k2": v2}`` (``--baseline-options``); bad input is an
    AgentsError naming the item."""
    if text is None:
        return None
    out: dict = {}
    for item in text.split(","):
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq or not key.isidentifier() or not val.strip():
            raise AgentsError(f"--baseline-options: expected NAME=VALUE items separated by commas, "
                              f"found {item!r} in {text!r}")
        if key in out:
            raise AgentsError(f"--baseline-options: {key!r} is given twice in {text!r}")
        out[key] = _value(val)
    return out


def env_kwargs_from(args) -> dict:
    kw: dict = {}
    if getattr(args, "env_config", None):
        kw["config"] = args.env_config
    if getattr(args, "randomize", False):
        kw["randomization"] = {"enabled": True}
    return kw


def run(args: argparse.Namespace) -> int:
    """``flexsat evaluate``: evaluate, then print the summary lines."""
    if args.episodes < 1:
        raise AgentsError(f"--episodes: expected >= 1, found {args.episodes}")
    for flag, v in (("--pointing-tol-deg", args.pointing_tol_deg), ("--energy-tol-j", args.energy_tol_j)):
        if not (np.isfinite(v) and v > 0):   # NaN compares false: every episode would "settle"
            raise AgentsError(f"{flag}: expected a finite number > 0, found {v}")
    if args.rerun_episodes < 1:
        raise AgentsError(f"--rerun-episodes: expected >= 1, found {args.rerun_episodes}")
    spec = EvalSpec(args.env_id, args.policy, args.episodes, args.seed, args.out, env_kwargs_from(args),
                    float(np.radians(args.pointing_tol_deg)), args.energy_tol_j, not args.stochastic,
                    args.rerun, args.rerun_episodes, args.algo, args.force, not args.no_plots, progress=True,
                    trust_pickle=args.trust_pickle, normalize=not args.no_normalize,
                    policy_options=baseline_options(args.baseline_options))
    m = evaluate(spec, log=lambda msg: print(msg, file=sys.stderr))
    st = m["mean_settling_time_s"]
    print(f"{m['env_id']} {m['policy']}: return {m['mean_return']:.2f} ± {m['std_return']:.2f} over "
          f"{m['episodes']} episodes; settling {'never' if st is None else f'{st:.2f} s'} "
          f"({m['settled_fraction']:.0%} settle); RMS pointing {np.degrees(m['rms_pointing_error_rad']):.4f} deg; "
          f"peak root strain {m['peak_root_strain'] * 1e6:.2f} µε; RMS torque {m['rms_torque_nm']:.3f} N m")
    if m.get("normalized_score") is not None:
        print(f"normalised score {m['normalized_score']:.1f} (zero torque {m['zero_return']:.2f} = 0, privileged "
              f"oracle {m['oracle_return']:.2f} = 100, same episodes)")
    elif "normalization_error" in m:
        print(f"normalised score: unavailable ({m['normalization_error']})")
    if m.get("privileged"):
        print(f"privileged reference (not a controller): solver time "
              f"{m['oracle_solve_time_s_per_episode']:.1f} s per episode")
    print(f"wrote {Path(args.out) / 'metrics.json'}" + (f" and {args.rerun}" if args.rerun else ""))
    return 0


COMMAND = Command("evaluate", HELP, DESCRIPTION, add_arguments, run, extra="train")
add_commands = COMMAND.add_to
#: ``agents/evaluate.py``: the command on its own
main = COMMAND.main
