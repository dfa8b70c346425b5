"""The RL benchmark (what ``flexsat benchmark`` runs): algorithms x seeds x tasks, each with a step
budget, plus every baseline and the privileged oracle; a markdown table and learning-curve plots
(what the README's results section shows)."""

from __future__ import annotations

import csv
import itertools
import json
import multiprocessing as mp
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict
from pathlib import Path

import numpy as np

from flexsat_gym.util.files import atomic_write_text
from flexsat_gym.util.resources import config_path
from flexsat_gym.util.run_folder import MARKER, RunFolderError, check_name, child, locked

from .algorithms import ALGOS, check_algo
from .backends import ray_map
from .errors import AgentsError, suggest
from .evaluate import EvalSpec, evaluate, reference_returns
from .flexsat_envs import check_env_id
from .hyperparams import read_config
from .leaderboard import leaderboard_table
from .outputs import check_out, write_json
from .policy_names import BASELINE_POLICIES, NON_PRIVILEGED_CLASSICAL, PRIVILEGED_POLICIES
from .progress import Board, Interrupted, exit_if_orphaned, ignore_sigint, stop_requested
from .run_info import git_state, hardware
from .statistics import StatsOptions, benchmark_statistics, fair_bar, performance_profile
from .train import EVAL_SEED, TrainSpec, train

__all__ = ["load_benchmark_config", "run_benchmark", "markdown_table", "group", "from_scratch",
           "learning_curves", "short_name", "NON_PRIVILEGED_CLASSICAL"]

_TOP = {"tasks", "algos", "agents", "seeds", "eval", "heldout", "statistics", "train", "hyperparams", "jobs",
        "settling"}
_TASK = {"timesteps", "baselines"}
_EVAL = {"episodes", "seed"}
_STATS = {"reps", "confidence", "seed"}
_TRAIN = {"eval_every", "eval_episodes", "checkpoint_every"}
_SETTLING = {"pointing_tol_deg", "energy_tol_j"}


class _Checks:
    """Checks of a benchmark file whose errors name the file and line."""

    def __init__(self, f) -> None:
        self.f = f

    def unknown(self, keys, allowed, *where) -> None:
        for k in keys:
            if k not in allowed:
                raise AgentsError(f"{self.f.where(*where, k)}: {suggest(str(k), sorted(allowed), 'key')}")

    def need(self, cond, msg, *where) -> None:
        if not cond:
            raise AgentsError(f"{self.f.where(*where)}: {msg}")

    def named(self, check, name: str, *where) -> str:
        """``check(name)`` with its AgentsError located at ``where``."""
        try:
            return check(name)
        except AgentsError as exc:
            raise AgentsError(f"{self.f.where(*where)}: {exc}") from None


def _agents(c: _Checks, d: dict) -> tuple[str, dict]:
    """The ``agents`` (or ``algos``) section: name -> {algo, hyperparams, eval_every}."""
    agents_ = d.get("agents", d.get("algos", list(ALGOS)))
    key = "agents" if "agents" in d else "algos"
    c.need(isinstance(agents_, (list, dict)), f"{key}: expected a list of algorithms or a mapping name -> "
           f"{{algo, hyperparams, eval_every}}", key)
    if isinstance(agents_, list):
        agents_ = {str(a): {"algo": str(a)} for a in agents_}
    agents = {}
    for name, spec in agents_.items():
        c.named(_identifier, name, key, name)     # names become folder names under --out
        spec = dict(spec or {})
        c.unknown(spec, {"algo", "hyperparams", "eval_every"}, key, name)
        algo = c.named(check_algo, str(spec.get("algo", name)), key, name)
        hpx = spec.get("hyperparams") or {}
        c.need(isinstance(hpx, dict), "hyperparams: expected a mapping", key, name, "hyperparams")
        agents[str(name)] = {"algo": algo, "hyperparams": dict(hpx), "eval_every": spec.get("eval_every")}
    return key, agents


def _identifier(name) -> str:
    """An agent name that becomes part of a run folder's name (``[A-Za-z0-9_.-]``, no ``..``)."""
    try:
        return check_name(name, "name")
    except ValueError as exc:
        raise AgentsError(str(exc).removeprefix("name: ")) from None


