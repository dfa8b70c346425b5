"""``flexsat evaluate``: run a saved model or a baseline controller for N seeded episodes and
write metrics (JSON, CSV), time-history plots and optionally a rerun recording."""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import (
    BASELINE_POLICIES,
    AgentsError,
    atomic_dir,
    check_env_id,
    check_writable,
    hardware,
    write_json,
)
from .metrics import ENERGY_TOL_J, POINTING_TOL_RAD, Trajectory, aggregate, episode_metrics, root_strain_columns
from .policies import TrainedPolicy, load_trained

DESCRIPTION = """\
Evaluate a policy on a FlexSat environment: a saved Stable-Baselines3 model (the model.zip of a
`flexsat train` run, whose normalisation statistics and action transform are picked up from the
same folder; nothing pickled is loaded unless --trust-pickle) or a
classical baseline (zero, pd, lqr, lqg, shaped), over N seeded episodes (episode i is reset with
seed S+i; domain randomisation off unless --randomize).

Writes into --out (created atomically; nothing is left on error):
  metrics.json    mean_return, std_return, episodes, mean_settling_time_s (null where no episode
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
  flexsat evaluate FlexSat-Vibration-v0 --policy runs/ppo_vib/model.zip --episodes 10 --seed 0 \\
      --out runs/eval_ppo --rerun runs/eval_ppo.rrd
"""


# --------------------------------------------------------------------------- policies
# (model files are read by .policies, the one loader: safe, with normalisation and transforms)


def check_spaces(policy: TrainedPolicy, env_id: str, obs_space, act_space) -> None:
    ms, ma = policy.model.observation_space, policy.model.action_space
    if tuple(ms.shape) != tuple(obs_space.shape):
        other = f" (trained on {policy.env_id})" if policy.env_id else ""
        raise AgentsError(f"the model{other} expects observations of shape {tuple(ms.shape)}, but {env_id} "
                          f"with these settings gives {tuple(obs_space.shape)}: observation-space mismatch; "
                          f"evaluate it on the env (and sensor settings) it was trained on")
    if tuple(ma.shape) != tuple(act_space.shape):
        raise AgentsError(f"the model's actions have shape {tuple(ma.shape)}, {env_id} expects "
                          f"{tuple(act_space.shape)}")


def make_vec(env_id: str, n: int, env_kwargs: dict | None = None):
    import gymnasium as gym

    from flexsat_gym.envs.vector import FlexSatVectorEnv

    spec = gym.spec(env_id)
    kw = {**spec.kwargs, **(env_kwargs or {})}
    kw.setdefault("max_episode_steps", spec.max_episode_steps)
    try:
        return FlexSatVectorEnv(num_envs=n, **kw)
    except ValueError as exc:
        raise AgentsError(f"{env_id}: invalid env settings: {exc}") from None


def is_model_path(spec: Any) -> bool:
    """Whether a policy spec names a model file or run folder (rather than a baseline)."""
    s = str(spec)
    return s.endswith(".zip") or Path(s).exists() or Path(s + ".zip").exists()


def resolve(policy: Any, venv, env_id: str, algo: str | None = None):
    """(policy object, name): a baseline name, a model path, or an object with ``predict``."""
    if hasattr(policy, "predict"):
        if isinstance(policy, TrainedPolicy):
            check_spaces(policy, env_id, venv.single_observation_space, venv.single_action_space)
            policy.bind(venv)
            if policy.env_id and policy.env_id != env_id:
                print(f"flexsat evaluate: note: the model was trained on {policy.env_id}, "
                      f"evaluating on {env_id}", file=sys.stderr)
        return policy, getattr(policy, "label", type(policy).__name__)
    s = str(policy)
    if s in BASELINE_POLICIES:
        from flexsat_gym.control import make_baseline

        try:
            return make_baseline(s, venv), s
        except ValueError as exc:
            raise AgentsError(f"baseline {s!r} on {env_id}: {exc}") from None
    if is_model_path(s):
        return resolve(load_trained(s, algo, env=venv), venv, env_id)
    from .common import suggest

    raise AgentsError(suggest(s, [*BASELINE_POLICIES, "PATH/model.zip"], "policy") +
                      " (no such model file)")


