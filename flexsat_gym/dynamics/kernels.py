"""The compiled hot path: the state derivative and the exponential control steps as numba kernels.

One code path for one state and a batch: every kernel works on ``(B, nx)`` arrays (a single state
is a batch of one) and handles one state at a time in :func:`_step_one` (the derivative, one
ETDRK4 or one ETD2RK step; its only call of the derivative :func:`_rhs_one` sits in the stage
loop, which keeps the compile time down); the batch drivers loop over states, serially
(:func:`run`) or, for large batches, with ``prange`` over blocks of states on all cores
(:func:`run_parallel`).  Nothing here allocates per state: each block of states gets one set of
work arrays.  :class:`CompiledModel` is the Python entry.

The equations are those of :mod:`.equations` (the readable oracle, Eqs. 13–15, 17, 28–34), with
the exact structure of beams whose two bending directions share the mode shapes (always the case
here).  For appendage k with e2 / e3 coordinates ``a``, ``b`` and 1-D modal mass ``M1`` (the
diagonal blocks of ``Mee``, which is block diagonal, one block per appendage and direction)::

    sum_i w_ij eta_i         = e1 gamma_j,      gamma = [-M1 b; M1 a]          (G = h + e1 gamma)
    sum_ij J2_ij eta_i eta_j = (s_aa + s_bb) I - s_aa e2 e2^T - s_bb e3 e3^T - s_ab (e2 e3^T + e3 e2^T)
    s_aa = a^T M1 a,  s_bb = b^T M1 b,  s_ab = a^T M1 b

so the ``O(N^2)`` and ``O(N^2 x 9)`` contractions of the generic invariants become block products.
The tests check every kernel against :mod:`.equations` to rounding.  ``Mee^-1`` is constant, so
the solve is the 6x6 Schur complement onto the rigid accelerations ``S = M_rr - M_re Mee^-1 M_er``.

Compilation is lazy (first call) and cached on disk (``cache=True``): importing the package
compiles nothing.

Packed model arrays (built by :func:`pack_model`; layouts are fixed by the ``_I*`` indices):

* ``scal`` (13,): ``[m, c0 (3), J0 (9, row-major)]``
* ``mats`` (6, N, N): ``Mee, Mee^-1, K, C, G1, G2`` (all block diagonal)
* ``ph`` (2, 3, N): ``P, h``;  ``J1`` (N, 3, 3)
* ``geo`` (n_app, 4, 3): ``e1, e2, e3, r_k`` per appendage
* ``coord`` (3, N) int: appendage, direction (0: e2, 1: e3), partner coordinate (same mode,
  other direction) of each elastic coordinate;  ``blocks`` (n_blocks + 1,) int: block starts
* ``flags`` (2,) int: ``[attitude size (4 quaternion, 3 angles), geometric stiffening]``

Propagators of an exponential step (:func:`pack_propagators`): the linear part ``L`` vanishes on
the kinematic rows and columns and on the V, omega columns, so every ``phi_k(h L)`` is
``s_k I`` there; ``props`` (n, nd, 2N) holds the dense rest (rows of the dynamic part, columns
eta and eta_dot) with the ``s_k I`` part removed, ``pscal`` (n,) the ``s_k``.

Floating point: the kernels may reassociate sums (``fastmath`` reassoc/contract only: results
differ from the numpy formulation by rounding, ~1e-16 relative); NaN and inf propagate as in
numpy (no "no-NaN" assumptions), which is what divergence detection relies on.
"""

from __future__ import annotations

import os
import threading

import numba
import numpy as np
from numba import njit, prange

__all__ = ["CompiledModel", "pack_model", "pack_propagators", "run", "run_parallel", "KIND_RHS", "KIND_ETDRK4",
           "KIND_ETD2RK", "PARALLEL_MIN_BATCH", "BLOCK", "work_size", "parallel_blocks",
           "ETDRK4_SLOTS", "ETD2RK_SLOTS", "THREADING_LAYER"]

#: kernel kinds of :func:`run`
KIND_RHS, KIND_ETDRK4, KIND_ETD2RK = 0, 1, 2
#: batches at least this large are stepped on all cores (:func:`run_parallel`)
PARALLEL_MIN_BATCH = 64
#: LLVM fast-math flags: reassociation and FMA contraction only (NaN/inf semantics kept)
_FAST = {"reassoc", "contract"}
#: states per block of the parallel driver (one work array per block)
BLOCK = 16

