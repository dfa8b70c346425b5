"""flexsat_gym: Gymnasium environments for flexible spacecraft control.

Importing the package registers ``FlexSat-Vibration-v0``, ``FlexSat-Slew-v0`` and
``FlexSat-Disturbance-v0`` (see :mod:`flexsat_gym.envs`).
"""

#: the package version (semantic versioning; what changed: CHANGELOG.md). The single source:
#: pyproject.toml reads it from here. Env ids carry their own version (``-v0``).
__version__ = "0.2.0"

from flexsat_gym.util.threads import apply_blas_thread_policy as _apply_blas_thread_policy  # noqa: E402

_apply_blas_thread_policy()   # one BLAS thread by default: see flexsat_gym/util/threads.py

from flexsat_gym.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