# --------------------------------------------------------------------------- rollouts
def rollout(env_id: str, policy: Any, episodes: int, seed: int = 0, env_kwargs: dict | None = None,
            deterministic: bool = True, batch: int = 32, algo: str | None = None, progress: bool = False):
    """Run ``episodes`` episodes (episode i reset with ``seed + i``) on the native vector env, in
    batches; returns ``(trajectories, policy name, strain labels)``. ``progress``: show the
    episode-steps done (on stderr, for work longer than two seconds)."""
    import gymnasium as gym

    from flexsat_gym._progress import Meter

    trajs: list[Trajectory] = []
    name, labels = str(policy), []
    pol = None
    steps = gym.spec(env_id).max_episode_steps or 1
    meter = Meter(f"evaluating {env_id} ({episodes} episodes)", episodes * steps, "episode-steps",
                  quiet_s=2.0 if progress else float("inf"))
    for start in range(0, episodes, batch):
        n = min(batch, episodes - start)
        venv = make_vec(env_id, n, env_kwargs)
        try:
            if pol is None or not isinstance(pol, TrainedPolicy):
                pol, name = resolve(policy, venv, env_id, algo)
            else:
                pol.bind(venv)
            labels = list(venv.observation_layout()["strain"].labels) if "strain" in venv.observation_layout() else []
            trajs.extend(_run_batch(venv, pol, seed + start, deterministic, meter))
        finally:
            venv.close()
    meter.close()
    return trajs, name, labels


def _run_batch(venv, pol, seed: int, deterministic: bool, meter=None) -> list[Trajectory]:
    n = venv.num_envs
    obs, info = venv.reset(seed=seed)
    keys = ("time", "attitude_error", "elastic_energy", "strain", "torque")
    rec = {k: [] for k in (*keys, "reward")}
    alive = np.ones(n, dtype=bool)
    length = np.zeros(n, dtype=int)
    term = np.zeros(n, dtype=bool)
    reasons = [""] * n
    state, first = None, np.ones(n, dtype=bool)
    while alive.any():
        action, state = pol.predict(obs, state=state, episode_start=first, deterministic=deterministic)
        first = np.zeros(n, dtype=bool)
        obs, reward, te, tr, info = venv.step(np.asarray(action, dtype=np.float32).reshape(n, -1))
        for k in keys:
            rec[k].append(np.array(info[k], dtype=float))
        rec["reward"].append(np.asarray(reward, dtype=float))
        length[alive] += 1
        if meter is not None:
            meter.update(int(alive.sum()))
        done = (te | tr) & alive
        for i in np.flatnonzero(done):
            term[i] = bool(te[i])
            reasons[i] = str(info["reason"][i])
        alive &= ~done
    arr = {k: np.stack(v, axis=1) for k, v in rec.items()}   # (n, T, ...)
    out = []
    for i in range(n):
        L = length[i]
        out.append(Trajectory(time=arr["time"][i, :L], attitude_error=arr["attitude_error"][i, :L],
                              elastic_energy=arr["elastic_energy"][i, :L], strain=arr["strain"][i, :L],
                              torque=arr["torque"][i, :L], reward=arr["reward"][i, :L],
                              terminated=bool(term[i]), reason=reasons[i]))
    return out