def _tasks(c: _Checks, d: dict, algos: list[str]) -> dict:
    """The ``tasks`` section: env id -> {timesteps per algorithm, baselines}."""
    references = [*BASELINE_POLICIES, *PRIVILEGED_POLICIES]
    tasks = {}
    for env_id, body in d["tasks"].items():
        c.named(check_env_id, str(env_id), "tasks", env_id)
        body = body or {}
        c.need(isinstance(body, dict), "expected a mapping (timesteps, baselines)", "tasks", env_id)
        c.unknown(body, _TASK, "tasks", env_id)
        ts = body.get("timesteps", 100_000)
        if not isinstance(ts, dict):
            ts = {a: ts for a in algos}
        c.unknown(ts, set(algos), "tasks", env_id, "timesteps")
        for a, v in ts.items():
            c.need(isinstance(v, int) and v >= 0, f"timesteps.{a}: expected an integer >= 0, found {v!r}",
                   "tasks", env_id, "timesteps", a)
        bl = body.get("baselines", list(BASELINE_POLICIES))
        c.need(isinstance(bl, list), "baselines: expected a list", "tasks", env_id, "baselines")
        for b in bl:
            c.need(b in references, suggest(str(b), references, "baseline"), "tasks", env_id, "baselines")
        tasks[str(env_id)] = {"timesteps": {a: int(ts.get(a, 0)) for a in algos}, "baselines": list(bl)}
    return tasks


def _section(c: _Checks, d: dict, name: str, allowed: set) -> dict:
    body = d.get(name) or {}
    c.need(isinstance(body, dict), f"{name}: expected a mapping", name)
    c.unknown(body, allowed, name)
    return body


def _episode_set(c: _Checks, d: dict, name: str, default: dict | None) -> dict | None:
    """``eval`` or ``heldout``: ``{episodes: N >= 1, seed: S >= 0}`` (episode seeds S..S+N-1);
    ``default`` when the key is absent."""
    if name not in d:
        return default
    body = _section(c, d, name, _EVAL)
    out = {**(default or {}), **body}
    for key in ("episodes", "seed"):
        v = out.get(key)
        low = 1 if key == "episodes" else 0
        c.need(isinstance(v, int) and not isinstance(v, bool) and v >= low,
               f"{name}.{key}: expected an integer >= {low}, found {v!r}", name, *([key] if key in body else []))
    return {"episodes": out["episodes"], "seed": out["seed"]}


def _evaluation_sections(c: _Checks, d: dict) -> tuple[dict, dict | None, dict]:
    """``eval`` (default 20 episodes from seed 1000), ``heldout`` (None when absent; its episodes
    apart from eval's) and ``statistics`` (:class:`~flexsat_gym.agents.statistics.StatsOptions`)."""
    ev = _episode_set(c, d, "eval", {"episodes": 20, "seed": 1000})
    held = _episode_set(c, d, "heldout", None)
    last = ev["seed"] + ev["episodes"] - 1
    c.need(held is None or held["seed"] > last or held["seed"] + held["episodes"] <= ev["seed"],
           f"heldout: its episodes must not overlap eval's ({ev['seed']}..{last})", "heldout")
    stats = _section(c, d, "statistics", _STATS)
    try:
        return ev, held, asdict(StatsOptions(**stats))
    except AgentsError as exc:
        raise AgentsError(f"{c.f.where('statistics')}: {exc}") from None


def load_benchmark_config(path: str | os.PathLike) -> dict:
    """Read and check a benchmark file: unknown keys and bad values name the file and line."""
    f = read_config(config_path(path))   # configs/benchmark.yaml: also from an installed package
    d, c = f.data, _Checks(f)
    c.unknown(d, _TOP)
    c.need(isinstance(d.get("tasks"), dict) and d["tasks"], "tasks: expected a mapping of env ids", "tasks")
    _, agents = _agents(c, d)
    algos = list(agents)
    seeds = d.get("seeds", [0])
    c.need(isinstance(seeds, list) and all(isinstance(s, int) for s in seeds) and seeds,
           "seeds: expected a list of integers", "seeds")
    tasks = _tasks(c, d, algos)
    ev, held, stats = _evaluation_sections(c, d)
    tr = _section(c, d, "train", _TRAIN)
    st = d.get("settling") or {}
    c.unknown(st, _SETTLING, "settling")
    hp = d.get("hyperparams") or {}
    c.need(isinstance(hp, dict), "hyperparams: expected a mapping algo -> overrides", "hyperparams")
    c.unknown(hp, set(ALGOS), "hyperparams")
    jobs = d.get("jobs", 1)
    c.need(isinstance(jobs, int) and jobs >= 1, "jobs: expected an integer >= 1", "jobs")
    return {"tasks": tasks, "algos": algos, "agents": agents, "seeds": seeds, "eval": ev, "heldout": held,
            "statistics": stats,
            "train": {"eval_every": int(tr.get("eval_every", 25_000)), "eval_episodes": int(tr.get("eval_episodes", 8)),
                      "checkpoint_every": int(tr.get("checkpoint_every", 0))},
            "settling": {"pointing_tol_rad": float(np.radians(st.get("pointing_tol_deg", 0.01))),
                         "energy_tol_j": float(st.get("energy_tol_j", 1e-2))},
            "hyperparams": {k: dict(v or {}) for k, v in hp.items()}, "jobs": jobs, "source": str(f.path)}


