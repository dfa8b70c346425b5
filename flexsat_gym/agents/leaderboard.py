"""The leaderboard: the markdown table of a benchmark's results.json (its ``statistics`` section),
the same in the benchmark's results.md and in docs/benchmark.md (``docs/_ext/leaderboard.py``)."""

from __future__ import annotations

from .errors import AgentsError
from .statistics import FEW_SEEDS

__all__ = ["leaderboard_table", "HEADER"]

#: the table's columns
HEADER = ("| task | policy | kind | score [95 % CI] | IQM [95 % CI] | vs fair bar Δ [95 % CI] | held-out score "
          "[95 % CI] | held-out Δ [95 % CI] | seeds × episodes | policy ms/step (max) |")

_VERDICT = {"above": "above", "below": "below", "tie": "tie: the interval spans 0"}


def _estimate(e: dict | None, note: str | None = None) -> str:
    if e is None:
        return "—"
    if e["ci"] is None:
        return f"{e['value']:.1f}" + (" (interval needs ≥ 2 seeds)" if note == FEW_SEEDS else "")
    lo, hi = e["ci"]
    return f"{e['value']:.1f} [{lo:.1f}, {hi:.1f}]"


def _difference(d: dict | None) -> str:
    if d is None:
        return "—"
    if d["ci"] is None:
        return f"{d['value']:+.1f} ({d.get('note') or 'no interval'})"
    lo, hi = d["ci"]
    return f"{d['value']:+.1f} [{lo:+.1f}, {hi:+.1f}] {_VERDICT[d['verdict']]}"


def _kind(p: dict, policy: str, bar: str | None) -> str:
    if p["kind"] == "privileged":
        return "privileged (the 100)" if policy == "oracle" else "privileged"
    if p["kind"] == "true state":
        return "classical, true state (privileged)"
    return "classical, **fair bar**" if policy == bar else p["kind"]


def _size(p: dict) -> str:
    if p.get("n_episodes") is None:
        return "—"
    return f"{p['n_seeds']} × {p['n_episodes']}" if p["n_seeds"] else f"deterministic × {p['n_episodes']}"


def _ms(p: dict) -> str:
    m = p.get("policy_ms_per_step")
    return "—" if m is None else f"{m['mean']:.2f} ({m['max']:.1f})"


def _row(task: str, policy: str, p: dict, bar: str | None) -> str:
    held = p.get("heldout") or {}
    score = _estimate(p["mean"], p.get("note"))
    if p["mean"] is None and p.get("note"):
        score = f"— ({p['note']})"
    cells = [task, f"`{policy}`", _kind(p, policy, bar), score, _estimate(p["iqm"], p.get("note")),
             _difference(p.get("vs_bar")), _estimate(held.get("mean"), held.get("note")) if held else "—",
             _difference(held.get("vs_bar")), _size(p), _ms(p)]
    return "| " + " | ".join(c.replace("|", "/") for c in cells) + " |"


def _short(env_id: str) -> str:
    return env_id.replace("FlexSat-", "").replace("-v0", "")


def leaderboard_table(results: dict) -> str:
    """The markdown leaderboard of ``results`` (a benchmark's results.json): one row per task and
    policy, learned rows first by score, then the classical controllers and the privileged ones;
    under it each task's fair bar and headroom."""
    stats = results.get("statistics")
    if not isinstance(stats, dict) or not isinstance(stats.get("tasks"), dict):
        raise AgentsError("results.json: no 'statistics' section (flexsat benchmark writes it)")
    lines = [HEADER, "|" + "---|" * (HEADER.count("|") - 1)]
    notes = []
    order = {"from scratch": 0, "residual": 0, "classical": 1, "true state": 2, "privileged": 3}
    for env_id, t in stats["tasks"].items():
        bar = (t.get("fair_bar") or {}).get("policy")
        pols = sorted(t["policies"].items(), key=lambda kv: (order[kv[1]["kind"]],
                                                             -((kv[1]["mean"] or {}).get("value", -1e300))))
        lines += [_row(_short(env_id), pol, p, bar) for pol, p in pols]
        if bar:
            notes.append(f"- {_short(env_id)}: fair bar `{bar}` {t['fair_bar']['score']:.1f}, "
                         f"headroom {t['headroom']:.1f}.")
        else:
            notes.append(f"- {_short(env_id)}: no fair classical controller with a score; no headroom.")
    return "\n".join(lines + [""] + notes) + "\n"
