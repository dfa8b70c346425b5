"""Training speed benchmark (``flexsat bench --part train``): env steps per second of SB3's
``learn`` (rollouts and updates) on a FlexSat task, with the hyperparameters ``flexsat train``
uses, against SB3 PPO on Pendulum-v1 measured in the same run, with the ratio.

Rows:

* the peers: SB3 PPO on Pendulum-v1 the rl-zoo way of ``flexsat bench --part envs``
  (:func:`flexsat_gym.envs.speed.bench_ppo`: ``make_vec_env`` n_envs 8, n_steps 256, batch 256,
  4 epochs), measured before and after the other rows (the ratio is against their mean), and
  with rl-zoo3's own Pendulum-v1 PPO hyperparameters at n_envs 8 (:data:`ZOO_PENDULUM_PPO`);
* PPO on the FlexSat task with ``configs/hyperparams/ppo.yml`` (the native vector env at the
  file's ``n_envs``, VecNormalize and all, built as ``flexsat train`` builds it);
* each off-policy algorithm (``--algos``, e.g. sac, tqc): one env with one gradient step per env
  step (SB3's classic setting), then ``--offpolicy-envs`` envs with update-to-data ratios
  ``--utd`` (``gradient_steps = UTD x n_envs`` per step of all envs, at least one: the row
  names the ratio it ran): env steps and gradient steps per second.

A row is a warm-up ``learn`` of one update (off-policy: past ``learning_starts``, set to one
step of all envs), then ``learn`` calls of one update each (PPO: a rollout of ``n_steps x
n_envs`` and its epochs; off-policy: about ``--chunk`` gradient steps and their env steps)
until ``--seconds`` of process CPU time and at least ``--updates`` updates have passed.  Rates
are per second of process CPU time (both cores count when the physics kernels use both:
conservative for FlexSat) and per second
of wall time; the ratio is of the CPU rates.  The load average is printed with the table.

Usage::

    python -m flexsat_gym.agents.train_speed [--env FlexSat-VibrationRateLimited-v0]
        [--algos ppo sac] [--offpolicy-envs 256] [--utd 1/64 1] [--updates 2] [--seconds 2] [--chunk 64]
        [--peer-steps 8192] [--no-zoo-pendulum]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

from .algorithms import check_algo
from .errors import AgentsError
from .flexsat_envs import check_env_id
from .hyperparams import OFF_POLICY

__all__ = ["ZOO_PENDULUM_PPO", "LIMITS", "parse_args", "run", "format_table", "main"]

#: rl-baselines3-zoo's PPO hyperparameters for Pendulum-v1 (its hyperparams/ppo.yml), n_envs 8
ZOO_PENDULUM_PPO = {"n_steps": 1024, "gae_lambda": 0.95, "gamma": 0.9, "n_epochs": 10, "ent_coef": 0.0,
                    "learning_rate": 1e-3, "clip_range": 0.2, "use_sde": True, "sde_sample_freq": 4}

#: the range of each numeric argument: (low, high), both included
LIMITS = {"updates": (1, 1000), "seconds": (0.0, 600.0), "chunk": (1, 100_000), "offpolicy_envs": (1, 65_536),
          "peer_steps": (1, 10_000_000)}


class _Clock:
    """Process CPU time and wall time since construction."""

    def __init__(self) -> None:
        self.cpu, self.wall = time.process_time(), time.perf_counter()

    def elapsed(self) -> tuple[float, float]:
        return time.process_time() - self.cpu, time.perf_counter() - self.wall


def _timed_learn(model, chunk: int, updates: int, seconds: float, grads_per_update: int = 1) -> dict:
    """Rates of ``model.learn(chunk)`` repeated (after one warm-up call) until ``seconds`` of CPU
    time and ``updates`` calls have passed; gradient steps are ``grads_per_update`` per count of
    SB3's ``_n_updates`` (PPO counts epochs, off-policy algorithms gradient steps)."""
    model.learn(chunk, reset_num_timesteps=False)
    steps0, grads0, n = model.num_timesteps, model._n_updates, 0
    clock = _Clock()
    while True:
        model.learn(chunk, reset_num_timesteps=False)
        n += 1
        cpu, wall = clock.elapsed()
        if n >= updates and cpu >= seconds:
            break
    steps, grads = model.num_timesteps - steps0, (model._n_updates - grads0) * grads_per_update
    return {"cpu": steps / max(cpu, 1e-9), "wall": steps / max(wall, 1e-9), "grad_cpu": grads / max(cpu, 1e-9)}