# propagator slots: ETDRK4 uses E, E2, P2, F1, F2, F3 and L; ETD2RK uses E, P1, P2 and L
ETDRK4_SLOTS = ("E", "E2", "P2", "F1", "F2", "F3", "L")
ETD2RK_SLOTS = ("E", "P1", "P2", "L")


def pack_model(model) -> tuple:
    """The model's constant arrays in the kernels' packed layout (see the module docstring)."""
    inv = model.inv
    N = inv.n_elastic
    apps = model.spacecraft.appendages
    scal = np.concatenate([[inv.mass], inv.c0, inv.J0.ravel()]).astype(np.float64)
    Mi = np.linalg.inv(inv.Mee) if N else np.zeros((0, 0))
    mats = np.ascontiguousarray(np.stack([inv.Mee, Mi, inv.K, inv.C, inv.G1, inv.G2]).reshape(6, N, N),
                                dtype=np.float64)
    ph = np.ascontiguousarray(np.stack([inv.P, inv.h]).reshape(2, 3, N), dtype=np.float64)
    J1 = np.ascontiguousarray(inv.J1.reshape(N, 3, 3), dtype=np.float64)
    geo = np.ascontiguousarray(np.stack([inv.axes, inv.bend2, inv.bend3, inv.roots], axis=1)
                               .reshape(len(apps), 4, 3), dtype=np.float64)
    coord = np.zeros((3, N), dtype=np.int64)
    starts = [0]
    for k, a in enumerate(apps):
        o, n = int(inv.offsets[k]), a.n_modes
        for d in range(2):
            sl = slice(o + d * n, o + (d + 1) * n)
            coord[0, sl] = k
            coord[1, sl] = d
            coord[2, sl] = np.arange(o + (1 - d) * n, o + (2 - d) * n)
            starts.append(o + (d + 1) * n)
    blocks = np.array(starts, dtype=np.int64)
    # the kernels rely on Mee, K, C, G1, G2 being block diagonal with these blocks
    mask = np.zeros((N, N), dtype=bool)
    for b in range(len(blocks) - 1):
        mask[blocks[b]:blocks[b + 1], blocks[b]:blocks[b + 1]] = True
    if N and np.any(mats[:, ~mask] != 0.0):   # pragma: no cover - guaranteed by compute_invariants
        raise ValueError("pack_model: the modal matrices are not block diagonal per appendage and direction")
    flags = np.array([model.sl_att.stop - model.sl_att.start, int(model.geometric_stiffening and N > 0)],
                     dtype=np.int64)
    return scal, mats, ph, J1, geo, coord, blocks, flags


