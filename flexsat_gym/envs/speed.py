"""Environment speed benchmark (the env part of ``flexsat bench``): what a user runs, against a
gymnasium peer measured in the same run, with the ratio.

Rows (``FlexSat-<task>-v0``, default the Vibration task):

* ``gym.make`` loop with ``action_space.sample()`` inline, against ``Pendulum-v1`` (same loop);
* the same loop with actions presampled;
* SB3 PPO the rl-zoo way: ``make_vec_env(id, n_envs=8)``, ``MlpPolicy``, ``n_steps=256``,
  ``batch_size=256``, ``n_epochs=4``, torch with one thread: environment steps per second of
  ``learn`` (SB3's ``fps``), against Pendulum-v1 with the same settings (skipped with a note when
  stable-baselines3/torch are not installed);
* the native vector env at N = 1024 (``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
  total env-steps/s, presampled actions) against gymnasium's ``CartPoleVectorEnv``;
* with ``--wheels``: the single env and the native vector env with reaction wheels
  (``actuator.kind: reaction_wheels``) against the same id with body torque;

then the first-ever JIT compile time of the physics and the env kernels (a subprocess with an
empty numba cache) and a fresh process's latency to its first ``env.step`` with a warm cache (from
interpreter start, imports included).

Clocks: the single-env and PPO rows run on one thread, so they are timed in process CPU time
(steps per CPU second; on an idle machine that is the wall-clock rate, on a shared one it is
not distorted by the other jobs), as ``--rounds`` alternating flexsat/peer pairs whose medians
are shown (the ratio is the median of the pairs' ratios).  The vector rows use both cores and
are timed in wall-clock time.

Usage::

    python -m flexsat_gym.envs.speed [--task vibration] [--seconds 1.0] [--sizes 1024]
                                     [--ppo-steps 4096] [--rounds 3] [--no-ppo] [--no-startup]
                                     [--wheels]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time


def _timed(step, reset, seconds: float, min_steps: int, clock=time.perf_counter) -> float:
    """Calls per second of ``step(k)`` (``reset`` when it returns True), over >= ``seconds``
    of ``clock``."""
    reset()
    for k in range(min(3, min_steps)):          # warm-up
        if step(k):
            reset()
    n, t0 = 0, clock()
    while True:
        if step(n):
            reset()
        n += 1
        if n >= min_steps and clock() - t0 >= seconds:
            break
    return n / (clock() - t0)


def bench_single(env_id: str, seconds: float, seed: int = 0, inline: bool = True,
                 **make_kwargs) -> float:
    """Steps/s of one env made with ``gym.make``: ``action_space.sample()`` inside the loop
    (``inline``) or actions presampled."""
    import gymnasium as gym

    env = gym.make(env_id, **make_kwargs)
    env.action_space.seed(seed)
    if inline:
        def step(k):
            _, _, te, tr, _ = env.step(env.action_space.sample())
            return te or tr
    else:
        acts = [env.action_space.sample() for _ in range(4096)]

        def step(k):
            _, _, te, tr, _ = env.step(acts[k % len(acts)])
            return te or tr

    rate = _timed(step, lambda: env.reset(seed=seed), seconds, 50, clock=time.process_time)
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


def bench_ppo(env_id: str, total_steps: int, seed: int = 0) -> float:
    """Env steps/s of SB3 PPO trained the rl-zoo way (see the module docstring): the rate of a
    second ``learn`` call of ``total_steps``, after a first one of one rollout (warm-up)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    venv = make_vec_env(env_id, n_envs=8, seed=seed)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=4, seed=seed, verbose=0,
                device="cpu")
    model.learn(total_timesteps=8 * 256)
    t0 = time.process_time()
    model.learn(total_timesteps=total_steps, reset_num_timesteps=False)
    rate = total_steps / (time.process_time() - t0)
    venv.close()
    return rate


_FIRST_STEP = """\
import time, sys
t0 = float(sys.argv[1])
import gymnasium as gym
import flexsat_gym
env = gym.make(sys.argv[2])
env.reset(seed=0)
env.step(env.action_space.sample())
print(time.time() - t0)
"""

_COMPILE = """\
import time
import numpy as np
from flexsat_gym.dynamics import HybridModel, default_spacecraft, kernels
m = HybridModel(default_spacecraft())
x = m.state(omega=(0.01, 0.02, 0.03))
m.integrator()
t0 = time.process_time()
m.step(x, [0.1, 0.0, 0.0])
t1 = time.process_time()
m.step(np.tile(x, (kernels.PARALLEL_MIN_BATCH, 1)), [0.1, 0.0, 0.0])
t2 = time.process_time()
from flexsat_gym.envs import FlexSatEnv
env = FlexSatEnv()
t3 = time.process_time()
env.reset(seed=0)
env.step(np.zeros(3))
print(t1 - t0, t2 - t1, time.process_time() - t3)
"""


