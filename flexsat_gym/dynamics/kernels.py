"""The compiled hot path: the state derivative and the exponential control steps as numba kernels.

One code path for one state and a batch: the kernels work on a *block* of states stored as
columns, ``(nx, L)`` (structure of arrays), and every loop over the states of a block is the
innermost one, so the compiler vectorises across states.  :func:`_step_blk` is the derivative,
one ETDRK4 or one ETD2RK step of a block (its only call of the derivative :func:`_rhs_blk` sits
in the stage loop, which keeps the compile time down).  The block size ``L`` is a compile-time
constant and the same source is compiled twice: ``L = 1`` (a single state is a block of one: the
loops over states vanish, the single-env hot path) and ``L = BLOCK``.  The drivers take
``(B, nx)`` arrays: :func:`run` steps state by state (one state, small batches) and
:func:`run_parallel` in blocks of ``BLOCK`` (the last one padded), the blocks on all cores
(``prange``).  Nothing allocates per state: work arrays per call (per
thread in the parallel driver) and small stack arrays.  :class:`CompiledModel` is the Python
entry.

The equations are those of :mod:`.equations` (the readable oracle, Eqs. 13–15, 17, 28–34), with
the exact structure of beams whose two bending directions share the mode shapes (always the case
here).  For appendage k with e2 / e3 coordinates ``a``, ``b`` and 1-D modal mass ``M1`` (the
diagonal blocks of ``Mee``, which is block diagonal, one block per appendage and direction)::

    sum_i w_ij eta_i         = e1 gamma_j,      gamma = [-M1 b; M1 a]          (G = h + e1 gamma)
    sum_ij J2_ij eta_i eta_j = (s_aa + s_bb) I - s_aa e2 e2^T - s_bb e3 e3^T - s_ab (e2 e3^T + e3 e2^T)
    s_aa = a^T M1 a,  s_bb = b^T M1 b,  s_ab = a^T M1 b

so the ``O(N^2)`` and ``O(N^2 x 9)`` contractions of the generic invariants become block products.
The tests check every kernel against :mod:`.equations` to rounding.  ``Mee^-1`` is constant, so
the solve is the 6x6 Schur complement onto the rigid accelerations ``S = M_rr - M_re Mee^-1 M_er``;
the coupling blocks are a constant part ``A = [P; h]`` plus one outer product per appendage (the
``e1 gamma`` of ``G``, the stiffening rows of ``M_er``), so ``A Mee^-1 A^T`` and ``A Mee^-1`` are
packed once and ``S`` needs only a few per-appendage products per state (see :func:`_rhs_blk`).

Compilation is lazy (first call) and cached on disk (``cache=True``): importing the package
compiles nothing, and the first call of a driver on a machine whose cache lacks it says so on
stderr (:func:`_first_call`).  Compile time is kept down by compiling each helper once per
block size: no array-to-array slice assignments (their shape-check error message costs seconds
to compile) and run-time, not literal, product bounds.

Packed model arrays (built by :func:`pack_model`; layouts are fixed by the ``_I*`` indices):

* ``scal`` (13 + 10 n_wheels,): ``[m, c0 (3), J0 (9, row-major)]``, then the reaction wheels'
  parameters (:mod:`.wheel_kernels`; the wheel momenta are the last rows of a state, their
  torque commands the last rows of the inputs, after the modal forces)
* ``mats`` (6, N, N): ``Mee, Mee^-1, K, C, G1, G2`` (all block diagonal)
* ``ph`` (2, 3, N): ``P, h``;  ``cpl`` (6, 6 + N): ``[A Mee^-1 A^T, A Mee^-1]``, ``A = [P; h]``;
  ``J1`` (N, 3, 3)
* ``geo`` (n_app, 4, 3): ``e1, e2, e3, r_k`` per appendage
* ``coord`` (3, N) int: appendage, direction (0: e2, 1: e3), partner coordinate (same mode,
  other direction) of each elastic coordinate;  ``blocks`` (2 n_app + 1,) int: block starts
  (appendage k owns blocks 2k, 2k + 1: its two directions)
* ``flags`` (2,) int: ``[attitude size (4 quaternion, 3 angles), geometric stiffening]``

Propagators of an exponential step (:func:`pack_propagators`): the linear part ``L`` vanishes on
the kinematic rows and columns and on the V, omega columns, so every ``phi_k(h L)`` is
``s_k I`` there; ``props`` (n, nd, 2N) holds the dense rest (rows of the dynamic part, columns
eta and eta_dot) with the ``s_k I`` part removed, ``pscal`` (n,) the ``s_k``.

Floating point: IEEE semantics, no ``fastmath`` (no reassociation, no implicit contraction),
and nothing is summed across the states of a block, so a state's result does not depend on the
block size nor on its place in the block: a batch gives, bit for bit, what stepping its states
one by one gives (tested).  The propagator products use explicit fused multiply-adds
(:func:`_fma`, one rounding, in the same order for every state).  Results differ from the numpy
formulation by rounding (~1e-16 relative); NaN and inf propagate as in numpy, which is what
divergence detection relies on.
"""

from __future__ import annotations

import os
import threading

import numba
import numpy as np
from numba import njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from flexsat_gym.util.progress import CompileNotice

from .wheel_kernels import gyrostat_block, pack_wheels

__all__ = ["CompiledModel", "pack_model", "pack_propagators", "run", "run_parallel", "KIND_RHS", "KIND_ETDRK4",
           "KIND_ETD2RK", "PARALLEL_MIN_BATCH", "BLOCK", "work_size",
           "ETDRK4_SLOTS", "ETD2RK_SLOTS", "THREADING_LAYER", "COMPILE_SECONDS"]

#: kernel kinds of :func:`run`
KIND_RHS, KIND_ETDRK4, KIND_ETD2RK = 0, 1, 2
#: batches at least this large are stepped in blocks of BLOCK states on all cores
#: (:func:`run_parallel`); smaller ones state by state (:func:`run`)
PARALLEL_MIN_BATCH = 24
#: LLVM fast-math flags: none (see "Floating point" above: bit-identical results for a state
#: whatever the block it is stepped in)
_FAST = set()
#: states per block: the kernels step a block of states at once, vectorised across them
BLOCK = 64

# propagator slots: ETDRK4 uses E, E2, P2, F1, F2, F3 and L; ETD2RK uses E, P1, P2 and L
ETDRK4_SLOTS = ("E", "E2", "P2", "F1", "F2", "F3", "L")
ETD2RK_SLOTS = ("E", "P1", "P2", "L")


