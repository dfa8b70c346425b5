"""Screenshots of recordings in the rerun web viewer, for the README and the docs.

Records a Vibration episode (no control: the free vibration) and a Slew episode (the PD
baseline) up to the time of the screenshot (a Slew's peak tip deflection; a Vibration's largest
after the first second), serves each with the web viewer bundled in rerun-sdk, opens it in
headless Chromium and saves the screenshots::

    python -m flexsat_gym.cli.screenshots --out docs/images

Needs the ``viz`` extra, the ``playwright`` package and Chromium (see
:mod:`flexsat_gym.viz.browser`). Takes one to two minutes per task on a laptop CPU.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from flexsat_gym.util.files import PNG_IMAGE, RERUN_RECORDING, check_overwrite

from .readback import read_rrd
from .rollout import RolloutOptions, make_env, record_rollouts

__all__ = ["TASKS", "PolicyResolver", "check_outputs", "record_task", "take_screenshots"]

#: ``resolve(policy name, env) -> (policy object, name)``: how the caller builds a policy.
PolicyResolver = Callable[[str, Any], tuple[Any, str]]

#: Each screenshot's env id, policy name, file stem and earliest time [s]: the screenshot shows
#: the largest tip deflection from that time on (a free vibration's largest is its initial
#: condition, so that one is taken a second in, with some history in the plots).
TASKS = {
    "vibration": ("FlexSat-Vibration-v0", "zero", "viz_vibration", 1.0),
    "slew": ("FlexSat-Slew-v0", "pd", "viz_slew", 0.0),
}


def _peak_time(rrd: Path, after: float) -> float:
    """sim_time [s] of the largest tip deflection at or after ``after`` in a recording."""
    data = read_rrd(rrd)
    best_t, best = after, -1.0
    for e in sorted(data.entity_paths):
        if e.startswith("/plots/tip_deflection/"):
            t, v = data.column(e, "Scalars:scalars")
            m = np.where(t >= after - 1e-9, np.hypot(v[:, 0], v[:, 1]), -1.0)
            i = int(np.argmax(m))
            if m[i] > best:
                best, best_t = float(m[i]), float(t[i])
    return best_t


def record_task(task: str, out: Path, resolve: PolicyResolver, seed: int = 0,
                max_steps: int | None = None) -> float:
    """Record one episode of ``task`` (a key of :data:`TASKS`) to ``out`` (.rrd), ending at the
    time of the screenshot (the viewer opens a recording at its end); returns that time [s].
    ``resolve(name, env) -> (policy, name)`` builds the task's policy on the env (e.g.
    ``flexsat_gym.agents.policies.resolve_policy``). The episode is run twice: once to find the
    time."""
    env_id, policy, _, after = TASKS[task]

    def run(n: int | None) -> dict:
        env = make_env(env_id)
        try:
            pol, name = resolve(policy, env)
            return record_rollouts(env, pol, RolloutOptions(seed=seed, out=out, max_steps=n),
                                   name=name)
        finally:
            env.close()

    first = run(max_steps)
    dt = first["dt"]
    n = min(first["lengths"][0], max(1, int(round(_peak_time(Path(out), after) / dt))))
    run(n)
    return n * dt


def check_outputs(tasks, out: str | Path, force: bool = False) -> Path:
    """The folder ``out`` of :func:`take_screenshots`, or ``ValueError`` (one line) when it is
    blank or a file it would write exists: without ``force`` any existing file; with ``force``
    one that is not a PNG image (the screenshot) or a rerun recording (the ``.rrd``)."""
    if not str(out).strip():
        raise ValueError(f"--out: expected a folder name, found {str(out)!r}")
    out = Path(out)
    for task in tasks:
        stem = TASKS[task][2]
        check_overwrite(out / f"{stem}.png", "--out", force, PNG_IMAGE)
        check_overwrite(out / f"{stem}.rrd", "--out", force, RERUN_RECORDING)
    return out


def take_screenshots(tasks, out: str | Path, resolve: PolicyResolver, seed: int = 0,
                     size: tuple[int, int] = (1600, 900), keep_rrd: bool = False,
                     force: bool = False) -> int:
    """Record each task of ``tasks`` and save its screenshot ``<out>/<stem>.png`` (progress on
    stdout); 0, or 2 when a file would be overwritten (:func:`check_outputs`; ``force``
    replaces earlier screenshots and recordings only) or no browser can be driven (the reason
    on stderr)."""
    from .browser import BrowserUnavailable, capture  # needs playwright (optional)

    try:
        out = check_outputs(tasks, out, force)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    for task in tasks:
        env_id, policy, stem, _ = TASKS[task]
        rrd = out / f"{stem}.rrd"
        print(f"[{task}] recording {env_id} with policy {policy} (seed {seed}) ...", flush=True)
        t = record_task(task, rrd, resolve, seed=seed)
        png = out / f"{stem}.png"
        print(f"[{task}] screenshot at sim_time {t:.2f} s ...", flush=True)
        try:
            capture(rrd, png, width=size[0], height=size[1])
        except BrowserUnavailable as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not keep_rrd:
            rrd.unlink()
        print(f"[{task}] saved {png}", flush=True)
    return 0
