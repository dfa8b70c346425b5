"""BLAS thread pool policy, applied when ``flexsat_gym`` is imported.

The physics hot path is many small matrix products. OpenBLAS' thread pool costs far more than
it brings there, and collapses when the other core is busy: measured on the 2-core machine with
the other core loaded, a (1024 x 45) @ (45 x 45) product took 10.9 ms with 2 threads against
0.16 ms with 1. So on import the BLAS pool is limited to ``FLEXSAT_BLAS_THREADS`` threads
(default 1) through ``threadpoolctl``; set ``FLEXSAT_BLAS_THREADS=keep`` to leave it alone.
Torch keeps its own pool: training scripts call ``torch.set_num_threads`` themselves.
"""

from __future__ import annotations

import os
import sys

_limiter = None


def apply_blas_thread_policy() -> int | None:
    """Limit the BLAS pool as configured; returns the limit applied, or None."""
    global _limiter
    value = os.environ.get("FLEXSAT_BLAS_THREADS", "1").strip().lower()
    if value in ("keep", "", "0"):
        return None
    try:
        n = int(value)
    except ValueError:
        raise ValueError(f"FLEXSAT_BLAS_THREADS: expected a positive integer or 'keep', "
                         f"found {value!r}") from None
    if "numpy" not in sys.modules:   # cheapest: the pools read these when the libraries load
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, str(n))
    # numpy and scipy each bundle their own OpenBLAS: load both, then limit whatever is loaded
    # (imported here, not at the top: the variables above must be set before they load)
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:   # pragma: no cover - threadpoolctl is a core dependency
        return n
    _limiter = threadpool_limits(limits=n, user_api="blas")
    return n
