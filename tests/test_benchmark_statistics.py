"""The benchmark's statistics (flexsat_gym.agents.statistics) and leaderboard on results rows built
here with known answers: IQM of a known matrix, paired differences of constant offsets, the fair
bar without privileged controllers, fewer than two seeds, the config's checks."""

import numpy as np
import pytest

pytest.importorskip("rliable", reason="the statistics need the 'train' extra (rliable)")

from flexsat_gym.agents.errors import AgentsError  # noqa: E402
from flexsat_gym.agents.leaderboard import leaderboard_table  # noqa: E402
from flexsat_gym.agents.policy_names import NON_PRIVILEGED_CLASSICAL  # noqa: E402
from flexsat_gym.agents.statistics import (  # noqa: E402
    FEW_SEEDS,
    StatsOptions,
    benchmark_statistics,
    check_rows,
    episode_scores,
    fair_bar,
    interval_estimates,
    paired_difference,
    performance_profile,
)

OPT = StatsOptions(reps=400, seed=3)
ENV = "FlexSat-VibrationRateLimited-v0"


def row(policy, seed, scores, privileged=False, from_scratch=False, first=1000, env=ENV):
    """A results row whose episodes have the normalised ``scores``."""
    scores = np.asarray(scores, dtype=float)
    return {"env_id": env, "policy": policy, "seed": seed, "run": None if seed is None else f"runs/{policy}_s{seed}",
            "from_scratch": from_scratch,
            "metrics": {"privileged": privileged, "policy_ms_per_step": {"mean": 0.5, "max": 2.0},
                        "episode_scores": scores.tolist(), "episode_seeds": list(range(first, first + len(scores))),
                        "normalized_score": float(scores.mean())}}


def test_episode_scores_are_the_rows_or_none():
    r = row("lqg", None, [90.0, 95.0, 100.0])
    np.testing.assert_allclose(episode_scores(r["metrics"]), [90.0, 95.0, 100.0], atol=1e-12)
    assert episode_scores({**r["metrics"], "episode_scores": [90.0, None, 100.0]}) is None


def test_iqm_and_mean_of_a_known_matrix():
    """8 scores 0..6 and 100: IQM = mean(2, 3, 4, 5) = 3.5 (the outlier trimmed), mean 15.125."""
    m = np.array([[0.0, 1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 100.0]])
    est = interval_estimates(m, OPT)
    assert est["iqm"]["value"] == pytest.approx(3.5, abs=1e-12)
    assert est["mean"]["value"] == pytest.approx(15.125, abs=1e-12)
    lo, hi = est["mean"]["ci"]
    assert lo < est["mean"]["value"] < hi and est["n_seeds"] == 2 and est["n_episodes"] == 4
    assert est["note"] is None


def test_intervals_cover_the_population_mean_and_repeat_with_the_seed():
    rng = np.random.default_rng(0)
    m = 90.0 + rng.normal(0.0, 1.0, size=(5, 1)) + rng.normal(0.0, 0.2, size=(5, 20))
    a, b = interval_estimates(m, OPT), interval_estimates(m, OPT)
    assert a == b                                     # same seed, same interval
    lo, hi = a["mean"]["ci"]
    assert lo < m.mean() < hi and 0.05 < hi - lo < 5.0
    assert np.random.get_state()[1][0] == np.random.get_state()[1][0]   # the global state is restored


def test_fewer_than_two_seeds_gives_no_interval_and_says_so():
    est = interval_estimates(np.array([[90.0, 91.0, 92.0, 93.0]]), OPT)
    assert est["mean"]["ci"] is None and est["iqm"]["ci"] is None and est["note"] == FEW_SEEDS
    assert est["mean"]["value"] == pytest.approx(91.5, abs=1e-12)


def test_paired_difference_of_a_constant_offset_excludes_zero():
    bar = np.linspace(80.0, 99.0, 20)                       # episodes of very different difficulty
    learned = np.stack([bar + 2.0 + s for s in (-0.5, 0.0, 0.5)])   # seed offsets average to 0
    d = paired_difference(learned, bar, OPT)
    assert d["value"] == pytest.approx(2.0, abs=1e-12) and d["ci"] == pytest.approx([2.0, 2.0], abs=1e-12)
    assert d["verdict"] == "above" and d["n_episodes"] == 20
    rng = np.random.default_rng(1)
    noisy = paired_difference(learned + rng.normal(0.0, 0.3, learned.shape), bar, OPT)
    assert noisy["ci"][0] > 0.0 and noisy["ci"][0] < 2.0 < noisy["ci"][1]
    below = paired_difference(bar[None] - 1.0 + rng.normal(0.0, 0.3, (1, 20)), bar, OPT)
    assert below["verdict"] == "below" and below["ci"][1] < 0.0


def test_paired_difference_of_noise_alone_is_a_tie():
    rng = np.random.default_rng(2)
    bar = np.linspace(80.0, 99.0, 20)
    d = paired_difference((bar + rng.normal(0.0, 1.0, 20))[None], bar, OPT)
    assert d["verdict"] == "tie" and d["ci"][0] < 0.0 < d["ci"][1]


