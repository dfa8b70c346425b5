"""``flexsat envs``: the registered ids, presets and one env's observation layout.

* ``flexsat envs [ID] [--config PATH_OR_PRESET] [--yaml]``: the registered ids, and for one id
  its observation layout table (and, with ``--yaml``, its full configuration as YAML).
* ``flexsat compile [--stages single batch]``: compile the envs' numba kernels for this machine
  once (:func:`flexsat_gym.envs.warmup.warm_up`), so no later process waits for them.

The env speed benchmark is :func:`flexsat_gym.envs.speed.main` (``python -m
flexsat_gym.envs.speed``); ``flexsat bench`` runs it next to the physics benchmark.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import yaml

from flexsat_gym.envs import ENV_IDS, env_presets, spacecraft_presets
from flexsat_gym.envs.warmup import STAGES, warm_up


def _cmd_envs(args: argparse.Namespace) -> int:
    if args.id is None:
        w_id = max(len(i) for i in ENV_IDS)          # column widths from the ids themselves
        w_task = max(len(str(t)) for t, _, _ in ENV_IDS.values())
        for env_id, (task, steps, threshold) in ENV_IDS.items():
            print(f"{env_id:<{w_id}}  task={task:<{w_task}}  max_episode_steps={steps:<5} "
                  f"reward_threshold={threshold}")
        print(f"spacecraft presets: {', '.join(spacecraft_presets())}")
        print(f"env presets:        {', '.join(env_presets())}")
        return 0
    if args.id not in ENV_IDS:     # another package's id has no FlexSat layout to show
        raise ValueError(f"{args.id!r} is not a FlexSat env id; expected one of {', '.join(ENV_IDS)}")
    kw = {"config": args.config} if args.config else {}
    env = gym.make(args.id, **kw)
    u = env.unwrapped
    print(f"{args.id}: observation {env.observation_space.shape}, action {env.action_space}")
    print(u.core.layout.describe())
    if args.yaml:
        print(yaml.safe_dump(u.config.to_dict(), sort_keys=False))
    return 0


ENVS_DESCRIPTION = """\
Without an id: list the registered FlexSat env ids (task, episode length, reward threshold)
and the spacecraft and env presets. With an id: its observation and action spaces and its
observation layout (slice, unit, scale and noise of every channel; obs[slice] * scale is the
sensed value); --yaml adds its full configuration as YAML (every setting gym.make accepts).
Reads the --config file if given; writes no files.

examples:
  flexsat envs
  flexsat envs FlexSat-Slew-v0 --config configs/env/slew_randomized.yaml --yaml"""


def _cmd_compile(args: argparse.Namespace) -> int:
    warm_up(tuple(args.stages))
    return 0


COMPILE_DESCRIPTION = """\
Compile the physics and env kernels for this machine, once: numba keeps the machine code in its
on-disk cache, so afterwards every process starts stepping at once. Without it, the first
single-env step on a fresh install waits about 25 s on an idle core, and the first step of a
batch of 24 or more envs about 40 s more (a notice on stderr says so). `flexsat run` does this
first. Stages: single (one env: what gym.make builds), batch (the blocked multi-core driver of
the vector env). Prints how long each stage took; writes only numba's cache (NUMBA_CACHE_DIR,
else __pycache__ beside the package's sources).

examples:
  flexsat compile
  flexsat compile --stages single"""


def add_commands(sub) -> None:
    p = sub.add_parser("envs", help="list the FlexSat env ids, or show one env's observation "
                                    "layout and configuration",
                       description=ENVS_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("id", nargs="?", default=None, help="an env id, e.g. FlexSat-Slew-v0")
    p.add_argument("--config", default=None, help="env preset name or YAML path")
    p.add_argument("--yaml", action="store_true", help="print the full configuration as YAML")
    p.set_defaults(func=_cmd_envs)
    c = sub.add_parser("compile", help="compile the physics and env kernels for this machine, once "
                                       "(numba's cache; flexsat run does it first)",
                       description=COMPILE_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("--stages", nargs="+", choices=STAGES, default=list(STAGES),
                   help=f"what to compile (default: {' '.join(STAGES)})")
    c.set_defaults(func=_cmd_compile)
