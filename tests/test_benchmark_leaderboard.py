"""docs/benchmark.md's leaderboard is what docs/_ext/leaderboard.py makes of the committed
docs/benchmark/results.json, whose rows carry what the statistics need and whose statistics
agree with its rows."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import leaderboard as generator  # noqa: E402

from flexsat_gym.agents.statistics import check_rows, episode_scores, is_fair_classical  # noqa: E402

RESULTS = json.loads(generator.RESULTS.read_text(encoding="utf-8"))


def test_page_table_is_the_generated_one():
    text = generator.PAGE.read_text(encoding="utf-8")
    assert generator.page_table(text) == generator.table(), \
        "docs/benchmark.md's leaderboard is out of date: run python docs/_ext/leaderboard.py"
    assert text.count("\n") <= 150
    for page in generator.PAGES[1:]:          # README.md, once it shows the table
        other = page.read_text(encoding="utf-8")
        if generator.BEGIN in other:
            assert generator.page_table(other) == generator.table(), f"{page.name}'s leaderboard is out of date"


def test_committed_rows_have_what_the_statistics_need():
    check_rows(RESULTS["results"], "results")
    check_rows(RESULTS["heldout_results"], "heldout_results")
    for r in RESULTS["results"]:
        learned = r["seed"] is not None
        assert (r["run"] is not None) == learned
        if learned:
            assert r["run"].endswith(f"_s{r['seed']}") and r["from_scratch"] == (r["policy"] == "ppo")
        else:
            assert r["from_scratch"] is False


def test_committed_statistics_agree_with_the_rows():
    """Each policy's mean is the mean of its episodes' scores; the fair bar is the best fair
    classical row; the oracle scores 100."""
    for env_id, t in RESULTS["statistics"]["tasks"].items():
        rows = [r for r in RESULTS["results"] if r["env_id"] == env_id]
        for pol, p in t["policies"].items():
            scores = np.concatenate([episode_scores(r["metrics"]) for r in rows if r["policy"] == pol])
            assert p["mean"]["value"] == pytest.approx(scores.mean(), abs=1e-9)
        fair = {r["policy"]: episode_scores(r["metrics"]).mean() for r in rows if is_fair_classical(r)}
        best = max(fair, key=fair.get)
        assert t["fair_bar"]["policy"] == best
        assert t["headroom"] == pytest.approx(100.0 - fair[best], abs=1e-9)
        assert t["policies"]["oracle"]["mean"]["value"] == pytest.approx(100.0, abs=1e-6)
        assert t["policies"]["zero"]["mean"]["value"] == pytest.approx(0.0, abs=1e-6)