def short_name(env_id: str) -> str:
    """``FlexSat-Vibration-v0`` -> ``vibration`` (the names of run and eval folders)."""
    return env_id.replace("FlexSat-", "").replace("-v0", "").lower()

def _train_job(job: dict) -> dict:
    """One training run of the benchmark (reused when a complete one is there)."""
    try:
        return _train_job_body(job)
    finally:
        exit_if_orphaned()      # the main process was killed: the run is saved, stop here


def _train_job_body(job: dict) -> dict:
    run_dir = Path(job["out"])
    if (run_dir / "run.json").exists():
        r = json.loads((run_dir / "run.json").read_text())
        if r.get("status") == "completed" and r.get("timesteps") == job["timesteps"]:
            return {**r, "reused": True}
    pf = job.get("progress_file")
    if stop_requested(pf):    # Ctrl-C came before this run started
        return {"status": "not started", "out": str(run_dir)}
    # the main job ("embedded"): hyperparameters given in full, no YAML files
    hp = {"hp_resolved": job["hyperparams"]} if job.get("embedded") else {"hyperparams": job["hyperparams"]}
    try:
        return train(TrainSpec(job["env_id"], job["algo"], job["timesteps"], job["seed"], run_dir, **hp,
                               progress=False, force=True, quiet=True, progress_file=pf, **job["train"]))
    except KeyboardInterrupt:   # stopped: train() saved the run folder with status "interrupted"
        return _interrupted_run(run_dir)


def _evaluate_job(job: tuple) -> dict:
    """One evaluation of the benchmark (a trained run or a baseline) into its eval folder."""
    env_id, policy, episodes, seed, out, st = job
    try:
        return evaluate(EvalSpec(env_id, policy, episodes, seed, out, pointing_tol=st["pointing_tol_rad"],
                                 energy_tol=st["energy_tol_j"], force=True, progress=True))
    finally:
        exit_if_orphaned()


def _interrupted_run(run_dir: Path) -> dict:
    try:
        r = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return {"status": "not started", "out": str(run_dir)}
    return r if r.get("status") == "interrupted" else {"status": "not started", "out": str(run_dir)}


def _kept(jobs: list[dict], runs: dict, folder: str | None = None) -> str:
    """What an interrupted benchmark leaves behind, for the user (``folder``: where the run
    folders are, default: where the jobs wrote them)."""
    status = {j["out"]: runs.get(j["out"], {}).get("status", "not started") for j in jobs}
    done = [Path(o).name for o, st in status.items() if st == "completed"]
    part = [(Path(o).name, runs[o]) for o, st in status.items() if st == "interrupted"]
    folder = folder or (str(Path(jobs[0]["out"]).parent) if jobs else "runs")
    lines = [f"interrupted before the evaluations; kept in {folder}:",
             f"  {len(done)} completed run(s)" + (f": {', '.join(done)} (reused when the same command runs again)"
                                                  if done else "")]
    if part:
        lines.append(f"  {len(part)} interrupted run(s), model saved: " + ", ".join(
            f"{n} at {r.get('trained_timesteps', 0):,} of {r.get('timesteps', 0):,} steps" for n, r in part)
            + " (trained again from the start next time; `flexsat train ... --resume DIR` continues one)")
    rest = len(jobs) - len(done) - len(part)
    if rest:
        lines.append(f"  {rest} run(s) not started")
    return "\n".join(lines)


