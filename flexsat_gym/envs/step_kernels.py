"""The compiled per-step work of :class:`~flexsat_gym.envs.core.FlexSatCore` (numba): action
clipping, the divergence check, the sensors (observation and true quantities) and the reward
terms, for a batch of envs (the single env is a batch of one).

These kernels *are* the implementation of the formulas documented in :mod:`.sensors` (the
observation table), :class:`~flexsat_gym.envs.config.RewardConfig` (the reward terms),
:class:`~flexsat_gym.envs.config.ActuatorConfig` (the actuator stages) and
:data:`~flexsat_gym.envs.core.MAX_ROTATION_PER_STEP` (the divergence check);
the readable numpy formulation of the sensors and the reward is in :mod:`.sensors` and
:mod:`.rewards` (a test oracle: ``tests/test_envs_reward_oracle.py``,
``tests/test_envs_step_kernels.py``).
Every operation is written in the order of that formulation (no fast-math), so results agree
with it to the last bit except where numpy sums in another order (matrix products: strain,
modal energy), ~1e-16 relative.

All kernels live in this one module: numba's on-disk cache (``cache=True``) only notices edits
of the file a kernel is defined in.  Compilation is lazy (first call), so importing the package
compiles nothing.

Packed configuration, built once per core by :func:`pack`:

* ``P`` (float64): sensor scales and noise levels, the divergence limit and the reward weights,
  at the ``P_*`` indices;
* ``I`` (int64): state offsets, observation-channel offsets (-1: channel off) and offsets of each
  noise in an env's row of random numbers (-1: no noise), at the ``I_*`` indices.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["pack", "reward_params", "column_ranges", "clip_action", "take_rows", "actuate", "sense", "post_step",
           "reward_rows", "wheel_info",
           "modal_energy", "N_TERMS", "BAD_NONFINITE", "BAD_FAST", "BAD_STRAIN", "BAD_REWARD",
           "STATUS_SHIFT"]

# ------------------------------------------------------------------ float parameters P
(P_RATE_SCALE, P_ATT_SCALE, P_STRAIN_SCALE, P_GYRO_STD, P_ATT_STD, P_STRAIN_STD, P_BIAS_STEP,
 P_OBS_CLIP, P_DT, P_MAX_ROT,
 # reward (see reward_params)
 P_POINT_W, P_POINT_SCALE, P_VIB_W, P_ENERGY_SCALE, P_VIB_STRAIN_W, P_EFFORT_W, P_RATE_W,
 P_SETTLE_BONUS, P_SETTLE_ANGLE, P_SETTLE_RATE, P_SETTLE_ENERGY, P_TERM_W, P_MAX_STRAIN,
 P_VIB_STRAIN,
 # reaction-wheel tachometer: scale, noise [rad/s]
 P_WHEEL_SCALE, P_WHEEL_STD, N_P) = range(27)
#: with reaction wheels, P continues with (1 / inertia [1/(kg m²)], axis (3), speed limit
#: [rad/s]) per wheel: P_PER_WHEEL numbers each
P_PER_WHEEL = 5
P_REWARD = P_POINT_W   # the reward parameters are P[P_REWARD:]
# ------------------------------------------------------------------ integer layout I
(I_ATT, I_OMEGA, I_V, I_ETA, I_ETAD, I_N, I_NS,
 I_OBS_GYRO, I_OBS_ATT, I_OBS_STRAIN, I_OBS_PREV, I_OBS_TRUE,
 I_RN_GYRO, I_RN_BIAS, I_RN_ATT, I_RN_STRAIN,
 # reaction wheels: count, state offset of the momenta, observation and noise offsets
 I_NW, I_WHEEL, I_OBS_WHEEL, I_RN_WHEEL, I_NA, N_I) = range(22)

#: reward terms in the order of ``rewards.REWARD_TERMS`` (rows of the terms array)
N_TERMS = 6
#: status bits of :func:`post_step`, per env
BAD_NONFINITE, BAD_FAST, BAD_STRAIN, BAD_REWARD = 1, 2, 4, 8
STATUS_SHIFT = 4

_OPTS = dict(cache=True, nogil=True, error_model="numpy")
#: approximate first-ever compile time of the kernels a reset or step calls first [s] (2-core
#: development machine), told by the compile notice of :class:`flexsat_gym.envs.core.FlexSatCore`
COMPILE_SECONDS = {"sense": 4.0, "actuate": 1.0, "post_step": 2.0, "wheel_info": 1.0}


def reward_params(cfg, n_strain: int, n_action: int = 3) -> np.ndarray:
    """The reward part of ``P`` (from index ``P_REWARD`` to ``P_VIB_STRAIN``) for a
    :class:`RewardConfig`, ``n_strain`` gauges and an action of width ``n_action``; the
    coefficients are formed as in the documented formulas."""
    na = float(n_action)
    return np.array([
        -cfg.pointing_weight, cfg.pointing_scale,
        -cfg.vibration_weight, cfg.energy_scale,
        -cfg.vibration_weight / cfg.strain_scale ** 2 / max(n_strain, 1),
        -cfg.effort_weight / na, -cfg.action_rate_weight / na,
        cfg.settle_bonus, cfg.settle_angle, cfg.settle_rate, cfg.settle_energy,
        -cfg.termination_penalty, cfg.max_strain,
        1.0 if cfg.vibration == "strain" else 0.0], dtype=np.float64)


def pack(cfg, layout, model, rn: dict, max_rotation: float) -> tuple[np.ndarray, np.ndarray]:
    """``(P, I)`` for an :class:`EnvConfig`, its :class:`ObservationLayout`, the nominal model
    (state layout), the noise-row slices ``rn`` of the core and the divergence limit
    ``max_rotation`` [rad per step]."""
    if model.sl_att.stop - model.sl_att.start != 4:
        raise ValueError("the env needs the quaternion attitude (HybridModel attitude='quaternion')")
    sc = cfg.sensors
    nw = model.n_wheels
    P = np.zeros(N_P + P_PER_WHEEL * nw)
    P[P_RATE_SCALE], P[P_ATT_SCALE], P[P_STRAIN_SCALE] = sc.rate_scale, sc.attitude_scale, \
        sc.strain_scale
    P[P_GYRO_STD], P[P_ATT_STD], P[P_STRAIN_STD] = sc.gyro_noise_std, sc.attitude_noise_std, \
        sc.strain_noise_std
    P[P_BIAS_STEP] = sc.gyro_bias_walk * np.sqrt(cfg.dt)      # random-walk step [rad/s]
    P[P_OBS_CLIP], P[P_DT], P[P_MAX_ROT] = sc.obs_clip, cfg.dt, max_rotation
    na = {"reaction_wheels": nw, "thrusters": model.n_thrusters}.get(cfg.actuator.kind, 3)   # action width
    P[P_REWARD:P_VIB_STRAIN + 1] = reward_params(cfg.reward, layout.n_strain, na)
    P[P_WHEEL_SCALE], P[P_WHEEL_STD] = sc.wheel_speed_scale, sc.wheel_speed_noise_std
    wa = model.wheel_arrays
    for i in range(nw):
        k = N_P + P_PER_WHEEL * i
        P[k] = 1.0 / wa.inertia[i]
        P[k + 1:k + 4] = wa.axes[i]
        P[k + 4] = wa.max_speed[i]
    I = np.full(N_I, -1, dtype=np.int64)
    I[I_ATT], I[I_OMEGA], I[I_V] = model.sl_att.start, model.sl_omega.start, model.sl_V.start
    I[I_ETA], I[I_ETAD], I[I_N] = model.sl_eta.start, model.sl_eta_dot.start, model.n_elastic
    I[I_NS], I[I_NW], I[I_WHEEL], I[I_NA] = layout.n_strain, nw, model.sl_wheels.start, na
    for name, k in (("gyro", I_OBS_GYRO), ("attitude", I_OBS_ATT), ("strain", I_OBS_STRAIN),
                    ("previous_action", I_OBS_PREV), ("true_state", I_OBS_TRUE),
                    ("wheel_speed", I_OBS_WHEEL)):
        if name in layout:
            I[k] = layout[name].slice.start
    for name, k in (("gyro", I_RN_GYRO), ("bias", I_RN_BIAS), ("attitude", I_RN_ATT),
                    ("strain", I_RN_STRAIN), ("wheel_speed", I_RN_WHEEL)):
        if name in rn:
            I[k] = rn[name].start
    return P, I


@njit(**_OPTS)
def _clipped(v, lim):
    """``np.clip(v, -lim, lim)`` (NaN stays NaN)."""
    if v > lim:
        return lim
    if v < -lim:
        return -lim
    return v


@njit(**_OPTS)
def clip_action(a):
    """Clip the float64 array ``a`` to [-1, 1] in place; returns the flat index of its first
    non-finite element (nothing clipped then), or -1."""
    f = a.reshape(-1)
    for i in range(f.size):
        if not math.isfinite(f[i]):
            return i
    for i in range(f.size):
        f[i] = _clipped(f[i], 1.0)
    return -1


@njit(**_OPTS)
def take_rows(ptr, blockN, blockU, rn, ru):
    """Copy row ``ptr[e]`` of every env's blocks of random numbers into ``rn[e]``, ``ru[e]``
    and advance ``ptr``; returns -1, or the first env whose block is used up (then nothing is
    taken: the core refills that block from the env's generator and calls again)."""
    B = ptr.shape[0]
    for e in range(B):
        if ptr[e] >= blockN.shape[1]:
            return e
    for e in range(B):
        p = ptr[e]
        for c in range(blockN.shape[2]):
            rn[e, c] = blockN[e, p, c]
        for c in range(blockU.shape[2]):
            ru[e, c] = blockU[e, p, c]
        ptr[e] = p + 1
    return -1


@njit(**_OPTS)
def actuate(action, max_torque, buffer, torque, alpha, max_delta, sat, out):
    """The actuator stages of :class:`~flexsat_gym.envs.actuator.Actuator` for actions (B, n)
    (n: the action width, 3 body axes or one per reaction wheel):
    command ``action * max_torque``; delay (``buffer`` (B, d, n), a FIFO shifted in place); lag
    ``prev + alpha (cmd - prev)`` from the held ``torque`` (skipped when ``alpha`` is 1); rate
    limit ``prev + clip(tq - prev, -max_delta, max_delta)`` (skipped when ``max_delta`` < 0);
    saturation ``clip(tq, -sat, sat)``.  Writes the applied torque into ``out`` (B, n)."""
    d = buffer.shape[1]
    for e in range(action.shape[0]):
        for c in range(action.shape[1]):
            cmd = action[e, c] * max_torque[c]
            if d:
                held = buffer[e, 0, c]
                for k in range(d - 1):
                    buffer[e, k, c] = buffer[e, k + 1, c]
                buffer[e, d - 1, c] = cmd
                cmd = held
            prev = torque[e, c]
            tq = cmd if alpha == 1.0 else prev + alpha * (cmd - prev)
            if max_delta >= 0.0:
                tq = prev + _clipped(tq - prev, max_delta)
            if tq > sat[c]:
                tq = sat[c]
            elif tq < -sat[c]:
                tq = -sat[c]
            out[e, c] = tq


def column_ranges(*mats) -> np.ndarray:
    """``(len(mats), W, 2)`` int64: for each matrix and column, the first and one past the last
    row with a non-zero entry (``Mee`` and ``K`` are block diagonal, the strain map nearly so).
    The kernels' products skip the exact zeros outside, which leaves every sum unchanged."""
    W = max([m.shape[1] for m in mats] + [1])
    out = np.zeros((len(mats), W, 2), dtype=np.int64)
    for k, m in enumerate(mats):
        for c in range(m.shape[1]):
            nz = np.flatnonzero(m[:, c])
            if nz.size:
                out[k, c] = nz[0], nz[-1] + 1
    return out


@njit(**_OPTS)
def _quadratic(v, M, lo, n, cols):
    """``v[lo:lo+n] . (v[lo:lo+n] @ M)`` (``cols``: the column ranges of ``M``)."""
    s = 0.0
    for i in range(n):
        t = 0.0
        for j in range(cols[i, 0], cols[i, 1]):
            t += v[lo + j] * M[j, i]
        s += v[lo + i] * t
    return s


@njit(**_OPTS)
def _modal_energy(x, Mee, K, eta, etad, n, cols):
    """Elastic energy 1/2 eta_dot^T Mee eta_dot + 1/2 eta^T K eta [J] of state row ``x``
    (:meth:`HybridModel.modal_energy`); ``cols`` from
    :func:`column_ranges` ``(smap, Mee, K)``."""
    return 0.5 * (_quadratic(x, Mee, etad, n, cols[1]) + _quadratic(x, K, eta, n, cols[2]))


@njit(**_OPTS)
def modal_energy(eta, eta_dot, Mee, K, out):
    """Elastic energy [J] of rows ``eta``, ``eta_dot`` (B, N) into ``out`` (B,)."""
    n = eta.shape[1]
    z = np.empty(2 * n)
    cols = np.zeros((3, n, 2), dtype=np.int64)
    cols[1:, :, 1] = n                               # dense
    for b in range(eta.shape[0]):
        # element loops, not slice assignments: numba's array-to-array slice assignment
        # carries a shape check whose error message alone takes seconds to compile
        for i in range(n):
            z[i] = eta[b, i]
            z[n + i] = eta_dot[b, i]
        out[b] = _modal_energy(z, Mee, K, 0, n, n, cols)


@njit(**_OPTS)
def _row4(L, e, r, x, at):
    """Row ``r`` of ``L[e] @ x[at:at+4]``."""
    return L[e, r, 0] * x[at] + L[e, r, 1] * x[at + 1] + L[e, r, 2] * x[at + 2] \
        + L[e, r, 3] * x[at + 3]


@njit(**_OPTS)
def _sense_row(e, o, X, Lt, RN, bias, prev, smap, Mee, K, cols, P, I, obs, err, strain,
               energy):
    """Sensors of env ``e`` (state ``X[e]``) into output row ``o``; updates the gyro bias random
    walk ``bias[e]``.  Returns (|attitude error| [rad], |omega| [rad/s])."""
    x = X[e]
    at, om = I[I_ATT], I[I_OMEGA]
    # attitude error: rotvec(q_target* ⊗ q) with L = L(q_target*), the left-product matrix
    q0 = _row4(Lt, e, 0, x, at)
    q1, q2, q3 = _row4(Lt, e, 1, x, at), _row4(Lt, e, 2, x, at), _row4(Lt, e, 3, x, at)
    if q0 < 0:                                     # the short way round (rotations.quat_to_rotvec)
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    vn = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    ang = 2.0 * math.atan2(vn, q0)
    k = ang / vn if vn > 1e-12 else 2.0
    err[o, 0], err[o, 1], err[o, 2] = k * q1, k * q2, k * q3
    en = math.sqrt(err[o, 0] * err[o, 0] + err[o, 1] * err[o, 1] + err[o, 2] * err[o, 2])
    rn = math.sqrt(x[om] * x[om] + x[om + 1] * x[om + 1] + x[om + 2] * x[om + 2])
    # gauge strain (linear in eta) and modal elastic energy
    eta, n, ns = I[I_ETA], I[I_N], I[I_NS]
    for g in range(ns):
        s = 0.0
        for i in range(cols[0, g, 0], cols[0, g, 1]):
            s += x[eta + i] * smap[i, g]
        strain[o, g] = s
    energy[o] = _modal_energy(x, Mee, K, eta, I[I_ETAD], n, cols)
    # observation channels, each value / scale, clipped
    lim = P[P_OBS_CLIP]
    c0 = I[I_OBS_GYRO]
    if c0 >= 0:
        rg, rb = I[I_RN_GYRO], I[I_RN_BIAS]
        for c in range(3):
            if rb >= 0:
                bias[e, c] += P[P_BIAS_STEP] * RN[o, rb + c]
                v = (x[om + c] + bias[e, c] + P[P_GYRO_STD] * RN[o, rg + c]) / P[P_RATE_SCALE]
            else:
                v = x[om + c] / P[P_RATE_SCALE]
            obs[o, c0 + c] = _clipped(v, lim)
    c0 = I[I_OBS_ATT]
    if c0 >= 0:
        ra = I[I_RN_ATT]
        for c in range(3):
            v = err[o, c] + P[P_ATT_STD] * RN[o, ra + c] if ra >= 0 else err[o, c]
            obs[o, c0 + c] = _clipped(v / P[P_ATT_SCALE], lim)
    c0 = I[I_OBS_STRAIN]
    if c0 >= 0:
        rs = I[I_RN_STRAIN]
        for g in range(ns):
            v = strain[o, g] + P[P_STRAIN_STD] * RN[o, rs + g] if rs >= 0 else strain[o, g]
            obs[o, c0 + g] = _clipped(v / P[P_STRAIN_SCALE], lim)
    c0 = I[I_OBS_PREV]
    if c0 >= 0:
        for c in range(I[I_NA]):
            obs[o, c0 + c] = _clipped(prev[e, c], lim)
    c0 = I[I_OBS_WHEEL]
    if c0 >= 0:        # tachometer: Omega_i = h_i / I_i - a_i . omega (Eq. W1) + noise
        rw, hw = I[I_RN_WHEEL], I[I_WHEEL]
        for i in range(I[I_NW]):
            k = N_P + P_PER_WHEEL * i
            v = x[hw + i] * P[k] - (P[k + 1] * x[om] + P[k + 2] * x[om + 1]
                                    + P[k + 3] * x[om + 2])
            if rw >= 0:
                v = v + P[P_WHEEL_STD] * RN[o, rw + i]
            obs[o, c0 + i] = _clipped(v / P[P_WHEEL_SCALE], lim)
    c0 = I[I_OBS_TRUE]
    if c0 >= 0:        # [R, e, V, omega, eta, eta_dot], clipped to 1e6
        for c in range(3):
            obs[o, c0 + c] = _clipped(x[c], 1e6)
            obs[o, c0 + 3 + c] = _clipped(err[o, c], 1e6)
            obs[o, c0 + 6 + c] = _clipped(x[I[I_V] + c], 1e6)
            obs[o, c0 + 9 + c] = _clipped(x[om + c], 1e6)
        for i in range(2 * n):
            obs[o, c0 + 12 + i] = _clipped(x[eta + i], 1e6)
    return en, rn


@njit(**_OPTS)
def sense(envs, rows, X, Lt, RN, bias, prev, smap, Mee, K, cols, P, I, obs, err, strain, energy):
    """Sensors of envs ``envs[j]`` into output rows ``rows[j]`` (random numbers ``RN[rows[j]]``):
    a reset's observation."""
    for j in range(envs.shape[0]):
        _sense_row(envs[j], rows[j], X, Lt, RN, bias, prev, smap, Mee, K, cols, P, I, obs, err,
                   strain, energy)


@njit(**_OPTS)
def _terms(R, err, rate, energy, strain, tq, max_tq, a, a_prev, terminated, terms, o):
    """Reward terms of one env (``RewardConfig``'s formulas; ``R`` = ``reward_params``) into
    ``terms[:, o]``; returns their sum, the reward."""
    P0 = P_REWARD
    if R[P_VIB_STRAIN - P0] != 0.0:      # mean squared gauge strain
        s = 0.0
        for g in range(strain.shape[0]):
            s += strain[g] * strain[g]
        vib = R[P_VIB_STRAIN_W - P0] * s
    else:                                # modal energy
        vib = R[P_VIB_W - P0] * energy / R[P_ENERGY_SCALE - P0]
    u = 0.0
    d = 0.0
    for c in range(tq.shape[0]):
        f = tq[c] / max_tq[c]
        u += f * f
        dc = a[c] - a_prev[c]
        d += dc * dc
    settled = (err < R[P_SETTLE_ANGLE - P0]) and (rate < R[P_SETTLE_RATE - P0]) and \
        (energy < R[P_SETTLE_ENERGY - P0])
    terms[0, o] = R[P_POINT_W - P0] * err / R[P_POINT_SCALE - P0]
    terms[1, o] = vib
    terms[2, o] = R[P_EFFORT_W - P0] * u
    terms[3, o] = R[P_RATE_W - P0] * d
    terms[4, o] = R[P_SETTLE_BONUS - P0] * (1.0 if settled else 0.0)
    terms[5, o] = R[P_TERM_W - P0] * (1.0 if terminated else 0.0)
    # summed in the order of the names, as sum(info['reward_terms'].values())
    return 0.0 + terms[0, o] + terms[1, o] + terms[2, o] + terms[3, o] + terms[4, o] + terms[5, o]


@njit(**_OPTS)
def reward_rows(R, err, rate, energy, strain, tq, max_tq, a, a_prev, terminated, terms, reward):
    """Reward terms (N_TERMS, B) and reward (B,) of a batch (``rewards.reward_terms``)."""
    for b in range(err.shape[0]):
        reward[b] = _terms(R, err[b], rate[b], energy[b], strain[b], tq[b], max_tq, a[b],
                           a_prev[b], terminated[b], terms, b)


@njit(**_OPTS)
def post_step(envs, X, X0, active, Lt, RN, bias, action, a_prev, tq, max_tq, smap, Mee, K, cols,
              P, I, steps, obs, err, strain, energy, fastest, status, terms, reward):
    """Everything after the physics for envs ``envs`` (one model group), in place on ``X``
    (the stepped states, B x nx; ``X0`` the states before):

    1. divergence check: a non-finite state or a hub rate ``|omega|`` turning more than
       ``P[P_MAX_ROT]`` rad per step (``fastest[e]`` = ``|omega|``, inf when non-finite); such an
       env, and one not ``active``, gets its state before the step back;
    2. the sensors (:func:`_sense_row`; the previous-action channel shows ``action``);
    3. the structural limit (true |strain| above ``max_strain`` at a gauge);
    4. the reward terms, with termination = diverged or structural limit;
    5. ``steps[e] += 1``.

    ``status[e]`` gets the ``BAD_*`` bits of what happened, and with ``BAD_NONFINITE`` the first
    non-finite state component shifted by ``STATUS_SHIFT`` (the core words the reasons).
    Returns the number of envs with a non-zero status."""
    om, nx = I[I_OMEGA], X.shape[1]
    flagged = 0
    R = P[P_REWARD:]
    for j in range(envs.shape[0]):
        e = envs[j]
        finite = True
        bad = 0
        for c in range(nx):
            if not math.isfinite(X[e, c]):
                finite = False
                bad = c
                break
        fa = math.hypot(math.hypot(X[e, om], X[e, om + 1]), X[e, om + 2]) if finite else math.inf
        fastest[e] = fa
        fast = finite and fa * P[P_DT] > P[P_MAX_ROT]
        trusted = finite and not fast
        st = 0 if finite else BAD_NONFINITE | (bad << STATUS_SHIFT)
        if fast:
            st |= BAD_FAST
        if not trusted or not active[e]:
            for c in range(nx):
                X[e, c] = X0[e, c]
        en, rn = _sense_row(e, e, X, Lt, RN, bias, action, smap, Mee, K, cols, P, I, obs, err,
                            strain, energy)
        # structural limit: max |strain| > max_strain (a NaN strain never triggers it)
        mx = 0.0
        nan = False
        for g in range(strain.shape[1]):
            v = abs(strain[e, g])
            if v != v:
                nan = True
            elif v > mx:
                mx = v
        over = trusted and not nan and mx > P[P_MAX_STRAIN]
        if over:
            st |= BAD_STRAIN
        r = _terms(R, en, rn, energy[e], strain[e], tq[e], max_tq, action[e], a_prev[e],
                   (not trusted) or over, terms, e)
        reward[e] = r
        if not math.isfinite(r):
            st |= BAD_REWARD
        status[e] = st
        if st:
            flagged += 1
        steps[e] += 1
    return flagged


@njit(**_OPTS)
def wheel_info(X, tq, P, I, speed, clipped, body):
    """The reaction wheels' ``info`` rows of states ``X`` (B, nx) under the applied motor
    commands ``tq`` (B, n_wheels) [N m]: ``speed`` (B, n_wheels) rotor speeds relative to the
    hub [rad/s] (Eq. W1, as the tachometer reads them without noise); ``clipped`` (B,) how many
    wheels the speed limit stops from taking their command (at ``|Omega| >= max_speed`` a
    command that would speed the rotor up further is cut to zero, Eq. W2); ``body`` (B, 3) the
    motor torques' reaction on the hub ``-A^T tau`` [N m] (Eq. 15b' without friction and the
    gyroscopic ``omega x (A h)``).  The readable form: :func:`flexsat_gym.dynamics.equations.wheel_speeds`
    and ``-(tq @ axes)`` (``tests/test_envs_wheels.py``)."""
    om, hw = I[I_OMEGA], I[I_WHEEL]
    for e in range(X.shape[0]):
        w0, w1, w2 = X[e, om], X[e, om + 1], X[e, om + 2]
        b0 = b1 = b2 = 0.0
        n = 0
        for i in range(I[I_NW]):
            k = N_P + P_PER_WHEEL * i
            a0, a1, a2, lim = P[k + 1], P[k + 2], P[k + 3], P[k + 4]
            v = X[e, hw + i] * P[k] - (a0 * w0 + a1 * w1 + a2 * w2)
            speed[e, i] = v
            c = tq[e, i]
            if (v >= lim and c > 0.0) or (v <= -lim and c < 0.0):
                n += 1
            b0 += c * a0
            b1 += c * a1
            b2 += c * a2
        clipped[e] = n
        body[e, 0], body[e, 1], body[e, 2] = -b0, -b1, -b2