def test_fair_bar_leaves_out_the_true_state_lqr_and_the_privileged():
    rows = [row("pd", None, [50.0] * 4), row("lqg", None, [90.0] * 4), row("lqr", None, [99.0] * 4),
            row("oracle", None, [100.0] * 4, privileged=True),
            row("shaped", None, [97.0] * 4, privileged=True)]     # a row marked privileged: never the bar
    assert fair_bar(rows) == ("lqg", pytest.approx(90.0))
    assert fair_bar(rows[2:4]) is None


def _task(ars=(95.8, 95.7, 95.9, 95.8, 95.8), bar_policy="lqg", bar=92.2, eps=20):
    rows = [row("ars_residual_lqg", s, np.full(eps, v)) for s, v in enumerate(ars)]
    rows += [row("ppo", 0, np.linspace(-200.0, 10.0, eps), from_scratch=True),
             row("zero", None, np.zeros(eps)), row("pd", None, np.full(eps, -102.2)),
             row("lqr", None, np.full(eps, 92.3)), row(bar_policy, None, np.linspace(bar - 1, bar + 1, eps)),
             row("oracle", None, np.full(eps, 100.0), privileged=True)]
    held = [{**r, "metrics": row(r["policy"], r["seed"], np.full(eps, 95.0), first=2000)["metrics"]}
            for r in rows if r["policy"] in ("ars_residual_lqg", bar_policy)]
    return rows, held


def test_statistics_section_and_leaderboard_of_a_task():
    rows, held = _task()
    st = benchmark_statistics(rows, held, OPT)["tasks"][ENV]
    assert st["fair_bar"] == {"policy": "lqg", "score": pytest.approx(92.2)}
    assert st["headroom"] == pytest.approx(7.8)
    ars = st["policies"]["ars_residual_lqg"]
    assert ars["n_seeds"] == 5 and ars["n_episodes"] == 20 and ars["kind"] == "residual"
    assert ars["mean"]["value"] == pytest.approx(95.8, abs=1e-9)
    assert ars["vs_bar"]["value"] == pytest.approx(3.6, abs=1e-9) and ars["vs_bar"]["verdict"] == "above"
    assert ars["heldout"]["episode_seeds"] == [2000, 2019] and ars["heldout"]["vs_bar"]["verdict"] == "tie"
    assert st["policies"]["ppo"]["note"] == FEW_SEEDS and st["policies"]["ppo"]["kind"] == "from scratch"
    assert st["policies"]["lqr"]["kind"] == "true state" and "vs_bar" not in st["policies"]["lqg"]
    md = leaderboard_table({"statistics": benchmark_statistics(rows, held, OPT)})
    line = next(x for x in md.splitlines() if "`ars_residual_lqg`" in x)
    lo, hi = ars["mean"]["ci"]
    assert 95.7 <= lo < 95.8 < hi <= 95.9          # the seeds' spread, 95.7 ... 95.9
    lo, hi = ars["vs_bar"]["ci"]
    assert 3.0 < lo < 3.6 < hi < 4.2               # the bar's spread over episodes, 91.2 ... 93.2
    assert f"| 95.8 [{ars['mean']['ci'][0]:.1f}, " in line and "| 5 × 20 |" in line
    assert f"+3.6 [{lo:+.1f}, {hi:+.1f}] above" in line
    assert "interval needs ≥ 2 seeds" in next(x for x in md.splitlines() if "`ppo`" in x)
    assert "classical, **fair bar**" in next(x for x in md.splitlines() if "`lqg`" in x)
    assert "fair bar `lqg` 92.2, headroom 7.8" in md


@pytest.mark.skipif("mpc" not in NON_PRIVILEGED_CLASSICAL, reason="the registry has no mpc baseline")
def test_mpc_on_the_estimate_takes_the_win_away():
    """VibrationRateLimited as measured: the ARS residual 95.8 is above the LQG (92.2) but MPC on
    the Kalman estimate (99.9) is the fair bar, and the leaderboard says the residual is below."""
    rows, held = _task(bar_policy="mpc", bar=99.9)
    rows.append(row("lqg", None, np.full(20, 92.2)))
    st = benchmark_statistics(rows, held, OPT)["tasks"][ENV]
    assert st["fair_bar"]["policy"] == "mpc" and st["headroom"] == pytest.approx(0.1)
    assert st["policies"]["ars_residual_lqg"]["vs_bar"]["verdict"] == "below"
    md = leaderboard_table({"statistics": benchmark_statistics(rows, held, OPT)})
    assert "above" not in next(x for x in md.splitlines() if "`ars_residual_lqg`" in x)


def test_rows_without_what_evaluate_writes_are_refused():
    r = row("lqg", None, [90.0, 91.0])
    del r["metrics"]["policy_ms_per_step"]
    with pytest.raises(AgentsError, match=r"results\[0\] \(.*lqg\): metrics has no 'policy_ms_per_step'"):
        check_rows([r])
    r = row("lqg", None, [90.0, 91.0])
    del r["from_scratch"]
    with pytest.raises(AgentsError, match="no 'from_scratch'"):
        benchmark_statistics([r], opt=OPT)
    with pytest.raises(AgentsError, match="different episodes"):
        benchmark_statistics([row("ppo", 0, [1.0, 2.0]), row("ppo", 1, [1.0, 2.0], first=5)], opt=OPT)


