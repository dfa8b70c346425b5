"""The ``flexsat`` command line, the top layer: one entry point with sub-commands (``flexsat --help``).

``run``, ``physics`` and ``bench`` are defined here; the other parts of the package contribute
theirs through a function ``add_commands(subparsers)`` in the modules listed in ``_PLUGINS``
(each sets ``func`` on its parsers); a module that is not there, or whose optional dependency is
missing, is skipped. What users read is in ``DESCRIPTION``/``EPILOG`` and each parser's help.
"""

from __future__ import annotations

import argparse
import sys

from .errors import call_guarded


def _cmd_physics(args: argparse.Namespace) -> int:
    import numpy as np

    from flexsat_gym.dynamics import HybridModel, default_spacecraft

    if not (np.isfinite(args.duration) and 0 < args.duration <= 3600):
        raise ValueError(f"--duration: expected a number in (0, 3600] [s], found {args.duration}")
    if not np.isfinite(args.torque):
        raise ValueError(f"--torque: expected a finite number [N m], found {args.torque}")
    if not 1 <= args.modes <= 12:
        raise ValueError(f"--modes: expected an integer in [1, 12], found {args.modes}")
    model = HybridModel(default_spacecraft(n_modes=args.modes), geometric_stiffening=True)
    dt, T = model.dt, args.duration
    t = np.arange(0.0, T + 0.5 * dt, dt)

    def torque(tk, x):  # bang-bang yaw slew: +tau for the first half, -tau for the second
        return np.array([0.0, 0.0, args.torque if tk < T / 2 else -args.torque])

    xs = model.simulate(model.state(), t, torque=torque, method="rk4")
    from flexsat_gym.dynamics.rotations import quat_to_rotvec

    yaw = quat_to_rotvec(model.quaternion(xs))[:, 2]
    tip = model.tip_deflection(xs, appendage=0)[:, 0]
    root = model.strain(xs, 0, [0.0])[:, 0, 0] * 1e6
    print(f"flexsat physics: default spacecraft, {model.n_elastic} elastic coordinates, "
          f"{len(t) - 1} steps of {dt} s")
    print("  free-free frequencies [Hz]: "
          + ", ".join(f"{f:.3f}" for f in model.natural_frequencies()[:4:2] / (2 * np.pi)))
    print(f"  final yaw {np.degrees(yaw[-1]):.3f} deg, peak |tip deflection| {np.abs(tip).max()*1e3:.2f} mm, "
          f"peak |root strain| {np.abs(root).max():.2f} microstrain")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    """The physics table (flexsat_gym.dynamics.speed), then the env table (flexsat_gym.envs.speed)."""
    from flexsat_gym.dynamics import speed as bench

    rc = 0
    if args.part in ("all", "physics"):
        rc |= bench.main(args.physics_args.split() if args.physics_args else [])
        print()
    if args.part in ("all", "envs"):
        from flexsat_gym.envs import speed as env_bench

        rc |= env_bench.main(args.env_args.split() if args.env_args else [])
    return rc


DESCRIPTION = """\
flexsat: Gymnasium environments for controlling flexible spacecraft (a rigid hub with elastic
beam appendages), with classical baselines, training, evaluation and a rerun viewer.

Start with `flexsat run`: it trains PPO on FlexSat-Vibration-v0 (about ten minutes on two CPU
cores), compares it with the classical controllers and writes a report into runs/main/.
Each command's --help says what it does, what it reads and writes, with an example."""

EPILOG = """\
examples:
  flexsat run                                                   train, evaluate, report
  flexsat envs FlexSat-Slew-v0                                  what an env observes
  flexsat evaluate FlexSat-Vibration-v0 --policy pd --out runs/eval_pd
  flexsat train FlexSat-Vibration-v0 --algo ppo --timesteps 200000 --out runs/ppo_vib
  flexsat viz FlexSat-Slew-v0 --policy lqr --out slew.rrd && flexsat replay slew.rrd

documentation: the README and docs/ (one page per env id, tutorials, API reference)."""

