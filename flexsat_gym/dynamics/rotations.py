"""Attitude parametrisations: unit quaternion (default) and the paper's 2-1-3 angles.

Conventions (all functions broadcast over leading batch dimensions):

* Quaternion ``q = [q0, q1, q2, q3]``, scalar first, body-to-inertial: a body vector ``v_b`` has
  inertial components ``C_bi(q) v_b``.  Kinematics ``q_dot = 1/2 q ⊗ [0, omega]`` (omega in body
  axes) — the quaternion form of Eq. (17b).
* Angles ``theta = [theta1, theta2, theta3]`` of Fig. 2 of the paper (rotation theta2 about y,
  then theta1 about x, then theta3 about z).  Eq. (24a) gives the inertial-to-body direction
  cosine matrix ``C``; Eq. (24b) the matrix ``D`` with ``omega = D theta_dot``; so
  ``theta_dot = D^-1 omega`` (Eq. 17b, written out as Eq. 25d–f).  Singular at theta1 = ±90°.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "quat_to_matrix",
    "quat_rate",
    "quat_multiply",
    "quat_from_rotvec",
    "quat_to_rotvec",
    "matrix_to_quat",
    "angles_to_matrix",
    "angles_rate",
    "angles_from_matrix",
]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Body-to-inertial rotation matrix (..., 3, 3) of a unit quaternion (..., 4)."""
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3), dtype=q.dtype)
    m[..., 0, 0] = 1 - 2 * (q2 * q2 + q3 * q3)
    m[..., 0, 1] = 2 * (q1 * q2 - q0 * q3)
    m[..., 0, 2] = 2 * (q1 * q3 + q0 * q2)
    m[..., 1, 0] = 2 * (q1 * q2 + q0 * q3)
    m[..., 1, 1] = 1 - 2 * (q1 * q1 + q3 * q3)
    m[..., 1, 2] = 2 * (q2 * q3 - q0 * q1)
    m[..., 2, 0] = 2 * (q1 * q3 - q0 * q2)
    m[..., 2, 1] = 2 * (q2 * q3 + q0 * q1)
    m[..., 2, 2] = 1 - 2 * (q1 * q1 + q2 * q2)
    return m


# q ⊗ [0, w] is bilinear in (q, w): out[a] = sum_bc _QW[b, c, a] q[b] w[c].
_QW = np.zeros((4, 3, 4))
# scalar part: -(q1 w1 + q2 w2 + q3 w3)
_QW[1, 0, 0] = _QW[2, 1, 0] = _QW[3, 2, 0] = -1.0
# vector part: q0 w + q_vec x w
for _c in range(3):
    _QW[0, _c, 1 + _c] = 1.0
_QW[2, 2, 1] = 1.0   # q2 w3
_QW[3, 1, 1] = -1.0  # -q3 w2
_QW[3, 0, 2] = 1.0   # q3 w1
_QW[1, 2, 2] = -1.0  # -q1 w3
_QW[1, 1, 3] = 1.0   # q1 w2
_QW[2, 0, 3] = -1.0  # -q2 w1
_QW_FLAT = 0.5 * _QW.reshape(12, 4)


def quat_rate(q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """q_dot = 1/2 q ⊗ [0, omega] (Eq. 17b in quaternion form); shapes (..., 4), (..., 3)."""
    qw = (q[..., :, None] * omega[..., None, :]).reshape(q.shape[:-1] + (12,))
    return qw @ _QW_FLAT


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q (scalar first)."""
    p0, pv = p[..., :1], p[..., 1:]
    q0, qv = q[..., :1], q[..., 1:]
    return np.concatenate([p0 * q0 - np.sum(pv * qv, -1, keepdims=True),
                           p0 * qv + q0 * pv + np.cross(pv, qv)], axis=-1)


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector v [rad] (axis * angle)."""
    v = np.asarray(v, dtype=float)
    ang = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * ang
    k = np.where(ang > 1e-12, np.sin(half) / np.where(ang > 1e-12, ang, 1.0), 0.5 - ang**2 / 48.0)
    return np.concatenate([np.cos(half), k * v], axis=-1)


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a unit quaternion (the short way round)."""
    q = np.where(q[..., :1] < 0, -q, q)
    vn = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(vn, q[..., :1])
    k = np.where(vn > 1e-12, ang / np.where(vn > 1e-12, vn, 1.0), 2.0)
    return k * q[..., 1:]


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (scalar first, q0 >= 0) of a body-to-inertial rotation matrix."""
    shp = m.shape[:-2]
    xyzw = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=-1)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(shp + (4,))


def angles_to_matrix(theta: np.ndarray) -> np.ndarray:
    """Body-to-inertial matrix C^T for the 2-1-3 angles; C is Eq. (24a) (inertial to body)."""
    s1, s2, s3 = np.sin(theta[..., 0]), np.sin(theta[..., 1]), np.sin(theta[..., 2])
    c1, c2, c3 = np.cos(theta[..., 0]), np.cos(theta[..., 1]), np.cos(theta[..., 2])
    C = np.empty(theta.shape[:-1] + (3, 3), dtype=theta.dtype)
    C[..., 0, 0] = c2 * c3 + s1 * s2 * s3          # Eq. (24a), row 1
    C[..., 0, 1] = c1 * s3
    C[..., 0, 2] = -s2 * c3 + s1 * c2 * s3
    C[..., 1, 0] = -c2 * s3 + s1 * s2 * c3         # row 2 (cf. the OCR error in Eq. 25a)
    C[..., 1, 1] = c1 * c3
    C[..., 1, 2] = s2 * s3 + s1 * c2 * c3
    C[..., 2, 0] = c1 * s2                         # row 3
    C[..., 2, 1] = -s1
    C[..., 2, 2] = c1 * c2
    return np.swapaxes(C, -1, -2)


def angles_rate(theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """theta_dot = D^-1 omega, D of Eq. (24b); the rows are Eq. (25d–f)."""
    s1, c1 = np.sin(theta[..., 0]), np.cos(theta[..., 0])
    s3, c3 = np.sin(theta[..., 2]), np.cos(theta[..., 2])
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    t1 = c3 * wx - s3 * wy                          # Eq. (25d)
    t2 = (s3 * wx + c3 * wy) / c1                   # Eq. (25e)
    t3 = wz + s1 * t2                               # Eq. (25f)
    return np.stack([t1, t2, t3], axis=-1)


def angles_from_matrix(m_bi: np.ndarray) -> np.ndarray:
    """2-1-3 angles of a body-to-inertial matrix (inverse of :func:`angles_to_matrix`)."""
    C = np.swapaxes(np.asarray(m_bi, dtype=float), -1, -2)   # inertial-to-body, Eq. (24a)
    th1 = np.arcsin(np.clip(-C[..., 2, 1], -1.0, 1.0))
    th2 = np.arctan2(C[..., 2, 0], C[..., 2, 2])
    th3 = np.arctan2(C[..., 0, 1], C[..., 1, 1])
    return np.stack([th1, th2, th3], axis=-1)