def pack_propagators(model, matrices: dict, slots: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(props, pscal)`` for the named full ``(nx, nx)`` matrices in ``slots`` order."""
    d0 = model.sl_dyn.start
    e0 = model.sl_eta.start
    nx = model.nx
    props = np.zeros((len(slots), nx - d0, nx - e0))
    pscal = np.zeros(len(slots))
    I = np.eye(nx)
    for k, name in enumerate(slots):
        Mf = matrices[name]
        s = Mf[0, 0]
        rest = Mf - s * I
        # everything outside rows d0: / columns e0: is s I (L vanishes there): check it
        outside = rest.copy()
        outside[d0:, e0:] = 0.0
        if np.max(np.abs(outside)) > 1e-12 * max(1.0, np.max(np.abs(Mf))):  # pragma: no cover
            raise ValueError(f"pack_propagators: {name} is not s I outside the elastic columns")
        props[k] = rest[d0:, e0:]
        pscal[k] = s
    return np.ascontiguousarray(props), pscal


def work_size(model) -> int:
    """Length of the derivative's work array (its temporaries)."""
    return 10 * model.n_elastic + 69 + 6 * len(model.spacecraft.appendages)


# --------------------------------------------------------------------------- the derivative
@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def _rhs_one(x, tq, F, Q, scal, mats, ph, J1, geo, coord, blocks, flags, out, w, w2):
    """Derivative of one state ``x`` (nx,) into ``out``.  Work arrays (indexed by offset, no
    views, so no reference counting in the hot loop): ``w`` (work_size,) and ``w2`` (18, N)
    holding ``M_re = [P; G]`` (rows 0-5), ``M_er^T`` (6-11) and ``(Mee^-1 M_er)^T`` (12-17)."""
    na = flags[0]
    stiff = flags[1] != 0
    N = Q.shape[0]
    nap = geo.shape[0]
    o = 3 + na
    ie = o + 6              # eta in x
    idd = o + 6 + N         # eta_dot in x
    m = scal[0]
    V0, V1, V2 = x[o], x[o + 1], x[o + 2]
    w0, w1, w2_ = x[o + 3], x[o + 4], x[o + 5]
    # offsets into w
    oMe, oMd, oKe, oCe, og1, og2 = 0, N, 2 * N, 3 * N, 4 * N, 5 * N
    ogam, ogamd, ofe, oy = 6 * N, 7 * N, 8 * N, 9 * N
    oS = 10 * N
    orr = oS + 36
    oc = orr + 6
    oPed = oc + 3
    ohed = oPed + 3
    oJ = ohed + 3
    oJd = oJ + 9
    oq = oJd + 9
    # block-diagonal products: Mee eta, Mee eta_dot, K eta, C eta_dot, G1 eta, G2 eta
    for b in range(blocks.shape[0] - 1):
        s0, s1 = blocks[b], blocks[b + 1]
        for i in range(s0, s1):
            a_me = 0.0
            a_md = 0.0
            a_k = 0.0
            a_c = 0.0
            a_g1 = 0.0
            a_g2 = 0.0
            for j in range(s0, s1):
                ej = x[ie + j]
                dj = x[idd + j]
                a_me += mats[0, i, j] * ej
                a_md += mats[0, i, j] * dj
                a_k += mats[2, i, j] * ej
                a_c += mats[3, i, j] * dj
                a_g1 += mats[4, i, j] * ej
                a_g2 += mats[5, i, j] * ej
            w[oMe + i] = a_me
            w[oMd + i] = a_md
            w[oKe + i] = a_k
            w[oCe + i] = a_c
            w[og1 + i] = a_g1
            w[og2 + i] = a_g2
    for j in range(N):   # gamma = [-M1 b; M1 a]: sum_i w_ij eta_i = e1 gamma_j
        sg = -1.0 if coord[1, j] == 0 else 1.0
        w[ogam + j] = sg * w[oMe + coord[2, j]]
        w[ogamd + j] = sg * w[oMd + coord[2, j]]
    # c = c0 + P eta (Eq. 14a), P eta_dot, h eta_dot; J(eta), J_dot (Eq. 14b): J0 + J1 part
    for a in range(3):
        ca = scal[1 + a]
        pa = 0.0
        ha = 0.0
        for j in range(N):
            ca += ph[0, a, j] * x[ie + j]
            pa += ph[0, a, j] * x[idd + j]
            ha += ph[1, a, j] * x[idd + j]
        w[oc + a] = ca
        w[oPed + a] = pa
        w[ohed + a] = ha
        for bb in range(3):
            ja = scal[4 + 3 * a + bb]
            jd = 0.0
            for j in range(N):
                ja += J1[j, a, bb] * x[ie + j]
                jd += J1[j, a, bb] * x[idd + j]
            w[oJ + 3 * a + bb] = ja
            w[oJd + 3 * a + bb] = jd
    # J2 part, per appendage: s_aa, s_bb, s_ab and their rates
    for k in range(6 * nap):
        w[oq + k] = 0.0
    for j in range(N):
        q = oq + 6 * coord[0, j]
        pj = coord[2, j]
        ej = x[ie + j]
        dj = x[idd + j]
        if coord[1, j] == 0:
            w[q] += ej * w[oMe + j]
            w[q + 2] += ej * w[oMe + pj]
            w[q + 3] += 2.0 * dj * w[oMe + j]
            w[q + 5] += dj * w[oMe + pj] + ej * w[oMd + pj]
        else:
            w[q + 1] += ej * w[oMe + j]
            w[q + 4] += 2.0 * dj * w[oMe + j]
    for k in range(nap):
        q = oq + 6 * k
        for a in range(3):
            for bb in range(3):
                e2e2 = geo[k, 1, a] * geo[k, 1, bb]
                e3e3 = geo[k, 2, a] * geo[k, 2, bb]
                e23 = geo[k, 1, a] * geo[k, 2, bb] + geo[k, 2, a] * geo[k, 1, bb]
                dlt = 1.0 if a == bb else 0.0
                w[oJ + 3 * a + bb] += ((w[q] + w[q + 1]) * dlt - w[q] * e2e2
                                       - w[q + 1] * e3e3 - w[q + 2] * e23)
                w[oJd + 3 * a + bb] += ((w[q + 3] + w[q + 4]) * dlt - w[q + 3] * e2e2
                                        - w[q + 4] * e3e3 - w[q + 5] * e23)
    c0, c1, c2 = w[oc], w[oc + 1], w[oc + 2]
    # momenta (Eq. 13): p = m V + omega x c + P eta_dot, H = c x V + J omega + G eta_dot
    p0 = m * V0 + (w1 * c2 - w2_ * c1) + w[oPed]
    p1 = m * V1 + (w2_ * c0 - w0 * c2) + w[oPed + 1]
    p2 = m * V2 + (w0 * c1 - w1 * c0) + w[oPed + 2]
    H0 = (c1 * V2 - c2 * V1) + w[oJ] * w0 + w[oJ + 1] * w1 + w[oJ + 2] * w2_ + w[ohed]
    H1 = (c2 * V0 - c0 * V2) + w[oJ + 3] * w0 + w[oJ + 4] * w1 + w[oJ + 5] * w2_ + w[ohed + 1]
    H2 = (c0 * V1 - c1 * V0) + w[oJ + 6] * w0 + w[oJ + 7] * w1 + w[oJ + 8] * w2_ + w[ohed + 2]
    for j in range(N):
        k = coord[0, j]
        ge = w[ogam + j] * x[idd + j]
        H0 += geo[k, 0, 0] * ge
        H1 += geo[k, 0, 1] * ge
        H2 += geo[k, 0, 2] * ge
    # (15a): m V_dot - c~ omega_dot + P eta_ddot = F - omega x (P eta_dot + p)
    s0_, s1_, s2_ = w[oPed] + p0, w[oPed + 1] + p1, w[oPed + 2] + p2
    w[orr] = F[0] - (w1 * s2_ - w2_ * s1_)
    w[orr + 1] = F[1] - (w2_ * s0_ - w0 * s2_)
    w[orr + 2] = F[2] - (w0 * s1_ - w1 * s0_)
    # (15b): c~ V_dot + J omega_dot + G eta_ddot = M + V x (P eta_dot - p) - J_dot omega - omega x H
    d0_, d1_, d2_ = w[oPed] - p0, w[oPed + 1] - p1, w[oPed + 2] - p2
    w[orr + 3] = (tq[0] + (V1 * d2_ - V2 * d1_)
                  - (w[oJd] * w0 + w[oJd + 1] * w1 + w[oJd + 2] * w2_) - (w1 * H2 - w2_ * H1))
    w[orr + 4] = (tq[1] + (V2 * d0_ - V0 * d2_)
                  - (w[oJd + 3] * w0 + w[oJd + 4] * w1 + w[oJd + 5] * w2_) - (w2_ * H0 - w0 * H2))
    w[orr + 5] = (tq[2] + (V0 * d1_ - V1 * d0_)
                  - (w[oJd + 6] * w0 + w[oJd + 7] * w1 + w[oJd + 8] * w2_) - (w0 * H1 - w1 * H0))
    # (15c): f_e = Q - K eta - C eta_dot - 2 omega.(e1 gamma_dot) + p_j.(V x omega)
    #              + 1/2 omega^T dJ/deta_j omega + stiffening (Eq. 28-29, 34 generalised)
    vw0 = V1 * w2_ - V2 * w1
    vw1 = V2 * w0 - V0 * w2_
    vw2 = V0 * w1 - V1 * w0
    wsq = w0 * w0 + w1 * w1 + w2_ * w2_
    for j in range(N):
        k = coord[0, j]
        pj = coord[2, j]
        e10, e11, e12 = geo[k, 0, 0], geo[k, 0, 1], geo[k, 0, 2]
        we1 = w0 * e10 + w1 * e11 + w2_ * e12
        we2 = w0 * geo[k, 1, 0] + w1 * geo[k, 1, 1] + w2_ * geo[k, 1, 2]
        we3 = w0 * geo[k, 2, 0] + w1 * geo[k, 2, 1] + w2_ * geo[k, 2, 2]
        # 1/2 omega^T J1_j omega
        j1 = (w0 * (J1[j, 0, 0] * w0 + J1[j, 0, 1] * w1 + J1[j, 0, 2] * w2_)
              + w1 * (J1[j, 1, 0] * w0 + J1[j, 1, 1] * w1 + J1[j, 1, 2] * w2_)
              + w2_ * (J1[j, 2, 0] * w0 + J1[j, 2, 1] * w1 + J1[j, 2, 2] * w2_))
        # omega^T (sum_i J2_ij eta_i) omega, from the structured J2 above
        we = we2 if coord[1, j] == 0 else we3
        cen = w[oMe + j] * (wsq - we * we) - w[oMe + pj] * we2 * we3
        f = (Q[j] - w[oKe + j] - w[oCe + j] - 2.0 * we1 * w[ogamd + j]
             + ph[0, 0, j] * vw0 + ph[0, 1, j] * vw1 + ph[0, 2, j] * vw2 + 0.5 * j1 + cen)
        # the coupling blocks M_re = [P; G] and M_er = M_re^T - g [e1^T, (r_k x e1)^T]
        for a in range(3):
            w2[a, j] = ph[0, a, j]
            w2[6 + a, j] = ph[0, a, j]
            gja = ph[1, a, j] + geo[k, 0, a] * w[ogam + j]
            w2[3 + a, j] = gja
            w2[9 + a, j] = gja
        if stiff:
            r0, r1, r2 = geo[k, 3, 0], geo[k, 3, 1], geo[k, 3, 2]
            wr = w0 * r0 + w1 * r1 + w2_ * r2
            e1r = e10 * r0 + e11 * r1 + e12 * r2
            # alpha0 without the accelerations: e1.(omega x V + omega x (omega x r_k))
            alpha0 = -(e10 * vw0 + e11 * vw1 + e12 * vw2) + we1 * wr - wsq * e1r
            alpha1 = we1 * we1 - wsq
            gj = w[og1 + j]
            f += alpha0 * gj + alpha1 * w[og2 + j]
            w2[6, j] -= gj * e10
            w2[7, j] -= gj * e11
            w2[8, j] -= gj * e12
            w2[9, j] -= gj * (r1 * e12 - r2 * e11)
            w2[10, j] -= gj * (r2 * e10 - r0 * e12)
            w2[11, j] -= gj * (r0 * e11 - r1 * e10)
        w[ofe + j] = f
    # y = Mee^-1 f_e, Z = Mee^-1 M_er (block diagonal)
    for b in range(blocks.shape[0] - 1):
        s0, s1 = blocks[b], blocks[b + 1]
        for i in range(s0, s1):
            ay = 0.0
            for j in range(s0, s1):
                ay += mats[1, i, j] * w[ofe + j]
            w[oy + i] = ay
            for a in range(6):
                az = 0.0
                for j in range(s0, s1):
                    az += mats[1, i, j] * w2[6 + a, j]
                w2[12 + a, i] = az
    # Schur complement S = M_rr - M_re Z, right side r = f_r - M_re y
    for k in range(36):
        w[oS + k] = 0.0
    for a in range(3):
        w[oS + 7 * a] = m
        for bb in range(3):
            w[oS + 6 * (3 + a) + 3 + bb] = w[oJ + 3 * a + bb]
    # -c~ in the upper right, c~ in the lower left (c~ b = c x b)
    w[oS + 4], w[oS + 5], w[oS + 9], w[oS + 11], w[oS + 15], w[oS + 16] = c2, -c1, -c2, c0, c1, -c0
    w[oS + 24], w[oS + 30], w[oS + 19], w[oS + 31], w[oS + 20], w[oS + 26] = c2, -c1, -c2, c0, c1, -c0
    for a in range(6):
        ra = w[orr + a]
        for j in range(N):
            ra -= w2[a, j] * w[oy + j]
        w[orr + a] = ra
        for bb in range(6):
            sab = w[oS + 6 * a + bb]
            for j in range(N):
                sab -= w2[a, j] * w2[12 + bb, j]
            w[oS + 6 * a + bb] = sab
    # 6x6 solve, Gaussian elimination with partial pivoting
    for col in range(6):
        piv = col
        best = abs(w[oS + 7 * col])
        for i in range(col + 1, 6):
            if abs(w[oS + 6 * i + col]) > best:
                best = abs(w[oS + 6 * i + col])
                piv = i
        if piv != col:
            for bb in range(6):
                tmp = w[oS + 6 * col + bb]
                w[oS + 6 * col + bb] = w[oS + 6 * piv + bb]
                w[oS + 6 * piv + bb] = tmp
            tmp = w[orr + col]
            w[orr + col] = w[orr + piv]
            w[orr + piv] = tmp
        inv_p = 1.0 / w[oS + 7 * col]
        for i in range(col + 1, 6):
            fct = w[oS + 6 * i + col] * inv_p
            for bb in range(col, 6):
                w[oS + 6 * i + bb] -= fct * w[oS + 6 * col + bb]
            w[orr + i] -= fct * w[orr + col]
    for i in range(5, -1, -1):
        acc = w[orr + i]
        for bb in range(i + 1, 6):
            acc -= w[oS + 6 * i + bb] * w[orr + bb]
        w[orr + i] = acc / w[oS + 7 * i]
    # out = [R_dot, attitude_dot, V_dot, omega_dot, eta_dot, eta_ddot]
    for a in range(6):
        out[o + a] = w[orr + a]
    for j in range(N):
        out[ie + j] = x[idd + j]
        acc = w[oy + j]
        for a in range(6):
            acc -= w2[12 + a, j] * w[orr + a]
        out[idd + j] = acc
    # kinematics (Eq. 17a-b)
    if na == 4:
        q0, q1, q2, q3 = x[3], x[4], x[5], x[6]
        # C_bi(q) as the homogeneous quadratic form (diagonal '1' = |q|^2)
        out[0] = ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * V0 + 2.0 * (q1 * q2 - q0 * q3) * V1
                  + 2.0 * (q1 * q3 + q0 * q2) * V2)
        out[1] = (2.0 * (q1 * q2 + q0 * q3) * V0 + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * V1
                  + 2.0 * (q2 * q3 - q0 * q1) * V2)
        out[2] = (2.0 * (q1 * q3 - q0 * q2) * V0 + 2.0 * (q2 * q3 + q0 * q1) * V1
                  + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * V2)
        # q_dot = 1/2 q (x) [0, omega]
        out[3] = 0.5 * (-q1 * w0 - q2 * w1 - q3 * w2_)
        out[4] = 0.5 * (q0 * w0 + q2 * w2_ - q3 * w1)
        out[5] = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2_)
        out[6] = 0.5 * (q0 * w2_ + q1 * w1 - q2 * w0)
    else:
        t1, t2, t3 = x[3], x[4], x[5]
        s1, cs1 = np.sin(t1), np.cos(t1)
        s2, cs2 = np.sin(t2), np.cos(t2)
        s3, cs3 = np.sin(t3), np.cos(t3)
        # C^T of Eq. (24a) times V
        out[0] = (cs2 * cs3 + s1 * s2 * s3) * V0 + (-cs2 * s3 + s1 * s2 * cs3) * V1 + cs1 * s2 * V2
        out[1] = cs1 * s3 * V0 + cs1 * cs3 * V1 - s1 * V2
        out[2] = (-s2 * cs3 + s1 * cs2 * s3) * V0 + (s2 * s3 + s1 * cs2 * cs3) * V1 + cs1 * cs2 * V2
        # theta_dot = D^-1 omega (Eq. 25d-f)
        out[3] = cs3 * w0 - s3 * w1
        th2 = (s3 * w0 + cs3 * w1) / cs1
        out[4] = th2
        out[5] = w2_ + s1 * th2


