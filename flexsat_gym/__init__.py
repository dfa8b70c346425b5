"""flexsat_gym: Gymnasium environments for flexible spacecraft control.

Importing the package registers ``FlexSat-Vibration-v0``, ``FlexSat-Slew-v0`` and
``FlexSat-Disturbance-v0`` (see :mod:`flexsat_gym.envs`).
"""

__version__ = "0.1.0"

from flexsat_gym._threads import apply_blas_thread_policy as _apply_blas_thread_policy  # noqa: E402

_apply_blas_thread_policy()   # one BLAS thread by default: see flexsat_gym/_threads.py

from flexsat_gym.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