def startup_times(env_id: str) -> dict:
    """First-ever compile [s CPU] of the serial and the parallel physics kernels and of the env
    kernels (a reset and a step; empty numba cache in a subprocess), and a fresh process's wall
    time to its first ``env.step`` [s] (warm cache)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        r = subprocess.run([sys.executable, "-c", _COMPILE], env=env, capture_output=True,
                           text=True, check=True)
        out["compile_serial_s"], out["compile_parallel_s"], out["compile_env_s"] = map(
            float, r.stdout.split())
    subprocess.run([sys.executable, "-c", _FIRST_STEP, str(time.time()), env_id],
                   capture_output=True, check=True)          # makes sure the cache is warm
    r = subprocess.run([sys.executable, "-c", _FIRST_STEP, str(time.time()), env_id],
                       capture_output=True, text=True, check=True)
    out["first_step_s"] = float(r.stdout.split()[-1])
    return out


def _paired(flexsat, peer, rounds: int) -> tuple[float, float, float]:
    """``rounds`` alternating measurements of ``flexsat()`` and ``peer()``: the median of each
    and the median of the ratios pair by pair (robust when the machine's speed drifts)."""
    fs, ps = [], []
    for _ in range(rounds):
        fs.append(flexsat())
        ps.append(peer())
    return (statistics.median(fs), statistics.median(ps),
            statistics.median(f / p for f, p in zip(fs, ps, strict=True)))


def run(task: str = "vibration", seconds: float = 1.0, sizes=(1024,), ppo_steps: int = 4096,
        ppo: bool = True, rounds: int = 3, wheels: bool = False) -> list[tuple]:
    """The benchmark rows ``(what, flexsat rate, peer, peer rate, ratio)``.  The single-env and
    PPO rows (one thread each) are rates per second of process CPU time, ``rounds`` alternating
    pairs (medians); the vector rows are wall-clock rates (they use both cores).  ``wheels``:
    also the rows of :func:`wheel_rows`."""
    import gymnasium as gym
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    import flexsat_gym  # noqa: F401  (registers the ids)

    env_id = f"FlexSat-{task.capitalize()}-v0"
    rows = []
    for inline, what in ((True, "`gym.make` loop, `action_space.sample()` inline"),
                         (False, "same, actions presampled")):
        f, p, q = _paired(lambda inline=inline: bench_single(env_id, seconds, inline=inline),
                          lambda inline=inline: bench_single("Pendulum-v1", seconds, inline=inline), rounds)
        rows.append((what + " [steps per CPU s]", f, "Pendulum-v1", p, q))
    if ppo:
        try:
            import stable_baselines3  # noqa: F401
            import torch  # noqa: F401
        except ImportError:
            rows.append(("SB3 PPO the rl-zoo way: skipped (pip install flexsat-gym[train])",
                         float("nan"), "Pendulum-v1", float("nan"), float("nan")))
        else:
            f, p, q = _paired(lambda: bench_ppo(env_id, ppo_steps),
                              lambda: bench_ppo("Pendulum-v1", ppo_steps), rounds)
            rows.append(("SB3 PPO the rl-zoo way (make_vec_env n_envs=8, MlpPolicy, n_steps 256, "
                         "batch 256, 4 epochs, 1 torch thread) [env steps per CPU s]", f,
                         "Pendulum-v1", p, q))
    for n in sizes:
        f = bench_vector(lambda k: gym.make_vec(env_id, num_envs=k,
                                                vectorization_mode="vector_entry_point"),
                         n, seconds)
        c = bench_vector(lambda k: CartPoleVectorEnv(num_envs=k), n, seconds)
        rows.append((f"native vector env, N = {n} [env-steps/s]", f, "CartPoleVectorEnv", c, f / c))
    return rows + (wheel_rows(env_id, seconds, sizes, rounds) if wheels else [])


def wheel_rows(env_id: str, seconds: float, sizes, rounds: int) -> list[tuple]:
    """The id with reaction wheels (``actuator.kind: reaction_wheels``, four wheels) against
    the same id with body torque: the single env (presampled actions, CPU time, ``rounds``
    alternating pairs) and the native vector env at each of ``sizes`` (wall clock)."""
    import gymnasium as gym

    rw = {"actuator": {"kind": "reaction_wheels"}}
    f, p, q = _paired(lambda: bench_single(env_id, seconds, inline=False, **rw),
                      lambda: bench_single(env_id, seconds, inline=False), rounds)
    rows = [("single env with reaction wheels, actions presampled [steps per CPU s]", f,
             "body torque", p, q)]
    for n in sizes:
        f = bench_vector(lambda k: gym.make_vec(env_id, num_envs=k, vectorization_mode="vector_entry_point",
                                                **rw), n, seconds)
        c = bench_vector(lambda k: gym.make_vec(env_id, num_envs=k,
                                                vectorization_mode="vector_entry_point"), n, seconds)
        rows.append((f"native vector env with reaction wheels, N = {n} [env-steps/s]", f,
                     "body torque", c, f / c))
    return rows


def format_table(rows, env_id: str, startup: dict | None = None) -> str:
    out = [f"flexsat env benchmark: {env_id}, each peer measured in the same run (one-thread "
           f"rows: rates per CPU second of the process, medians of alternating pairs)",
           "", "| what a user runs | flexsat | peer | ratio |", "|---|---|---|---|"]
    for what, f, peer, r, q in rows:
        if f != f:   # NaN: skipped
            out.append(f"| {what} | – | {peer} – | – |")
        else:
            out.append(f"| {what} | {f:,.0f} | {peer} {r:,.0f} | {q:.3f} |")
    if startup:
        out += ["", f"first-ever JIT compile of the physics kernels (empty cache): "
                    f"{startup['compile_serial_s']:.1f} s CPU (serial), "
                    f"+{startup['compile_parallel_s']:.1f} s CPU (parallel batch driver), "
                    f"+{startup['compile_env_s']:.1f} s CPU (env kernels: actuator, sensors, "
                    f"reward, divergence check)",
                f"fresh process to its first env.step (warm cache, imports included): "
                f"{startup['first_step_s']:.2f} s"]
    return "\n".join(out)


class _Parser(argparse.ArgumentParser):
    """Bad arguments are a ValueError (one line), not a usage block and an exit."""

    def error(self, message: str):
        raise ValueError(" ".join(message.split()))


#: the range of each numeric argument: (low, high), both included (--sizes: each size)
LIMITS = {"seconds": (0.01, 600.0), "sizes": (1, 65_536), "ppo_steps": (1, 10_000_000), "rounds": (1, 100)}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The benchmark's arguments; ValueError ``"argument --NAME: ..."`` for a bad one (a
    number that is not finite or outside :data:`LIMITS` included)."""
    ap = _Parser(prog="flexsat bench (envs)", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="vibration", choices=("vibration", "slew", "disturbance"),
                    help="which FlexSat task to time (default vibration)")
    ap.add_argument("--seconds", type=float, default=1.0,
                    help="minimum time per measurement [s] (CPU time for the single-env rows, "
                         "wall time for the vector rows; default 1)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024],
                    help="native vector env sizes N (default 1024)")
    ap.add_argument("--ppo-steps", type=int, default=4096,
                    help="env steps of the timed PPO learn call (default 4096)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="alternating flexsat/peer pairs per one-thread row; the table shows "
                         "medians (default 3)")
    ap.add_argument("--no-ppo", action="store_true", help="skip the SB3 PPO row")
    ap.add_argument("--wheels", action="store_true",
                    help="also time the task with reaction wheels against body torque")
    ap.add_argument("--no-startup", action="store_true",
                    help="skip the compile-time and first-step subprocess measurements")
    a = ap.parse_args(argv)
    for name, (lo, hi) in LIMITS.items():
        for v in (getattr(a, name) if name == "sizes" else [getattr(a, name)]):
            if not lo <= v <= hi:      # NaN fails too
                raise ValueError(f"argument --{name.replace('_', '-')}: expected a number in "
                                 f"[{lo:g}, {hi:g}], found {v}")
    return a


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (ValueError for bad arguments, before anything runs)."""
    a = parse_args(argv)
    rows = run(a.task, a.seconds, tuple(a.sizes), a.ppo_steps, not a.no_ppo, a.rounds, a.wheels)
    startup = None if a.no_startup else startup_times(f"FlexSat-{a.task.capitalize()}-v0")
    print(format_table(rows, f"FlexSat-{a.task.capitalize()}-v0", startup))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ValueError as exc:
        sys.exit(f"python -m flexsat_gym.envs.speed: error: {exc}")
