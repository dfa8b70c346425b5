"""The BLAS thread policy applied on import (flexsat_gym/util/threads.py)."""

import json
import os
import subprocess
import sys

PROBE = ("import json, numpy, {mod}; from threadpoolctl import threadpool_info; "
         "print(json.dumps([d['num_threads'] for d in threadpool_info() if d['user_api'] == 'blas']))")


def _threads(env_value, mod="flexsat_gym"):
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "FLEXSAT_BLAS_THREADS")}
    if env_value is not None:
        env["FLEXSAT_BLAS_THREADS"] = env_value
    out = subprocess.run([sys.executable, "-c", PROBE.format(mod=mod)], env=env, capture_output=True,
                         text=True, timeout=120)
    return out.returncode, out.stdout, out.stderr


def test_import_limits_every_blas_pool_to_one_thread_by_default():
    rc, out, err = _threads(None)
    assert rc == 0, err
    counts = json.loads(out)
    assert counts and all(c == 1 for c in counts)


def test_keep_leaves_the_pools_alone_and_bad_values_are_named():
    rc, base, err = _threads(None, mod="scipy.linalg")
    rc2, kept, err2 = _threads("keep", mod="scipy.linalg, flexsat_gym")
    assert rc == 0 and rc2 == 0, err + err2
    assert json.loads(kept) == json.loads(base)
    rc3, _, err3 = _threads("many")
    assert rc3 != 0 and "FLEXSAT_BLAS_THREADS: expected a positive integer or 'keep', found 'many'" in err3
