"""Compile, once per machine, every numba kernel the envs use: ``flexsat compile``, and the
first stage of ``flexsat run``.

numba compiles a kernel the first time it is called and keeps the machine code in its on-disk
cache (``cache=True``), so only the first process on a machine pays for it.  Without a warm-up
that first process is the user's: the first ``reset``/``step`` of a single env then takes
about 25 s on an idle core (the physics driver :func:`~flexsat_gym.dynamics.kernels.run` and
the sensor, actuator and reward kernels of :mod:`.step_kernels`), and the first step of a batch
of :data:`~flexsat_gym.dynamics.kernels.PARALLEL_MIN_BATCH` or more envs about 40 s more (the
blocked, multi-core driver :func:`~flexsat_gym.dynamics.kernels.run_parallel`).  After
:func:`warm_up` both start at once in every process (the cache is loaded, in well under a
second).  Each stage says on stderr what it compiles, about how long it takes and, after, how
long it took (:class:`~flexsat_gym.util.progress.CompileNotice`); a stage whose kernels are
cached already says nothing.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flexsat_gym.dynamics import kernels
from flexsat_gym.util.progress import CompileNotice, cache_is_cold

from . import step_kernels
from .env import FlexSatEnv
from .vector import FlexSatVectorEnv

__all__ = ["Stage", "STAGES", "warm_up"]

#: the task the stages step (every FlexSat id uses the same kernels)
TASK = "vibration"


@dataclass(frozen=True)
class Stage:
    """One warm-up stage: ``what`` it compiles (for the notice), the ``kernels`` whose cache
    tells whether it must compile (pairs of a numba dispatcher and its approximate compile time
    [s] on an idle core), and the ``number of envs`` it steps (1: the single-state driver;
    ``PARALLEL_MIN_BATCH`` or more: the blocked one)."""

    name: str
    what: str
    kernels: tuple
    num_envs: int


def _env_kernels() -> tuple:
    names = ("sense", "actuate", "post_step", "wheel_info")
    return tuple((getattr(step_kernels, n), step_kernels.COMPILE_SECONDS[n]) for n in names)


def stages() -> tuple[Stage, ...]:
    """The warm-up stages: the single env, then the batch of envs."""
    single = Stage("single", "the physics and env kernels of a single env",
                   ((kernels.run, kernels.COMPILE_SECONDS["run"]), *_env_kernels()), 1)
    batch = Stage("batch", "the batch physics kernel of a vector env (blocks of "
                  f"{kernels.BLOCK} states, every core)",
                  ((kernels.run_parallel, kernels.COMPILE_SECONDS["run_parallel"]),),
                  kernels.PARALLEL_MIN_BATCH)
    return single, batch


STAGES = tuple(s.name for s in stages())


def _step_once(num_envs: int) -> None:
    """One reset and one zero-command step of the :data:`TASK`: a single env (``num_envs`` 1,
    what ``gym.make`` builds; with body torque, then with reaction wheels) or a vector env of
    ``num_envs``; every kernel such a step calls is compiled (or loaded from the cache) on the
    way."""
    if num_envs == 1:
        envs = [FlexSatEnv(task=TASK), FlexSatEnv(task=TASK, actuator={"kind": "reaction_wheels"})]
    else:
        envs = [FlexSatVectorEnv(num_envs=num_envs, task=TASK)]
    for env in envs:
        try:
            env.reset(seed=0)
            env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
        finally:
            env.close()


def warm_up(names: tuple[str, ...] = STAGES, log: Callable[[str], None] = print) -> dict[str, float]:
    """Compile (or load from numba's cache) the kernels of the stages ``names`` (see
    :data:`STAGES`), with a notice on stderr for each stage that compiles.  Returns the seconds
    each stage took; ``log`` gets one summary line."""
    chosen = [s for s in stages() if s.name in names]
    unknown = sorted(set(names) - {s.name for s in chosen})
    if unknown:
        raise ValueError(f"warm-up stages: expected some of {', '.join(STAGES)}, found {', '.join(unknown)}")
    took, compiled = {}, False
    for stage in chosen:
        compiled |= any(cache_is_cold(d) is not False for d, _ in stage.kernels)
        t0 = time.monotonic()
        with CompileNotice(stage.what, stage.kernels):
            _step_once(stage.num_envs)
        took[stage.name] = time.monotonic() - t0
    log(f"flexsat_gym: kernels ready ({', '.join(f'{k} {v:.1f} s' for k, v in took.items())}; "
        f"{'compiled and cached for this machine' if compiled else 'loaded from the cache'})")
    return took