def _flexsat_row(env_id: str, algo: str, overrides: dict, chunk: int | None, a) -> dict:
    """A row of ``algo`` on ``env_id`` with its hyperparameter file and ``overrides``, built as
    ``flexsat train`` builds its run (no periodic evaluation, no checkpoints)."""
    from .train import TrainSpec, make_training, run_hyperparams

    with tempfile.TemporaryDirectory(prefix="flexsat-train-speed-") as tmp:
        spec = TrainSpec(env_id, algo, 1, 0, Path(tmp) / "run", hyperparams=overrides, progress=False,
                         quiet=True, checkpoint_every=0)
        hp, _ = run_hyperparams(spec, env_id, algo)
        venv, model = make_training(spec, hp, Path(tmp))
        n_envs, per = venv.num_envs, 1
        if chunk is None:       # PPO: one rollout and its update (its epochs of minibatches)
            chunk = int(hp.get("n_steps", 2048)) * n_envs
            per = -(-chunk // int(hp.get("batch_size", 64)))
        r = _timed_learn(model, max(chunk, n_envs), a.updates, a.seconds, per)
        venv.close()
    return {**r, "n_envs": n_envs, "hp": hp}


def _off_policy_rows(env_id: str, algo: str, a) -> list[tuple[str, dict]]:
    """SB3's classic one env and one gradient step per step, then ``a.offpolicy_envs`` envs at
    each UTD (the file's other hyperparameters)."""
    n_envs = a.offpolicy_envs
    rows = [(f"{algo.upper()}, 1 env, train_freq 1, gradient_steps 1 (UTD 1)",
             _flexsat_row(env_id, algo, {"n_envs": 1, "train_freq": 1, "gradient_steps": 1,
                                         "learning_starts": 1}, a.chunk, a))]
    for utd in a.utd:
        g = max(int(utd * n_envs), 1)       # gradient steps per step of all n_envs (at least one)
        rows.append((f"{algo.upper()}, {n_envs} envs, train_freq 1, gradient_steps {g} (UTD {Fraction(g, n_envs)})",
                     _flexsat_row(env_id, algo, {"n_envs": n_envs, "train_freq": 1, "gradient_steps": g,
                                                 "learning_starts": n_envs},
                                  max(a.chunk // g, 1) * n_envs, a)))
    return rows


def _zoo_pendulum(a) -> dict:
    """SB3 PPO on Pendulum-v1 with :data:`ZOO_PENDULUM_PPO` at n_envs 8 (one rollout per update)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("Pendulum-v1", n_envs=8, seed=0)
    model = PPO("MlpPolicy", venv, seed=0, verbose=0, device="cpu", **ZOO_PENDULUM_PPO)
    rollout = 8 * ZOO_PENDULUM_PPO["n_steps"]
    r = _timed_learn(model, rollout, a.updates, a.seconds, -(-rollout // model.batch_size))
    venv.close()
    return r


def run(a: argparse.Namespace) -> list[tuple[str, dict]]:
    """The rows ``(what, rates)``; ``rates`` has ``cpu``, ``wall`` (env steps/s), ``grad_cpu``
    (gradient steps per CPU s) and, for the FlexSat rows, ``ratio`` (CPU rate over the peer's)."""
    import torch

    from flexsat_gym.envs.speed import bench_ppo

    from .train import TORCH_THREADS

    torch.set_num_threads(TORCH_THREADS)
    peer0 = bench_ppo("Pendulum-v1", a.peer_steps)
    rows = [("PPO, configs/hyperparams/ppo.yml", _flexsat_row(a.env, "ppo", {}, None, a))] if "ppo" in a.algos else []
    for algo in a.algos:
        if algo in OFF_POLICY:
            rows += _off_policy_rows(a.env, algo, a)
    zoo = None if a.no_zoo_pendulum else _zoo_pendulum(a)
    peer = 0.5 * (peer0 + bench_ppo("Pendulum-v1", a.peer_steps))
    for _, r in rows:
        r["ratio"] = r["cpu"] / peer
        if zoo is not None:
            r["ratio_zoo"] = r["cpu"] / zoo["cpu"]
    head = [("peer: SB3 PPO, Pendulum-v1 the rl-zoo way of `flexsat bench --part envs` (mean of the "
             "measurements before and after)", {"cpu": peer, "wall": float("nan"), "grad_cpu": float("nan")})]
    if zoo is not None:
        head.append(("peer: SB3 PPO, Pendulum-v1, rl-zoo3's Pendulum-v1 hyperparameters, n_envs 8", zoo))
    return head + rows


def format_table(rows: list[tuple[str, dict]], env_id: str) -> str:
    """The rows as a markdown table, with the machine's load average."""
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    zoo = any("ratio_zoo" in r for _, r in rows)
    out = [f"flexsat training benchmark: {env_id}, peers measured in the same run; load average "
           f"(1, 5, 15 min) {load} on {os.cpu_count()} CPUs", "",
           "| what `learn` runs | env steps / CPU s | env steps / wall s | gradient steps / CPU s "
           "| ratio to the peer |" + (" ratio to rl-zoo3 Pendulum |" if zoo else ""),
           "|---|---|---|---|---|" + ("---|" if zoo else "")]

    def num(x: float) -> str:
        return "–" if x != x else f"{x:,.0f}"

    for what, r in rows:
        ratio = f"{r['ratio']:.2f}" if "ratio" in r else "–"
        line = f"| {what} | {num(r['cpu'])} | {num(r['wall'])} | {num(r['grad_cpu'])} | {ratio} |"
        if zoo:
            line += f" {r['ratio_zoo']:.2f} |" if "ratio_zoo" in r else " – |"
        out.append(line)
    return "\n".join(out)


class _Parser(argparse.ArgumentParser):
    """Bad arguments are a ValueError (one line), not a usage block and an exit."""

    def error(self, message: str):
        raise ValueError(" ".join(message.split()))


def _utd(text: str) -> Fraction:
    try:
        v = Fraction(text)
    except (ValueError, ZeroDivisionError):
        raise argparse.ArgumentTypeError(f"expected a ratio such as 1/64 or 1, found {text!r}") from None
    if not 0 < v <= 64:
        raise argparse.ArgumentTypeError(f"expected a ratio in (0, 64], found {text!r}")
    return v


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The benchmark's arguments; ValueError ``"argument --NAME: ..."`` for a bad one (an env id
    or algorithm that is not one, a number outside :data:`LIMITS`)."""
    ap = _Parser(prog="flexsat bench (train)", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="FlexSat-VibrationRateLimited-v0", help="FlexSat env id to train on")
    ap.add_argument("--algos", nargs="+", default=["ppo", "sac"],
                    help=f"ppo and/or off-policy algorithms ({', '.join(OFF_POLICY)}); default ppo sac")
    ap.add_argument("--utd", type=_utd, nargs="+", default=[Fraction(1, 64), Fraction(1)],
                    help="update-to-data ratios of the batched off-policy rows (default 1/64 1)")
    ap.add_argument("--offpolicy-envs", type=int, default=256,
                    help="envs of the batched off-policy rows (default 256)")
    ap.add_argument("--updates", type=int, default=2, help="minimum timed updates per row (default 2)")
    ap.add_argument("--seconds", type=float, default=2.0, help="minimum CPU time per row [s] (default 2)")
    ap.add_argument("--chunk", type=int, default=64,
                    help="gradient steps per timed learn call of the off-policy rows (at least one step of "
                         "all envs; default 64)")
    ap.add_argument("--peer-steps", type=int, default=8192,
                    help="env steps of each timed Pendulum-v1 peer learn call (default 8192)")
    ap.add_argument("--no-zoo-pendulum", action="store_true",
                    help="skip the peer with rl-zoo3's Pendulum-v1 hyperparameters")
    a = ap.parse_args(argv)
    for name, (lo, hi) in LIMITS.items():
        if not lo <= getattr(a, name) <= hi:      # NaN fails too
            raise ValueError(f"argument --{name.replace('_', '-')}: expected a number in [{lo:g}, {hi:g}], "
                             f"found {getattr(a, name)}")
    for name, check in (("env", check_env_id), ("algos", lambda xs: [check_algo(x) for x in xs])):
        try:
            setattr(a, name, check(getattr(a, name)))
        except AgentsError as exc:
            raise ValueError(f"argument --{name}: {exc}") from None
    bad = [x for x in a.algos if x != "ppo" and x not in OFF_POLICY]
    if bad:
        raise ValueError(f"argument --algos: expected ppo or one of {', '.join(OFF_POLICY)}, found {bad[0]}")
    return a


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (ValueError for bad arguments, before anything runs)."""
    a = parse_args(argv)
    print(format_table(run(a), a.env))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ValueError as exc:
        sys.exit(f"python -m flexsat_gym.agents.train_speed: error: {exc}")
