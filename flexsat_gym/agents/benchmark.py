"""``flexsat benchmark``: algorithms x seeds x tasks, each with a step budget, plus every baseline;
a markdown table and learning-curve plots (what the README's results section shows)."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from flexsat_gym.util.resources import config_path

from .common import (
    ALGOS,
    BASELINE_POLICIES,
    PRIVILEGED_POLICIES,
    AgentsError,
    YamlFile,
    check_algo,
    check_env_id,
    git_state,
    hardware,
    suggest,
    to_plain,
    write_json,
)

DESCRIPTION = """\
Run the benchmark described by a YAML file (configs/benchmark.yaml):

  tasks:                         # env id -> settings
    FlexSat-Vibration-v0:
      timesteps: {ppo: 400000, sac: 30000}    # step budget per algorithm (or one number)
      baselines: [zero, pd, lqr, lqg]
  algos: [ppo, sac, td3]
  seeds: [0, 1]
  eval: {episodes: 10, seed: 1000}             # final evaluation of every policy
  train: {eval_every: 25000, eval_episodes: 8, checkpoint_every: 0}
  hyperparams: {ppo: {n_envs: 16}}             # overrides per algorithm (optional)
  jobs: 1                                      # training runs in parallel (processes)

Into --out: runs/<task>_<algo>_s<seed>/ (train run folders; an existing complete run is reused,
so an interrupted benchmark continues where it stopped), eval/<task>_<policy>[_s<seed>]/
(evaluate folders), results.md (the table: mean ± std over seeds for trained policies, over
episodes for the deterministic baselines; budget, training wall time and hardware stated),
results.json, and learning_curves_<task>.png (deterministic evaluation return vs. steps, mean
and range over seeds, with the baselines and the oracle on the same evaluation episodes as
lines).

Every task also gets the privileged oracle (flexsat_gym.control.oracle: optimal control of the
env's reward with each episode's true state, model and disturbances), evaluated on the same
episodes: it is the 100 of the normalised score (zero torque the 0), a reference that is never
ranked.  Each row shows its normalised score; each task its headroom, 100 minus the best score of
a non-privileged classical controller (pd, lqg, shaped; lqr reads the true state).

While it trains, every training run shows its steps, steps/s and ETA (redrawn in a terminal; a
line every 25 s otherwise). Ctrl-C stops the runs, each saving its model, and says what was kept.

example:
  flexsat benchmark --config configs/benchmark.yaml --out runs/benchmark
