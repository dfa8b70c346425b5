"""Clamped–free beam eigenfunctions, used as the admissible functions of the assumed-modes method.

The boundary conditions of the paper's example (Eq. 36–37: clamped at the hub, free at the tip)
are those of a cantilever, whose eigenfunctions satisfy all of them (Rayleigh–Ritz comparison
functions).  With z = beta_i s and beta_i L the roots of cos(x) cosh(x) = -1
(1.875104, 4.694091, 7.854757, 10.995541, ...)::

    phi_i(s) = cosh z - cos z - sigma_i (sinh z - sin z),
    sigma_i  = (cosh beta_i L + cos beta_i L) / (sinh beta_i L + sin beta_i L).

``cosh z - sigma sinh z`` cancels catastrophically for high modes; it is evaluated here as
``((1 - sigma) e^z + (1 + sigma) e^-z) / 2`` with ``1 - sigma`` formed without cancellation, so
the shapes stay accurate to rounding for any mode count.

Normalisation: every shape is scaled to ``phi_i(L) = 1`` so that a modal coordinate is the tip
deflection contributed by that mode, in metres.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from scipy.optimize import brentq

__all__ = ["cantilever_roots", "cantilever_shapes", "cantilever_frequency"]


@cache
def _root(i: int) -> float:
    """beta_i L, the i-th (1-based) root of cos x cosh x + 1 = 0."""
    f = lambda x: math.cos(x) + 1.0 / math.cosh(x)  # noqa: E731  (same roots, no overflow)
    lo, hi = (0.5, math.pi) if i == 1 else ((i - 1) * math.pi, i * math.pi)
    return brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def cantilever_roots(n: int) -> np.ndarray:
    """The first ``n`` values beta_i L of the clamped–free beam (dimensionless)."""
    return np.array([_root(i) for i in range(1, n + 1)])


def cantilever_frequency(i: int, length: float, mass_per_length: float, stiffness: float) -> float:
    """Closed-form i-th natural frequency [rad/s] of a uniform cantilever: (beta_i L)^2 sqrt(EI/(rho L^4))."""
    return _root(i) ** 2 * math.sqrt(stiffness / (mass_per_length * length**4))


def cantilever_shapes(n: int, length: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mode shapes and their first two derivatives at stations ``s`` [m].

    Returns ``(phi, dphi, ddphi)``, each of shape ``(len(s), n)``, with units
    [-], [1/m], [1/m²]; every shape has unit tip value.
    """
    s = np.asarray(s, dtype=float)
    bl = cantilever_roots(n)                       # beta_i L
    beta = bl / length                             # [1/m]
    sh, ch = np.sinh(bl), np.cosh(bl)
    sigma = (ch + np.cos(bl)) / (sh + np.sin(bl))
    one_minus_sigma = (-np.exp(-bl) + np.sin(bl) - np.cos(bl)) / (sh + np.sin(bl))
    z = s[:, None] * beta[None, :]
    ep = 0.5 * one_minus_sigma * np.exp(z - 0.0)   # (1 - sigma) e^z / 2, O(1)
    em = 0.5 * (1.0 + sigma) * np.exp(-z)          # (1 + sigma) e^-z / 2
    c, sn = np.cos(z), np.sin(z)
    phi = ep + em - c + sigma * sn
    dphi = beta * (ep - em + sn + sigma * c)
    ddphi = beta**2 * (ep + em + c - sigma * sn)
    # tip value, evaluated the same stable way, for the unit-tip normalisation
    zl = bl
    tip = 0.5 * one_minus_sigma * np.exp(zl) + 0.5 * (1 + sigma) * np.exp(-zl) - np.cos(zl) + sigma * np.sin(zl)
    return phi / tip, dphi / tip, ddphi / tip
