"""The main job (``flexsat run``): on FlexSat-VibrationRateLimited-v0 (a benchmark task with
headroom: Vibration with actuator lag, a 0.5 N m/s rate limit and a 2-step delay, more initial
energy) train two learners with embedded defaults, for a budget that fits in fifteen minutes on
two CPU cores (two seeds each, two runs at a time) — PPO from scratch, and ARS (random search with
paired episodes, :mod:`.ars`) of a linear residual on the actuator-aware LQG that observes the
LQG's command and estimate — evaluate them against the classical baselines and the privileged
oracle, and write a short report (normalised table, learning curves, time histories, a rerun
recording); prints where the report is."""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexsat_gym.envs.warmup import warm_up

from .benchmark import group, markdown_table, run_benchmark, short_name
from .errors import AgentsError
from .evaluate import record
from .outputs import atomic_dir
from .policy_names import NON_PRIVILEGED_CLASSICAL, TRUE_STATE_BASELINES
from .progress import Interrupted

#: embedded defaults of the main job (their results: README "Results")
ENV_ID = "FlexSat-VibrationRateLimited-v0"
TIMESTEPS = 1_500_000
SEEDS = (0, 1)
EPISODES = 10
EVAL_SEED = 1000
#: PPO hyperparameters of the main job (the same as configs/hyperparams/ppo.yml's default)
#: (the batch-speed path: 256 envs of the native vector env per physics call, 4096 steps per update)
PPO = {
    "n_envs": 256, "policy": "MlpPolicy", "normalize": {"norm_obs": True, "norm_reward": True},
    "n_steps": 16, "batch_size": 1024, "n_epochs": 5, "gamma": 0.99, "gae_lambda": 0.95,
    "learning_rate": 3.0e-4, "clip_range": 0.2, "ent_coef": 0.0, "max_grad_norm": 0.5,
    "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.0, "activation_fn": "relu"},
}
#: the residual learner of the main job: ARS (agents.ars) of a linear residual on the LQG, observing
#: the LQG's command and estimate (as configs/benchmark.yaml's ars_residual_lqg)
ARS_NAME = "ars_residual_lqg"
ARS_TIMESTEPS = 18_432_000          # 120 iterations of 2 x 16 candidates x 8 paired 600-step episodes
ARS = {
    "n_envs": 1, "policy": "LinearPolicy", "normalize": False, "n_delta": 16, "n_top": 8,
    "n_eval_episodes": 8, "delta_std": 0.002, "learning_rate": 0.002, "zero_policy": True,
}
ARS_IO = {"residual": "lqg", "observe_base": True, "observe_estimate": True, "observe_sensors": False}
BASELINES = ("zero", "pd", "lqr", "lqg", "mpc")   # + the privileged oracle (always, as the 100)
#: what the main job trains and how long it takes (the command line's help says so)
LEARNERS = "PPO and an ARS residual on the LQG"
DURATION = "about 15 minutes on two CPU cores"