"""

_TOP = {"tasks", "algos", "agents", "seeds", "eval", "train", "hyperparams", "jobs", "settling"}
_TASK = {"timesteps", "baselines"}
_EVAL = {"episodes", "seed"}
_TRAIN = {"eval_every", "eval_episodes", "checkpoint_every"}
_SETTLING = {"pointing_tol_deg", "energy_tol_j"}


def load_config(path: str | os.PathLike) -> dict:
    """Read and check a benchmark file: unknown keys and bad values name the file and line."""
    f = YamlFile(config_path(path))   # configs/benchmark.yaml: also from an installed package
    d = f.data

    def unknown(keys, allowed, *where):
        for k in keys:
            if k not in allowed:
                raise AgentsError(f"{f.where(*where, k)}: {suggest(str(k), sorted(allowed), 'key')}")

    def need(cond, msg, *where):
        if not cond:
            raise AgentsError(f"{f.where(*where)}: {msg}")

    unknown(d, _TOP)
    need(isinstance(d.get("tasks"), dict) and d["tasks"], "tasks: expected a mapping of env ids", "tasks")
    agents_ = d.get("agents", d.get("algos", list(ALGOS)))
    key = "agents" if "agents" in d else "algos"
    need(isinstance(agents_, (list, dict)), f"{key}: expected a list of algorithms or a mapping name -> "
         f"{{algo, hyperparams, eval_every}}", key)
    if isinstance(agents_, list):
        agents_ = {str(a): {"algo": str(a)} for a in agents_}
    agents = {}
    for name, spec in agents_.items():
        spec = dict(spec or {})
        unknown(spec, {"algo", "hyperparams", "eval_every"}, key, name)
        try:
            algo = check_algo(str(spec.get("algo", name)))
        except AgentsError as exc:
            raise AgentsError(f"{f.where(key, name)}: {exc}") from None
        hpx = spec.get("hyperparams") or {}
        need(isinstance(hpx, dict), "hyperparams: expected a mapping", key, name, "hyperparams")
        agents[str(name)] = {"algo": algo, "hyperparams": dict(hpx), "eval_every": spec.get("eval_every")}
    algos = list(agents)
    seeds = d.get("seeds", [0])
    need(isinstance(seeds, list) and all(isinstance(s, int) for s in seeds) and seeds,
         "seeds: expected a list of integers", "seeds")
    tasks = {}
    for env_id, body in d["tasks"].items():
        try:
            check_env_id(str(env_id))
        except AgentsError as exc:
            raise AgentsError(f"{f.where('tasks', env_id)}: {exc}") from None
        body = body or {}
        need(isinstance(body, dict), "expected a mapping (timesteps, baselines)", "tasks", env_id)
        unknown(body, _TASK, "tasks", env_id)
        ts = body.get("timesteps", 100_000)
        if not isinstance(ts, dict):
            ts = {a: ts for a in algos}
        unknown(ts, set(algos), "tasks", env_id, "timesteps")
        for a, v in ts.items():
            need(isinstance(v, int) and v >= 0, f"timesteps.{a}: expected an integer >= 0, found {v!r}",
                 "tasks", env_id, "timesteps", a)
        bl = body.get("baselines", list(BASELINE_POLICIES))
        need(isinstance(bl, list), "baselines: expected a list", "tasks", env_id, "baselines")
        for b in bl:
            need(b in (*BASELINE_POLICIES, *PRIVILEGED_POLICIES), suggest(str(b), [*BASELINE_POLICIES, *PRIVILEGED_POLICIES], "baseline"), "tasks", env_id, "baselines")
        tasks[str(env_id)] = {"timesteps": {a: int(ts.get(a, 0)) for a in algos}, "baselines": list(bl)}
    ev = d.get("eval") or {}
    need(isinstance(ev, dict), "eval: expected a mapping", "eval")
    unknown(ev, _EVAL, "eval")
    tr = d.get("train") or {}
    need(isinstance(tr, dict), "train: expected a mapping", "train")
    unknown(tr, _TRAIN, "train")
    st = d.get("settling") or {}
    unknown(st, _SETTLING, "settling")
    hp = d.get("hyperparams") or {}
    need(isinstance(hp, dict), "hyperparams: expected a mapping algo -> overrides", "hyperparams")
    unknown(hp, set(ALGOS), "hyperparams")
    jobs = d.get("jobs", 1)
    need(isinstance(jobs, int) and jobs >= 1, "jobs: expected an integer >= 1", "jobs")
    return {"tasks": tasks, "algos": algos, "agents": agents, "seeds": seeds,
            "eval": {"episodes": int(ev.get("episodes", 10)), "seed": int(ev.get("seed", 1000))},
            "train": {"eval_every": int(tr.get("eval_every", 25_000)), "eval_episodes": int(tr.get("eval_episodes", 8)),
                      "checkpoint_every": int(tr.get("checkpoint_every", 0))},
            "settling": {"pointing_tol_rad": float(np.radians(st.get("pointing_tol_deg", 0.01))),
                         "energy_tol_j": float(st.get("energy_tol_j", 1e-2))},
            "hyperparams": {k: dict(v or {}) for k, v in hp.items()}, "jobs": jobs, "source": str(f.path)}


#: classical controllers that use only the env's sensors (the headroom is measured against them)
NON_PRIVILEGED_CLASSICAL = ("pd", "lqg", "shaped")


def _short(env_id: str) -> str:
    return env_id.replace("FlexSat-", "").replace("-v0", "").lower()


def _train_job(job: dict) -> dict:
    from .progress import exit_if_orphaned

    try:
        return _train_job_body(job)
    finally:
        exit_if_orphaned()      # the main process was killed: the run is saved, stop here


def _train_job_body(job: dict) -> dict:
    from .progress import stop_requested
    from .train import train

    run_dir = Path(job["out"])
    if (run_dir / "run.json").exists():
        import json

        r = json.loads((run_dir / "run.json").read_text())
        if r.get("status") == "completed" and r.get("timesteps") == job["timesteps"]:
            return {**r, "reused": True}
    pf = job.get("progress_file")
    if stop_requested(pf):    # Ctrl-C came before this run started
        return {"status": "not started", "out": str(run_dir)}
    try:
        if job.get("embedded"):   # the main job: hyperparameters given in full, no YAML files
            return train(job["env_id"], job["algo"], job["timesteps"], job["seed"], run_dir,
                         hp_resolved=job["hyperparams"], progress=False, force=True, quiet=True,
                         progress_file=pf, **job["train"])
        return train(job["env_id"], job["algo"], job["timesteps"], job["seed"], run_dir,
                     hyperparams=job["hyperparams"], progress=False, force=True, quiet=True, progress_file=pf,
                     **job["train"])
    except KeyboardInterrupt:   # stopped: train() saved the run folder with status "interrupted"
        return _interrupted_run(run_dir)


def _evaluate_job(job: tuple) -> dict:
    """One evaluation of the benchmark (a trained run or a baseline) into its eval folder."""
    from .evaluate import evaluate
    from .progress import exit_if_orphaned

    env_id, policy, episodes, seed, out, st = job
    try:
        return evaluate(env_id, policy, episodes, seed, out, pointing_tol=st["pointing_tol_rad"],
                        energy_tol=st["energy_tol_j"], force=True, progress=True)
    finally:
        exit_if_orphaned()


def _interrupted_run(run_dir: Path) -> dict:
    import json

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
    from .progress import Board, Interrupted, ignore_sigint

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
                import multiprocessing as mp
                from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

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


def run_benchmark(cfg: dict, out: str | os.PathLike, log=print) -> dict:
    from .evaluate import evaluate, reference_returns
    from .train import EVAL_SEED

    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    (out / "eval").mkdir(parents=True, exist_ok=True)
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
                             "out": str(out / "runs" / f"{_short(env_id)}_{name}_s{seed}"),
                             "hyperparams": {**cfg["hyperparams"].get(ag["algo"], {}), **ag["hyperparams"]},
                             "train": tr, "embedded": bool(cfg.get("hp_resolved"))})
    t0 = time.perf_counter()
    log(f"benchmark: {len(jobs)} training runs, {cfg['jobs']} at a time; hardware: {hardware()}")
    ray = cfg.get("backend", "local") == "ray"
    if ray:   # every training run and evaluation a Ray task (agents/backends.py)
        from .backends import ray_map

        runs = ray_map(_train_job, jobs, cfg.get("address"), log, "training run")
        if any(r.get("status") != "completed" for r in runs):
            from .progress import Interrupted

            raise Interrupted(_kept(jobs, {j["out"]: r for j, r in zip(jobs, runs, strict=True)}))
    else:
        runs = _train_all(jobs, cfg["jobs"], out / ".progress", log)
    ev, st = cfg["eval"], cfg["settling"]
    results = []
    evals = [(job["env_id"], str(Path(job["out"]) / "model.zip"), ev["episodes"], ev["seed"],
              str(out / "eval" / Path(job["out"]).name), st) for job in jobs]
    ms = ray_map(_evaluate_job, evals, cfg.get("address"), log, "evaluation") if ray else None
    for k, (job, r) in enumerate(zip(jobs, runs, strict=True)):
        name = Path(job["out"]).name
        m = ms[k] if ray else _evaluate_job(evals[k])
        results.append({"env_id": job["env_id"], "policy": job["agent"], "algo": job["algo"], "seed": job["seed"],
                        "timesteps": job["timesteps"], "wall_time_s": r["wall_time_s"], "metrics": _summary(m),
                        "run": job["out"]})
        log(f"  evaluated {name}: return {m['mean_return']:.2f}")
    curve_baselines: dict = {}

    def refs(t):   # the baselines, then the privileged oracle (always: the 100 of the score)
        return [b for b in t["baselines"] if b not in PRIVILEGED_POLICIES] + list(PRIVILEGED_POLICIES)

    bevals = [(env_id, b, ev["episodes"], ev["seed"], str(out / "eval" / f"{_short(env_id)}_{b}"), st)
              for env_id, t in cfg["tasks"].items() for b in refs(t)]
    bms = iter(ray_map(_evaluate_job, bevals, cfg.get("address"), log, "evaluation") if ray
               else (_evaluate_job(j) for j in bevals))
    for env_id, t in cfg["tasks"].items():
        for b in refs(t):
            m = next(bms)
            results.append({"env_id": env_id, "policy": b, "seed": None, "timesteps": 0,
                            "wall_time_s": 0.0, "metrics": _summary(m)})
            n_curve = cfg["train"]["eval_episodes"]
            if b in PRIVILEGED_POLICIES:    # the oracle's returns are cached per episode seed
                curve = float(np.mean(reference_returns(env_id, n_curve, EVAL_SEED, log=log)[1]))
            else:
                curve = evaluate(env_id, b, n_curve, EVAL_SEED, normalize=False)["mean_return"]
            curve_baselines.setdefault(env_id, {})[b] = curve
            score = m.get("normalized_score")
            log(f"  evaluated {env_id} {b}: return {m['mean_return']:.2f}"
                + (f", normalised score {score:.1f}" if score is not None else ""))
    summary = {"config": cfg, "hardware": hardware(), "code": git_state(), "wall_time_s": time.perf_counter() - t0,
               "results": results, "curve_baselines": curve_baselines}
    plots = {env_id: learning_curves(out, env_id, cfg, curve_baselines.get(env_id, {})) for env_id in cfg["tasks"]}
    summary["plots"] = {k: str(v) for k, v in plots.items() if v}
    write_json(out / "results.json", summary)
    tmp = out / ".results.md.partial"
    tmp.write_text(markdown_table(summary, out), encoding="utf-8")
    os.replace(tmp, out / "results.md")
    return summary


def _summary(m: dict) -> dict:
    out = {k: m[k] for k in ("mean_return", "std_return", "episodes", "mean_settling_time_s", "settled_fraction",
                             "rms_pointing_error_rad", "final_pointing_error_rad", "peak_root_strain",
                             "rms_torque_nm", "final_elastic_energy_j", "terminated_fraction")}
    for k in ("normalized_score", "zero_return", "oracle_return", "normalization_error", "privileged",
              "oracle_solve_time_s_per_episode"):
        if k in m:
            out[k] = m[k]
    return out


def headroom(rows: list[dict]) -> dict:
    """{env id: (headroom, best non-privileged classical policy)}: 100 minus the best normalised
    score of :data:`NON_PRIVILEGED_CLASSICAL` among ``rows`` (of :func:`group`)."""
    out: dict = {}
    for r in rows:
        if r["policy"] in NON_PRIVILEGED_CLASSICAL and r.get("normalized_score") is not None:
            best = out.get(r["env_id"])
            if best is None or 100.0 - r["normalized_score"] < best[0]:
                out[r["env_id"]] = (100.0 - r["normalized_score"], r["policy"])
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
    cfg = summary["config"]
    ev, st = cfg["eval"], cfg["settling"]
    lines = [
        "# FlexSat benchmark", "",
        f"Hardware: {summary['hardware']}; torch single-threaded per training process; "
        f"{cfg['jobs']} training process(es) at a time; training wall time summed over runs "
        f"{sum(r['wall_time_s'] for r in summary['results']) / 60:.1f} min; this call's wall time "
        f"{summary['wall_time_s'] / 60:.1f} min (completed runs are reused). Config: `{cfg['source']}`. "
        f"Code: {summary.get('code') or '?'}.", "",
        f"Evaluation: {ev['episodes']} deterministic episodes per policy, seeds {ev['seed']}…"
        f"{ev['seed'] + ev['episodes'] - 1}, randomisation as the env id defines it (on only for the *Randomized ids). Trained policies: mean ± std over training seeds "
        f"{cfg['seeds']} of each seed's mean return; baselines (deterministic controllers): mean ± std over the "
        f"episodes. Settling: pointing error < {np.degrees(st['pointing_tol_rad']):g}° and elastic energy < "
        f"{st['energy_tol_j']:g} J for the rest of the episode; the mean is over the episodes that settle "
        f"('settled' is the fraction that does; '—' none does).", "",
        "Score: the normalised score 100 (R − R_zero) / (R_oracle − R_zero) of the mean returns on the same "
        "episodes (zero torque = 0, the privileged oracle = 100; trained policies: mean ± std over seeds). "
        "The oracle knows each episode's true state, model and disturbances: a reference, not a controller. "
        "Headroom: 100 − the best score of a classical controller on the env's own sensors (pd, lqg, shaped; "
        "lqr reads the true state).", "",
        "| task | policy | score | return | settling [s] | settled | RMS pointing [deg] | peak root strain [µε] | "
        "RMS torque [N m] | budget [steps] | train wall [min] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows = group(summary["results"])
    for r in rows:
        s = r["mean_settling_time_s"]
        sc = r.get("normalized_score")
        score = "—" if sc is None else (f"{sc:.1f} ± {r['std_normalized_score']:.1f}" if r["trained"] else f"{sc:.1f}")
        pol = r["policy"]
        if r.get("privileged"):
            t_ = r.get("oracle_solve_time_s_per_episode")
            pol = f"{pol} (privileged{f'; solve {t_:.0f} s/episode' if t_ else ''})"
        lines.append(
            f"| {_short(r['env_id'])} | {pol} | {score} | {r['mean_return']:.1f} ± {r['std_return']:.1f} | "
            f"{'—' if s is None else f'{s:.2f}'} | {r['settled_fraction']:.0%} | "
            f"{np.degrees(r['rms_pointing_error_rad']):.4f} | {r['peak_root_strain'] * 1e6:.2f} | "
            f"{r['rms_torque_nm']:.3f} | {r['timesteps'] if r['trained'] else '—'} | "
            f"{r['wall_time_s'] / 60:.1f} |" if r["trained"] else
            f"| {_short(r['env_id'])} | {pol} | {score} | {r['mean_return']:.1f} ± {r['std_return']:.1f} | "
            f"{'—' if s is None else f'{s:.2f}'} | {r['settled_fraction']:.0%} | "
            f"{np.degrees(r['rms_pointing_error_rad']):.4f} | {r['peak_root_strain'] * 1e6:.2f} | "
            f"{r['rms_torque_nm']:.3f} | — | — |")
    lines.append("")
    for env_id, (h, best) in headroom(rows).items():
        lines.append(f"Headroom of {env_id}: {h:.1f} (best classical on sensors: {best}).")
    lines.append("")
    for env_id, p in summary.get("plots", {}).items():
        lines += [f"![learning curves {env_id}]({Path(p).relative_to(out)})", ""]
    return "\n".join(lines)


def learning_curves(out: Path, env_id: str, cfg: dict, baselines: dict) -> Path | None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # right panel, where the zero and oracle lines exist: the normalised score on the same
    # episodes, zoomed onto the top of the scale (the best classical controller and above)
    zoom = "zero" in baselines and any(b in PRIVILEGED_POLICIES for b in baselines)
    if zoom:
        fig, (ax, az) = plt.subplots(1, 2, figsize=(12.5, 4.5), gridspec_kw={"width_ratios": [3, 2]})
        r0 = baselines["zero"]
        r100 = next(v for b, v in baselines.items() if b in PRIVILEGED_POLICIES)
        zoom = r100 > r0
    else:
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
    any_curve, top, bottom = False, -np.inf, np.inf
    zoom_curves = []
    colors = iter(f"C{i}" for i in range(10))
    for algo in cfg["algos"]:
        curves = []
        for seed in cfg["seeds"]:
            f = out / "runs" / f"{_short(env_id)}_{algo}_s{seed}" / "eval_log.csv"
            if not f.exists():
                continue
            with open(f) as fh:
                rows = list(csv.DictReader(fh))
            if rows:
                curves.append((np.array([float(r["timesteps"]) for r in rows]),
                               np.array([float(r["mean_return"]) for r in rows])))
        if not curves:
            continue
        any_curve = True
        c = next(colors)
        n = min(len(cv[0]) for cv in curves)
        x = curves[0][0][:n]
        y = np.stack([cv[1][:n] for cv in curves])
        ax.plot(x, y.mean(0), color=c, marker=".", ms=3, label=f"{algo} (mean of {len(curves)} seeds, range shaded)")
        ax.fill_between(x, y.min(0), y.max(0), color=c, alpha=0.2)
        zoom_curves.append((algo, c, x, y))
        top = max(top, float(y.max()))
        bottom = min(bottom, float(y.mean(0).min()))
    styles = iter([(0, (4, 2)), (0, (1, 1)), (0, (6, 2, 1, 2)), (0, (2, 3)), (0, (8, 3))])
    for b, v in baselines.items():
        if b in PRIVILEGED_POLICIES:
            ax.axhline(v, color="k", ls="-", lw=1.5, label=f"{b} (privileged, = 100) ({v:.1f})")
        else:
            ax.axhline(v, color="0.35" if b != "zero" else "0.7", ls=next(styles), lw=1.2,
                       label=f"{b} baseline ({v:.1f})")
        top = max(top, v)
    if not any_curve and not baselines:
        plt.close(fig)
        return None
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
    if zoom:
        def score(v):
            return 100.0 * (np.asarray(v) - r0) / (r100 - r0)

        classical = [score(v) for b, v in baselines.items() if b not in PRIVILEGED_POLICIES and b != "zero"]
        best = max([c for c in classical if c < 100.0] or [90.0])
        for algo, c, x, y in zoom_curves:
            az.plot(x, score(y.mean(0)), color=c, marker=".", ms=3, label=algo)
            az.fill_between(x, score(y.min(0)), score(y.max(0)), color=c, alpha=0.2)
        styles = iter([(0, (4, 2)), (0, (1, 1)), (0, (6, 2, 1, 2)), (0, (2, 3)), (0, (8, 3))])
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
    fig.tight_layout()
    path = out / f"learning_curves_{_short(env_id)}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default="configs/benchmark.yaml", metavar="YAML",
                   help="the benchmark file (default configs/benchmark.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (existing complete runs are reused)")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help="local: worker processes on this machine (default); ray: every training run and "
                        "evaluation a Ray task, on this machine or the cluster of --address / RAY_ADDRESS "
                        "(needs the ray extra; see flexsat_gym.agents.backends)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --backend ray: an existing Ray cluster (e.g. HEAD:6379 or ray://HEAD:10001; "
                        "default RAY_ADDRESS, else Ray starts here)")


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    if args.address and args.backend != "ray":
        raise AgentsError("--address: only with --backend ray")
    cfg = {**cfg, "backend": args.backend, "address": args.address}
    s = run_benchmark(cfg, args.out)
    print(f"benchmark done in {s['wall_time_s'] / 60:.1f} min: {Path(args.out) / 'results.md'}")
    return 0




__all__ = ["load_config", "run_benchmark", "markdown_table", "group", "headroom", "to_plain",
           "NON_PRIVILEGED_CLASSICAL"]
