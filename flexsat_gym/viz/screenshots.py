"""Screenshots of recordings in the rerun web viewer, for the README and the docs.

Records a Vibration episode (no control: the free vibration) and a Slew episode (the PD
baseline) up to the time of the screenshot (a Slew's peak tip deflection; a Vibration's largest
after the first second), serves each with the web viewer bundled in rerun-sdk, opens it in
headless Chromium and saves the screenshots::

    python -m flexsat_gym.viz.screenshots --out docs/images

Needs the ``viz`` extra, the ``playwright`` package and Chromium (see
:mod:`flexsat_gym.viz.browser`). Takes one to two minutes per task on a laptop CPU.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["TASKS", "record_task", "main"]

#: (env id, policy, file stem, earliest time [s] of the screenshot) of each screenshot: the
#: screenshot shows the largest tip deflection from that time on (a free vibration's largest is
#: its initial condition, so that one is taken a second in, with some history in the plots)
TASKS = {
    "vibration": ("FlexSat-Vibration-v0", "zero", "viz_vibration", 1.0),
    "slew": ("FlexSat-Slew-v0", "pd", "viz_slew", 0.0),
}


def _peak_time(rrd: Path, after: float) -> float:
    """sim_time [s] of the largest tip deflection at or after ``after`` in a recording."""
    import numpy as np

    from .readback import read_rrd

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


def record_task(task: str, out: Path, seed: int = 0, max_steps: int | None = None) -> float:
    """Record one episode of ``task`` (a key of :data:`TASKS`) to ``out`` (.rrd), ending at the
    time of the screenshot (the viewer opens a recording at its end); returns that time [s].
    The episode is run twice: once to find the time."""
    from .rollout import record_rollouts

    env_id, policy, _, after = TASKS[task]
    first = record_rollouts(env_id, policy, seed=seed, out=out, max_steps=max_steps)
    dt = first["dt"]
    n = min(first["lengths"][0], max(1, int(round(_peak_time(Path(out), after) / dt))))
    record_rollouts(env_id, policy, seed=seed, out=out, max_steps=n)
    return n * dt


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m flexsat_gym.viz.screenshots",
        description="Record a Vibration and a Slew episode and save screenshots of them in the "
                    "rerun web viewer (headless Chromium), time cursor at the peak tip "
                    "deflection.")
    p.add_argument("--out", type=Path, default=Path("docs/images"), metavar="DIR",
                   help="folder for the PNGs and the recordings (default docs/images)")
    p.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=["vibration", "slew"],
                   help="which screenshots (default: both)")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode (default 0)")
    p.add_argument("--size", type=int, nargs=2, default=(1600, 900), metavar=("W", "H"),
                   help="page size in pixels (default 1600 900)")
    p.add_argument("--keep-rrd", action="store_true",
                   help="keep the recordings next to the PNGs (default: deleted)")
    args = p.parse_args(argv)
    from .browser import BrowserUnavailable, capture

    args.out.mkdir(parents=True, exist_ok=True)
    for task in args.tasks:
        env_id, policy, stem, _ = TASKS[task]
        rrd = args.out / f"{stem}.rrd"
        print(f"[{task}] recording {env_id} with policy {policy} (seed {args.seed}) ...",
              flush=True)
        t = record_task(task, rrd, seed=args.seed)
        png = args.out / f"{stem}.png"
        print(f"[{task}] screenshot at sim_time {t:.2f} s ...", flush=True)
        try:
            capture(rrd, png, width=args.size[0], height=args.size[1])
        except BrowserUnavailable as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not args.keep_rrd:
            rrd.unlink()
        print(f"[{task}] saved {png}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
