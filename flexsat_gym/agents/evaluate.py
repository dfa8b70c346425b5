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
    ALGOS,
    BASELINE_POLICIES,
    PRIVILEGED_POLICIES,
    AgentsError,
    atomic_dir,
    check_env_id,
    check_writable,
    hardware,
    write_json,
)
from .metrics import (
    ENERGY_TOL_J,
    POINTING_TOL_RAD,
    Trajectory,
    aggregate,
    episode_metrics,
    normalized_score,
    root_strain_columns,
)
from .policies import TrainedPolicy, load_trained

DESCRIPTION = """\
Evaluate a policy on a FlexSat environment: a saved Stable-Baselines3 model (the model.zip of a
`flexsat train` run, whose normalisation statistics and action transform are picked up from the
same folder; nothing pickled is loaded unless --trust-pickle), a classical baseline (zero, pd,
lqr, lqg, shaped), or the privileged oracle (`oracle`: optimal control of the env's own reward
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
                  privileged (true for the oracle; its oracle_solve_time_s_per_episode), episodes, mean_settling_time_s (null where no episode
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


def check_spaces(policy: TrainedPolicy, env_id: str, obs_space, act_space, env=None) -> None:
    from .policies import policy_observation_space

    ms, ma = policy.model.observation_space, policy.model.action_space
    obs_space = policy_observation_space(obs_space, policy.io_spec, env)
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
            check_spaces(policy, env_id, venv.single_observation_space, venv.single_action_space, venv)
            policy.bind(venv)
            if policy.env_id and policy.env_id != env_id:
                print(f"flexsat evaluate: note: the model was trained on {policy.env_id}, "
                      f"evaluating on {env_id}", file=sys.stderr)
        return policy, getattr(policy, "label", type(policy).__name__)
    s = str(policy)
    if s in BASELINE_POLICIES or s in PRIVILEGED_POLICIES:
        from flexsat_gym.control import make_baseline

        try:
            return make_baseline(s, venv), s
        except ValueError as exc:
            raise AgentsError(f"{'policy' if s in PRIVILEGED_POLICIES else 'baseline'} {s!r} on "
                              f"{env_id}: {exc}") from None
    if is_model_path(s):
        return resolve(load_trained(s, algo, env=venv), venv, env_id)
    from .common import suggest

    raise AgentsError(suggest(s, [*BASELINE_POLICIES, *PRIVILEGED_POLICIES, "PATH/model.zip"], "policy") +
                      " (no such model file)")


# --------------------------------------------------------------------------- rollouts
def rollout(env_id: str, policy: Any, episodes: int, seed: int = 0, env_kwargs: dict | None = None,
            deterministic: bool = True, batch: int = 32, algo: str | None = None, progress: bool = False,
            stats: dict | None = None):
    """Run ``episodes`` episodes (episode i reset with ``seed + i``) on the native vector env, in
    batches; returns ``(trajectories, policy name, strain labels)``. ``progress``: show the
    episode-steps done (on stderr, for work longer than two seconds).  ``stats`` (a dict, filled
    in): ``solve_time_s`` and ``solves`` of a policy that solves optimisation problems (the
    oracle), and ``privileged``."""
    import gymnasium as gym

    from flexsat_gym.util.progress import Meter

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
        if stats is not None and hasattr(pol, "solve_time_s"):
            stats["solve_time_s"] = stats.get("solve_time_s", 0.0) + pol.solve_time_s
            stats["solves"] = stats.get("solves", 0) + pol.solves
            stats["inaccurate_solves"] = stats.get("inaccurate_solves", 0) + getattr(pol, "inaccurate_solves", 0)
            pol.solve_time_s, pol.solves, pol.episodes, pol.inaccurate_solves = 0.0, 0, 0, 0
    meter.close()
    if stats is not None:
        stats["privileged"] = bool(getattr(pol, "privileged", False))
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
        try:
            action, state = pol.predict(obs, state=state, episode_start=first, deterministic=deterministic)
        except ValueError as exc:   # the oracle's solver failures name the env of the batch
            i = getattr(exc, "env_index", None)
            if i is None:
                raise
            raise AgentsError(f"{exc} (episode seed {seed + i})") from None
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


# --------------------------------------------------------------------------- normalisation
#: bump when the oracle or the physics changes what a cached oracle return would be
ORACLE_CACHE_VERSION = 1


def _oracle_cache_file(env_id: str, env_kwargs: dict | None) -> Path:
    import hashlib
    import json

    venv = make_vec(env_id, 1, env_kwargs)
    try:
        cfg = venv.config.to_dict()
        steps = venv.max_episode_steps
    finally:
        venv.close()
    key = json.dumps({"v": ORACLE_CACHE_VERSION, "env_id": env_id, "config": cfg, "steps": steps},
                     sort_keys=True, default=str)
    root = Path(os.environ.get("FLEXSAT_ORACLE_CACHE") or Path.home() / ".cache" / "flexsat_gym" / "oracle")
    return root / f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.json"


def _read_cache(path: Path) -> dict:
    import json

    try:
        data = json.loads(path.read_text())
        return {int(k): float(v) for k, v in data.get("returns", {}).items()}
    except (OSError, ValueError, TypeError, AttributeError):
        return {}


def _write_cache(path: Path, returns: dict, env_id: str) -> None:
    import json

    path.parent.mkdir(parents=True, exist_ok=True)
    old = _read_cache(path)
    old.update(returns)
    tmp = path.with_suffix(f".{os.getpid()}.partial")
    tmp.write_text(json.dumps({"env_id": env_id, "returns": {str(k): v for k, v in sorted(old.items())}}))
    os.replace(tmp, path)


def reference_returns(env_id: str, episodes: int, seed: int, env_kwargs: dict | None = None,
                      known: dict | None = None, log=None) -> tuple[list[float], list[float], dict]:
    """Per-episode returns of zero torque and of the privileged oracle on episodes ``seed``..
    ``seed + episodes - 1`` (the oracle's from the cache where present; ``known``: oracle
    returns by seed just measured).  Returns ``(zero, oracle, info)`` with ``info`` holding the
    oracle's solve time per episode (of the episodes solved now) and the cache file."""
    seeds = list(range(seed, seed + episodes))
    zt, _, _ = rollout(env_id, "zero", episodes, seed, env_kwargs)
    zero = [float(np.sum(t.reward)) for t in zt]
    path = _oracle_cache_file(env_id, env_kwargs)
    cache = _read_cache(path)
    if known:
        cache.update(known)
        _write_cache(path, known, env_id)
    info: dict = {"oracle_cache": str(path)}
    todo = [s for s in seeds if s not in cache]
    if todo:
        if log:
            log(f"oracle: solving {len(todo)} episode(s) of {env_id} (cached in {path})")
        # contiguous runs of missing seeds
        runs: list[list[int]] = []
        for s in todo:
            if runs and s == runs[-1][-1] + 1:
                runs[-1].append(s)
            else:
                runs.append([s])
        new, st = {}, {}
        for r in runs:
            ot, _, _ = rollout(env_id, "oracle", len(r), r[0], env_kwargs, stats=st)
            new.update({s: float(np.sum(t.reward)) for s, t in zip(r, ot, strict=True)})
        _write_cache(path, new, env_id)
        cache.update(new)
        info["oracle_solve_time_s_per_episode"] = st.get("solve_time_s", 0.0) / len(todo)
    return zero, [cache[s] for s in seeds], info