def _train_all(jobs: list[dict], n_jobs: int, progress_dir: Path, log) -> list[dict]:
    """Train every job (``n_jobs`` worker processes at a time, or in this process), showing the
    live progress of each (:class:`~flexsat_gym.agents.progress.Board`). Ctrl-C stops the
    workers, each saving its run, and raises :class:`~flexsat_gym.agents.progress.Interrupted`
    saying what was kept."""
    board = Board(progress_dir, [(Path(j["out"]).name, j["timesteps"]) for j in jobs])
    jobs = [{**j, "progress_file": board.path(Path(j["out"]).name)} for j in jobs]
    runs: dict[str, dict] = {}

    def done(job: dict, r: dict) -> None:
        runs[job["out"]] = r
        name = Path(job["out"]).name
        if r.get("status") == "completed":
            board.finish(name, "reused" if r.get("reused") else "trained")
            board.log(f"  trained {name}: {r['wall_time_s']:.0f} s" + (" (reused)" if r.get("reused") else ""))
        else:
            board.finish(name, r.get("status", "?"))

    with board:
        try:
            if n_jobs > 1 and len(jobs) > 1:
                ctx = mp.get_context("spawn")
                with ProcessPoolExecutor(n_jobs, mp_context=ctx, initializer=ignore_sigint) as ex:
                    futs = {ex.submit(_train_job, j): j for j in jobs}
                    try:
                        pending = set(futs)
                        while pending:
                            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                            for f in finished:
                                done(futs[f], f.result())
                    except KeyboardInterrupt:
                        board.log("stopping the training runs (each saves its model) ...")
                        board.stop_workers()
                        for f in futs:
                            f.cancel()
                        for f, j in futs.items():
                            if not f.cancelled() and j["out"] not in runs:
                                done(j, f.result())
                        raise
            else:
                for j in jobs:          # in this process: Ctrl-C reaches train(), which saves the run
                    r = _train_job(j)
                    done(j, r)
                    if r.get("status") != "completed":
                        raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise Interrupted(_kept(jobs, runs)) from None
    if any(r.get("status") != "completed" for r in runs.values()):
        raise Interrupted(_kept(jobs, runs))
    return [runs[j["out"]] for j in jobs]



def _jobs(cfg: dict, out: Path) -> list[dict]:
    """The training runs: every task x agent with a budget x seed."""
    jobs = []
    for env_id, t in cfg["tasks"].items():
        for name in cfg["algos"]:
            ag = cfg["agents"][name]
            if t["timesteps"].get(name, 0) <= 0:
                continue
            tr = dict(cfg["train"])
            if ag.get("eval_every"):
                tr["eval_every"] = int(ag["eval_every"])
            for seed in cfg["seeds"]:
                jobs.append({"env_id": env_id, "agent": name, "algo": ag["algo"], "seed": seed,
                             "timesteps": t["timesteps"][name],
                             "out": str(child(out, "runs", f"{short_name(env_id)}_{name}_s{seed}")),
                             "hyperparams": {**cfg["hyperparams"].get(ag["algo"], {}), **ag["hyperparams"]},
                             "train": tr, "embedded": bool(cfg.get("hp_resolved"))})
    return jobs


def _map(fn, items: list, cfg: dict, log, what: str) -> list:
    """``[fn(x) for x in items]``, each a Ray task with the ray backend."""
    if cfg.get("backend", "local") == "ray":
        return ray_map(fn, items, cfg.get("address"), log, what)
    return [fn(x) for x in items]


def _train_runs(cfg: dict, jobs: list[dict], out: Path, log) -> list[dict]:
    if cfg.get("backend", "local") != "ray":
        return _train_all(jobs, cfg["jobs"], out / ".progress", log)
    runs = ray_map(_train_job, jobs, cfg.get("address"), log, "training run")
    if any(r.get("status") != "completed" for r in runs):
        raise Interrupted(_kept(jobs, {j["out"]: r for j, r in zip(jobs, runs, strict=True)}))
    return runs


def _trained_results(cfg: dict, jobs: list[dict], runs: list[dict], out: Path, log) -> list[dict]:
    """The final evaluation of every training run."""
    ev, st = cfg["eval"], cfg["settling"]
    evals = [(job["env_id"], str(Path(job["out"]) / "model.zip"), ev["episodes"], ev["seed"],
              str(out / "eval" / Path(job["out"]).name), st) for job in jobs]
    ray = cfg.get("backend", "local") == "ray"
    ms = ray_map(_evaluate_job, evals, cfg.get("address"), log, "evaluation") if ray else None
    results = []
    for k, (job, r) in enumerate(zip(jobs, runs, strict=True)):
        m = ms[k] if ray else _evaluate_job(evals[k])
        results.append({"env_id": job["env_id"], "policy": job["agent"], "algo": job["algo"], "seed": job["seed"],
                        "timesteps": job["timesteps"], "wall_time_s": r["wall_time_s"], "metrics": _summary(m),
                        "run": job["out"], "from_scratch": from_scratch(r)})
        log(f"  evaluated {Path(job['out']).name}: return {m['mean_return']:.2f}")
    return results


def from_scratch(run: dict) -> bool:
    """True when no classical controller is inside a trained policy: its run's hyperparameters
    (run.json) name no ``residual``."""
    return not (run.get("hyperparams") or {}).get("residual")


def _references(t: dict) -> list[str]:
    """A task's baselines, then the privileged oracle (always: the 100 of the score)."""
    return [b for b in t["baselines"] if b not in PRIVILEGED_POLICIES] + list(PRIVILEGED_POLICIES)