@pytest.mark.parametrize("kw,field", [({"reps": 10}, "statistics.reps"), ({"confidence": 1.0}, "statistics.confidence"),
                                      ({"seed": -1}, "statistics.seed")])
def test_stats_options_name_the_bad_field(kw, field):
    with pytest.raises(AgentsError, match=field):
        StatsOptions(**kw)


def test_performance_profile_is_written(tmp_path):
    rows, _ = _task(eps=6)
    p = performance_profile(rows, ENV, tmp_path / "profile.png", OPT)
    assert p == tmp_path / "profile.png" and p.stat().st_size > 10_000
    assert performance_profile(rows, "FlexSat-Slew-v0", tmp_path / "none.png", OPT) is None


def test_paired_difference_on_one_episode_has_no_interval():
    from flexsat_gym.agents.statistics import FEW_EPISODES

    d = paired_difference(np.array([[95.0], [96.0]]), np.array([92.0]), OPT)
    assert d["value"] == pytest.approx(3.5) and d["ci"] is None and d["note"] == FEW_EPISODES
    assert d["verdict"] == "tie"


BASE = "agents: [ppo]\nseeds: [0]\ntasks:\n  FlexSat-Vibration-v0: {timesteps: 10}\n"


@pytest.mark.parametrize("extra,match", [
    ("eval: {episodes: 20, seed: 1000}\nheldout: {episodes: 5, seed: 1010}\n", r":6: heldout: .*overlap.*1000\.\.1019"),
    ("eval: {episodes: 0}\n", r":5: eval.episodes: expected an integer >= 1, found 0"),
    ("heldout: {episodes: 3, seed: -1}\n", r":5: heldout.seed: expected an integer >= 0, found -1"),
    ("heldout: {episode: 3}\n", r":5: .*did you mean 'episodes'"),
    ("statistics: {reps: 5}\n", r":5: statistics.reps: expected an integer >= 100, found 5"),
    ("tasks2: 1\n", r"did you mean 'tasks'"),
])
def test_benchmark_config_checks_the_evaluation_sections(tmp_path, extra, match):
    from flexsat_gym.agents.benchmark import load_benchmark_config

    f = tmp_path / "bench.yaml"
    f.write_text(BASE + extra)
    with pytest.raises(AgentsError, match=match):
        load_benchmark_config(f)


def test_benchmark_config_validates_baselines_against_the_registry(tmp_path):
    from flexsat_gym.agents.benchmark import load_benchmark_config
    from flexsat_gym.agents.policy_names import BASELINE_POLICIES, PRIVILEGED_POLICIES

    f = tmp_path / "bench.yaml"
    task = "agents: [ppo]\nseeds: [0]\ntasks:\n  FlexSat-Vibration-v0:\n    baselines: [{}]\n"
    f.write_text(task.format(", ".join(BASELINE_POLICIES + PRIVILEGED_POLICIES)))
    cfg = load_benchmark_config(f)
    assert cfg["tasks"]["FlexSat-Vibration-v0"]["baselines"] == list(BASELINE_POLICIES + PRIVILEGED_POLICIES)
    assert cfg["eval"] == {"episodes": 20, "seed": 1000} and cfg["heldout"] is None
    f.write_text(task.format("pd, mpcc"))
    with pytest.raises(AgentsError, match="unknown baseline 'mpcc'"):
        load_benchmark_config(f)


def test_repository_benchmark_config_has_the_statistics_settings():
    from pathlib import Path

    from flexsat_gym.agents.benchmark import load_benchmark_config

    cfg = load_benchmark_config(Path(__file__).resolve().parents[1] / "configs" / "benchmark.yaml")
    assert cfg["seeds"] == [0, 1, 2, 3, 4]
    assert cfg["eval"] == {"episodes": 20, "seed": 1000} and cfg["heldout"] == {"episodes": 20, "seed": 2000}
    assert cfg["statistics"] == {"reps": 10000, "confidence": 0.95, "seed": 0}


def test_learning_curves_with_more_baselines_than_line_styles(tmp_path):
    """A task with six classical baselines and the oracle (FlexSat-Slew-v0's list) draws its
    learning-curve figure: the line styles repeat (the benchmark stopped at this plot, after every
    evaluation, when a task had more baselines than styles)."""
    from flexsat_gym.agents.benchmark import learning_curves

    names = ("zero", "pd", "lqr", "lqg", "shaped", "mpc", "oracle")
    baselines = {b: -400.0 + 40.0 * i for i, b in enumerate(names)}
    cfg = {"algos": [], "seeds": [0], "train": {"eval_episodes": 8}}
    p = learning_curves(tmp_path, "FlexSat-Slew-v0", cfg, baselines)
    assert p == tmp_path / "learning_curves_slew.png" and p.stat().st_size > 10_000
