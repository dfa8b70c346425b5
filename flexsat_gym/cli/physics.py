"""``flexsat physics`` (a quick simulation of the default spacecraft) and ``flexsat bench`` (the
speed tables of the physics core, of the envs and of training)."""

from __future__ import annotations

import argparse
import importlib.util
import shlex

import numpy as np

from flexsat_gym.dynamics import HybridModel, default_spacecraft
from flexsat_gym.dynamics import speed as physics_speed
from flexsat_gym.dynamics.rotations import quat_to_rotvec
from flexsat_gym.envs import speed as env_speed

from .parsers import add_command

__all__ = ["add_commands"]


def _cmd_physics(args: argparse.Namespace) -> int:
    """``flexsat physics``: a bang-bang yaw slew of the default spacecraft."""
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


def _train_speed():
    """:mod:`flexsat_gym.agents.train_speed` (needs the train extra: imported when asked for)."""
    from flexsat_gym.agents import train_speed

    return train_speed


def _cmd_bench(args: argparse.Namespace) -> int:
    """The physics table (flexsat_gym.dynamics.speed), the env table (flexsat_gym.envs.speed),
    then the training table (flexsat_gym.agents.train_speed), as ``--part`` asks."""
    parts = {"physics": (lambda: physics_speed, "--physics-args", args.physics_args),
             "envs": (lambda: env_speed, "--env-args", args.env_args),
             "train": (_train_speed, "--train-args", args.train_args)}
    chosen = [name for name in parts if args.part in ("all", name)]
    if "train" in chosen and not all(importlib.util.find_spec(m) for m in ("stable_baselines3", "torch")):
        if args.part == "train":
            raise ValueError("--part train: needs stable-baselines3 and torch (pip install 'flexsat-gym[train]')")
        chosen.remove("train")
        print("flexsat bench: the training table is skipped (pip install 'flexsat-gym[train]')")
    for mod, flag, text in parts.values():   # every argument checked before anything runs
        try:
            mod().parse_args(shlex.split(text))
        except ValueError as exc:
            raise ValueError(f"{flag}: {exc}") from None
    rc = 0
    for i, name in enumerate(chosen):
        mod, _, text = parts[name]
        if i:
            print()
        rc |= mod().main(shlex.split(text))
    return rc


_PHYSICS_DESCRIPTION = """\
Simulate a rest-to-rest bang-bang yaw slew of the default spacecraft (a hub with two 10 m beam
wings) with the hybrid equations of motion, and print its free-free frequencies, the final yaw,
the peak tip deflection and the peak root strain. Reads and writes no files.

example:
  flexsat physics --duration 20 --torque 1"""

_BENCH_DESCRIPTION = """\
Measure the speed on this machine and print up to three tables: the physics core
(right-hand-side evaluations and control steps per second, for one state and a batch;
integrator error against the reference solver), the environments (env steps per second of the
single env against Pendulum-v1 and of the vector env against CartPoleVectorEnv at N = 1, 64,
1024, measured in the same run, with their ratio) and training (env steps per second of SB3's
learn, rollouts and updates, with the hyperparameters of `flexsat train`, for PPO and the
off-policy algorithms, against SB3 PPO on Pendulum-v1 in the same run; needs the train extra).
Writes no files.

examples:
  flexsat bench --part envs --env-args '--seconds 2'
  flexsat bench --part train --train-args '--algos ppo sac --utd 1/64 1'"""


def _physics_arguments(q: argparse.ArgumentParser) -> None:
    q.add_argument("--duration", type=float, default=20.0, help="slew duration [s] (default 20)")
    q.add_argument("--torque", type=float, default=1.0, help="yaw torque magnitude [N m] (default 1)")
    q.add_argument("--modes", type=int, default=4, help="assumed modes per bending direction (default 4)")


def _bench_arguments(b: argparse.ArgumentParser) -> None:
    b.add_argument("--part", choices=("all", "physics", "envs", "train"), default="all",
                   help="which tables (default all)")
    b.add_argument("--physics-args", default="", help="arguments for the physics benchmark, e.g. '--repeat 3'")
    b.add_argument("--env-args", default="", help="arguments for the env benchmark, e.g. '--seconds 2'")
    b.add_argument("--train-args", default="",
                   help="arguments for the training benchmark, e.g. '--algos ppo sac --updates 3'")


def add_commands(subparsers) -> None:
    add_command(subparsers, "physics", "simulate a bang-bang yaw slew of the default spacecraft (a quick check)",
                _PHYSICS_DESCRIPTION, _physics_arguments, _cmd_physics)
    add_command(subparsers, "bench", "speed benchmark on this machine: physics core, the envs and training vs "
                "gymnasium and SB3 peers", _BENCH_DESCRIPTION, _bench_arguments, _cmd_bench)
