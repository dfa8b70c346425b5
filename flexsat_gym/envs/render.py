"""A small numpy-only picture of the spacecraft (for ``render_mode="rgb_array"``).

Top view onto the inertial x-y plane: the hub as a disc, each appendage as its deformed centre
line (deflection exaggerated by ``deflection_scale``), a line for the body x axis and one for the
target's x axis.  Geometry comes from ``model.deflection`` and the attitude; no physics here."""

from __future__ import annotations

import numpy as np

from flexsat_gym.dynamics import HybridModel
from flexsat_gym.dynamics.rotations import quat_to_matrix

__all__ = ["render_rgb"]

_COLORS = np.array([[30, 110, 220], [220, 120, 30], [40, 160, 70], [160, 60, 160]], np.uint8)


def _disc(img, cx, cy, r, color):
    h, w, _ = img.shape
    y, x = np.ogrid[:h, :w]
    img[(x - cx) ** 2 + (y - cy) ** 2 <= r * r] = color


def _polyline(img, pts, color, width=2):
    h, w, _ = img.shape
    for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
        n = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        xs = np.linspace(x0, x1, n)
        ys = np.linspace(y0, y1, n)
        for dx in range(-(width // 2), width - width // 2):
            for dy in range(-(width // 2), width - width // 2):
                xi = np.clip(np.round(xs + dx).astype(int), 0, w - 1)
                yi = np.clip(np.round(ys + dy).astype(int), 0, h - 1)
                img[yi, xi] = color


def render_rgb(model: HybridModel, x: np.ndarray, q_target: np.ndarray, size: int = 256,
               deflection_scale: float = 50.0) -> np.ndarray:
    """(size, size, 3) uint8 image of state ``x`` (nx,)."""
    img = np.full((size, size, 3), 255, np.uint8)
    sc = model.spacecraft
    extent = sc.hub.radius + max((np.linalg.norm(a.root) + a.length for a in sc.appendages),
                                 default=1.0)
    px = 0.45 * size / extent                      # pixels per metre
    C = model.body_to_inertial(x)

    def to_px(p_inertial):
        return np.stack([size / 2 + px * p_inertial[..., 0], size / 2 - px * p_inertial[..., 1]],
                        axis=-1)

    _disc(img, size / 2, size / 2, max(2.0, px * sc.hub.radius), np.array([120, 120, 120],
                                                                         np.uint8))
    for k, a in enumerate(sc.appendages):
        s = np.linspace(0.0, a.length, 21)
        d = model.deflection(x, k, s) * deflection_scale          # (21, 2) [m], exaggerated
        pts = (a.root[None] + s[:, None] * a.axis[None] + d[:, :1] * a.bending_axis[None]
               + d[:, 1:] * a.second_bending_axis[None])
        _polyline(img, to_px(pts @ C.T), _COLORS[k % len(_COLORS)])
    r = sc.hub.radius + 0.5
    _polyline(img, to_px(np.array([[0.0, 0, 0], C[:, 0] * r])), np.array([0, 0, 0], np.uint8))
    Ct = quat_to_matrix(np.asarray(q_target, float))
    _polyline(img, to_px(np.array([[0.0, 0, 0], Ct[:, 0] * (r + 0.5)])),
              np.array([220, 30, 30], np.uint8), width=1)
    return img