# --------------------------------------------------------------------------- outputs
def plot_timeseries(trajs: list[Trajectory], root_cols, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, tr in enumerate(trajs):
        c = f"C{i % 10}"
        err = np.degrees(np.linalg.norm(tr.attitude_error, axis=1))
        ax[0].semilogy(tr.time, np.maximum(err, 1e-6), color=c, lw=0.8)
        if tr.strain.size:
            ax[1].plot(tr.time, 1e6 * np.abs(tr.strain[:, root_cols]).max(axis=1), color=c, lw=0.8)
        ax[2].plot(tr.time, np.linalg.norm(tr.torque, axis=1), color=c, lw=0.8)
    ax[0].set_ylabel("pointing error [deg]")
    ax[1].set_ylabel("max |root strain| [µε]")
    ax[2].set_ylabel("|torque| [N m]")
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evaluate(env_id: str, policy: Any, episodes: int = 10, seed: int = 0, out: str | os.PathLike | None = None,
             env_kwargs: dict | None = None, pointing_tol: float = POINTING_TOL_RAD,
             energy_tol: float = ENERGY_TOL_J, deterministic: bool = True, rerun: str | None = None,
             rerun_episodes: int = 1, algo: str | None = None, force: bool = False, plots: bool = True,
             progress: bool = False, trust_pickle: bool = False) -> dict:
    """Evaluate and (with ``out``) write the files listed in ``flexsat evaluate --help``;
    returns the metrics dict. ``progress``: show the progress of long evaluations on stderr.
    ``trust_pickle``: also read pickled normalisation statistics / model entries (runs the code
    they hold; see :mod:`flexsat_gym.agents.policies`)."""
    env_id = check_env_id(env_id)
    if episodes < 1:
        raise AgentsError(f"--episodes: expected >= 1, found {episodes}")
    if rerun:   # fail now, not after the rollouts
        check_writable(rerun, "--rerun", directory_ok=False)
    spec = policy
    if not hasattr(policy, "predict") and str(policy) not in BASELINE_POLICIES and \
            is_model_path(policy):
        policy = load_trained(policy, algo, trust_pickle=trust_pickle)
    t0 = time.perf_counter()
    trajs, name, labels = rollout(env_id, policy, episodes, seed, env_kwargs, deterministic, algo=algo,
                                  progress=progress)
    wall = time.perf_counter() - t0
    cols = root_strain_columns(labels)
    rows = [{"episode": i, "seed": seed + i, **episode_metrics(tr, cols, pointing_tol, energy_tol)}
            for i, tr in enumerate(trajs)]
    metrics = {"env_id": env_id, "policy": name, "policy_spec": str(spec) if not hasattr(spec, "predict") else name,
               "seed": seed, **aggregate(rows),
               "settling": {"pointing_tol_rad": pointing_tol, "energy_tol_j": energy_tol},
               "deterministic": deterministic, "env_kwargs": env_kwargs or {},
               "wall_time_s": wall, "hardware": hardware(), "per_episode": rows}
    if out is None:
        return metrics
    rerun_final = Path(rerun) if rerun else None
    with atomic_dir(out, force=force) as tmp:
        write_json(tmp / "metrics.json", metrics)
        with open(tmp / "episodes.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        np.savez_compressed(tmp / "timeseries.npz", **{
            f"{k}_{i}": getattr(tr, k) for i, tr in enumerate(trajs)
            for k in ("time", "attitude_error", "elastic_energy", "strain", "torque", "reward")},
            strain_labels=np.array(labels))
        if plots:
            plot_timeseries(trajs, cols, tmp / "timeseries.png",
                            f"{env_id} — {name}, {episodes} episodes from seed {seed}")
        if rerun_final is not None:
            rerun_tmp = tmp / "recording.rrd"
            record(env_id, policy, min(rerun_episodes, episodes), seed, rerun_tmp, env_kwargs, algo,
                   progress=progress)
            try:   # inside the folder's transaction: a failed move leaves no --out folder
                rerun_final.parent.mkdir(parents=True, exist_ok=True)
                shutil.move(rerun_tmp, rerun_final)
            except OSError as exc:
                raise AgentsError(f"--rerun {str(rerun_final)!r}: cannot be written "
                                  f"({exc.strerror or exc})") from None
            metrics["rerun"] = str(rerun_final)
            write_json(tmp / "metrics.json", metrics)
    return metrics