def _baseline_results(cfg: dict, out: Path, log) -> tuple[list[dict], dict]:
    """The evaluation of every baseline, and each one's return on the learning curves' episodes."""
    ev, st = cfg["eval"], cfg["settling"]
    bevals = [(env_id, b, ev["episodes"], ev["seed"], str(out / "eval" / f"{short_name(env_id)}_{b}"), st)
              for env_id, t in cfg["tasks"].items() for b in _references(t)]
    bms = iter(_map(_evaluate_job, bevals, cfg, log, "evaluation"))
    results, curve_baselines = [], {}
    for env_id, t in cfg["tasks"].items():
        for b in _references(t):
            m = next(bms)
            results.append({"env_id": env_id, "policy": b, "seed": None, "timesteps": 0, "wall_time_s": 0.0,
                            "metrics": _summary(m), "run": None, "from_scratch": False})
            n_curve = cfg["train"]["eval_episodes"]
            if b in PRIVILEGED_POLICIES:    # the oracle's returns are cached per episode seed
                curve = float(np.mean(reference_returns(env_id, n_curve, EVAL_SEED, log=log)[1]))
            else:
                curve = evaluate(EvalSpec(env_id, b, n_curve, EVAL_SEED, normalize=False))["mean_return"]
            curve_baselines.setdefault(env_id, {})[b] = curve
            score = m.get("normalized_score")
            log(f"  evaluated {env_id} {b}: return {m['mean_return']:.2f}"
                + (f", normalised score {score:.1f}" if score is not None else ""))
    return results, curve_baselines


def _heldout_results(cfg: dict, trained: list[dict], baselines: list[dict], out: Path, log) -> list[dict]:
    """Every trained run and the fair bar of its task (chosen on the evaluation episodes) on the
    held-out episodes of ``cfg["heldout"]`` (none without it): rows as ``results``'."""
    held, st = cfg.get("heldout"), cfg["settling"]
    if not held or not trained:
        return []
    rows, evals = [], []
    for r in trained:
        rows.append(r)
        evals.append((r["env_id"], str(Path(r["run"]) / "model.zip"), held["episodes"], held["seed"],
                      str(out / "eval" / f"{Path(r['run']).name}_heldout"), st))
    for env_id in dict.fromkeys(r["env_id"] for r in trained):
        bar = fair_bar([b for b in baselines if b["env_id"] == env_id])
        if bar:
            rows.append(next(b for b in baselines if b["env_id"] == env_id and b["policy"] == bar[0]))
            evals.append((env_id, bar[0], held["episodes"], held["seed"],
                          str(out / "eval" / f"{short_name(env_id)}_{bar[0]}_heldout"), st))
    ms = _map(_evaluate_job, evals, cfg, log, "held-out evaluation")
    log(f"  evaluated {len(evals)} policies on the held-out episodes {held['seed']}…"
        f"{held['seed'] + held['episodes'] - 1}")
    return [{**row, "metrics": _summary(m)} for row, m in zip(rows, ms, strict=True)]


def _benchmark_folder(out: str | os.PathLike) -> Path:
    """``out`` as the benchmark's folder, filled run by run (completed runs are reused): a new
    folder, or one this package marked as a run folder; never a folder of the user's."""
    out = Path(out)
    if out.exists() or out.is_symlink():
        try:
            check_out(out, force=True)
        except AgentsError as exc:
            raise AgentsError(f"{exc} (the benchmark adds to a folder only when it wrote it)") from None
        return out
    check_out(out)
    out.mkdir(parents=True)
    (out / MARKER).write_text(json.dumps({"package": "flexsat_gym", "command": "benchmark"}) + "\n")
    return out


def run_benchmark(cfg: dict, out: str | os.PathLike, log=print) -> dict:
    """Train, evaluate and report as ``cfg`` (of :func:`load_benchmark_config`) says, into
    ``out``; returns the summary written to results.json."""
    out = _benchmark_folder(out)
    try:
        with locked(out):
            return _run_benchmark(cfg, out, log)
    except RunFolderError as exc:
        raise AgentsError(str(exc)) from None


