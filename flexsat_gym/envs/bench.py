"""Environment speed benchmark (the env part of ``flexsat bench``).

Measured in one run, with presampled random actions:

* single env steps/s of ``gym.make("FlexSat-<task>-v0")`` against ``gym.make("Pendulum-v1")``
  (both with gymnasium's standard wrappers, resetting when an episode ends), and the ratio;
* vector env total env-steps/s of the native ``FlexSatVectorEnv`` at N = 1, 64, 1024 against
  gymnasium's ``CartPoleVectorEnv`` at the same N, and the ratio.

Usage::

    python -m flexsat_gym.envs.bench [--task slew] [--seconds 1.0] [--sizes 1 64 1024]
                                     [--threads 1]

``--threads N`` runs the benchmark in a subprocess with ``FLEXSAT_BLAS_THREADS=N`` (0: the
library default, ``keep``); without it the package's policy applies (one BLAS thread, see
``flexsat_gym/_threads.py``).  Single-threaded BLAS is faster here: the batched physics is many
small matrix products, for which OpenBLAS' threads cost more than they bring (measured on the
2-core machine at N = 1024 with the other core busy: about 45 000 env-steps/s with 1 thread
against about 4 000 with 2).  No torch import.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time


def _timed(step, reset, seconds: float, min_steps: int) -> float:
    """Calls per second of ``step(k)`` (``reset`` when it returns True), over >= ``seconds``."""
    reset()
    for k in range(min(3, min_steps)):          # warm-up
        if step(k):
            reset()
    n, t0 = 0, time.perf_counter()
    while True:
        if step(n):
            reset()
        n += 1
        if n >= min_steps and time.perf_counter() - t0 >= seconds:
            break
    return n / (time.perf_counter() - t0)


def bench_single(env_id: str, seconds: float, seed: int = 0, **make_kwargs) -> float:
    """Steps/s of one env made with ``gym.make`` under presampled random actions."""
    import gymnasium as gym

    env = gym.make(env_id, **make_kwargs)
    env.action_space.seed(seed)
    acts = [env.action_space.sample() for _ in range(4096)]

    def step(k):
        _, _, te, tr, _ = env.step(acts[k % len(acts)])
        return te or tr

    rate = _timed(step, lambda: env.reset(seed=seed), seconds, 50)
    env.close()
    return rate


def bench_vector(make, n: int, seconds: float, seed: int = 0) -> float:
    """Total env-steps/s of the vector env ``make(n)`` (autoreset inside) with random actions."""
    venv = make(n)
    venv.action_space.seed(seed)
    acts = [venv.action_space.sample() for _ in range(64)]

    def step(k):
        venv.step(acts[k % len(acts)])
        return False

    rate = _timed(step, lambda: venv.reset(seed=seed), seconds, 5) * n
    venv.close()
    return rate


def run(task: str = "slew", seconds: float = 1.0, sizes=(1, 64, 1024),
        integrators=("rk4",)) -> list[tuple]:
    """The benchmark rows ``(what, N, flexsat steps/s, reference steps/s, ratio)``, for each
    physics integrator (``EnvConfig.integrator``) asked for."""
    import gymnasium as gym
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    import flexsat_gym  # noqa: F401  (registers the ids)

    env_id = f"FlexSat-{task.capitalize()}-v0"
    rows = []
    for integ in integrators:
        tag = f" [{integ}]"
        f = bench_single(env_id, seconds, integrator=integ)
        p = bench_single("Pendulum-v1", seconds)
        rows.append((f"single {env_id}{tag} vs Pendulum-v1", 1, f, p, f / p))
        for n in sizes:
            f = bench_vector(lambda k, integ=integ: gym.make_vec(env_id, num_envs=k, integrator=integ,
                                                                 vectorization_mode="vector_entry_point"),
                             n, seconds)
            c = bench_vector(lambda k: CartPoleVectorEnv(num_envs=k), n, seconds)
            rows.append((f"vector {env_id}{tag} vs CartPoleVectorEnv", n, f, c, f / c))
    return rows


def format_table(rows) -> str:
    threads = os.environ.get("FLEXSAT_BLAS_THREADS", "1")
    out = [f"flexsat env benchmark (FLEXSAT_BLAS_THREADS={threads}; total env-steps/s)",
           f"{'benchmark':<52} {'N':>5} {'flexsat':>12} {'reference':>12} {'ratio':>8}"]
    for what, n, f, r, q in rows:
        out.append(f"{what:<52} {n:>5} {f:>12,.0f} {r:>12,.0f} {q:>8.3f}")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flexsat bench (envs)", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="slew", choices=("vibration", "slew", "disturbance"),
                    help="which FlexSat task to time (default slew)")
    ap.add_argument("--seconds", type=float, default=1.0,
                    help="minimum wall time per measurement [s] (default 1)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024],
                    help="vector env sizes N (default 1 64 1024)")
    ap.add_argument("--integrators", nargs="+", default=["rk4", "etd2"], choices=("rk4", "etd2"),
                    help="physics integrators to time (EnvConfig.integrator; default both)")
    ap.add_argument("--threads", type=int, default=None,
                    help="BLAS threads, 0 = library default (runs in a subprocess with "
                         "FLEXSAT_BLAS_THREADS set; default: the package policy, 1)")
    a = ap.parse_args(argv)
    want = None if a.threads is None else (str(a.threads) if a.threads > 0 else "keep")
    if want is not None and os.environ.get("FLEXSAT_BLAS_THREADS") != want:
        env = {**os.environ, "FLEXSAT_BLAS_THREADS": want}
        args = list(argv if argv is not None else sys.argv[1:])
        return subprocess.call([sys.executable, "-m", "flexsat_gym.envs.bench", *args], env=env)
    print(format_table(run(a.task, a.seconds, tuple(a.sizes), tuple(a.integrators))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