def config(timesteps: int = TIMESTEPS, seeds=SEEDS, episodes: int = EPISODES, residual: bool = False,
           jobs: int | None = None, ars_timesteps: int = ARS_TIMESTEPS) -> dict:
    """The benchmark config of the main job (see
    :func:`flexsat_gym.agents.benchmark.load_benchmark_config`); ``ars_timesteps`` 0 leaves the ARS
    residual out."""
    name = "ppo_residual_pd" if residual else "ppo"
    hp = {"residual": "pd", "action_scale": 0.2} if residual else {}
    if jobs is None:
        try:
            jobs = max(1, min(len(os.sched_getaffinity(0)), len(seeds)))
        except AttributeError:
            jobs = 1
    agents = {name: {"algo": "ppo", "hyperparams": hp, "eval_every": None}}
    budget = {name: int(timesteps)}
    if ars_timesteps > 0:
        agents[ARS_NAME] = {"algo": "ars", "hyperparams": dict(ARS_IO),
                            "eval_every": max(int(ars_timesteps) // 6, 1)}
        budget[ARS_NAME] = int(ars_timesteps)
    return {"tasks": {ENV_ID: {"timesteps": budget, "baselines": list(BASELINES)}},
            "algos": list(agents), "agents": agents,
            "seeds": list(seeds), "eval": {"episodes": int(episodes), "seed": EVAL_SEED},
            "train": {"eval_every": max(int(timesteps) // 20, 10_000), "eval_episodes": min(8, int(episodes)),
                      "checkpoint_every": 0},
            "settling": {"pointing_tol_rad": float(np.radians(0.01)), "energy_tol_j": 1e-2},
            "hyperparams": {"ppo": dict(PPO), "ars": dict(ARS)}, "jobs": int(jobs),
            "source": "embedded defaults (flexsat_gym.agents.main_job)",
            "hp_resolved": True}


@dataclass(frozen=True)
class MainJobSpec:
    """What :func:`main_job` runs: PPO's budget ``timesteps`` and the ARS residual's
    ``ars_timesteps`` (0: left out) per seed of ``seeds``, ``episodes`` evaluation episodes,
    ``residual``: PPO as a residual on PD; ``rerun``: a recording of the best policy; into ``out``
    (``force``: replace it)."""

    timesteps: int = TIMESTEPS
    ars_timesteps: int = ARS_TIMESTEPS
    episodes: int = EPISODES
    residual: bool = False
    rerun: bool = True
    seeds: tuple[int, ...] = SEEDS
    force: bool = False
    out: str | os.PathLike = "runs/main"

    def __post_init__(self) -> None:
        if self.timesteps < 1 or self.episodes < 1:
            raise AgentsError("--timesteps and --episodes: expected >= 1")
        if self.ars_timesteps < 0:
            raise AgentsError(f"--ars-timesteps: expected >= 0 (0: no ARS residual), found {self.ars_timesteps}")


def main_job(spec: MainJobSpec, log=print) -> Path:
    """Run the main job (train, evaluate, report) into ``spec.out``; returns the report's path."""
    out = Path(spec.out)
    if out.exists() and not spec.force:
        raise AgentsError(f"output folder {str(out)!r} exists; choose another --out or pass --force")
    cfg = config(spec.timesteps, spec.seeds, spec.episodes, spec.residual, ars_timesteps=spec.ars_timesteps)
    t0 = time.perf_counter()
    with atomic_dir(out, force=spec.force, command="run") as tmp:
        warm_up(log=log)    # compiled once here, not once per training process
        try:
            summary = run_benchmark(cfg, tmp, log=log)
        except Interrupted as exc:      # Ctrl-C: keep the trained runs, say where
            raise Interrupted(_keep_interrupted(tmp, out, str(exc))) from None
        names = cfg["algos"]
        best = min(summary["results"], key=lambda r: -r["metrics"]["mean_return"] if r["seed"] is not None
                   else float("inf"))
        rec = None
        if spec.rerun:
            try:
                rec = record(ENV_ID, str(Path(best["run"]) / "model.zip"), 1, EVAL_SEED, tmp / "recording.rrd")
            except Exception as exc:  # noqa: BLE001  (rerun missing: the report still stands)
                log(f"main job: no rerun recording ({exc})")
        report = _report(summary, group(summary["results"]), names, tmp, best, rec is not None,
                         time.perf_counter() - t0)
        (tmp / "report.md").write_text(report, encoding="utf-8")
        _relocate(tmp, out)
    return out / "report.md"


def _keep_interrupted(tmp: Path, out: Path, message: str) -> str:
    """Move an interrupted main job's folder to ``<out>-interrupted`` (or -2, -3, ...); returns
    the message with the new place."""
    keep, k = out.with_name(f"{out.name}-interrupted"), 1
    while keep.exists():
        k += 1
        keep = out.with_name(f"{out.name}-interrupted-{k}")
    shutil.rmtree(tmp / ".progress", ignore_errors=True)
    _relocate(tmp, keep)
    os.replace(tmp, keep)
    return message.replace(str(tmp), str(keep)) + "\n(`flexsat run` starts again from the beginning)"


def _relocate(tmp: Path, out: Path) -> None:
    """Run folders mention their temporary path; rewrite it to the final one."""
    for f in list(tmp.rglob("*.json")) + list(tmp.rglob("*.md")) + list(tmp.rglob("*.yaml")):
        s = f.read_text(encoding="utf-8")
        if str(tmp) in s:
            f.write_text(s.replace(str(tmp), str(out)), encoding="utf-8")


def _fmt_settle(r: dict) -> str:
    s = r["mean_settling_time_s"]
    return "never settles" if s is None else f"{s:.2f} s ({r['settled_fraction']:.0%} of episodes settle)"


def _score_lines(by: dict, names: list[str], stats: dict | None = None) -> list[str]:
    """The normalised scores of the baselines and of each learner against the task's fair bar
    (``stats``: the task's entry of results.json's ``statistics``)."""
    pd_, lqr, lqg, orc = by.get("pd"), by.get("lqr"), by.get("lqg"), by.get("oracle")
    lines = []
    if orc and lqr and pd_ and lqg and lqg.get("normalized_score") is not None:
        lines += [f"**Normalised score** (zero torque 0, privileged oracle 100 = {orc['mean_return']:.2f}; "
                  f"mean ± std over seeds): the actuator-aware LQG on the env's sensors "
                  f"{lqg['normalized_score']:.1f}, full-state LQR {lqr['normalized_score']:.1f}, "
                  f"PD {pd_['normalized_score']:.1f}.", ""]
    bar = (stats or {}).get("fair_bar")
    missing = [b for b in NON_PRIVILEGED_CLASSICAL if b not in TRUE_STATE_BASELINES and b not in by]
    for name in names:
        rl, vs = by.get(name), ((stats or {}).get("policies", {}).get(name) or {}).get("vs_bar")
        if not rl or rl.get("normalized_score") is None or not bar or not vs:
            continue
        sd = rl.get("std_normalized_score") or 0.0
        ci = f"95 % interval [{vs['ci'][0]:+.1f}, {vs['ci'][1]:+.1f}]" if vs["ci"] else vs["note"]
        verdict = {"above": "above it", "below": "below it", "tie": "not distinguishable from it"}[vs["verdict"]]
        lines += [f"- `{name}` {rl['normalized_score']:.1f} ± {sd:.1f} over seeds {rl['seeds']}: against the fair "
                  f"bar (`{bar['policy']}`, {bar['score']:.1f}, the best controller on the env's sensors run here) "
                  f"{vs['value']:+.1f} points per episode ({ci}): {verdict}."
                  + (f" Not run here: {', '.join(missing)}; docs/benchmark.md compares with every fair "
                     f"controller (MPC on the Kalman estimate scores higher on this task), so this is no win "
                     f"over classical control." if missing and vs["verdict"] == "above" else "")]
    lines.append("")
    return lines


def _return_lines(by: dict, names: list[str]) -> list[str]:
    """Each learner's return and settling against PD, LQR and LQG."""
    pd_, lqr, lqg = by.get("pd"), by.get("lqr"), by.get("lqg")
    lines = []
    for name in names:
        rl = by.get(name)
        if not (rl and pd_):
            continue
        verdict_r = "beats" if rl["mean_return"] > pd_["mean_return"] else "does not beat"
        rs, ps = rl["mean_settling_time_s"], pd_["mean_settling_time_s"]
        if rs is not None and (ps is None or rs < ps):
            verdict_s = "settles faster than"
        elif rs is None:
            verdict_s = "does not settle, unlike" if ps is not None else "does not settle, like"
        else:
            verdict_s = "settles slower than"
        lines += [f"**`{name}`** ({rl['timesteps']} steps per seed, seeds {rl['seeds']}) returns "
                  f"{rl['mean_return']:.2f} ± {rl['std_return']:.2f} (mean ± std over seeds) and {verdict_r} the "
                  f"rigid-body PD baseline ({pd_['mean_return']:.2f}) on return; it {verdict_s} PD "
                  f"(policy: {_fmt_settle(rl)}; PD: {_fmt_settle(pd_)})."]
        for b in (lqr, lqg):
            if b:
                rel = "above" if rl["mean_return"] > b["mean_return"] else "below"
                lines[-1] += f" It is {rel} {b['policy'].upper()} ({b['mean_return']:.2f}, {_fmt_settle(b)})."
        lines.append("")
    return lines


def _report(summary: dict, rows: list[dict], names: list[str], tmp: Path, best: dict, recorded: bool,
            wall: float) -> str:
    """report.md of the main job."""
    by = {r["policy"]: r for r in rows}
    lines = [f"# FlexSat main job: {', '.join(names)} on {ENV_ID}", "",
             f"Total wall time {wall / 60:.1f} min on {summary['hardware']}.", ""]
    lines += _score_lines(by, names, summary.get("statistics", {}).get("tasks", {}).get(ENV_ID))
    lines += _return_lines(by, names)
    lines += [markdown_table(summary, tmp).split("\n", 2)[2], ""]
    lines += ["## Time histories", "",
              f"Best seed (`{Path(best['run']).name}`) and the PD baseline on the evaluation episodes "
              f"(pointing error, root strain, torque):", "",
              f"![policy](eval/{Path(best['run']).name}/timeseries.png)", "",
              f"![pd](eval/{short_name(ENV_ID)}_pd/timeseries.png)", ""]
    if recorded:
        lines += [f"Rerun recording of the best seed's policy (episode seed {EVAL_SEED}): `recording.rrd` "
                  "(open it with `flexsat replay recording.rrd` from this report's folder).", ""]
    lines += ["Per-run folders: `runs/` (model.zip, vecnormalize.npz, config.yaml, eval_log.csv, TensorBoard logs), "
              "`eval/` (metrics.json, episodes.csv, plots). Reproduce: `flexsat run`; a longer benchmark: "
              "`flexsat benchmark --config configs/benchmark.yaml --out runs/benchmark`.", ""]
    return "\n".join(lines)