def record(env_id: str, policy: Any, episodes: int, seed: int, path: Path, env_kwargs=None, algo=None,
           progress: bool = True) -> Path:
    """A rerun recording of ``episodes`` episodes (needs the viz extra); ``progress``: show it."""
    try:
        from flexsat_gym.viz.rollout import make_env, record_rollouts
    except ImportError as exc:
        raise AgentsError(f"--rerun needs the viz extra (rerun-sdk): {exc}") from None
    env = make_env(env_id, **(env_kwargs or {}))
    try:
        pol = policy
        if isinstance(policy, TrainedPolicy):
            pol = policy.bind(env)
        elif not hasattr(policy, "predict") and str(policy) not in BASELINE_POLICIES:
            pol = load_trained(policy, algo).bind(env)
        elif str(policy) in BASELINE_POLICIES:
            from flexsat_gym.control import make_baseline

            pol = make_baseline(str(policy), env)
        record_rollouts(env, pol, episodes=episodes, seed=seed, out=str(path), progress=progress)
    finally:
        env.close()
    return path


# --------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", metavar="ENV_ID", help="FlexSat env id, e.g. FlexSat-Vibration-v0")
    p.add_argument("--policy", required=True, metavar="DIR/model.zip|zero|pd|lqr|lqg|shaped",
                   help="a saved model (.zip of `flexsat train`, or its run folder) or a baseline")
    p.add_argument("--episodes", type=int, default=10, metavar="N", help="episodes (default 10)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="episode i is reset with seed S+i (default 0)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (must not exist unless --force)")
    p.add_argument("--algo", default=None, choices=("ppo", "sac", "td3"),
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
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument("--trust-pickle", action="store_true",
                   help="also load pickled files (an older run's vecnormalize.pkl, pickled model "
                        "entries): they can run code; only for files you trust")


def env_kwargs_from(args) -> dict:
    kw: dict = {}
    if getattr(args, "env_config", None):
        kw["config"] = args.env_config
    if getattr(args, "randomize", False):
        kw["randomization"] = {"enabled": True}
    return kw


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise AgentsError(f"--episodes: expected >= 1, found {args.episodes}")
    for flag, v in (("--pointing-tol-deg", args.pointing_tol_deg), ("--energy-tol-j", args.energy_tol_j)):
        if not (np.isfinite(v) and v > 0):   # NaN compares false: every episode would "settle"
            raise AgentsError(f"{flag}: expected a finite number > 0, found {v}")
    if args.rerun_episodes < 1:
        raise AgentsError(f"--rerun-episodes: expected >= 1, found {args.rerun_episodes}")
    m = evaluate(args.env_id, args.policy, args.episodes, args.seed, args.out, env_kwargs_from(args),
                 float(np.radians(args.pointing_tol_deg)), args.energy_tol_j, not args.stochastic,
                 args.rerun, args.rerun_episodes, args.algo, args.force, not args.no_plots, progress=True,
                 trust_pickle=args.trust_pickle)
    st = m["mean_settling_time_s"]
    print(f"{m['env_id']} {m['policy']}: return {m['mean_return']:.2f} ± {m['std_return']:.2f} over "
          f"{m['episodes']} episodes; settling {'never' if st is None else f'{st:.2f} s'} "
          f"({m['settled_fraction']:.0%} settle); RMS pointing {np.degrees(m['rms_pointing_error_rad']):.4f} deg; "
          f"peak root strain {m['peak_root_strain'] * 1e6:.2f} µε; RMS torque {m['rms_torque_nm']:.3f} N m")
    print(f"wrote {Path(args.out) / 'metrics.json'}" + (f" and {args.rerun}" if args.rerun else ""))
    return 0


def main(argv: list[str] | None = None) -> int:
    from .cli import run_main

    return run_main("evaluate", argv)
