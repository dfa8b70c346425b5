"""Compiled reaction-wheel terms of the derivative kernel: the wheels' torque on the hub (Eq. 15b')
and the wheel momentum rates (Eqs. W1–W4).

:func:`gyrostat_block` is called once per derivative by :func:`.kernels._rhs_blk` (inside the
numba-compiled kernels) for a block of ``L`` states stored as columns; without wheels it copies
the external torque and does nothing else, so a spacecraft without wheels goes through exactly
the floating-point operations it went through before wheels existed.  The readable form of the
same equations, the test oracle, is :func:`.equations.wheel_rates` and
:func:`.equations.gyrostat_torque` (docs/physics.md § 2.4).

Packed wheel parameters (:func:`pack_wheels`): ``WHEEL_FIELDS`` numbers per wheel appended to
the kernels' ``scal`` array after its first ``SCAL_BASE`` entries:
``[a (3), I_w, 1 / I_w, max_torque, max_speed, c_v, c_c, 1 / Omega_s]``.

numba's on-disk cache keys a function on its own source file only: after editing this module,
clear the cache of :mod:`.kernels` too (``__pycache__/kernels.*.nbi``/``.nbc``), or the cached
kernels keep the old wheel code.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["gyrostat_block", "pack_wheels", "WHEEL_FIELDS", "SCAL_BASE"]

#: numbers per wheel in the packed parameters, and where they start in ``scal``
WHEEL_FIELDS = 10
SCAL_BASE = 13


def pack_wheels(wheels) -> np.ndarray:
    """The packed parameters (``WHEEL_FIELDS`` per wheel, module docstring) of a sequence of
    :class:`~.params.ReactionWheel`."""
    rows = [[*w.axis, w.inertia, 1.0 / w.inertia, w.max_torque, w.max_speed, w.viscous_friction,
             w.coulomb_friction, 1.0 / w.coulomb_speed] for w in wheels]
    return np.array(rows, dtype=np.float64).reshape(-1)


@njit(cache=True, nogil=True, error_model="numpy")
def gyrostat_block(x, u, scal, o, ih, iu, mt, out, L):
    """Hub torque ``mt`` (3, L) = external torque ``u[0:3]`` plus the wheels' reaction
    ``-A h_dot - omega x (A h)`` (Eq. 15b'), and the wheel momentum rates into ``out[ih + i]``
    (Eq. W4), for a block of ``L`` states ``x`` (nx, L).

    ``o``: row of V in ``x`` (omega at ``o + 3``); ``ih``: row of the first wheel momentum in
    ``x`` and ``out``; ``iu``: row of the first wheel torque command in ``u``.  The number of
    wheels is ``(scal.shape[0] - SCAL_BASE) // WHEEL_FIELDS`` (zero: a plain copy)."""
    nw = (scal.shape[0] - SCAL_BASE) // WHEEL_FIELDS
    for a in range(3):
        for s in range(L):
            mt[a, s] = u[a, s]
    for i in range(nw):
        b = SCAL_BASE + WHEEL_FIELDS * i
        a0, a1, a2 = scal[b], scal[b + 1], scal[b + 2]
        inv_i, tmax, smax = scal[b + 4], scal[b + 5], scal[b + 6]
        cv, cc, inv_s = scal[b + 7], scal[b + 8], scal[b + 9]
        for s in range(L):
            w0, w1, w2 = x[o + 3, s], x[o + 4, s], x[o + 5, s]
            h = x[ih + i, s]
            om = h * inv_i - (a0 * w0 + a1 * w1 + a2 * w2)            # (W1) speed relative to the hub
            tau = u[iu + i, s]
            if tau > tmax:                                             # (W2) torque limit
                tau = tmax
            elif tau < -tmax:
                tau = -tmax
            if (om >= smax and tau > 0.0) or (om <= -smax and tau < 0.0):
                tau = 0.0                                              # (W2) speed limit
            hd = tau - (cv * om + cc * np.tanh(om * inv_s))            # (W3, W4)
            out[ih + i, s] = hd
            ah0, ah1, ah2 = a0 * h, a1 * h, a2 * h
            mt[0, s] -= a0 * hd + (w1 * ah2 - w2 * ah1)                # (15b')
            mt[1, s] -= a1 * hd + (w2 * ah0 - w0 * ah2)
            mt[2, s] -= a2 * hd + (w0 * ah1 - w1 * ah0)
