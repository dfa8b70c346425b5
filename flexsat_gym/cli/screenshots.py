"""``python -m flexsat_gym.cli.screenshots``: the screenshots of the docs
(:mod:`flexsat_gym.viz.screenshots`), with the policies named in its tasks resolved by
:func:`flexsat_gym.agents.policies.resolve_policy`."""

from __future__ import annotations

import argparse

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from flexsat_gym.agents.policies import resolve_policy
    from flexsat_gym.viz.screenshots import TASKS, take_screenshots

    p = argparse.ArgumentParser(
        prog="python -m flexsat_gym.cli.screenshots",
        description="Record a Vibration and a Slew episode and save screenshots of them in the "
                    "rerun web viewer (headless Chromium), time cursor at the peak tip "
                    "deflection.")
    p.add_argument("--out", default="docs/images", metavar="DIR",
                   help="folder for the PNGs and the recordings (default docs/images)")
    p.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=["vibration", "slew"],
                   help="which screenshots (default: both)")
    p.add_argument("--seed", type=int, default=0, help="reset seed of the episode (default 0)")
    p.add_argument("--size", type=int, nargs=2, default=(1600, 900), metavar=("W", "H"),
                   help="page size in pixels (default 1600 900)")
    p.add_argument("--keep-rrd", action="store_true",
                   help="keep the recordings next to the PNGs (default: deleted)")
    p.add_argument("--force", action="store_true",
                   help="replace earlier screenshots and recordings (only PNGs and .rrd files)")
    args = p.parse_args(argv)
    return take_screenshots(args.tasks, args.out, resolve_policy, seed=args.seed,
                            size=tuple(args.size), keep_rrd=args.keep_rrd,
                            force=args.force)


if __name__ == "__main__":
    raise SystemExit(main())
