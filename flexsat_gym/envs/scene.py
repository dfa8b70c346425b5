"""What the pictures show, shared by the rerun recorder and the ``rgb_array`` frames (numpy only;
no rerun, no gymnasium).

* **Exaggeration** (:func:`exaggeration_for`): the factor on elastic deflections is chosen per
  episode so that the episode's peak tip deflection is drawn at 10-15 % of the wing length
  (:data:`TARGET_FRACTION`), rounded to a readable number (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8
  times a power of ten). The recorder measures the peak over the episode;
  ``rgb_array`` frames must be drawn as the episode runs, so they use
  :func:`predicted_peak_tip` (the larger of the initial tip deflection and twice the
  quasi-static deflection under the actuator's full torque, the dynamic load factor of a step).
* **Panels** (:func:`panel_mesh`): each appendage is a strip of width :func:`panel_width` along
  its first bending direction e2 (face normal e3), deformed along both bending directions:
  ``r(s, w) = root + s e1 + a (d2(s) e2 + d3(s) e3) + w e2``, ``|w| <= width / 2``.
* **Strain colours** (:func:`strain_colors`): a fixed, logarithmic scale per env from its
  structural limit ``eps_max`` (``reward.max_strain``): blue at ``eps_max / 1000`` and below,
  red at ``eps_max``; :func:`strain_legend` gives the legend's stops in µε.
* **Camera** (:func:`camera`): an orbit eye above and in front of the spacecraft that frames both
  wing tips.
* **Reaction wheels** (:func:`wheel_layout`, :func:`wheel_drawing`): each wheel is a rim in the
  plane normal to its spin axis, outside the hub along the axis, with one spoke turned by the
  wheel's angle relative to the hub slowed down :data:`WHEEL_SPIN_SLOWDOWN` times (at thousands
  of rpm the true angle would alias from one 50 ms sample to the next), coloured by
  ``|Omega| / max_speed`` on the strain palette (blue at rest, red at the speed limit).
* **Thrusters** (:func:`thruster_points`, :func:`thruster_plume`): each thruster sits at its hub
  point, or at its appendage station moved with the beam, ``r + a phi eta`` with the same
  exaggeration ``a`` as the panels (so it stays on the drawn wing); a firing thruster has a
  plume, a cone from the nozzle opposite to its force, :func:`plume_length` long
  (:data:`PLUME_LENGTH_PER_NEWTON` per newton of thrust, at most :data:`PLUME_MAX_LENGTH`),
  half-angle :data:`PLUME_HALF_ANGLE`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "TARGET_FRACTION", "STRAIN_DECADES", "DEFAULT_STRAIN_LIMIT", "exaggeration_for",
    "predicted_peak_tip", "peak_tip_deflection", "panel_width", "centerline", "panel_mesh",
    "strain_unit", "strain_colors", "strain_legend", "camera", "span", "WHEEL_SPIN_SLOWDOWN",
    "wheel_layout", "wheel_drawing", "wheel_colors", "PLUME_LENGTH_PER_NEWTON", "PLUME_MAX_LENGTH",
    "PLUME_HALF_ANGLE", "thruster_points", "plume_length", "thruster_plume",
]

#: the drawn spoke turns this many times slower than the wheel relative to the hub
WHEEL_SPIN_SLOWDOWN = 200.0

#: drawn length of a thruster's plume per newton of thrust [m/N] (1 m for a 0.1 N thruster)
PLUME_LENGTH_PER_NEWTON = 10.0
#: the longest plume drawn [m] (a 0.5 N hub thruster's 5 m is drawn 2.5 m long)
PLUME_MAX_LENGTH = 2.5
#: half the opening angle of the drawn plume cone [rad] (15 degrees)
PLUME_HALF_ANGLE = math.radians(15.0)

#: Peak tip deflection drawn at this fraction of the wing length (lower, upper, aim).
TARGET_FRACTION = (0.10, 0.15, 0.125)
#: The strain colour scale spans this many decades below the structural limit.
STRAIN_DECADES = 3
#: Structural limit [m/m] used when the caller names none (the envs' ``reward.max_strain``).
DEFAULT_STRAIN_LIMIT = 2e-4
_MANTISSAS = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
_MAX_EXAGGERATION = 1e6

# |strain| on the scale (0..1) -> colour: blue, cyan, yellow, red
_CMAP_STOPS = np.array([0.0, 0.35, 0.7, 1.0])
_CMAP_RGB = np.array([[40, 90, 220], [60, 200, 200], [250, 210, 50], [225, 40, 40]], float)


def exaggeration_for(peak_tip: float, length: float) -> float:
    """The readable factor that draws a peak tip deflection ``peak_tip`` [m] at 10-15 % of
    ``length`` [m] (the one nearest 12.5 %); 1 for no deflection, at most 1e6."""
    lo, hi, aim = TARGET_FRACTION
    peak, L = float(peak_tip), float(length)
    if not (math.isfinite(peak) and peak > 0 and L > 0):
        return 1.0
    want = aim * L / peak
    if want >= _MAX_EXAGGERATION:
        return _MAX_EXAGGERATION
    if want <= 1.0:
        return 1.0          # already visible at true scale: never shrink a deflection
    best = None
    e = math.floor(math.log10(want))
    for p in (e - 1, e, e + 1):
        for m in _MANTISSAS:
            f = m * 10.0 ** p
            frac = f * peak / L
            if lo <= frac <= hi and (best is None or abs(frac - aim) < abs(best * peak / L - aim)):
                best = f
    return float(best if best is not None else want)


def peak_tip_deflection(model, states) -> float:
    """Largest tip deflection magnitude [m] of any appendage over ``states`` ``(n, nx)``."""
    xs = np.atleast_2d(np.asarray(states, dtype=float))
    peak = 0.0
    for k in range(len(model.spacecraft.appendages)):
        d = np.asarray(model.tip_deflection(xs, k)).reshape(len(xs), 2)
        peak = max(peak, float(np.max(np.hypot(d[:, 0], d[:, 1]), initial=0.0)))
    return peak


def predicted_peak_tip(model, x0, max_torque) -> float:
    """A peak tip deflection [m] to expect in an episode from ``x0``, before it is run: the larger
    of the initial tip deflection and twice the quasi-static tip deflection under the full torque
    ``max_torque`` [N m] about each body axis in turn (the hub accelerating, the wings lagging;
    2 is the dynamic load factor of a suddenly applied torque)."""
    peak = peak_tip_deflection(model, x0)
    n = model.n_elastic
    if n == 0:
        return peak
    A, B = model.linearize(model.state())
    o = 12                                         # [R, e, V, omega] first (see linearize)
    Aee, Be = A[o + n:o + 2 * n, o:o + n], B[o + n:o + 2 * n]
    tmax = np.broadcast_to(np.asarray(max_torque, dtype=float).reshape(-1), (3,))
    try:
        eta = -np.linalg.solve(Aee, Be * tmax[None, :])      # (n, 3): one column per axis
    except np.linalg.LinAlgError:
        return peak
    xs = np.stack([model.state(eta=eta[:, i]) for i in range(3)])
    return max(peak, 2.0 * peak_tip_deflection(model, xs))


def panel_width(appendage) -> float:
    """Width [m] of an appendage's panel: its ``width`` attribute when it has one, else 20 % of
    its length, at most 2 m (a solar-array strip)."""
    w = getattr(appendage, "width", None)
    if w is not None and float(w) > 0:
        return float(w)
    return min(2.0, 0.2 * float(appendage.length))


def centerline(model, x, k: int, stations, exaggeration: float):
    """Deformed centre line and surface strain of appendage ``k`` in body axes.

    Returns ``(points, strain)``: ``(n, 3)`` positions [m] and ``(n, 2)`` strain [m/m] along
    (e2, e3) at the arc lengths ``stations`` [m]."""
    a = model.spacecraft.appendages[k]
    s = np.asarray(stations, dtype=float)
    d = np.asarray(model.deflection(x, k, s)).reshape(len(s), 2)
    eps = np.asarray(model.strain(x, k, s)).reshape(len(s), 2)
    pts = (a.root[None, :] + s[:, None] * a.axis[None, :]
           + exaggeration * (d[:, :1] * a.bending_axis[None, :]
                             + d[:, 1:] * a.second_bending_axis[None, :]))
    return pts, eps


def panel_mesh(model, x, k: int, stations, exaggeration: float, width: float | None = None):
    """The deformed panel of appendage ``k``: ``(vertices (2n, 3) [m, body axes], triangles
    (2(n-1), 3), strain magnitude per vertex (2n,) [m/m])``. Vertices ``2i`` and ``2i + 1`` are
    the two edges at station ``i``."""
    a = model.spacecraft.appendages[k]
    w = panel_width(a) if width is None else float(width)
    pts, eps = centerline(model, x, k, stations, exaggeration)
    half = 0.5 * w * a.bending_axis[None, :]
    verts = np.empty((2 * len(pts), 3))
    verts[0::2], verts[1::2] = pts - half, pts + half
    i = np.arange(len(pts) - 1)
    tri = np.concatenate([np.stack([2 * i, 2 * i + 1, 2 * i + 2], 1),
                          np.stack([2 * i + 1, 2 * i + 3, 2 * i + 2], 1)])
    mag = np.repeat(np.hypot(eps[:, 0], eps[:, 1]), 2)
    return verts, tri.astype(np.uint32), mag


def strain_unit(magnitude, limit: float = DEFAULT_STRAIN_LIMIT) -> np.ndarray:
    """Position 0..1 of strain magnitudes [m/m] on the log scale ``limit/1000 .. limit``."""
    m = np.maximum(np.asarray(magnitude, dtype=float), 1e-300)
    u = (np.log10(m / float(limit)) + STRAIN_DECADES) / STRAIN_DECADES
    return np.clip(u, 0.0, 1.0)


def strain_colors(magnitude, limit: float = DEFAULT_STRAIN_LIMIT) -> np.ndarray:
    """RGB ``uint8`` colours of strain magnitudes [m/m] on the env's fixed scale (blue at
    ``limit / 1000`` and below, red at ``limit`` and above)."""
    u = strain_unit(magnitude, limit)
    rgb = np.stack([np.interp(u, _CMAP_STOPS, _CMAP_RGB[:, c]) for c in range(3)], axis=-1)
    return np.round(rgb).astype(np.uint8)


def strain_legend(limit: float = DEFAULT_STRAIN_LIMIT) -> list[tuple[str, np.ndarray]]:
    """The legend's stops, one per decade: ``[(label, rgb), ...]`` from ``limit / 1000`` to the
    limit, labels in µε (``"0.2 µε"``, ..., ``"200 µε limit"``)."""
    out = []
    for j in range(STRAIN_DECADES + 1):
        v = float(limit) * 10.0 ** (j - STRAIN_DECADES)
        lab = f"{v * 1e6:.3g} µε" + (" limit" if j == STRAIN_DECADES else "")
        out.append((lab, strain_colors([v], limit)[0]))
    return out


def span(spacecraft) -> float:
    """Largest distance [m] of a wing tip (or the hub rim) from the body origin."""
    r = float(spacecraft.hub.radius)
    tips = [float(np.linalg.norm(a.root + a.length * a.axis)) for a in spacecraft.appendages]
    return max([r, 1.0, *tips])


#: Direction (unit after scaling) from the look target to the eye: in front (-y), to the right
#: (+x) and above (+z), so that both wings along ±x and their bending along y and z show.
_EYE_DIR = np.array([0.25, -0.8, 0.95])


def camera(spacecraft, distance: float = 1.9) -> tuple[np.ndarray, np.ndarray]:
    """``(eye position, look target)`` [m], world axes: an eye ``distance`` spans away that frames
    both wing tips (and the exaggerated deflection) in a square-ish view."""
    d = _EYE_DIR / np.linalg.norm(_EYE_DIR)
    return d * distance * span(spacecraft), np.zeros(3)


def wheel_layout(spacecraft) -> tuple[np.ndarray, float]:
    """``(centres (nw, 3), rim radius)`` [m] body axes: each wheel's rim centred on its spin axis
    at 1.4 hub radii from the origin (outside the hub), radius 0.35 hub radii."""
    r = float(spacecraft.hub.radius)
    axes = np.array([w.axis for w in spacecraft.wheels], dtype=float).reshape(-1, 3)
    return 1.4 * r * axes, 0.35 * r


def wheel_drawing(axis, centre, radius: float, angle: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """``(rim (n + 1, 3), spoke (2, 3))`` [m]: the closed rim of a wheel of spin ``axis`` (unit)
    around ``centre``, and its spoke from the centre at ``angle`` [rad] about the axis
    (right-handed; angle 0 along the unit vector normal to the axis closest to body x, or to y
    when the axis is along x)."""
    a = np.asarray(axis, dtype=float)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - (ref @ a) * a
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    th = np.linspace(0.0, 2.0 * math.pi, n + 1)
    c = np.asarray(centre, dtype=float)
    rim = c + radius * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    spoke = np.stack([c, c + radius * (math.cos(angle) * u + math.sin(angle) * v)])
    return rim, spoke


def wheel_colors(speed, max_speed) -> np.ndarray:
    """RGB ``uint8`` colours of wheel speeds [rad/s] (nw,): ``|speed| / max_speed`` on the strain
    palette, linear (blue at rest, red at the limit)."""
    u = np.clip(np.abs(np.asarray(speed, dtype=float)) / np.asarray(max_speed, dtype=float), 0.0, 1.0)
    rgb = np.stack([np.interp(u, _CMAP_STOPS, _CMAP_RGB[:, c]) for c in range(3)], axis=-1)
    return np.round(rgb).astype(np.uint8)


def thruster_points(model, x, exaggeration: float = 1.0) -> np.ndarray:
    """Each thruster's point now, ``(..., nt, 3)`` [m] body axes, for states ``x`` ``(..., nx)``:
    ``r + a phi eta`` from ``model.thruster_arrays`` (``r`` the undeformed point, ``phi`` the
    mode vectors at it, zero on the hub) with the deflection exaggerated ``a = exaggeration``
    times, as the panels are drawn (1: the true point)."""
    ta = model.thruster_arrays
    eta = np.asarray(x, dtype=float)[..., model.sl_eta]
    return ta.r + float(exaggeration) * np.einsum("iaj,...j->...ia", ta.phi, eta)


def plume_length(thrust):
    """Drawn plume length [m] of a thrust [N] (scalar or array):
    ``min(PLUME_LENGTH_PER_NEWTON * thrust, PLUME_MAX_LENGTH)``."""
    return np.minimum(PLUME_LENGTH_PER_NEWTON * np.asarray(thrust, dtype=float), PLUME_MAX_LENGTH)


def thruster_plume(point, direction, thrust: float, n: int = 8) -> list[np.ndarray]:
    """The plume of a firing thruster [m], body axes, as line strips: ``[axis (2, 3), rim
    (n + 1, 3), edge (2, 3) x n]``. The cone's apex is the nozzle at ``point``; its axis points
    opposite to the force ``direction`` (unit), :func:`plume_length` ``(thrust [N])`` long; the
    closed rim at the far end has radius ``length * tan(PLUME_HALF_ANGLE)``, and ``n`` edges
    join the apex to it."""
    p = np.asarray(point, dtype=float).reshape(3)
    d = -np.asarray(direction, dtype=float).reshape(3)
    d = d / np.linalg.norm(d)
    length = float(plume_length(thrust))
    ref = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - (ref @ d) * d
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    end = p + length * d
    th = np.linspace(0.0, 2.0 * math.pi, n + 1)
    rim = end + length * math.tan(PLUME_HALF_ANGLE) * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    return [np.stack([p, end]), rim, *(np.stack([p, q]) for q in rim[:-1])]