# --------------------------------------------------------------------------- exponential steps
@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def _mv_add(P, s, v, out, d0, e0):
    """out += phi v for one propagator ``phi = s I + [dense block P on rows d0:, columns e0:]``."""
    nx = v.shape[0]
    if s != 0.0:
        for i in range(nx):
            out[i] += s * v[i]
    for i in range(P.shape[0]):
        acc = 0.0
        for j in range(P.shape[1]):
            acc += P[i, j] * v[e0 + j]
        out[d0 + i] += acc


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def _step_one(kind, x, tq, F, Q, scal, mats, ph, J1, geo, coord, blocks, flags, props, pscal,
              d0, e0, out, st, rw, rw2):
    """Kernel ``kind`` for one state ``x``: the derivative (kind 0) or one exponential step.

    ``st`` (9, nx): stage inputs ``y_s`` in rows 0-3, their ``N_s = f(y_s) - L y_s`` in rows 4-7,
    scratch in row 8.  ETDRK4 (Cox–Matthews; slots E, E2, P2, F1, F2, F3, L)::

        y0 = u,  y1 = e^{hL/2} u + P2 N0,  y2 = e^{hL/2} u + P2 N1,
        y3 = e^{hL/2} y1 + P2 (2 N2 - N0),  u+ = E u + F1 N0 + F2 (N1 + N2) + F3 N3

    ETD2RK (slots E, P1, P2, L):  y0 = u,  y1 = e^{hL} u + h phi1 N0,  u+ = y1 + h phi2 (N1 - N0).
    The quaternion is renormalised after a step."""
    nx = x.shape[0]
    n_stages = 1 if kind == 0 else (4 if kind == 1 else 2)
    kL = 6 if kind == 1 else 3
    tmp = st[8]
    for s in range(n_stages):
        y = st[s]
        if s == 0:
            y[:] = x
        elif kind == 1:
            y[:] = 0.0
            if s == 1:
                tmp[:] = 0.0
                _mv_add(props[1], pscal[1], x, tmp, d0, e0)          # e^{hL/2} u, kept for y2
                y[:] = tmp
                _mv_add(props[2], pscal[2], st[4], y, d0, e0)
            elif s == 2:
                y[:] = tmp
                _mv_add(props[2], pscal[2], st[5], y, d0, e0)
            else:
                _mv_add(props[1], pscal[1], st[1], y, d0, e0)
                for i in range(nx):
                    tmp[i] = 2.0 * st[6, i] - st[4, i]
                _mv_add(props[2], pscal[2], tmp, y, d0, e0)
        else:
            y[:] = 0.0
            _mv_add(props[0], pscal[0], x, y, d0, e0)
            _mv_add(props[1], pscal[1], st[4], y, d0, e0)
        f = st[4 + s]
        _rhs_one(y, tq, F, Q, scal, mats, ph, J1, geo, coord, blocks, flags, f, rw, rw2)
        if kind != 0:                                            # N(y) = f(y) - L y
            P = props[kL]
            for r in range(P.shape[0]):
                acc = 0.0
                for j in range(P.shape[1]):
                    acc += P[r, j] * y[e0 + j]
                f[d0 + r] -= acc
    if kind == 0:
        out[:] = st[4]
        return
    if kind == 1:
        out[:] = 0.0
        _mv_add(props[0], pscal[0], x, out, d0, e0)
        _mv_add(props[3], pscal[3], st[4], out, d0, e0)
        for i in range(nx):
            tmp[i] = st[5, i] + st[6, i]
        _mv_add(props[4], pscal[4], tmp, out, d0, e0)
        _mv_add(props[5], pscal[5], st[7], out, d0, e0)
    else:
        out[:] = st[1]
        for i in range(nx):
            tmp[i] = st[5, i] - st[4, i]
        _mv_add(props[2], pscal[2], tmp, out, d0, e0)
    if flags[0] == 4:   # quaternion attitude: renormalise
        n = np.sqrt(out[3] * out[3] + out[4] * out[4] + out[5] * out[5] + out[6] * out[6])
        for a in range(3, 7):
            out[a] /= n


