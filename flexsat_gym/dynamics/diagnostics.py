"""Diagnostics of a state (any leading batch dimensions): attitude matrices, momenta and energies
(Eq. 13), deflections and strains along an appendage (sums over its modes), as the methods of
:class:`StateDiagnostics`, which :class:`~flexsat_gym.dynamics.model.HybridModel` inherits.

Everything here is numpy on the readable formulation (:mod:`.equations`); nothing is on the hot
path except :meth:`~StateDiagnostics.modal_energy` (the vibration reward), which is two quadratic forms.
"""

from __future__ import annotations

import numpy as np

from . import equations as eq
from . import rotations as rot
from .modes import cantilever_shapes

__all__ = ["StateDiagnostics"]


class StateDiagnostics:
    """The diagnostics of a :class:`~flexsat_gym.dynamics.model.HybridModel`'s states (a mixin:
    it reads the model's ``inv``, ``spacecraft``, ``attitude``, state slices and
    ``check_state``)."""

    def body_to_inertial(self, x) -> np.ndarray:
        """3x3 rotation matrix (B x 3 x 3 for a batch): v_inertial = C @ v_body."""
        att = self.check_state(x, any_batch=True)[..., self.sl_att]
        if self.attitude == "quaternion":
            return rot.quat_to_matrix(att / np.linalg.norm(att, axis=-1, keepdims=True))
        return rot.angles_to_matrix(att)

    def quaternion(self, x) -> np.ndarray:
        """Body-to-inertial unit quaternion of the state (converted from angles if needed)."""
        att = self.check_state(x, any_batch=True)[..., self.sl_att]
        if self.attitude == "quaternion":
            return att / np.linalg.norm(att, axis=-1, keepdims=True)
        return rot.matrix_to_quat(rot.angles_to_matrix(att))

    def momenta(self, x):
        """Body-axis momenta (p, H about O, pi) of Eq. (13), of the hub and the beams (the
        reaction wheels' axial momenta are not in H: :meth:`wheel_angular_momentum`)."""
        x = self.check_state(x, any_batch=True)
        inv = self.inv
        V, w = x[..., self.sl_V], x[..., self.sl_omega]
        eta, ed = x[..., self.sl_eta], x[..., self.sl_eta_dot]
        c, J, G = eq.mass_properties(inv, eta)
        p = inv.mass * V + np.cross(w, c) + ed @ inv.P.T
        H = np.cross(c, V) + np.einsum("...ab,...b->...a", J, w) + np.einsum("...aj,...j->...a", G, ed)
        pi = V @ inv.P + np.einsum("...a,...aj->...j", w, G) + ed @ inv.Mee
        return p, H, pi

    def linear_momentum(self, x) -> np.ndarray:
        """Total linear momentum, inertial components [kg m/s]."""
        p, _, _ = self.momenta(x)
        return (self.body_to_inertial(x) @ p[..., None])[..., 0]

    def wheel_angular_momentum(self, x) -> np.ndarray:
        """The reaction wheels' axial angular momentum A h, body axes [N m s] (zero without
        wheels; Eq. 13')."""
        x = self.check_state(x, any_batch=True)
        return x[..., self.sl_wheels] @ self.wheel_arrays.axes

    def angular_momentum(self, x) -> np.ndarray:
        """Total angular momentum (hub, beams and reaction wheels, Eq. 13') about the inertial
        origin, inertial components [kg m²/s]."""
        x = self.check_state(x, any_batch=True)
        p, H, _ = self.momenta(x)
        if self.n_wheels:
            H = H + self.wheel_angular_momentum(x)
        C = self.body_to_inertial(x)
        return np.cross(x[..., self.sl_R], (C @ p[..., None])[..., 0]) + (C @ H[..., None])[..., 0]

    def kinetic_energy(self, x) -> np.ndarray:
        """Kinetic energy T = 1/2 (V.p + omega.H + eta_dot.pi) of Eq. (13), plus the wheels'
        sum h_i^2 / (2 I_i) (Eq. W5) [J]."""
        x = self.check_state(x, any_batch=True)
        p, H, pi = self.momenta(x)
        T = 0.5 * (np.sum(x[..., self.sl_V] * p, -1) + np.sum(x[..., self.sl_omega] * H, -1)
                   + np.sum(x[..., self.sl_eta_dot] * pi, -1))
        if self.n_wheels:
            h = x[..., self.sl_wheels]
            T = T + 0.5 * np.sum(h * h / self.wheel_arrays.inertia, -1)
        return T

    def strain_energy(self, x) -> np.ndarray:
        """Bending strain energy 1/2 eta^T K eta [J] (Eq. 28 without the axial-load term)."""
        eta = self.check_state(x, any_batch=True)[..., self.sl_eta]
        return 0.5 * np.sum(eta * (eta @ self.inv.K), -1)

    def modal_energy(self, eta, eta_dot) -> np.ndarray:
        """Energy of the elastic coordinates alone [J]: 1/2 eta_dot^T Mee eta_dot + 1/2 eta^T K eta
        (vibration measured relative to the hub); ``eta``, ``eta_dot`` of shape (..., N)."""
        eta, ed = np.asarray(eta), np.asarray(eta_dot)
        return 0.5 * (np.sum(ed * (ed @ self.inv.Mee), -1) + np.sum(eta * (eta @ self.inv.K), -1))

    def energy(self, x) -> np.ndarray:
        """Kinetic + bending strain energy [J]; conserved in torque-free motion without damping
        and without geometric stiffening."""
        return self.kinetic_energy(x) + self.strain_energy(x)

    def _appendage(self, appendage: int):
        apps = self.spacecraft.appendages
        if not isinstance(appendage, (int, np.integer)) or not 0 <= appendage < len(apps):
            raise ValueError(f"appendage: expected an index in [0, {len(apps)}), found {appendage!r}")
        return apps[appendage], int(self.inv.offsets[appendage])

    def modal_sum(self, x, appendage: int, stations, derivative: int = 0) -> np.ndarray:
        """``sum_i phi_i^(d)(s) eta_i`` for both bending directions (e2, e3) of one appendage at
        stations ``s`` [m] (``derivative`` d = 0: deflection [m], 2: curvature [1/m]); (..., n_s, 2)."""
        a, o = self._appendage(appendage)
        s = np.atleast_1d(np.asarray(stations, dtype=float))
        shape = cantilever_shapes(a.n_modes, a.length, s)[derivative]
        eta = self.check_state(x, any_batch=True)[..., self.sl_eta]
        n = a.n_modes
        return np.stack([eta[..., o:o + n] @ shape.T, eta[..., o + n:o + 2 * n] @ shape.T], axis=-1)

    def deflection(self, x, appendage: int, stations) -> np.ndarray:
        """Elastic deflection (along e2, along e3) [m] at stations s [m]: shape (..., n_s, 2)."""
        return self.modal_sum(x, appendage, stations, 0)

    def tip_deflection(self, x, appendage: int = 0) -> np.ndarray:
        """Tip deflection (along bending_axis, along axis x bending_axis) [m]; shape (..., 2)."""
        a, _ = self._appendage(appendage)
        return self.modal_sum(x, appendage, [a.length], 0)[..., 0, :]

    def strain(self, x, appendage: int, stations) -> np.ndarray:
        """Surface bending strain -c u''(s) [m/m] at stations s for both directions: (..., n_s, 2)."""
        a, _ = self._appendage(appendage)
        c = np.asarray(a.neutral_axis_distance, dtype=float)      # (c2, c3) [m]
        return -c * self.modal_sum(x, appendage, stations, 2)