_RUN_DESCRIPTION = """\
The main job, with embedded defaults: train PPO on FlexSat-Vibration-v0 (two seeds in parallel,
a budget that takes about ten minutes on two CPU cores), evaluate the policies and the classical
baselines (zero, pd, lqr, lqg) on the same seeded episodes, and write a report.
Needs the train extra (pip install -e ".[all]").

Writes into --out (default runs/main): report.md (the table, the verdict against PD/LQR/LQG,
plots), learning_curves_vibration.png, results.md/.json, runs/<run>/ (each training run: model.zip,
config.yaml, command.txt, run.json, eval_log.csv, logs/), eval/<policy>/ (metrics.json, plots) and
recording.rrd (the best seed's policy; open it with `flexsat replay`). Prints the report's path.

While it trains, every training run shows its steps, steps/s and ETA (redrawn in a terminal; a
line every 25 s otherwise, FLEXSAT_PROGRESS_INTERVAL=SECONDS changes that). Ctrl-C stops the
runs; each saves its model, and they are kept in <out>-interrupted/.

examples:
  flexsat run
  flexsat run --timesteps 200000 --out runs/main_quick      (a short run)"""


def _add_run_arguments(p: argparse.ArgumentParser) -> None:
    try:
        from flexsat_gym.agents.report import add_arguments
    except ImportError:
        return
    add_arguments(p)


def _cmd_run(args: argparse.Namespace) -> int:
    try:
        from flexsat_gym.agents.report import run
    except ImportError as exc:
        print(f"flexsat run: error: the main job needs the agents package and the train extra ({exc}); "
              f"pip install -e '.[all]'", file=sys.stderr)
        return 2
    return call_guarded("run", run, args, extra="train")


class _Parser(argparse.ArgumentParser):
    """Bad arguments are one line on stderr, exit status 2 (no usage block); the sub-command
    parsers are of this class too."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from flexsat_gym import __version__

    p = _Parser(prog="flexsat", description=DESCRIPTION, epilog=EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"flexsat_gym {__version__}")
    sub = p.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("run", help="the main job: train PPO on Vibration (~10 min), compare with the baselines, "
                       "write a report", description=_RUN_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_run_arguments(r)
    r.set_defaults(func=_cmd_run)
    import importlib

    for mod in _PLUGINS:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name and (exc.name == mod or mod.startswith(exc.name + ".")):
                continue   # that part of the package does not exist (yet)
            raise
        m.add_commands(sub)
    fmt = argparse.RawDescriptionHelpFormatter
    q = sub.add_parser("physics", help="simulate a bang-bang yaw slew of the default spacecraft (a quick check)",
                       description=_PHYSICS_DESCRIPTION, formatter_class=fmt)
    q.add_argument("--duration", type=float, default=20.0, help="slew duration [s] (default 20)")
    q.add_argument("--torque", type=float, default=1.0, help="yaw torque magnitude [N m] (default 1)")
    q.add_argument("--modes", type=int, default=4, help="assumed modes per bending direction (default 4)")
    q.set_defaults(func=_cmd_physics)
    b = sub.add_parser("bench", help="speed benchmark on this machine: physics core, then the envs vs gymnasium peers",
                       description=_BENCH_DESCRIPTION, formatter_class=fmt)
    b.add_argument("--part", choices=("all", "physics", "envs"), default="all", help="which tables (default all)")
    b.add_argument("--physics-args", default="", help="arguments for the physics benchmark, e.g. '--repeat 3'")
    b.add_argument("--env-args", default="", help="arguments for the env benchmark, e.g. '--seconds 2'")
    b.set_defaults(func=_cmd_bench)
    return p


_PHYSICS_DESCRIPTION = """\
Simulate a rest-to-rest bang-bang yaw slew of the default spacecraft (a hub with two 10 m beam
wings) with the hybrid equations of motion, and print its free-free frequencies, the final yaw,
the peak tip deflection and the peak root strain. Reads and writes no files.

example:
  flexsat physics --duration 20 --torque 1"""

_BENCH_DESCRIPTION = """\
Measure the speed on this machine and print two tables: the physics core (right-hand-side
evaluations and control steps per second, for one state and a batch; integrator error against
the reference solver) and the environments (env steps per second of the single env against
Pendulum-v1 and of the vector env against CartPoleVectorEnv at N = 1, 64, 1024, measured in the
same run, with their ratio). Writes no files.

example:
  flexsat bench --part envs --env-args '--seconds 2'"""


#: modules that add sub-commands (``add_commands(subparsers)``); they must import their
#: optional dependencies lazily, inside the command functions.
_PLUGINS = (                     # in the order `flexsat --help` lists them
    "flexsat_gym.cli.envs",      # envs
    "flexsat_gym.cli.agents",    # train, evaluate, benchmark
    "flexsat_gym.cli.viz",       # viz, replay
)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return call_guarded(args.command, args.func, args)