def _run_benchmark(cfg: dict, out: Path, log) -> dict:
    (out / "runs").mkdir(exist_ok=True)
    (out / "eval").mkdir(exist_ok=True)
    jobs = _jobs(cfg, out)
    t0 = time.perf_counter()
    log(f"benchmark: {len(jobs)} training runs, {cfg['jobs']} at a time; hardware: {hardware()}")
    runs = _train_runs(cfg, jobs, out, log)
    results = _trained_results(cfg, jobs, runs, out, log)
    baselines, curve_baselines = _baseline_results(cfg, out, log)
    heldout = _heldout_results(cfg, results, baselines, out, log)
    opt = StatsOptions(**(cfg.get("statistics") or {}))
    summary = {"config": cfg, "hardware": hardware(), "code": git_state(), "wall_time_s": time.perf_counter() - t0,
               "results": results + baselines, "heldout_results": heldout, "curve_baselines": curve_baselines,
               "statistics": benchmark_statistics(results + baselines, heldout, opt)}
    plots = {env_id: learning_curves(out, env_id, cfg, curve_baselines.get(env_id, {})) for env_id in cfg["tasks"]}
    summary["plots"] = {k: str(v) for k, v in plots.items() if v}
    profiles = {env_id: performance_profile(summary["results"], env_id,
                                            out / f"performance_profile_{short_name(env_id)}.png", opt)
                for env_id in cfg["tasks"]}
    summary["profiles"] = {k: str(v) for k, v in profiles.items() if v}
    write_json(out / "results.json", summary)
    atomic_write_text(out / "results.md", markdown_table(summary, out))
    return summary


def _summary(m: dict) -> dict:
    """A results row's ``metrics``: what the table and the statistics read of an evaluation's
    metrics (with every episode's return and seed, the pairs of the paired differences)."""
    for k in ("privileged", "policy_ms_per_step"):
        if k not in m:
            raise AgentsError(f"evaluation of {m.get('policy')!r} on {m.get('env_id')}: its metrics have no {k!r} "
                              f"(flexsat_gym.agents.evaluate writes it)")
    out = {k: m[k] for k in ("mean_return", "std_return", "episodes", "mean_settling_time_s", "settled_fraction",
                             "rms_pointing_error_rad", "final_pointing_error_rad", "peak_root_strain",
                             "rms_torque_nm", "final_elastic_energy_j", "terminated_fraction", "privileged",
                             "policy_ms_per_step")}
    out["episode_seeds"] = [int(r["seed"]) for r in m["per_episode"]]
    out["episode_returns"] = [float(r["return"]) for r in m["per_episode"]]
    out["episode_scores"] = [r.get("normalized_score") for r in m["per_episode"]]
    for k in ("normalized_score", "zero_return", "oracle_return", "normalization_error",
              "oracle_solve_time_s_per_episode"):
        if k in m:
            out[k] = m[k]
    return out


def group(results: list[dict]) -> list[dict]:
    """Rows per (task, policy): trained policies aggregated over seeds."""
    rows: dict = {}
    for r in results:
        rows.setdefault((r["env_id"], r["policy"]), []).append(r)
    order = {e: i for i, e in enumerate(dict.fromkeys(r["env_id"] for r in results))}
    out = []
    for (env_id, pol), rs in sorted(rows.items(), key=lambda kv: order[kv[0][0]]):
        ms = [r["metrics"] for r in rs]
        rets = np.array([m["mean_return"] for m in ms])
        trained = rs[0]["seed"] is not None
        settle = [m["mean_settling_time_s"] for m in ms]
        settled = [s for s in settle if s is not None]
        scores = [m.get("normalized_score") for m in ms]
        ok = all(sc is not None for sc in scores)
        out.append({
            "env_id": env_id, "policy": pol, "trained": trained, "seeds": [r["seed"] for r in rs] if trained else [],
            "privileged": bool(ms[0].get("privileged")),
            "normalized_score": float(np.mean(scores)) if ok else None,
            "std_normalized_score": (float(np.std(scores)) if trained else None) if ok else None,
            "per_seed_normalized_score": [float(sc) for sc in scores] if ok and trained else [],
            "oracle_return": ms[0].get("oracle_return"), "zero_return": ms[0].get("zero_return"),
            "oracle_solve_time_s_per_episode": ms[0].get("oracle_solve_time_s_per_episode"),
            "mean_return": float(rets.mean()),
            "std_return": float(rets.std()) if trained else float(ms[0]["std_return"]),
            "per_seed_return": rets.tolist() if trained else [],
            "mean_settling_time_s": float(np.mean(settled)) if settled else None,
            "settled_fraction": float(np.mean([m["settled_fraction"] for m in ms])),
            "rms_pointing_error_rad": float(np.mean([m["rms_pointing_error_rad"] for m in ms])),
            "peak_root_strain": float(np.max([m["peak_root_strain"] for m in ms])),
            "rms_torque_nm": float(np.mean([m["rms_torque_nm"] for m in ms])),
            "timesteps": rs[0]["timesteps"], "wall_time_s": float(np.mean([r["wall_time_s"] for r in rs])),
        })
    return out


