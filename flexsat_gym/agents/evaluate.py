"""Evaluation of a policy on a FlexSat env (what ``flexsat evaluate`` runs): N seeded episodes of a
saved model or a baseline controller on the native vector env, their metrics (with the normalised
score against zero torque and the privileged oracle), written as JSON, CSV, time-history arrays and
plots, optionally with a rerun recording."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from flexsat_gym.control.oracle import relaxed_env_kwargs
from flexsat_gym.util.files import atomic_write_json, check_writable
from flexsat_gym.util.progress import Meter

from .algorithms import ALGOS
from .errors import AgentsError
from .flexsat_envs import check_env_id, make_vec
from .metrics import (
    ENERGY_TOL_J,
    POINTING_TOL_RAD,
    Trajectory,
    aggregate,
    episode_metrics,
    normalized_score,
    root_strain_columns,
)
from .outputs import atomic_dir, check_out, write_json
from .policies import TrainedPolicy, is_model_path, load_trained, resolve_policy
from .policy_names import BASELINE_POLICIES
from .run_info import hardware

__all__ = ["EvalSpec", "RolloutOptions", "evaluate", "rollout", "record", "reference_returns",
           "plot_timeseries", "ORACLE_CACHE_VERSION"]


def _need(ok: bool, field: str, expected: str, found) -> None:
    if not ok:
        raise AgentsError(f"EvalSpec.{field}: expected {expected}, found {found!r}")


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class EvalSpec:
    """What :func:`evaluate` runs: ``episodes`` episodes of ``policy`` (a baseline name, the
    oracle, a model path or run folder, or an object with ``predict``) on ``env_id`` (episode i
    reset with ``seed + i``, ``env_kwargs`` passed to the env); settling tolerances
    ``pointing_tol`` [rad] and ``energy_tol`` [J]; with ``out``, the files of ``flexsat evaluate
    --help`` (``plots``: the PNG; ``rerun``: a recording of ``rerun_episodes`` episodes;
    ``force``: replace ``out``).  ``algo``: the algorithm of a saved model when its run does not
    say; ``progress``: show the progress of long evaluations on stderr; ``trust_pickle``: also
    read pickled statistics / model entries (runs the code they hold; see
    :mod:`flexsat_gym.agents.policies`); ``normalize``: add the normalised score;
    ``policy_options``: the options of a baseline given by name (``make_baseline(name, env,
    **policy_options)``, e.g. ``{"mpc_horizon": 300, "mpc_replan_every": 200}``)."""

    env_id: str
    policy: Any
    episodes: int = 10
    seed: int = 0
    out: str | os.PathLike | None = None
    env_kwargs: dict | None = None
    pointing_tol: float = POINTING_TOL_RAD
    energy_tol: float = ENERGY_TOL_J
    deterministic: bool = True
    rerun: str | os.PathLike | None = None
    rerun_episodes: int = 1
    algo: str | None = None
    force: bool = False
    plots: bool = True
    progress: bool = False
    trust_pickle: bool = False
    normalize: bool = True
    policy_options: dict | None = None

    def __post_init__(self) -> None:
        _need(isinstance(self.env_id, str), "env_id", "an env id string", self.env_id)
        if not _is_int(self.episodes) or self.episodes < 1:
            raise AgentsError(f"--episodes: expected >= 1, found {self.episodes}")
        _need(_is_int(self.seed), "seed", "an integer", self.seed)
        _need(self.env_kwargs is None or isinstance(self.env_kwargs, dict), "env_kwargs",
              "a mapping of gym.make arguments", self.env_kwargs)
        for name in ("pointing_tol", "energy_tol"):
            v = getattr(self, name)
            _need(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0,
                  name, "a finite number > 0", v)
        _need(_is_int(self.rerun_episodes) and self.rerun_episodes >= 1, "rerun_episodes",
              "an integer >= 1", self.rerun_episodes)
        _need(self.algo is None or self.algo in ALGOS, "algo", f"None or one of {', '.join(ALGOS)}",
              self.algo)
        for name in ("deterministic", "force", "plots", "progress", "trust_pickle", "normalize"):
            _need(isinstance(getattr(self, name), bool), name, "true or false", getattr(self, name))
        opts = self.policy_options
        _need(opts is None or (isinstance(opts, dict) and all(isinstance(k, str) for k in opts)),
              "policy_options", "a mapping of option names to values", opts)
        if opts:
            _need(isinstance(self.policy, str) and self.policy in BASELINE_POLICIES, "policy_options",
                  f"options of a baseline given by name ({', '.join(BASELINE_POLICIES)}); the policy "
                  f"is {self.policy!r}", opts)
            _need(not self.rerun, "policy_options", "no --rerun recording (it records the baseline "
                  "at its default options)", opts)


@dataclass(frozen=True)
class RolloutOptions:
    """How :func:`rollout` acts: ``deterministic`` actions, ``algo`` of a saved model,
    ``progress`` (the episode-steps done, on stderr, for work longer than two seconds),
    ``batch`` (episodes per vector env) and ``policy_options`` (of a baseline by name)."""

    deterministic: bool = True
    algo: str | None = None
    progress: bool = False
    batch: int = 32
    policy_options: dict | None = None


# --------------------------------------------------------------------------- rollouts
def _add_solver_stats(stats: dict, pol) -> None:
    """Move the solve counters of the oracle into ``stats``."""
    stats["solve_time_s"] = stats.get("solve_time_s", 0.0) + pol.solve_time_s
    stats["solves"] = stats.get("solves", 0) + pol.solves
    stats["inaccurate_solves"] = stats.get("inaccurate_solves", 0) + getattr(pol, "inaccurate_solves", 0)
    pol.solve_time_s, pol.solves, pol.episodes, pol.inaccurate_solves = 0.0, 0, 0, 0


#: at most this many fallback events are listed in metrics.json (all are counted)
MAX_FALLBACK_EVENTS = 100


def _add_mpc_stats(stats: dict, pol, seed: int) -> None:
    """Add the solve counters and the fallbacks of the ``mpc`` baseline (a batch whose first
    episode has seed ``seed``) to ``stats["mpc"]``."""
    m = stats.setdefault("mpc", {"solves": 0, "solve_time_s": 0.0, "solve_cpu_s": 0.0, "max_solve_s": 0.0,
                                 "max_solve_cpu_s": 0.0, "fallbacks": 0, "events": []})
    for key in ("solves", "solve_time_s", "solve_cpu_s", "fallbacks"):
        m[key] += getattr(pol, key)
    for key in ("max_solve_s", "max_solve_cpu_s"):
        m[key] = max(m[key], getattr(pol, key))
    m["events"] += [{"seed": seed + i, "step": k, "status": st} for i, k, st in pol.fallback_events]
    m["options"] = {"mpc_horizon": pol.options.horizon, "mpc_replan_every": pol.options.replan_every}


def _planner(pol):
    """The controller that plans: ``pol``, or the one inside a thruster modulator (``mpc`` on a
    thruster env is flown through :class:`flexsat_gym.control.modulation.ThrusterModulatedController`)."""
    return pol if hasattr(pol, "fallback_events") else getattr(pol, "inner", None)


def _mpc_metrics(m: dict) -> dict:
    """The ``mpc_*`` entries of metrics.json from ``stats["mpc"]``."""
    n = max(m["solves"], 1)
    return {"mpc_fallbacks": m["fallbacks"], "mpc_fallback_events": m["events"][:MAX_FALLBACK_EVENTS],
            "mpc_solves": m["solves"], "mpc_options": m["options"],
            "mpc_solve_ms": {"mean": 1e3 * m["solve_time_s"] / n, "max": 1e3 * m["max_solve_s"],
                             "cpu_mean": 1e3 * m["solve_cpu_s"] / n, "cpu_max": 1e3 * m["max_solve_cpu_s"]}}


def rollout(env_id: str, policy: Any, episodes: int, seed: int = 0, env_kwargs: dict | None = None,
            options: RolloutOptions | None = None, stats: dict | None = None):
    """Run ``episodes`` episodes (episode i reset with ``seed + i``) on the native vector env, in
    batches; returns ``(trajectories, policy name, strain labels)``.  ``stats`` (a dict, filled
    in): ``solve_time_s`` and ``solves`` of the oracle, ``mpc`` (the solves and fallbacks of the
    ``mpc`` baseline), ``privileged``, and ``policy_s``, ``policy_steps``, ``policy_max_s``: the
    wall time of the policy's ``predict`` calls in all, the env-steps they acted for, and the
    largest time per env-step of one call (a call for a batch of B envs counts B env-steps
    and its time divided by B)."""
    opt = options or RolloutOptions()
    trajs: list[Trajectory] = []
    name, labels = str(policy), []
    pol = None
    steps = gym.spec(env_id).max_episode_steps or 1
    meter = Meter(f"evaluating {env_id} ({episodes} episodes)", episodes * steps, "episode-steps",
                  quiet_s=2.0 if opt.progress else float("inf"))
    for start in range(0, episodes, opt.batch):
        n = min(opt.batch, episodes - start)
        venv = make_vec(env_id, n, env_kwargs)
        try:
            if pol is None or not isinstance(pol, TrainedPolicy):
                pol, name = resolve_policy(policy, venv, algo=opt.algo, options=opt.policy_options)
            else:
                pol.bind(venv)
            layout = venv.observation_layout()
            labels = list(layout["strain"].labels) if "strain" in layout else []
            trajs.extend(_run_batch(venv, pol, seed + start, opt.deterministic, meter, stats))
        finally:
            venv.close()
        if stats is not None and getattr(pol, "privileged", False) and hasattr(pol, "solve_time_s"):
            _add_solver_stats(stats, pol)
        elif stats is not None and hasattr(_planner(pol), "fallback_events"):
            _add_mpc_stats(stats, _planner(pol), seed + start)
    meter.close()
    if stats is not None:
        stats["privileged"] = bool(getattr(pol, "privileged", False))
    return trajs, name, labels


def _run_batch(venv, pol, seed: int, deterministic: bool, meter=None, stats=None) -> list[Trajectory]:
    """The episodes of one batch (env i reset with ``seed + i``); ``stats``: the timing of
    ``predict`` is added to it (see :func:`rollout`)."""
    n = venv.num_envs
    timing = {"policy_s": 0.0, "policy_steps": 0, "policy_max_s": 0.0} if stats is None else stats
    for key in ("policy_s", "policy_steps", "policy_max_s"):
        timing.setdefault(key, 0)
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
            t0 = time.perf_counter()
            action, state = pol.predict(obs, state=state, episode_start=first, deterministic=deterministic)
            dt = time.perf_counter() - t0
        except ValueError as exc:   # the oracle's solver failures name the env of the batch
            i = getattr(exc, "env_index", None)
            if i is None:
                raise
            raise AgentsError(f"{exc} (episode seed {seed + i})") from None
        timing["policy_s"] += dt
        timing["policy_steps"] += n
        timing["policy_max_s"] = max(timing["policy_max_s"], dt / n)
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
    """Pointing error, root strain and torque of every episode, one panel each, as a PNG."""
    import matplotlib  # the train extra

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


def oracle_env_kwargs(env_id: str, env_kwargs: dict | None) -> dict | None:
    """The env keywords the oracle of ``env_id`` runs with: ``env_kwargs``, or for on/off
    thrusters their relaxation (duty cycles; :func:`flexsat_gym.control.oracle.relaxed_env_kwargs`)."""
    venv = make_vec(env_id, 1, env_kwargs)
    try:
        relaxed = relaxed_env_kwargs(venv.config, env_kwargs)
    finally:
        venv.close()
    return env_kwargs if relaxed is None else relaxed


def _oracle_cache_file(env_id: str, env_kwargs: dict | None) -> Path:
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
    try:
        data = json.loads(path.read_text())
        return {int(k): float(v) for k, v in data.get("returns", {}).items()}
    except (OSError, ValueError, TypeError, AttributeError):
        return {}


def _write_cache(path: Path, returns: dict, env_id: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    old = _read_cache(path)
    old.update(returns)
    atomic_write_json(path, {"env_id": env_id, "returns": {str(k): v for k, v in sorted(old.items())}})


def _contiguous(seeds: list[int]) -> list[list[int]]:
    """``[1, 2, 3, 7, 8]`` -> ``[[1, 2, 3], [7, 8]]``."""
    runs: list[list[int]] = []
    for s in seeds:
        if runs and s == runs[-1][-1] + 1:
            runs[-1].append(s)
        else:
            runs.append([s])
    return runs


def reference_returns(env_id: str, episodes: int, seed: int, env_kwargs: dict | None = None,
                      known: dict | None = None, log=None,
                      progress: bool = False) -> tuple[list[float], list[float], dict]:
    """Per-episode returns of zero torque and of the privileged oracle on episodes ``seed``..
    ``seed + episodes - 1`` (the oracle's from the cache where present; ``known``: oracle
    returns by seed just measured; ``progress``: show the oracle's episode-steps on stderr, as
    :class:`RolloutOptions` does).  Returns ``(zero, oracle, info)`` with ``info`` holding the
    oracle's solve time per episode (of the episodes solved now), the cache file and the env
    keywords the oracle ran with (:func:`oracle_env_kwargs`)."""
    seeds = list(range(seed, seed + episodes))
    zt, _, _ = rollout(env_id, "zero", episodes, seed, env_kwargs)
    zero = [float(np.sum(t.reward)) for t in zt]
    env_kwargs = oracle_env_kwargs(env_id, env_kwargs)
    path = _oracle_cache_file(env_id, env_kwargs)
    cache = _read_cache(path)
    if known:
        cache.update(known)
        _write_cache(path, known, env_id)
    info: dict = {"oracle_cache": str(path), "oracle_env_kwargs": env_kwargs}
    todo = [s for s in seeds if s not in cache]
    if todo:
        if log:
            log(f"oracle: solving {len(todo)} episode(s) of {env_id} (cached in {path})")
        new, st = {}, {}
        for r in _contiguous(todo):
            ot, _, _ = rollout(env_id, "oracle", len(r), r[0], env_kwargs,
                               RolloutOptions(progress=progress), stats=st)
            new.update({s: float(np.sum(t.reward)) for s, t in zip(r, ot, strict=True)})
        _write_cache(path, new, env_id)
        cache.update(new)
        info["oracle_solve_time_s_per_episode"] = st.get("solve_time_s", 0.0) / len(todo)
    return zero, [cache[s] for s in seeds], info


def _normalisation(metrics: dict, rows: list[dict], spec: EvalSpec, known: dict | None,
                   log=None) -> None:
    """Add normalized_score, zero_return, oracle_return (per episode too) to ``metrics``."""
    try:
        zero, oracle, info = reference_returns(spec.env_id, spec.episodes, spec.seed, spec.env_kwargs,
                                               known, log, progress=spec.progress)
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
    if info["oracle_env_kwargs"] != spec.env_kwargs:   # on/off thrusters: the 100 is the relaxation's oracle
        metrics["oracle_env_kwargs"] = info["oracle_env_kwargs"]
    if metrics["normalized_score"] is None:
        metrics["normalization_error"] = (f"the oracle ({om:.4g}) is no better than zero torque ({zm:.4g}) "
                                          f"on these episodes: the scale is undefined")


def _metrics(spec: EvalSpec, policy: Any, log=None) -> tuple[dict, list[dict], list, list]:
    """Run the episodes: ``(metrics, per-episode rows, trajectories, strain labels)``."""
    t0 = time.perf_counter()
    stats: dict = {}
    opt = RolloutOptions(spec.deterministic, spec.algo, spec.progress, policy_options=spec.policy_options)
    kwargs = oracle_env_kwargs(spec.env_id, spec.env_kwargs) if policy == "oracle" else spec.env_kwargs
    trajs, name, labels = rollout(spec.env_id, policy, spec.episodes, spec.seed, kwargs, opt, stats)
    wall = time.perf_counter() - t0
    cols = root_strain_columns(labels)
    rows = [{"episode": i, "seed": spec.seed + i, **episode_metrics(tr, cols, spec.pointing_tol, spec.energy_tol)}
            for i, tr in enumerate(trajs)]
    given = spec.policy
    metrics = {"env_id": spec.env_id, "policy": name,
               "policy_spec": str(given) if not hasattr(given, "predict") else name,
               "privileged": bool(stats.get("privileged")), "policy_options": spec.policy_options or {},
               "policy_ms_per_step": {"mean": 1e3 * stats["policy_s"] / max(stats["policy_steps"], 1),
                                      "max": 1e3 * stats["policy_max_s"]},
               "seed": spec.seed, **aggregate(rows),
               "settling": {"pointing_tol_rad": spec.pointing_tol, "energy_tol_j": spec.energy_tol},
               "deterministic": spec.deterministic, "env_kwargs": spec.env_kwargs or {},
               "wall_time_s": wall, "hardware": hardware(), "per_episode": rows}
    if "solve_time_s" in stats:
        metrics["oracle_solve_time_s_per_episode"] = stats["solve_time_s"] / spec.episodes
        metrics["oracle_solves"] = stats["solves"]
        metrics["oracle_inaccurate_solves"] = stats.get("inaccurate_solves", 0)
    if "mpc" in stats:
        metrics.update(_mpc_metrics(stats["mpc"]))
    if spec.normalize:
        known = ({r["seed"]: r["return"] for r in rows} if name == "oracle" and spec.deterministic
                 and not hasattr(policy, "predict") else None)
        _normalisation(metrics, rows, spec, known, log)
    return metrics, rows, trajs, labels


def _write_outputs(spec: EvalSpec, tmp: Path, policy: Any, results: tuple) -> None:
    """The files of ``--out`` (and the ``--rerun`` recording), written into its claimed folder
    ``tmp``; ``results``: ``(metrics, rows, trajs, labels)`` of :func:`_metrics`."""
    metrics, rows, trajs, labels = results
    rerun_final = Path(spec.rerun) if spec.rerun else None
    write_json(tmp / "metrics.json", metrics)
    with open(tmp / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    np.savez_compressed(tmp / "timeseries.npz", **{
        f"{k}_{i}": getattr(tr, k) for i, tr in enumerate(trajs)
        for k in ("time", "attitude_error", "elastic_energy", "strain", "torque", "reward")},
        strain_labels=np.array(labels))
    if spec.plots:
        plot_timeseries(trajs, root_strain_columns(labels), tmp / "timeseries.png",
                        f"{spec.env_id} — {metrics['policy']}, {spec.episodes} episodes from seed {spec.seed}")
    if rerun_final is not None:
        rerun_tmp = tmp / "recording.rrd"
        record(spec.env_id, policy, min(spec.rerun_episodes, spec.episodes), spec.seed, rerun_tmp,
               spec.env_kwargs, spec.algo, progress=spec.progress)
        try:   # inside the folder's transaction: a failed move leaves no --out folder
            rerun_final.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(rerun_tmp, rerun_final)
        except OSError as exc:
            raise AgentsError(f"--rerun {str(rerun_final)!r}: cannot be written "
                              f"({exc.strerror or exc})") from None
        metrics["rerun"] = str(rerun_final)
        write_json(tmp / "metrics.json", metrics)


def evaluate(spec: EvalSpec, log=None) -> dict:
    """Evaluate as ``spec`` says and (with ``spec.out``) write the files listed in ``flexsat
    evaluate --help``; returns the metrics dict (with the normalised score unless
    ``spec.normalize`` is false).  ``log``: where the oracle's progress messages go."""
    check_env_id(spec.env_id)
    if spec.out is not None:   # fail now, not after the rollouts
        check_out(spec.out, spec.force)
    if spec.rerun:
        check_writable(spec.rerun, "--rerun", directory_ok=False)
        if spec.out is not None and Path(spec.rerun).resolve().is_relative_to(Path(spec.out).resolve()):
            raise AgentsError(f"--rerun {spec.rerun!r} is inside --out {str(spec.out)!r}, which is replaced "
                              f"as a whole; the recording goes outside it (or leave --rerun out)")
    policy = spec.policy
    if not hasattr(policy, "predict") and str(policy) not in BASELINE_POLICIES and is_model_path(policy):
        policy = load_trained(policy, spec.algo, trust_pickle=spec.trust_pickle)
    if spec.out is None:
        return _metrics(spec, policy, log)[0]
    with atomic_dir(spec.out, force=spec.force, command="evaluate") as tmp:   # locked while it works
        results = _metrics(spec, policy, log)
        _write_outputs(spec, tmp, policy, results)
    return results[0]


def record(env_id: str, policy: Any, episodes: int, seed: int, path: Path, env_kwargs=None, algo=None,
           progress: bool = True) -> Path:
    """A rerun recording of ``episodes`` episodes (needs the viz extra); ``progress``: show it."""
    try:
        from flexsat_gym.viz.rollout import make_env, record_rollouts  # the viz extra (rerun-sdk)
    except ImportError as exc:
        raise AgentsError(f"--rerun needs the viz extra (rerun-sdk): {exc}") from None
    env = make_env(env_id, **(env_kwargs or {}))
    try:
        if isinstance(policy, TrainedPolicy):
            pol = policy.bind(env)
        else:
            pol, _ = resolve_policy(policy, env, algo=algo)
        record_rollouts(env, pol, episodes=episodes, seed=seed, out=str(path), progress=progress)
    finally:
        env.close()
    return path