def _normalisation(metrics: dict, rows: list[dict], env_id: str, episodes: int, seed: int, env_kwargs,
                   known: dict | None, log=None) -> None:
    """Add normalized_score, zero_return, oracle_return (per episode too) to ``metrics``."""
    try:
        zero, oracle, info = reference_returns(env_id, episodes, seed, env_kwargs, known, log)
    except AgentsError as exc:
        metrics.update({"normalized_score": None, "zero_return": None, "oracle_return": None,
                        "normalization_error": str(exc)})
        return
    for r, z, o in zip(rows, zero, oracle, strict=True):
        r["zero_return"], r["oracle_return"] = z, o
        r["normalized_score"] = normalized_score(r["return"], z, o)
    zm, om = float(np.mean(zero)), float(np.mean(oracle))
    metrics.update({"normalized_score": normalized_score(metrics["mean_return"], zm, om),
                    "zero_return": zm, "oracle_return": om, "oracle_cache": info["oracle_cache"]})
    if metrics["normalized_score"] is None:
        metrics["normalization_error"] = (f"the oracle ({om:.4g}) is no better than zero torque ({zm:.4g}) "
                                          f"on these episodes: the scale is undefined")


def evaluate(env_id: str, policy: Any, episodes: int = 10, seed: int = 0, out: str | os.PathLike | None = None,
             env_kwargs: dict | None = None, pointing_tol: float = POINTING_TOL_RAD,
             energy_tol: float = ENERGY_TOL_J, deterministic: bool = True, rerun: str | None = None,
             rerun_episodes: int = 1, algo: str | None = None, force: bool = False, plots: bool = True,
             progress: bool = False, trust_pickle: bool = False, normalize: bool = True,
             log=None) -> dict:
    """Evaluate and (with ``out``) write the files listed in ``flexsat evaluate --help``;
    returns the metrics dict (with the normalised score unless ``normalize`` is false).
    ``progress``: show the progress of long evaluations on stderr.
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
    stats: dict = {}
    trajs, name, labels = rollout(env_id, policy, episodes, seed, env_kwargs, deterministic, algo=algo,
                                  progress=progress, stats=stats)
    wall = time.perf_counter() - t0
    cols = root_strain_columns(labels)
    rows = [{"episode": i, "seed": seed + i, **episode_metrics(tr, cols, pointing_tol, energy_tol)}
            for i, tr in enumerate(trajs)]
    privileged = bool(stats.get("privileged"))
    metrics = {"env_id": env_id, "policy": name, "policy_spec": str(spec) if not hasattr(spec, "predict") else name,
               "privileged": privileged, "seed": seed, **aggregate(rows),
               "settling": {"pointing_tol_rad": pointing_tol, "energy_tol_j": energy_tol},
               "deterministic": deterministic, "env_kwargs": env_kwargs or {},
               "wall_time_s": wall, "hardware": hardware(), "per_episode": rows}
    if "solve_time_s" in stats:
        metrics["oracle_solve_time_s_per_episode"] = stats["solve_time_s"] / episodes
        metrics["oracle_solves"] = stats["solves"]
        metrics["oracle_inaccurate_solves"] = stats.get("inaccurate_solves", 0)
    if normalize:
        known = ({r["seed"]: r["return"] for r in rows} if name == "oracle" and deterministic
                 and not hasattr(policy, "predict") else None)
        _normalisation(metrics, rows, env_id, episodes, seed, env_kwargs, known, log)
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
        elif not hasattr(policy, "predict") and str(policy) not in (*BASELINE_POLICIES, *PRIVILEGED_POLICIES):
            pol = load_trained(policy, algo).bind(env)
        elif str(policy) in (*BASELINE_POLICIES, *PRIVILEGED_POLICIES):
            from flexsat_gym.control import make_baseline

            pol = make_baseline(str(policy), env)
        record_rollouts(env, pol, episodes=episodes, seed=seed, out=str(path), progress=progress)
    finally:
        env.close()
    return path


# --------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("env_id", metavar="ENV_ID", help="FlexSat env id, e.g. FlexSat-Vibration-v0")
    p.add_argument("--policy", required=True, metavar="DIR/model.zip|zero|pd|lqr|lqg|shaped|oracle",
                   help="a saved model (.zip of `flexsat train`, or its run folder), a baseline, or the "
                        "privileged oracle (needs the oracle extra: cvxpy, clarabel)")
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
                 trust_pickle=args.trust_pickle, normalize=not args.no_normalize,
                 log=lambda msg: print(msg, file=sys.stderr))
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