def markdown_table(summary: dict, out: Path) -> str:
    """results.md: how the benchmark was run, the leaderboard
    (:func:`~flexsat_gym.agents.leaderboard.leaderboard_table`), the detailed table, the plots."""
    cfg = summary["config"]
    ev, held = cfg["eval"], cfg.get("heldout")
    lines = [
        "# FlexSat benchmark", "",
        f"Hardware: {summary['hardware']}; torch single-threaded per training process; "
        f"{cfg['jobs']} training process(es) at a time; training wall time summed over runs "
        f"{sum(r['wall_time_s'] for r in summary['results']) / 60:.1f} min; this call's wall time "
        f"{summary['wall_time_s'] / 60:.1f} min (completed runs are reused). Config: `{cfg['source']}`. "
        f"Code: {summary.get('code') or '?'}.", "",
        f"Evaluation: {ev['episodes']} deterministic episodes per policy, seeds {ev['seed']}…"
        f"{ev['seed'] + ev['episodes'] - 1}" + (f"; learned policies and each task's fair bar also on the held-out "
                                               f"seeds {held['seed']}…{held['seed'] + held['episodes'] - 1}"
                                               if held else "") +
        f"; randomisation as the env id defines it. Training seeds {cfg['seeds']}.", "",
        "Score: 100 (R − R_zero) / (R_oracle − R_zero) on the same episodes (zero torque 0, the privileged "
        "oracle 100). Intervals: 95 % stratified bootstrap over training seeds (rliable) for the score and "
        "its IQM; the paired difference against the task's fair bar (the best classical controller on the "
        "env's own sensors) per episode, averaged over seeds, with a bootstrap interval over the episodes.", "",
        "## Leaderboard", "", leaderboard_table(summary), "## Details", "",
        "Trained policies: mean ± std over seeds of each seed's mean; baselines: mean ± std over the episodes. "
        f"Settling: pointing error < {np.degrees(cfg['settling']['pointing_tol_rad']):g}° and elastic energy < "
        f"{cfg['settling']['energy_tol_j']:g} J for the rest of the episode ('—': no episode settles).", "",
        *_detail_table(summary["results"]), ""]
    for kind, plots in (("learning curves", summary.get("plots", {})),
                        ("performance profile", summary.get("profiles", {}))):
        for env_id, p in plots.items():
            lines += [f"![{kind} {env_id}]({Path(p).relative_to(out)})", ""]
    return "\n".join(lines)


