"""Where ``flexsat benchmark`` runs its work: ``local`` (this machine: worker processes, live
progress; see :mod:`flexsat_gym.agents.benchmark`) or ``ray`` (every training run and every
evaluation a Ray task).

``--backend ray`` starts Ray on this machine (``ray.init()``) unless ``--address ADDR`` or the
``RAY_ADDRESS`` environment variable names an existing cluster (``ray start --head`` on one
node, ``ray start --address HEAD:6379`` on the others).  The tasks call the same functions as
the local backend, so the run folders, ``results.json`` and resumption (complete runs are
reused) are the same.  On a cluster the flexsat_gym code is shipped with the job
(``runtime_env`` ``py_modules``); its dependencies (``pip install flexsat-gym[train]``) must be
installed on every node, and ``--out`` must be a folder every node sees (a shared filesystem).
Each task asks for one CPU: the SB3 MLP policies train on the CPU (``device="cpu"``), so a GPU
cluster gives more parallel runs, not GPU training.  Needs the ``ray`` extra.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import flexsat_gym

from .errors import AgentsError

__all__ = ["BACKENDS", "ray_map"]

BACKENDS = ("local", "ray")


def _init(address: str | None) -> None:
    try:
        import ray  # the ray extra
    except ImportError:
        raise AgentsError('--backend ray needs Ray: pip install "flexsat-gym[ray]"') from None
    if ray.is_initialized():
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    if address:   # an existing cluster: ship this copy of the package with the job
        kw["runtime_env"] = {"py_modules": [str(Path(flexsat_gym.__file__).parent)]}
    try:
        ray.init(address=address, **kw)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise AgentsError(f"--backend ray: cannot start or reach Ray"
                          f"{f' at {address}' if address else ''} ({exc})") from None


def ray_map(fn: Callable, items: Sequence, address: str | None = None,
            log: Callable = print, what: str = "task") -> list:
    """``[fn(x) for x in items]``, each call a Ray task (one CPU), results in order."""
    if not items:
        return []
    _init(address)
    import ray  # the ray extra

    remote = ray.remote(num_cpus=1)(fn)
    refs = [remote.remote(x) for x in items]
    out: dict = {}
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for r in ready:
                out[r] = ray.get(r)
                log(f"  ray: {len(out)}/{len(refs)} {what}s done")
    except KeyboardInterrupt:
        for r in pending:
            ray.cancel(r)
        raise
    return [out[r] for r in refs]