def pack_model(model) -> tuple:
    """The model's constant arrays in the kernels' packed layout (see the module docstring)."""
    inv = model.inv
    N = inv.n_elastic
    apps = model.spacecraft.appendages
    scal = np.concatenate([[inv.mass], inv.c0, inv.J0.ravel(),
                           pack_wheels(model.spacecraft.wheels)]).astype(np.float64)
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
    # the constant part of the coupling: A = [P; h], cpl = [A Mee^-1 A^T, A Mee^-1] (6, 6 + N)
    A = ph.reshape(6, N)
    AMi = A @ Mi
    cpl = np.ascontiguousarray(np.concatenate([AMi @ A.T, AMi], axis=1), dtype=np.float64)
    # the kernels rely on each appendage owning two consecutive blocks (its two directions)
    if len(blocks) != 2 * len(apps) + 1:   # pragma: no cover - guaranteed by the loop above
        raise ValueError("pack_model: expected two coordinate blocks per appendage")
    return scal, mats, ph, cpl, J1, geo, coord, blocks, flags


def pack_propagators(model, matrices: dict, slots: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(props, pscal)`` for the named full ``(nx, nx)`` matrices in ``slots`` order."""
    d0 = model.sl_dyn.start
    e0 = model.sl_eta.start
    nx = model.sl_dyn.stop      # the wheel momenta after it are outside L, like the kinematics
    props = np.zeros((len(slots), nx - d0, nx - e0))
    pscal = np.zeros(len(slots))
    I = np.eye(model.nx)
    for k, name in enumerate(slots):
        Mf = matrices[name]
        s = Mf[0, 0]
        rest = Mf - s * I
        # everything outside rows d0: / columns e0: is s I (L vanishes there): check it
        outside = rest.copy()
        outside[d0:nx, e0:nx] = 0.0
        if np.max(np.abs(outside)) > 1e-12 * max(1.0, np.max(np.abs(Mf))):  # pragma: no cover
            raise ValueError(f"pack_propagators: {name} is not s I outside the elastic columns")
        # the linear part is stored negated: the kernels form N(y) = f(y) + (-L) y
        props[k] = -rest[d0:nx, e0:nx] if name == "L" else rest[d0:nx, e0:nx]
        pscal[k] = s
    return np.ascontiguousarray(props), pscal


def work_size(model) -> int:
    """Length of the derivative's work array (its temporaries)."""
    return 12 * model.n_elastic + 21 * len(model.spacecraft.appendages)


# --------------------------------------------------------------------------- stack arrays
@intrinsic
def _stack_alloca(typingctx, rows, lanes):
    """A pointer to ``rows * lanes`` float64 (compile-time constants) on the caller's stack:
    the compiler knows such an array aliases nothing and, for one state, keeps it in registers."""
    if not (isinstance(rows, types.IntegerLiteral) and isinstance(lanes, types.IntegerLiteral)):
        return None
    n = rows.literal_value * lanes.literal_value

    def codegen(context, builder, signature, args):
        return cgutils.alloca_once(builder, context.get_value_type(types.float64),
                                   size=context.get_constant(types.intp, n))

    return types.CPointer(types.float64)(rows, lanes), codegen


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (the hardware's fused multiply-add): explicit, so that the
    result does not depend on whether the compiler vectorised the loop."""
    if not all(isinstance(t, types.Float) for t in (a, b, c)):
        return None

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return types.float64(types.float64, types.float64, types.float64), codegen


# --------------------------------------------------------------------------- the derivative
@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def _rhs_blk(x, u, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, out, w, L):
    """Derivative of a block of ``L`` states ``x`` (nx, L) into ``out`` (nx, L); inputs ``u``
    (6 + N + n_wheels, L): torque (rows 0-2), force (3-5), modal forces ``Q`` (6:6 + N), wheel
    torque commands (the rest; the wheels: :mod:`.wheel_kernels`).

    Structure of arrays: every loop over the states of the block is innermost (``for s in
    range(L)``), so the compiler vectorises across states, and each state goes through the same
    floating-point operations in the same order whatever its place in the block (nothing is
    summed across states).  ``L`` is a compile-time constant (one machine code per block size:
    1 and ``BLOCK``).  Sums are accumulated in small stack arrays (``acc``, ``rig``, ``sr``) and
    then stored: the compiler knows those alias nothing, so the loops vectorise without
    run-time overlap checks and, for one state, the accumulators stay in registers.

    Work array (rows by offset, no views): ``w`` (work_size, L)."""
    numba.literally(L)
    na = flags[0]
    stiff = flags[1] != 0
    N = mats.shape[1]
    nap = geo.shape[0]
    o = 3 + na
    ie = o + 6              # eta in x
    idd = o + 6 + N         # eta_dot in x
    m = scal[0]
    # row offsets into w
    oMe, oMd, oKe, oCe, og1, og2 = 0, N, 2 * N, 3 * N, 4 * N, 5 * N
    ogam, ogamd, ofe, oy = 6 * N, 7 * N, 8 * N, 9 * N
    ou, ov = 10 * N, 11 * N  # Mee^-1 gamma, Mee^-1 g
    oq = 12 * N             # per appendage s_aa, s_bb, s_ab and their rates (6 rows each)
    ok = oq + 6 * nap       # per appendage T_k, R_k, c_k, d_k, gamma_k.y (15 rows each)
    acc = numba.carray(_stack_alloca(27, L), (27, L))   # accumulators of the sections below
    # rig rows: c (0-2), P eta_dot (3-5), h eta_dot (6-8), J (9-17), J_dot (18-26),
    # p (27-29), H (30-32), rigid right-hand side f_r (33-38)
    rig = numba.carray(_stack_alloca(39, L), (39, L))
    # block-diagonal products: Mee eta, Mee eta_dot, K eta, C eta_dot, G1 eta, G2 eta
    for b in range(blocks.shape[0] - 1):
        s0, s1 = blocks[b], blocks[b + 1]
        for i in range(s0, s1):
            for r in range(6):
                for s in range(L):
                    acc[r, s] = 0.0
            for j in range(s0, s1):
                m0, m2, m3, m4, m5 = mats[0, i, j], mats[2, i, j], mats[3, i, j], mats[4, i, j], mats[5, i, j]
                for s in range(L):
                    ej = x[ie + j, s]
                    dj = x[idd + j, s]
                    acc[0, s] += m0 * ej
                    acc[1, s] += m0 * dj
                    acc[2, s] += m2 * ej
                    acc[3, s] += m3 * dj
                    acc[4, s] += m4 * ej
                    acc[5, s] += m5 * ej
            for s in range(L):
                w[oMe + i, s] = acc[0, s]
                w[oMd + i, s] = acc[1, s]
                w[oKe + i, s] = acc[2, s]
                w[oCe + i, s] = acc[3, s]
                w[og1 + i, s] = acc[4, s]
                w[og2 + i, s] = acc[5, s]
    # c = c0 + P eta (Eq. 14a), P eta_dot, h eta_dot; J(eta), J_dot (Eq. 14b): J0 + J1 part
    for a in range(3):
        for s in range(L):
            rig[a, s] = scal[1 + a]
            rig[3 + a, s] = 0.0
            rig[6 + a, s] = 0.0
    for k in range(9):
        for s in range(L):
            rig[9 + k, s] = scal[4 + k]
            rig[18 + k, s] = 0.0
    for j in range(N):
        P0, P1, P2 = ph[0, 0, j], ph[0, 1, j], ph[0, 2, j]
        h0, h1, h2 = ph[1, 0, j], ph[1, 1, j], ph[1, 2, j]
        for s in range(L):
            ej = x[ie + j, s]
            dj = x[idd + j, s]
            rig[0, s] += P0 * ej
            rig[1, s] += P1 * ej
            rig[2, s] += P2 * ej
            rig[3, s] += P0 * dj
            rig[4, s] += P1 * dj
            rig[5, s] += P2 * dj
            rig[6, s] += h0 * dj
            rig[7, s] += h1 * dj
            rig[8, s] += h2 * dj
        for k in range(9):
            jk = J1[j, k // 3, k % 3]
            for s in range(L):
                rig[9 + k, s] += jk * x[ie + j, s]
                rig[18 + k, s] += jk * x[idd + j, s]
    # gamma = [-M1 b; M1 a]: sum_i w_ij eta_i = e1 gamma_j
    for j in range(N):
        sg = -1.0 if coord[1, j] == 0 else 1.0
        pj = coord[2, j]
        for s in range(L):
            w[ogam + j, s] = sg * w[oMe + pj, s]
            w[ogamd + j, s] = sg * w[oMd + pj, s]
    # J2 part, per appendage: s_aa, s_bb, s_ab and their rates
    for k in range(6 * nap):
        for s in range(L):
            w[oq + k, s] = 0.0
    for j in range(N):
        q = oq + 6 * coord[0, j]
        pj = coord[2, j]
        if coord[1, j] == 0:
            for s in range(L):
                ej = x[ie + j, s]
                dj = x[idd + j, s]
                w[q, s] += ej * w[oMe + j, s]
                w[q + 2, s] += ej * w[oMe + pj, s]
                w[q + 3, s] += 2.0 * dj * w[oMe + j, s]
                w[q + 5, s] += dj * w[oMe + pj, s] + ej * w[oMd + pj, s]
        else:
            for s in range(L):
                w[q + 1, s] += x[ie + j, s] * w[oMe + j, s]
                w[q + 4, s] += 2.0 * x[idd + j, s] * w[oMe + j, s]
    for k in range(nap):
        q = oq + 6 * k
        for a in range(3):
            for bb in range(3):
                e2e2 = geo[k, 1, a] * geo[k, 1, bb]
                e3e3 = geo[k, 2, a] * geo[k, 2, bb]
                e23 = geo[k, 1, a] * geo[k, 2, bb] + geo[k, 2, a] * geo[k, 1, bb]
                dlt = 1.0 if a == bb else 0.0
                for s in range(L):
                    rig[9 + 3 * a + bb, s] += ((w[q, s] + w[q + 1, s]) * dlt - w[q, s] * e2e2
                                               - w[q + 1, s] * e3e3 - w[q + 2, s] * e23)
                    rig[18 + 3 * a + bb, s] += ((w[q + 3, s] + w[q + 4, s]) * dlt - w[q + 3, s] * e2e2
                                                - w[q + 4, s] * e3e3 - w[q + 5, s] * e23)
    # momenta (Eq. 13): p = m V + omega x c + P eta_dot, H = c x V + J omega + G eta_dot
    for s in range(L):
        V0, V1, V2 = x[o, s], x[o + 1, s], x[o + 2, s]
        w0, w1, w2_ = x[o + 3, s], x[o + 4, s], x[o + 5, s]
        c0, c1, c2 = rig[0, s], rig[1, s], rig[2, s]
        rig[27, s] = m * V0 + (w1 * c2 - w2_ * c1) + rig[3, s]
        rig[28, s] = m * V1 + (w2_ * c0 - w0 * c2) + rig[4, s]
        rig[29, s] = m * V2 + (w0 * c1 - w1 * c0) + rig[5, s]
        rig[30, s] = (c1 * V2 - c2 * V1) + rig[9, s] * w0 + rig[10, s] * w1 + rig[11, s] * w2_ + rig[6, s]
        rig[31, s] = (c2 * V0 - c0 * V2) + rig[12, s] * w0 + rig[13, s] * w1 + rig[14, s] * w2_ + rig[7, s]
        rig[32, s] = (c0 * V1 - c1 * V0) + rig[15, s] * w0 + rig[16, s] * w1 + rig[17, s] * w2_ + rig[8, s]
    for j in range(N):
        k = coord[0, j]
        e10, e11, e12 = geo[k, 0, 0], geo[k, 0, 1], geo[k, 0, 2]
        for s in range(L):
            ge = w[ogam + j, s] * x[idd + j, s]
            rig[30, s] += e10 * ge
            rig[31, s] += e11 * ge
            rig[32, s] += e12 * ge
    # hub torque: the external one, less the reaction wheels' (Eq. 15b'; a copy without wheels)
    mt = numba.carray(_stack_alloca(3, L), (3, L))
    gyrostat_block(x, u, scal, o, idd + N, 6 + N, mt, out, L)
    for s in range(L):
        V0, V1, V2 = x[o, s], x[o + 1, s], x[o + 2, s]
        w0, w1, w2_ = x[o + 3, s], x[o + 4, s], x[o + 5, s]
        p0, p1, p2 = rig[27, s], rig[28, s], rig[29, s]
        H0, H1, H2 = rig[30, s], rig[31, s], rig[32, s]
        # (15a): m V_dot - c~ omega_dot + P eta_ddot = F - omega x (P eta_dot + p)
        s0_, s1_, s2_ = rig[3, s] + p0, rig[4, s] + p1, rig[5, s] + p2
        rig[33, s] = u[3, s] - (w1 * s2_ - w2_ * s1_)
        rig[34, s] = u[4, s] - (w2_ * s0_ - w0 * s2_)
        rig[35, s] = u[5, s] - (w0 * s1_ - w1 * s0_)
        # (15b): c~ V_dot + J omega_dot + G eta_ddot = M + V x (P eta_dot - p) - J_dot omega - omega x H
        d0_, d1_, d2_ = rig[3, s] - p0, rig[4, s] - p1, rig[5, s] - p2
        rig[36, s] = (mt[0, s] + (V1 * d2_ - V2 * d1_)
                      - (rig[18, s] * w0 + rig[19, s] * w1 + rig[20, s] * w2_) - (w1 * H2 - w2_ * H1))
        rig[37, s] = (mt[1, s] + (V2 * d0_ - V0 * d2_)
                      - (rig[21, s] * w0 + rig[22, s] * w1 + rig[23, s] * w2_) - (w2_ * H0 - w0 * H2))
        rig[38, s] = (mt[2, s] + (V0 * d1_ - V1 * d0_)
                      - (rig[24, s] * w0 + rig[25, s] * w1 + rig[26, s] * w2_) - (w0 * H1 - w1 * H0))
    # (15c): f_e = Q - K eta - C eta_dot - 2 omega.(e1 gamma_dot) + p_j.(V x omega)
    #              + 1/2 omega^T dJ/deta_j omega + stiffening (Eq. 28-29, 34 generalised)
    for j in range(N):
        k = coord[0, j]
        pj = coord[2, j]
        first = coord[1, j] == 0
        e10, e11, e12 = geo[k, 0, 0], geo[k, 0, 1], geo[k, 0, 2]
        e20, e21, e22 = geo[k, 1, 0], geo[k, 1, 1], geo[k, 1, 2]
        e30, e31, e32 = geo[k, 2, 0], geo[k, 2, 1], geo[k, 2, 2]
        r0, r1, r2 = geo[k, 3, 0], geo[k, 3, 1], geo[k, 3, 2]
        e1r = e10 * r0 + e11 * r1 + e12 * r2
        P0, P1, P2 = ph[0, 0, j], ph[0, 1, j], ph[0, 2, j]
        h0, h1, h2 = ph[1, 0, j], ph[1, 1, j], ph[1, 2, j]
        a00, a01, a02 = J1[j, 0, 0], J1[j, 0, 1], J1[j, 0, 2]
        a10, a11, a12 = J1[j, 1, 0], J1[j, 1, 1], J1[j, 1, 2]
        a20, a21, a22 = J1[j, 2, 0], J1[j, 2, 1], J1[j, 2, 2]
        for s in range(L):
            V0, V1, V2 = x[o, s], x[o + 1, s], x[o + 2, s]
            w0, w1, w2_ = x[o + 3, s], x[o + 4, s], x[o + 5, s]
            vw0 = V1 * w2_ - V2 * w1
            vw1 = V2 * w0 - V0 * w2_
            vw2 = V0 * w1 - V1 * w0
            wsq = w0 * w0 + w1 * w1 + w2_ * w2_
            we1 = w0 * e10 + w1 * e11 + w2_ * e12
            we2 = w0 * e20 + w1 * e21 + w2_ * e22
            we3 = w0 * e30 + w1 * e31 + w2_ * e32
            # 1/2 omega^T J1_j omega
            j1 = (w0 * (a00 * w0 + a01 * w1 + a02 * w2_) + w1 * (a10 * w0 + a11 * w1 + a12 * w2_)
                  + w2_ * (a20 * w0 + a21 * w1 + a22 * w2_))
            # omega^T (sum_i J2_ij eta_i) omega, from the structured J2 above
            we = we2 if first else we3
            cen = w[oMe + j, s] * (wsq - we * we) - w[oMe + pj, s] * we2 * we3
            f = (u[6 + j, s] - w[oKe + j, s] - w[oCe + j, s] - 2.0 * we1 * w[ogamd + j, s]
                 + P0 * vw0 + P1 * vw1 + P2 * vw2 + 0.5 * j1 + cen)
            if stiff:
                wr = w0 * r0 + w1 * r1 + w2_ * r2
                # alpha0 without the accelerations: e1.(omega x V + omega x (omega x r_k))
                alpha0 = -(e10 * vw0 + e11 * vw1 + e12 * vw2) + we1 * wr - wsq * e1r
                alpha1 = we1 * we1 - wsq
                f += alpha0 * w[og1 + j, s] + alpha1 * w[og2 + j, s]
            acc[0, s] = f
        for s in range(L):
            w[ofe + j, s] = acc[0, s]
    # The coupling blocks are a constant part plus one outer product per appendage k:
    #   M_re = A + sum_k a_k gamma_k^T,   M_er = A^T + sum_k (gamma_k a_k^T - g_k b_k^T),
    #   A = [P; h],  a_k = [0; e1_k],  b_k = [e1_k; r_k x e1_k],  g = G1 eta (stiffening, else 0),
    # gamma_k, g_k: gamma, g on appendage k's coordinates.  With y = Mee^-1 f_e, u = Mee^-1 gamma,
    # v = Mee^-1 g (Mee^-1 block diagonal, so u_k, v_k stay on appendage k), T_k = A u_k,
    # R_k = A v_k, c_k = gamma_k.u_k, d_k = gamma_k.v_k, and Mee^-1 symmetric:
    #   S = M_rr - M_re Mee^-1 M_er = M_rr - A Mee^-1 A^T
    #       - sum_k (T_k a_k^T + a_k T_k^T - R_k b_k^T + c_k a_k a_k^T - d_k a_k b_k^T)
    #   r = f_r - M_re y = f_r - A y - sum_k a_k (gamma_k.y)
    #   eta_ddot = y - Mee^-1 M_er acc = y - (Mee^-1 A^T) acc - sum_k (u_k (a_k.acc) - v_k (b_k.acc))
    # (A Mee^-1 A^T and A Mee^-1 are constant: cpl)
    for b in range(blocks.shape[0] - 1):
        s0, s1 = blocks[b], blocks[b + 1]
        for i in range(s0, s1):
            for r in range(3):
                for s in range(L):
                    acc[r, s] = 0.0
            for j in range(s0, s1):
                mi = mats[1, i, j]
                for s in range(L):
                    acc[0, s] += mi * w[ofe + j, s]
                    acc[1, s] += mi * w[ogam + j, s]
                    acc[2, s] += mi * w[og1 + j, s]
            for s in range(L):
                w[oy + i, s] = acc[0, s]
                w[ou + i, s] = acc[1, s]
                w[ov + i, s] = acc[2, s] if stiff else 0.0
    # A y (acc rows 0-5, over all coordinates); per appendage T_k (rows 6-11), R_k (12-17),
    # c_k, d_k, gamma_k.y (18-20), stored at rows ok + 15 k
    for r in range(6):
        for s in range(L):
            acc[r, s] = 0.0
    for k in range(nap):
        for r in range(6, 21):
            for s in range(L):
                acc[r, s] = 0.0
        for j in range(blocks[2 * k], blocks[2 * k + 2]):
            A0, A1, A2 = ph[0, 0, j], ph[0, 1, j], ph[0, 2, j]
            A3, A4, A5 = ph[1, 0, j], ph[1, 1, j], ph[1, 2, j]
            for s in range(L):
                yj = w[oy + j, s]
                uj = w[ou + j, s]
                vj = w[ov + j, s]
                gj = w[ogam + j, s]
                acc[0, s] += A0 * yj
                acc[1, s] += A1 * yj
                acc[2, s] += A2 * yj
                acc[3, s] += A3 * yj
                acc[4, s] += A4 * yj
                acc[5, s] += A5 * yj
                acc[6, s] += A0 * uj
                acc[7, s] += A1 * uj
                acc[8, s] += A2 * uj
                acc[9, s] += A3 * uj
                acc[10, s] += A4 * uj
                acc[11, s] += A5 * uj
                acc[12, s] += A0 * vj
                acc[13, s] += A1 * vj
                acc[14, s] += A2 * vj
                acc[15, s] += A3 * vj
                acc[16, s] += A4 * vj
                acc[17, s] += A5 * vj
                acc[18, s] += gj * uj
                acc[19, s] += gj * vj
                acc[20, s] += gj * yj
        for r in range(15):
            for s in range(L):
                w[ok + 15 * k + r, s] = acc[6 + r, s]
    # Schur complement S (rows 0-35 of sr), right side r (36-41), elimination factor (42)
    sr = numba.carray(_stack_alloca(43, L), (43, L))
    for a in range(6):
        for bb in range(6):
            for s in range(L):
                sr[6 * a + bb, s] = -cpl[a, bb]
    for a in range(3):
        for s in range(L):
            sr[7 * a, s] += m
        for bb in range(3):
            for s in range(L):
                sr[6 * (3 + a) + 3 + bb, s] += rig[9 + 3 * a + bb, s]
    for s in range(L):
        c0, c1, c2 = rig[0, s], rig[1, s], rig[2, s]
        # -c~ in the upper right, c~ in the lower left (c~ b = c x b)
        sr[4, s] += c2
        sr[5, s] -= c1
        sr[9, s] -= c2
        sr[11, s] += c0
        sr[15, s] += c1
        sr[16, s] -= c0
        sr[24, s] += c2
        sr[30, s] -= c1
        sr[19, s] -= c2
        sr[31, s] += c0
        sr[20, s] += c1
        sr[26, s] -= c0
    for a in range(6):
        for s in range(L):
            sr[36 + a, s] = rig[33 + a, s] - acc[a, s]
    for k in range(nap):
        q = ok + 15 * k
        e10, e11, e12 = geo[k, 0, 0], geo[k, 0, 1], geo[k, 0, 2]
        r0, r1, r2 = geo[k, 3, 0], geo[k, 3, 1], geo[k, 3, 2]
        av = (0.0, 0.0, 0.0, e10, e11, e12)
        bv = (e10, e11, e12, r1 * e12 - r2 * e11, r2 * e10 - r0 * e12, r0 * e11 - r1 * e10)
        for a in range(6):
            for bb in range(6):
                ak_a, ak_b, bk_b = av[a], av[bb], bv[bb]
                for s in range(L):
                    sr[6 * a + bb, s] -= (w[q + a, s] * ak_b + ak_a * w[q + bb, s] - w[q + 6 + a, s] * bk_b
                                          + w[q + 12, s] * ak_a * ak_b - w[q + 13, s] * ak_a * bk_b)
        for a in range(3, 6):
            ak_a = av[a]
            for s in range(L):
                sr[36 + a, s] -= ak_a * w[q + 14, s]
    # 6x6 solve: Gaussian elimination without pivoting, the same operations in every state
    # (S is the rigid block of the mass matrix less its elastic part: close to symmetric
    # positive definite, its diagonal m, J dominates; the tests compare with a pivoted solve)
    for col in range(6):
        for i in range(col + 1, 6):
            for s in range(L):
                sr[42, s] = sr[6 * i + col, s] / sr[7 * col, s]
            for bb in range(col + 1, 6):
                for s in range(L):
                    sr[6 * i + bb, s] -= sr[42, s] * sr[6 * col + bb, s]
            for s in range(L):
                sr[36 + i, s] -= sr[42, s] * sr[36 + col, s]
    for i in range(5, -1, -1):
        for bb in range(i + 1, 6):
            for s in range(L):
                sr[36 + i, s] -= sr[6 * i + bb, s] * sr[36 + bb, s]
        for s in range(L):
            sr[36 + i, s] = sr[36 + i, s] / sr[7 * i, s]
    # out = [R_dot, attitude_dot, V_dot, omega_dot, eta_dot, eta_ddot]
    for a in range(6):
        for s in range(L):
            out[o + a, s] = sr[36 + a, s]
    for j in range(N):
        k = coord[0, j]
        e10, e11, e12 = geo[k, 0, 0], geo[k, 0, 1], geo[k, 0, 2]
        r0, r1, r2 = geo[k, 3, 0], geo[k, 3, 1], geo[k, 3, 2]
        b3, b4, b5 = r1 * e12 - r2 * e11, r2 * e10 - r0 * e12, r0 * e11 - r1 * e10
        z0, z1, z2, z3, z4, z5 = (cpl[0, 6 + j], cpl[1, 6 + j], cpl[2, 6 + j], cpl[3, 6 + j],
                                  cpl[4, 6 + j], cpl[5, 6 + j])
        for s in range(L):
            ar = e10 * sr[39, s] + e11 * sr[40, s] + e12 * sr[41, s]
            br = (e10 * sr[36, s] + e11 * sr[37, s] + e12 * sr[38, s]
                  + b3 * sr[39, s] + b4 * sr[40, s] + b5 * sr[41, s])
            out[ie + j, s] = x[idd + j, s]
            out[idd + j, s] = (w[oy + j, s] - z0 * sr[36, s] - z1 * sr[37, s] - z2 * sr[38, s]
                               - z3 * sr[39, s] - z4 * sr[40, s] - z5 * sr[41, s]
                               - w[ou + j, s] * ar + w[ov + j, s] * br)
    # kinematics (Eq. 17a-b)
    if na == 4:
        for s in range(L):
            V0, V1, V2 = x[o, s], x[o + 1, s], x[o + 2, s]
            w0, w1, w2_ = x[o + 3, s], x[o + 4, s], x[o + 5, s]
            q0, q1, q2, q3 = x[3, s], x[4, s], x[5, s], x[6, s]
            # C_bi(q) as the homogeneous quadratic form (diagonal '1' = |q|^2)
            out[0, s] = ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * V0 + 2.0 * (q1 * q2 - q0 * q3) * V1
                         + 2.0 * (q1 * q3 + q0 * q2) * V2)
            out[1, s] = (2.0 * (q1 * q2 + q0 * q3) * V0 + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * V1
                         + 2.0 * (q2 * q3 - q0 * q1) * V2)
            out[2, s] = (2.0 * (q1 * q3 - q0 * q2) * V0 + 2.0 * (q2 * q3 + q0 * q1) * V1
                         + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * V2)
            # q_dot = 1/2 q (x) [0, omega]
            out[3, s] = 0.5 * (-q1 * w0 - q2 * w1 - q3 * w2_)
            out[4, s] = 0.5 * (q0 * w0 + q2 * w2_ - q3 * w1)
            out[5, s] = 0.5 * (q0 * w1 + q3 * w0 - q1 * w2_)
            out[6, s] = 0.5 * (q0 * w2_ + q1 * w1 - q2 * w0)
    else:
        for s in range(L):
            V0, V1, V2 = x[o, s], x[o + 1, s], x[o + 2, s]
            w0, w1, w2_ = x[o + 3, s], x[o + 4, s], x[o + 5, s]
            t1, t2, t3 = x[3, s], x[4, s], x[5, s]
            s1, cs1 = np.sin(t1), np.cos(t1)
            s2, cs2 = np.sin(t2), np.cos(t2)
            s3, cs3 = np.sin(t3), np.cos(t3)
            # C^T of Eq. (24a) times V
            out[0, s] = (cs2 * cs3 + s1 * s2 * s3) * V0 + (-cs2 * s3 + s1 * s2 * cs3) * V1 + cs1 * s2 * V2
            out[1, s] = cs1 * s3 * V0 + cs1 * cs3 * V1 - s1 * V2
            out[2, s] = (-s2 * cs3 + s1 * cs2 * s3) * V0 + (s2 * s3 + s1 * cs2 * cs3) * V1 + cs1 * cs2 * V2
            # theta_dot = D^-1 omega (Eq. 25d-f)
            out[3, s] = cs3 * w0 - s3 * w1
            th2 = (s3 * w0 + cs3 * w1) / cs1
            out[4, s] = th2
            out[5, s] = w2_ + s1 * th2


# --------------------------------------------------------------------------- exponential steps
@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def _mv_add(P, sc, v, out, d0, e0, L, r0, r1, j0):
    """``out += phi v`` for a block of states (columns) and one propagator
    ``phi = sc I + [dense block P on rows d0:, columns e0:]``, using the rows ``r0:r1`` and the
    columns ``j0:`` of ``P`` only (the caller knows the rest multiplies zeros or is not needed).
    Every state gets the same operations in the same order (``out_i + P_ij0 v_j0 + ...``, j
    ascending), whether the block holds one state (j innermost, a register accumulator) or many
    (4 x 4 tiles of ``P`` with the states innermost, vectorised across states)."""
    numba.literally(L)
    nx = v.shape[0]
    ne = P.shape[1]
    if sc != 0.0:
        for i in range(nx):
            for s in range(L):
                out[i, s] += sc * v[i, s]
    if L == 1:   # four rows at a time: four independent accumulation chains
        i = r0
        while i + 4 <= r1:
            a0, a1, a2, a3 = out[d0 + i, 0], out[d0 + i + 1, 0], out[d0 + i + 2, 0], out[d0 + i + 3, 0]
            for j in range(j0, ne):
                vj = v[e0 + j, 0]
                a0 = _fma(P[i, j], vj, a0)
                a1 = _fma(P[i + 1, j], vj, a1)
                a2 = _fma(P[i + 2, j], vj, a2)
                a3 = _fma(P[i + 3, j], vj, a3)
            out[d0 + i, 0], out[d0 + i + 1, 0], out[d0 + i + 2, 0], out[d0 + i + 3, 0] = a0, a1, a2, a3
            i += 4
        for r in range(i, r1):
            acc = out[d0 + r, 0]
            for j in range(j0, ne):
                acc = _fma(P[r, j], v[e0 + j, 0], acc)
            out[d0 + r, 0] = acc
        return
    for i in range(r0, r1, 4):
        ni = min(4, r1 - i)
        for j in range(j0, ne, 4):
            if ni == 4 and j + 4 <= ne:
                p00, p01, p02, p03 = P[i, j], P[i, j + 1], P[i, j + 2], P[i, j + 3]
                p10, p11, p12, p13 = P[i + 1, j], P[i + 1, j + 1], P[i + 1, j + 2], P[i + 1, j + 3]
                p20, p21, p22, p23 = P[i + 2, j], P[i + 2, j + 1], P[i + 2, j + 2], P[i + 2, j + 3]
                p30, p31, p32, p33 = P[i + 3, j], P[i + 3, j + 1], P[i + 3, j + 2], P[i + 3, j + 3]
                for s in range(L):
                    v0, v1, v2, v3 = v[e0 + j, s], v[e0 + j + 1, s], v[e0 + j + 2, s], v[e0 + j + 3, s]
                    out[d0 + i, s] = _fma(p03, v3, _fma(p02, v2, _fma(p01, v1, _fma(p00, v0, out[d0 + i, s]))))
                    out[d0 + i + 1, s] = _fma(p13, v3, _fma(p12, v2, _fma(p11, v1, _fma(p10, v0, out[d0 + i + 1, s]))))
                    out[d0 + i + 2, s] = _fma(p23, v3, _fma(p22, v2, _fma(p21, v1, _fma(p20, v0, out[d0 + i + 2, s]))))
                    out[d0 + i + 3, s] = _fma(p33, v3, _fma(p32, v2, _fma(p31, v1, _fma(p30, v0, out[d0 + i + 3, s]))))
            else:
                for r in range(i, i + ni):
                    for jj in range(j, min(j + 4, ne)):
                        p = P[r, jj]
                        for s in range(L):
                            out[d0 + r, s] = _fma(p, v[e0 + jj, s], out[d0 + r, s])


@njit(cache=True, nogil=True, error_model="numpy")
def _copy(dst, src, L):
    """``dst[:, :] = src`` for two (nx, L) blocks, as loops: numba's array-to-array slice
    assignment carries a shape check whose error message alone takes seconds to compile."""
    for i in range(src.shape[0]):
        for c in range(L):
            dst[i, c] = src[i, c]


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def _step_blk(kind, x, u, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, props, pscal,
              d0, e0, out, st, rw, L):
    """Kernel ``kind`` for a block of states ``x`` (nx, L) (one state per column) with inputs
    ``u`` (6 + N, L) held: the derivative (kind 0) or one exponential step, into ``out`` (nx, L).

    ``st`` (9, nx, L): stage inputs ``y_s`` in rows 0-3, their ``N_s = f(y_s) - L y_s`` in rows
    4-7, scratch in row 8.  ETDRK4 (Cox–Matthews; slots E, E2, P2, F1, F2, F3, -L)::

        y0 = u,  y1 = e^{hL/2} u + P2 N0,  y2 = e^{hL/2} u + P2 N1,
        y3 = e^{hL/2} y1 + P2 (2 N2 - N0),  u+ = E u + F1 N0 + F2 (N1 + N2) + F3 N3

    ETD2RK (slots E, P1, P2, -L):  y0 = u,  y1 = e^{hL} u + h phi1 N0,  u+ = y1 + h phi2 (N1 - N0).
    The quaternion is renormalised after a step."""
    numba.literally(L)
    nx = x.shape[0]
    n_stages = 1 if kind == 0 else (4 if kind == 1 else 2)
    kL = 6 if kind == 1 else 3
    tmp = st[8]
    N = props.shape[2] // 2     # the wheel rows after the dense block are outside L
    nd = props.shape[1]
    # row and column bounds of the products as run-time integers (not literals): one machine
    # code of _mv_add per block size instead of one per combination of constant bounds
    zero = d0 - d0
    six = zero + 6
    # the products with a state use all of a propagator; the eta rows of every N_s are exactly
    # zero (f and L y share them: eta_dot), so the products with an N_s (or a combination of
    # them) skip the eta columns
    for s in range(n_stages):
        y = st[s]
        if s == 0:
            _copy(y, x, L)
        elif kind == 1:
            if s == 1:
                tmp[:, :] = 0.0
                _mv_add(props[1], pscal[1], x, tmp, d0, e0, L, zero, nd, zero)          # e^{hL/2} u, kept for y2
                _copy(y, tmp, L)
                _mv_add(props[2], pscal[2], st[4], y, d0, e0, L, zero, nd, N)
            elif s == 2:
                _copy(y, tmp, L)
                _mv_add(props[2], pscal[2], st[5], y, d0, e0, L, zero, nd, N)
            else:
                y[:, :] = 0.0
                _mv_add(props[1], pscal[1], st[1], y, d0, e0, L, zero, nd, zero)
                for i in range(nx):
                    for c in range(L):
                        tmp[i, c] = 2.0 * st[6, i, c] - st[4, i, c]
                _mv_add(props[2], pscal[2], tmp, y, d0, e0, L, zero, nd, N)
        else:
            y[:, :] = 0.0
            _mv_add(props[0], pscal[0], x, y, d0, e0, L, zero, nd, zero)
            _mv_add(props[1], pscal[1], st[4], y, d0, e0, L, zero, nd, N)
        f = st[4 + s]
        _rhs_blk(y, u, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, f, rw, L)
        if kind != 0:          # N(y) = f(y) + (-L) y; its eta rows: eta_dot - eta_dot = 0
            _mv_add(props[kL], 0.0, y, f, d0, e0, L, zero, six, zero)
            _mv_add(props[kL], 0.0, y, f, d0, e0, L, six + N, nd, zero)
            for i in range(e0, e0 + N):
                for c in range(L):
                    f[i, c] = f[i, c] - y[i + N, c]
    if kind == 0:
        _copy(out, st[4], L)
        return
    if kind == 1:
        out[:, :] = 0.0
        _mv_add(props[0], pscal[0], x, out, d0, e0, L, zero, nd, zero)
        _mv_add(props[3], pscal[3], st[4], out, d0, e0, L, zero, nd, N)
        for i in range(nx):
            for c in range(L):
                tmp[i, c] = st[5, i, c] + st[6, i, c]
        _mv_add(props[4], pscal[4], tmp, out, d0, e0, L, zero, nd, N)
        _mv_add(props[5], pscal[5], st[7], out, d0, e0, L, zero, nd, N)
    else:
        _copy(out, st[1], L)
        for i in range(nx):
            for c in range(L):
                tmp[i, c] = st[5, i, c] - st[4, i, c]
        _mv_add(props[2], pscal[2], tmp, out, d0, e0, L, zero, nd, N)
    if flags[0] == 4:   # quaternion attitude: renormalise
        for c in range(L):
            n = np.sqrt(out[3, c] * out[3, c] + out[4, c] * out[4, c] + out[5, c] * out[5, c]
                        + out[6, c] * out[6, c])
            for a in range(3, 7):
                out[a, c] /= n


@njit(cache=True, nogil=True, error_model="numpy")
def _block(kind, X, TQ, FF, QQ, lo, hi, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, props,
           pscal, d0, e0, out, xb, ub, ob, st, rw, L):
    """States ``lo:hi`` of ``X`` through :func:`_step_blk` as one block of ``L = xb.shape[1]``
    columns (transposed into ``xb``, inputs into ``ub``; a short last block is padded with
    copies of its last state, whose results are dropped)."""
    numba.literally(L)
    nx = X.shape[1]
    N = QQ.shape[1]
    for c in range(L):
        i = min(lo + c, hi - 1)
        for k in range(nx):
            xb[k, c] = X[i, k]
        for k in range(3):
            ub[k, c] = TQ[i, k]
            ub[3 + k, c] = FF[i, k]
        for k in range(N):
            ub[6 + k, c] = QQ[i, k]
    _step_blk(kind, xb, ub, scal, mats, ph, cpl, J1, geo, coord, blocks, flags,
              props, pscal, d0, e0, ob, st, rw, L)
    for c in range(hi - lo):
        for k in range(nx):
            out[lo + c, k] = ob[k, c]


@njit(cache=True, nogil=True, error_model="numpy")
def run(kind, X, TQ, FF, QQ, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, props, pscal, d0, e0,
        out, xb, ub, ob, st, rw):
    """Apply kernel ``kind`` (KIND_RHS, KIND_ETDRK4, KIND_ETD2RK) to every row of ``X`` (B, nx)
    with inputs ``TQ``, ``FF`` (B, 3), ``QQ`` (B, N), writing ``out`` (B, nx), one state at a
    time (blocks of one: the single-state path).  Work arrays, reused from state to state:
    ``xb``, ``ob`` (nx, 1), ``ub`` (6 + N, 1), ``st`` (9, nx, 1), ``rw`` (work_size, 1)."""
    for i in range(X.shape[0]):
        _block(kind, X, TQ, FF, QQ, i, i + 1, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, props,
               pscal, d0, e0, out, xb, ub, ob, st, rw, 1)


@njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def run_parallel(kind, X, TQ, FF, QQ, scal, mats, ph, cpl, J1, geo, coord, blocks, flags, props, pscal,
                 d0, e0, out, xb, ub, ob, st, rw):
    """:func:`run` in blocks of ``BLOCK`` states (vectorised across the states of a block; the
    last block padded with copies of its last state), the blocks on all cores; one set of work
    arrays, with ``BLOCK`` columns, per thread (leading axis, ``numba.config.NUMBA_NUM_THREADS``
    sets)."""
    B = X.shape[0]
    nblk = (B + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        t = numba.get_thread_id()
        lo = blk * BLOCK
        _block(kind, X, TQ, FF, QQ, lo, min(lo + BLOCK, B), scal, mats, ph, cpl, J1, geo, coord, blocks,
               flags, props, pscal, d0, e0, out, xb[t], ub[t], ob[t], st[t], rw[t], BLOCK)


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


class CompiledModel:
    """A model's packed arrays (:func:`pack_model`) and the Python entry to the kernels."""

    def __init__(self, model) -> None:
        self.arrays = pack_model(model)
        self.nx, self.n_elastic = model.nx, model.n_elastic
        self.n_wheels = model.nx - model.sl_dyn.stop
        self.d0, self.e0 = model.sl_dyn.start, model.sl_eta.start
        self.work = work_size(model)
        self.no_propagators = (np.zeros((1, model.sl_dyn.stop - self.d0, 2 * self.n_elastic)), np.zeros(1))
        self._q0 = np.zeros((1, self.n_elastic + self.n_wheels))
        # the state-by-state driver's work arrays (a few kB), kept per thread (by thread id) so
        # a single-env step allocates nothing and threads stepping one model never share them
        self._work1: dict = {}

    def _zeros_q(self, B: int) -> np.ndarray:
        if self._q0.shape[0] < B:
            self._q0 = np.zeros((B, self.n_elastic + self.n_wheels))
        return self._q0[:B]

    def _work(self, sets: int, L: int) -> tuple:
        """Work arrays of the drivers for blocks of ``L`` states: ``sets`` sets (``sets`` = 0:
        one set without the leading axis)."""
        lead = () if sets == 0 else (sets,)
        nx, N = self.nx, self.n_elastic + self.n_wheels
        return (np.empty(lead + (nx, L)), np.empty(lead + (6 + N, L)), np.empty(lead + (nx, L)),
                np.empty(lead + (9, nx, L)), np.empty(lead + (self.work, L)))

    def run(self, kind: int, X: np.ndarray, torque: np.ndarray, force: np.ndarray, Q=None,
            propagators=None, wheel_torque=None) -> np.ndarray:
        """Kernel ``kind`` on states ``X`` (B, nx) with checked inputs ``torque``, ``force``
        (B, 3), modal forces ``Q`` (B, N; ``None`` = zero) and wheel torque commands
        ``wheel_torque`` (B, n_wheels; ``None`` = zero), with the ``propagators`` of an
        exponential step (:func:`pack_propagators`), in blocks of up to ``BLOCK`` states;
        batches of ``PARALLEL_MIN_BATCH`` or more run on all cores.  Returns a new (B, nx)
        array."""
        B = X.shape[0]
        X = np.ascontiguousarray(X, dtype=np.float64)
        tq = np.ascontiguousarray(torque, dtype=np.float64)
        F = np.ascontiguousarray(force, dtype=np.float64)
        if self.n_wheels and (Q is not None or wheel_torque is not None):
            # the kernels read the wheel commands after the modal forces
            Q = np.concatenate([np.zeros((B, self.n_elastic)) if Q is None else Q,
                                np.zeros((B, self.n_wheels)) if wheel_torque is None else wheel_torque],
                               axis=1)
        Q = self._zeros_q(B) if Q is None else np.ascontiguousarray(Q, dtype=np.float64)
        props, pscal = self.no_propagators if propagators is None else propagators
        out = np.empty_like(X)
        args = (kind, X, tq, F, Q, *self.arrays, props, pscal, self.d0, self.e0, out)
        if B >= PARALLEL_MIN_BATCH:
            _choose_threading_layer()
            work = self._work(numba.config.NUMBA_NUM_THREADS, BLOCK)
            with _parallel_lock:
                if run_parallel in _called:
                    run_parallel(*args, *work)
                else:
                    _first_call(run_parallel, args + work)
        else:
            work = self._work1.get(threading.get_ident())
            if work is None:
                work = self._work1[threading.get_ident()] = self._work(0, 1)
            if run in _called:
                run(*args, *work)
            else:
                _first_call(run, args + work)
        return out


#: approximate first-ever compile time of each driver [s] (2-core development machine), told
#: by the compile notice
COMPILE_SECONDS = {"run": 14.0, "run_parallel": 40.0}
# the drivers called once in this process (compiled or loaded from the cache)
_called: set = set()


def _first_call(driver, args: tuple) -> None:
    """The first call of ``driver`` in this process, with a notice on stderr when numba has to
    compile it (:class:`flexsat_gym.util.progress.CompileNotice`)."""
    name = getattr(driver, "py_func", driver).__name__
    with CompileNotice("the physics kernels", ((driver, COMPILE_SECONDS[name]),)):
        driver(*args)
    _called.add(driver)