def _detail_table(results: list[dict]) -> list[str]:
    """The detailed table: score, return, settling, pointing, strain, torque, budget per row."""
    lines = ["| task | policy | score | return | settling [s] | settled | RMS pointing [deg] | "
             "peak root strain [µε] | RMS torque [N m] | budget [steps] | train wall [min] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in group(results):
        s, sc = r["mean_settling_time_s"], r.get("normalized_score")
        score = "—" if sc is None else (f"{sc:.1f} ± {r['std_normalized_score']:.1f}" if r["trained"] else f"{sc:.1f}")
        pol = r["policy"]
        if r.get("privileged"):
            t_ = r.get("oracle_solve_time_s_per_episode")
            pol = f"{pol} (privileged{f'; solve {t_:.0f} s/episode' if t_ else ''})"
        budget = f"{r['timesteps']} | {r['wall_time_s'] / 60:.1f}" if r["trained"] else "— | —"
        lines.append(
            f"| {short_name(r['env_id'])} | {pol} | {score} | {r['mean_return']:.1f} ± {r['std_return']:.1f} | "
            f"{'—' if s is None else f'{s:.2f}'} | {r['settled_fraction']:.0%} | "
            f"{np.degrees(r['rms_pointing_error_rad']):.4f} | {r['peak_root_strain'] * 1e6:.2f} | "
            f"{r['rms_torque_nm']:.3f} | {budget} |")
    return lines


#: dash patterns of the baselines' lines
_STYLES = [(0, (4, 2)), (0, (1, 1)), (0, (6, 2, 1, 2)), (0, (2, 3)), (0, (8, 3))]


def _curves(out: Path, env_id: str, cfg: dict) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(algo, steps, returns (seeds, points))`` of every algorithm with eval_log.csv files."""
    found = []
    for algo in cfg["algos"]:
        curves = []
        for seed in cfg["seeds"]:
            f = out / "runs" / f"{short_name(env_id)}_{algo}_s{seed}" / "eval_log.csv"
            if not f.exists():
                continue
            with open(f) as fh:
                rows = list(csv.DictReader(fh))
            if rows:
                curves.append((np.array([float(r["timesteps"]) for r in rows]),
                               np.array([float(r["mean_return"]) for r in rows])))
        if curves:
            n = min(len(cv[0]) for cv in curves)
            found.append((algo, curves[0][0][:n], np.stack([cv[1][:n] for cv in curves])))
    return found


def _plot_returns(ax, env_id: str, cfg: dict, curves: list, baselines: dict) -> list:
    """The left panel: returns against steps; returns ``(algo, colour, x, y)`` of each curve."""
    top, bottom = -np.inf, np.inf
    drawn = []
    for (algo, x, y), c in zip(curves, (f"C{i}" for i in range(10)), strict=False):
        ax.plot(x, y.mean(0), color=c, marker=".", ms=3, label=f"{algo} (mean of {len(y)} seeds, range shaded)")
        ax.fill_between(x, y.min(0), y.max(0), color=c, alpha=0.2)
        drawn.append((algo, c, x, y))
        top = max(top, float(y.max()))
        bottom = min(bottom, float(y.mean(0).min()))
    styles = itertools.cycle(_STYLES)      # more baselines than styles: they repeat
    for b, v in baselines.items():
        if b in PRIVILEGED_POLICIES:
            ax.axhline(v, color="k", ls="-", lw=1.5, label=f"{b} (privileged, = 100) ({v:.1f})")
        else:
            ax.axhline(v, color="0.35" if b != "zero" else "0.7", ls=next(styles), lw=1.2,
                       label=f"{b} baseline ({v:.1f})")
        top = max(top, v)
    ax.set_xscale("log")
    ax.set_xlabel("environment steps (log scale)")
    ax.set_ylabel("evaluation return (deterministic)")
    ax.set_title(f"{env_id}: learning curves ({cfg['train']['eval_episodes']} fixed evaluation episodes)",
                 fontsize=10)
    lo = min(baselines.values()) if baselines else None
    if lo is not None and lo < 0:
        span = max(top, lo) - lo
        ax.set_ylim(max(min(bottom, 1.5 * lo), 3.0 * lo), max(top, lo) + 0.1 * span + 1e-9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return drawn


def _plot_scores(az, drawn: list, baselines: dict, r0: float, r100: float) -> None:
    """The right panel: the normalised score on the same episodes, zoomed onto the top of the
    scale (the best classical controller and above)."""
    def score(v):
        return 100.0 * (np.asarray(v) - r0) / (r100 - r0)

    classical = [score(v) for b, v in baselines.items() if b not in PRIVILEGED_POLICIES and b != "zero"]
    best = max([c for c in classical if c < 100.0] or [90.0])
    for algo, c, x, y in drawn:
        az.plot(x, score(y.mean(0)), color=c, marker=".", ms=3, label=algo)
        az.fill_between(x, score(y.min(0)), score(y.max(0)), color=c, alpha=0.2)
    styles = itertools.cycle(_STYLES)      # more baselines than styles: they repeat
    for b, v in baselines.items():
        if b in PRIVILEGED_POLICIES:
            az.axhline(100.0, color="k", ls="-", lw=1.5, label=f"{b} (privileged) 100")
        else:
            az.axhline(float(score(v)), color="0.35" if b != "zero" else "0.7", ls=next(styles), lw=1.2,
                       label=f"{b} {float(score(v)):.1f}")
    az.set_ylim(best - 2.0 * (100.0 - best), 100.0 + 0.25 * (100.0 - best))
    az.set_xscale("log")
    az.set_xlabel("environment steps (log scale)")
    az.set_ylabel("normalised score (same episodes)")
    az.set_title("top of the scale: zero torque 0, oracle 100", fontsize=10)
    az.grid(True, alpha=0.3)
    az.legend(fontsize=7, loc="lower right")


def learning_curves(out: Path, env_id: str, cfg: dict, baselines: dict) -> Path | None:
    """learning_curves_<task>.png: the evaluation returns of every algorithm against steps (mean
    and range over seeds) with the baselines as lines, and, where the zero and oracle lines
    exist, the normalised score beside it; None when there is nothing to plot."""
    import matplotlib  # the train extra

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = _curves(out, env_id, cfg)
    if not curves and not baselines:
        return None
    r0 = baselines.get("zero")
    r100 = next((v for b, v in baselines.items() if b in PRIVILEGED_POLICIES), None)
    if r0 is not None and r100 is not None:
        fig, (ax, az) = plt.subplots(1, 2, figsize=(12.5, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    else:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
    drawn = _plot_returns(ax, env_id, cfg, curves, baselines)
    if r0 is not None and r100 is not None and r100 > r0:
        _plot_scores(az, drawn, baselines, r0, r100)
    fig.tight_layout()
    path = out / f"learning_curves_{short_name(env_id)}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
