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

What it opens (docs/integrations.md, "What Ray opens"): a Ray started here
(:data:`LOCAL_RAY_INIT`) has its node address on the loopback interface (``127.0.0.1``), so its
GCS, raylet, object manager and worker ports are addressed on this machine only, and no
dashboard (``include_dashboard=False``; were one started, ``dashboard_host`` keeps it on
``127.0.0.1``).  Ray's ports have no authentication: any local user can connect to them while
the benchmark runs.  With ``--address`` this process joins that cluster as a driver, reachable
from the cluster's nodes (that is how a cluster works; secure it as Ray's docs say).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import flexsat_gym

from .errors import AgentsError

__all__ = ["BACKENDS", "LOCAL_RAY_INIT", "CLUSTER_RAY_INIT", "ray_init_kwargs", "ray_map"]

BACKENDS = ("local", "ray")

#: ``ray.init`` arguments of either case: no dashboard, the workers' output not forwarded
CLUSTER_RAY_INIT = {"include_dashboard": False, "log_to_driver": False}
#: ``ray.init`` arguments when Ray starts on this machine: everything on the loopback interface
#: (``_node_ip_address`` is the address the GCS, raylet and object manager advertise and bind)
LOCAL_RAY_INIT = {**CLUSTER_RAY_INIT, "dashboard_host": "127.0.0.1", "_node_ip_address": "127.0.0.1"}


def ray_init_kwargs(address: str | None) -> dict[str, Any]:
    """The keyword arguments of ``ray.init``: :data:`LOCAL_RAY_INIT` without ``address`` (Ray
    starts here), else :data:`CLUSTER_RAY_INIT` and this copy of the package shipped with the job."""
    if not address:
        return dict(LOCAL_RAY_INIT)
    return {**CLUSTER_RAY_INIT, "runtime_env": {"py_modules": [str(Path(flexsat_gym.__file__).parent)]}}


def _init(address: str | None) -> None:
    try:
        import ray  # the ray extra
    except ImportError:
        raise AgentsError('--backend ray needs Ray: pip install "flexsat-gym[ray]"') from None
    if ray.is_initialized():
        return
    address = address or os.environ.get("RAY_ADDRESS") or None
    try:
        ray.init(address=address, **ray_init_kwargs(address))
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