@njit(cache=True, nogil=True, error_model="numpy")
def run(kind, X, TQ, FF, QQ, scal, mats, ph, J1, geo, coord, blocks, flags, props, pscal, d0, e0,
        out, st, rw, rw2):
    """Apply kernel ``kind`` (KIND_RHS, KIND_ETDRK4, KIND_ETD2RK) to every row of ``X`` (B, nx)
    with inputs ``TQ``, ``FF`` (B, 3), ``QQ`` (B, N), writing ``out`` (B, nx).  Work arrays,
    reused from state to state: ``st`` (9, nx) stage vectors, ``rw`` (work_size,) and ``rw2``
    (18, N) for the derivative."""
    for i in range(X.shape[0]):
        _step_one(kind, X[i], TQ[i], FF[i], QQ[i], scal, mats, ph, J1, geo, coord, blocks, flags,
                  props, pscal, d0, e0, out[i], st, rw, rw2)


@njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def run_parallel(kind, X, TQ, FF, QQ, scal, mats, ph, J1, geo, coord, blocks, flags, props, pscal,
                 d0, e0, out, st, rw, rw2):
    """:func:`run` over blocks of ``BLOCK`` states on all cores; one set of work arrays per
    block: ``st`` (n_blocks, 9, nx), ``rw`` (n_blocks, work_size), ``rw2`` (n_blocks, 18, N)."""
    B = X.shape[0]
    nblk = (B + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        lo = blk * BLOCK
        hi = min(lo + BLOCK, B)
        for i in range(lo, hi):
            _step_one(kind, X[i], TQ[i], FF[i], QQ[i], scal, mats, ph, J1, geo, coord, blocks,
                      flags, props, pscal, d0, e0, out[i], st[blk], rw[blk], rw2[blk])


#: numba threading layer asked for before the first parallel launch, unless the user chose one
#: (``NUMBA_THREADING_LAYER`` or ``numba.config.THREADING_LAYER``): "forksafe" is TBB where it is
#: installed, else numba's own workqueue.  numba's default on Linux without TBB is GNU OpenMP,
#: which is not fork-safe: a child forked after a parallel step is killed at its first one.
THREADING_LAYER = "forksafe"
# workqueue is not thread-safe (concurrent launches abort the process): launches are serialised
_parallel_lock = threading.Lock()


def _reset_lock_in_child() -> None:
    global _parallel_lock
    _parallel_lock = threading.Lock()   # a lock held by another parent thread at fork time


os.register_at_fork(after_in_child=_reset_lock_in_child)


def _choose_threading_layer() -> None:
    """Ask numba for :data:`THREADING_LAYER` unless the user chose a layer; no effect once a
    parallel function has run in this process (numba fixes the layer at its first launch)."""
    if "NUMBA_THREADING_LAYER" not in os.environ and numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER = THREADING_LAYER


def parallel_blocks(B: int) -> int:
    """Number of work-array sets :func:`run_parallel` needs for a batch of ``B``."""
    return (B + BLOCK - 1) // BLOCK


class CompiledModel:
    """A model's packed arrays (:func:`pack_model`) and the Python entry to the kernels."""

    def __init__(self, model) -> None:
        self.arrays = pack_model(model)
        self.nx, self.n_elastic = model.nx, model.n_elastic
        self.d0, self.e0 = model.sl_dyn.start, model.sl_eta.start
        self.work = work_size(model)
        self.no_propagators = (np.zeros((1, self.nx - self.d0, 2 * self.n_elastic)), np.zeros(1))
        self._q0 = np.zeros((1, self.n_elastic))

    def _zeros_q(self, B: int) -> np.ndarray:
        if self._q0.shape[0] < B:
            self._q0 = np.zeros((B, self.n_elastic))
        return self._q0[:B]

    def run(self, kind: int, X: np.ndarray, torque: np.ndarray, force: np.ndarray, Q=None,
            propagators=None) -> np.ndarray:
        """Kernel ``kind`` on states ``X`` (B, nx) with checked inputs ``torque``, ``force``
        (B, 3) and modal forces ``Q`` (B, N; ``None`` = zero), with the ``propagators`` of an
        exponential step (:func:`pack_propagators`); batches of ``PARALLEL_MIN_BATCH`` or more
        run on all cores.  Returns a new (B, nx) array."""
        B = X.shape[0]
        X = np.ascontiguousarray(X, dtype=np.float64)
        tq = np.ascontiguousarray(torque, dtype=np.float64)
        F = np.ascontiguousarray(force, dtype=np.float64)
        Q = self._zeros_q(B) if Q is None else np.ascontiguousarray(Q, dtype=np.float64)
        props, pscal = self.no_propagators if propagators is None else propagators
        out = np.empty_like(X)
        if B >= PARALLEL_MIN_BATCH:
            nb = parallel_blocks(B)
            _choose_threading_layer()
            with _parallel_lock:
                run_parallel(kind, X, tq, F, Q, *self.arrays, props, pscal, self.d0, self.e0, out,
                             np.empty((nb, 9, self.nx)), np.empty((nb, self.work)),
                             np.empty((nb, 18, self.n_elastic)))
        else:
            run(kind, X, tq, F, Q, *self.arrays, props, pscal, self.d0, self.e0, out,
                np.empty((9, self.nx)), np.empty(self.work), np.empty((18, self.n_elastic)))
        return out
