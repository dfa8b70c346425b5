"""The benchmark's statistics (rliable, Agarwal et al. 2021): IQM and mean of normalised scores
with stratified-bootstrap intervals, paired differences against the best fair classical controller,
performance profiles.

Scores.  Each evaluation episode ``i`` has its own normalised score
``100 (R_i - R_zero,i) / (R_oracle,i - R_zero,i)`` against zero torque and the oracle on that same
episode (``metrics.episode_scores``, from the per-episode rows of ``flexsat evaluate``): zero torque
scores 0 and the oracle 100 on every episode, so an episode's difficulty does not enter the score,
and a difference of two policies on one episode is their difference of returns on that episode's
scale.  (A row's ``normalized_score``, of its mean returns, differs slightly from the mean of its
episode scores; the statistics use the episode scores throughout.)

The scores matrix of a learned policy on one task is training seeds (rliable's "runs") x
evaluation episodes (rliable's "tasks"): the episodes are fixed conditions every policy meets (the
same episode seeds), the training seeds are the random repetitions.  rliable's stratified bootstrap
resamples the seeds within each episode, so the interval says how much the aggregate would move
with other training seeds on these episodes; it needs at least two seeds (one seed gives no
interval, and the summary says so).  A deterministic classical controller is one run: no interval.

Fair bar.  The best fair classical controller of a task is the one with the highest mean episode score among
:data:`~flexsat_gym.agents.policy_names.NON_PRIVILEGED_CLASSICAL` (controllers on the env's own
sensors: pd, lqg, shaped and those the registry adds, such as mpc) present in the task, excluding any
row whose metrics say ``privileged`` (the oracle) and the full-state LQR (it reads the env's true
state: :data:`~flexsat_gym.agents.policy_names.TRUE_STATE_BASELINES`).  The headroom of a task is 100
minus the bar's score.  The paired difference of a learned policy is, per evaluation episode, its
score averaged over training seeds minus the bar's score on the same episode; its interval is a
percentile bootstrap over the episodes (``scipy.stats.bootstrap``).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import AgentsError
from .policy_names import NON_PRIVILEGED_CLASSICAL, TRUE_STATE_BASELINES

__all__ = ["StatsOptions", "FEW_SEEDS", "FEW_EPISODES", "check_rows", "episode_scores", "score_matrix",
           "interval_estimates", "paired_difference", "is_fair_classical", "fair_bar", "policy_kind",
           "benchmark_statistics", "performance_profile"]

#: what a learned row with fewer than two training seeds shows instead of an interval
FEW_SEEDS = "interval needs ≥ 2 seeds"
#: what a paired difference on a single episode shows instead of an interval
FEW_EPISODES = "interval needs ≥ 2 episodes"
#: keys every results row's ``metrics`` must hold (written by ``flexsat evaluate``)
ROW_METRICS = ("privileged", "policy_ms_per_step", "episode_seeds", "episode_scores", "normalized_score")


@dataclass(frozen=True)
class StatsOptions:
    """How the intervals are computed: ``reps`` bootstrap resamples, ``confidence`` (the interval's
    coverage, 0 < c < 1), ``seed`` of the resampling (same seed, same intervals)."""

    reps: int = 10_000
    confidence: float = 0.95
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.reps, bool) or not isinstance(self.reps, int) or self.reps < 100:
            raise AgentsError(f"statistics.reps: expected an integer >= 100, found {self.reps!r}")
        if isinstance(self.confidence, bool) or not isinstance(self.confidence, (int, float)) \
                or not 0.0 < float(self.confidence) < 1.0:
            raise AgentsError(f"statistics.confidence: expected a number in (0, 1), found {self.confidence!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise AgentsError(f"statistics.seed: expected an integer >= 0, found {self.seed!r}")


def check_rows(rows: list[dict], where: str = "results") -> None:
    """Every row has ``env_id``, ``policy``, ``seed``, ``run``, ``from_scratch`` and the metrics of
    :data:`ROW_METRICS`; an error names the row and the missing key."""
    for k, r in enumerate(rows):
        for key in ("env_id", "policy", "seed", "run", "from_scratch", "metrics"):
            if key not in r:
                raise AgentsError(f"{where}[{k}]: the row has no {key!r}")
        for key in ROW_METRICS:
            if key not in r["metrics"]:
                raise AgentsError(f"{where}[{k}] ({r['env_id']}, {r['policy']}): metrics has no {key!r} "
                                  f"(written by flexsat evaluate)")
        if not isinstance(r["metrics"]["privileged"], bool):
            raise AgentsError(f"{where}[{k}]: metrics.privileged: expected true or false, "
                              f"found {r['metrics']['privileged']!r}")


def episode_scores(metrics: dict) -> np.ndarray | None:
    """The normalised score of every episode of one evaluation (module docstring); None when an
    episode has none (the row's ``normalization_error`` says why)."""
    scores = metrics["episode_scores"]
    if any(s is None for s in scores):
        return None
    return np.asarray(scores, dtype=float)


def score_matrix(rows: list[dict]) -> np.ndarray | None:
    """Training seeds x episodes of the rows of one (task, policy) on one episode set; all rows
    must share their episode seeds.  None when a row has no normalised score."""
    seeds = [list(r["metrics"]["episode_seeds"]) for r in rows]
    if any(s != seeds[0] for s in seeds):
        raise AgentsError(f"{rows[0]['env_id']} {rows[0]['policy']}: the training seeds were evaluated on "
                          f"different episodes; the scores cannot be stacked")
    scores = [episode_scores(r["metrics"]) for r in rows]
    if any(s is None for s in scores):
        return None
    return np.stack(scores)


@contextlib.contextmanager
def _numpy_global_seed(seed: int):
    """rliable's bootstrap draws from numpy's global generator: seed it for the call, then restore
    the caller's state."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _estimate(value: float, ci) -> dict:
    return {"value": float(value), "ci": None if ci is None else [float(ci[0]), float(ci[1])]}


def interval_estimates(matrix: np.ndarray, opt: StatsOptions = StatsOptions()) -> dict:
    """IQM and mean of a scores matrix (runs x episodes) with rliable's stratified-bootstrap
    intervals: ``{"iqm": {"value", "ci"}, "mean": {...}, "n_seeds", "n_episodes", "note"}``.  With
    fewer than two runs ``ci`` is None and ``note`` is :data:`FEW_SEEDS`."""
    from rliable import library as rly
    from rliable import metrics

    matrix = np.asarray(matrix, dtype=float)
    n_seeds, n_episodes = matrix.shape

    def aggregates(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    out = {"n_seeds": int(n_seeds), "n_episodes": int(n_episodes), "note": None}
    if n_seeds < 2:
        iqm, mean = aggregates(matrix)
        return {**out, "iqm": _estimate(iqm, None), "mean": _estimate(mean, None), "note": FEW_SEEDS}
    with _numpy_global_seed(opt.seed):
        point, ci = rly.get_interval_estimates({"p": matrix}, aggregates, reps=opt.reps,
                                               confidence_interval_size=opt.confidence)
    return {**out, "iqm": _estimate(point["p"][0], ci["p"][:, 0]), "mean": _estimate(point["p"][1], ci["p"][:, 1])}


def paired_difference(learned: np.ndarray, bar: np.ndarray, opt: StatsOptions = StatsOptions()) -> dict:
    """Per episode: ``learned`` (runs x episodes) averaged over runs minus ``bar`` (episodes,) on the
    same episodes; the mean difference with a percentile-bootstrap interval over the episodes:
    ``{"value", "ci", "n_episodes", "verdict", "note"}`` (verdict ``above``/``below`` when the interval
    excludes 0, else ``tie``; one episode: no interval, ``note`` :data:`FEW_EPISODES`)."""
    from scipy import stats

    d = np.asarray(learned, dtype=float).mean(axis=0) - np.asarray(bar, dtype=float)
    if d.ndim != 1 or d.size < 1:
        raise AgentsError(f"paired difference: expected paired episodes, found shape {d.shape}")
    if d.size < 2:
        return {"value": float(d.mean()), "ci": None, "n_episodes": 1, "verdict": "tie", "note": FEW_EPISODES}
    if np.ptp(d) == 0.0:        # every episode the same difference: the interval is that point
        lo = hi = float(d[0])
    else:
        res = stats.bootstrap((d,), np.mean, n_resamples=opt.reps, confidence_level=opt.confidence,
                              method="percentile", rng=np.random.default_rng(opt.seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    verdict = "above" if lo > 0.0 else "below" if hi < 0.0 else "tie"
    return {"value": float(d.mean()), "ci": [lo, hi], "n_episodes": int(d.size), "verdict": verdict, "note": None}


def is_fair_classical(row: dict) -> bool:
    """A classical controller on the env's own sensors (module docstring)."""
    return (row["seed"] is None and row["policy"] in NON_PRIVILEGED_CLASSICAL
            and row["policy"] not in TRUE_STATE_BASELINES and not row["metrics"].get("privileged"))


def fair_bar(rows: list[dict]) -> tuple[str, float] | None:
    """``(policy, mean episode score)`` of the best fair classical controller among the rows of one
    task, or None when none has scores."""
    best = None
    for r in rows:
        sc = episode_scores(r["metrics"]) if is_fair_classical(r) else None
        if sc is not None and (best is None or sc.mean() > best[1]):
            best = (r["policy"], float(sc.mean()))
    return best


def policy_kind(row: dict) -> str:
    """``privileged``, ``true state`` (full-state LQR), ``classical``, ``from scratch`` or ``residual``."""
    if row["metrics"].get("privileged"):
        return "privileged"
    if row["seed"] is None:
        return "true state" if row["policy"] in TRUE_STATE_BASELINES else "classical"
    return "from scratch" if row["from_scratch"] else "residual"


def _grouped(rows: list[dict]) -> dict:
    """``{env id: {policy: [rows]}}`` in the order the rows come."""
    out: dict = {}
    for r in rows:
        out.setdefault(r["env_id"], {}).setdefault(r["policy"], []).append(r)
    return out


def _ms_per_step(rows: list[dict]) -> dict | None:
    ms = [r["metrics"]["policy_ms_per_step"] for r in rows]
    if any(m is None for m in ms):
        return None
    return {"mean": float(np.mean([m["mean"] for m in ms])), "max": float(np.max([m["max"] for m in ms]))}


def _policy_statistics(rows: list[dict], bar: np.ndarray | None, opt: StatsOptions) -> dict:
    """The statistics of one policy on one episode set; ``bar``: the fair bar's episode scores on
    the same episodes (None: no paired difference)."""
    r0, learned = rows[0], rows[0]["seed"] is not None
    seeds = r0["metrics"]["episode_seeds"]
    out = {"kind": policy_kind(r0), "privileged": bool(r0["metrics"]["privileged"]),
           "from_scratch": bool(r0["from_scratch"]), "policy_ms_per_step": _ms_per_step(rows),
           "seeds": [r["seed"] for r in rows] if learned else [],
           "episode_seeds": [int(seeds[0]), int(seeds[-1])] if seeds else []}
    m = score_matrix(rows)
    if m is None:
        return {**out, "n_seeds": len(rows) if learned else 0, "n_episodes": len(seeds), "iqm": None, "mean": None,
                "note": r0["metrics"].get("normalization_error") or "no normalised score"}
    if learned:
        out.update(interval_estimates(m, opt))
        if bar is not None:
            out["vs_bar"] = paired_difference(m, bar, opt)
        return out
    from rliable import metrics

    iqm = float(metrics.aggregate_iqm(m))
    return {**out, "n_seeds": 0, "n_episodes": int(m.shape[1]), "iqm": _estimate(iqm, None),
            "mean": _estimate(float(m.mean()), None), "note": None}


def _bar_scores(rows_by_policy: dict, policy: str | None) -> np.ndarray | None:
    if policy is None or policy not in rows_by_policy:
        return None
    m = score_matrix(rows_by_policy[policy])
    return None if m is None else m[0]


def _task_statistics(by_policy: dict, heldout: dict, opt: StatsOptions) -> dict:
    """One task: its fair bar and headroom, every policy on the evaluation episodes, and the learned
    policies (and the bar) on the held-out episodes."""
    bar = fair_bar([r for rs in by_policy.values() for r in rs])
    name = bar[0] if bar else None
    out = {"fair_bar": {"policy": bar[0], "score": bar[1]} if bar else None,
           "headroom": 100.0 - bar[1] if bar else None, "policies": {}}
    scores = _bar_scores(by_policy, name)
    for pol, rs in by_policy.items():
        out["policies"][pol] = _policy_statistics(rs, scores, opt)
    held_bar = _bar_scores(heldout, name)
    for pol, rs in heldout.items():
        if pol in out["policies"]:
            out["policies"][pol]["heldout"] = _policy_statistics(rs, held_bar, opt)
    return out


def benchmark_statistics(results: list[dict], heldout: list[dict] | None = None,
                         opt: StatsOptions = StatsOptions()) -> dict:
    """The ``statistics`` section of results.json: per task, the fair bar and headroom, and per
    policy IQM and mean of the normalised scores (intervals for learned policies), the paired
    difference against the bar, the numbers of seeds and episodes and, for learned policies, the same
    on the held-out episodes (``heldout``: rows evaluated there, same layout as ``results``)."""
    heldout = heldout or []
    check_rows(results, "results")
    check_rows(heldout, "heldout_results")
    held = _grouped(heldout)
    tasks = {env_id: _task_statistics(by_policy, held.get(env_id, {}), opt)
             for env_id, by_policy in _grouped(results).items()}
    return {"method": {"score": "per episode 100 (R_i - R_zero,i) / (R_oracle,i - R_zero,i)",
                       "matrix": "training seeds (runs) x evaluation episodes (tasks)",
                       "intervals": "rliable stratified bootstrap over seeds (IQM, mean); percentile bootstrap "
                                    "over episodes (paired difference)",
                       "fair_bar": "best mean score of the classical controllers on the env's sensors "
                                   f"({', '.join(b for b in NON_PRIVILEGED_CLASSICAL if b not in TRUE_STATE_BASELINES)}"
                                   "); not the true-state LQR nor the privileged oracle",
                       "reps": opt.reps, "confidence": opt.confidence, "seed": opt.seed},
            "tasks": tasks}


def performance_profile(results: list[dict], env_id: str, path: Path,
                        opt: StatsOptions = StatsOptions()) -> Path | None:
    """The performance profile of every policy of ``env_id`` (rliable: the fraction of seed x episode
    scores above each threshold, with stratified-bootstrap bands) saved to ``path``; None when no
    policy of the task has normalised scores."""
    import matplotlib  # the train extra

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library as rly
    from rliable import plot_utils

    check_rows(results)
    mats = {pol: score_matrix(rs) for pol, rs in _grouped(results).get(env_id, {}).items()}
    mats = {p: m for p, m in mats.items() if m is not None}
    if not mats:
        return None
    lo = min(float(m.min()) for m in mats.values())
    hi = max(max(float(m.max()) for m in mats.values()), 100.0)
    taus = np.linspace(lo - 1e-9, hi + 1e-9, 201)
    with _numpy_global_seed(opt.seed):
        prof, cis = rly.create_performance_profile(mats, taus, reps=max(opt.reps // 10, 100),
                                                   confidence_interval_size=opt.confidence)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    plot_utils.plot_performance_profiles(prof, taus, performance_profile_cis=cis, ax=ax,
                                         xlabel=r"normalised score $\tau$ (zero torque 0, oracle 100)",
                                         ylabel=r"fraction of seed x episode scores $> \tau$",
                                         labelsize="medium", ticklabelsize="small")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(f"{env_id}: performance profiles ({opt.confidence:.0%} bands over training seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
