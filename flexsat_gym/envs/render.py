"""A small numpy-only picture of the spacecraft (for ``render_mode="rgb_array"``).

The same scene as the rerun recording (:mod:`flexsat_gym.envs.scene`, numpy only): seen from the
same camera (both wing tips in view), each appendage a panel of its real width deformed along
both bending directions with the elastic deflection exaggerated, coloured on the env's fixed
strain scale (from its structural limit), the target attitude as an orange outline of the
spacecraft; drawn on the frame: the time, the exaggeration, a length scale bar and the strain
colour legend in µε.

A frame must be drawn as the episode runs, before its peak deflection is known, so the
exaggeration of an episode is chosen at its first frame from
:func:`~flexsat_gym.envs.scene.predicted_peak_tip` (initial deflection, or twice the
quasi-static deflection under the actuator's full torque) with the recorder's rule
(:func:`~flexsat_gym.envs.scene.exaggeration_for`); it stays fixed for the episode.
Painter's algorithm over triangles; 480 x 480 by default."""

from __future__ import annotations

import numpy as np

from flexsat_gym.dynamics.rotations import quat_to_matrix

from . import scene

__all__ = ["FrameRenderer", "render_rgb", "DEFAULT_SIZE"]

#: Frame size [px] of ``render_mode="rgb_array"``.
DEFAULT_SIZE = 480

_BG = np.array([246, 246, 248], np.uint8)
_HUB = np.array([200, 170, 90], np.uint8)
_GHOST = np.array([255, 150, 40], np.uint8)
_INK = np.array([30, 30, 40], np.uint8)
_N_STATIONS = 21

# 5 x 7 bitmap glyphs ('#' = ink) for the few characters the frame needs
_GLYPHS = {
    "0": [".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."],
    "1": ["..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."],
    "2": [".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"],
    "3": ["####.", "....#", "....#", ".###.", "....#", "....#", "####."],
    "4": ["...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."],
    "5": ["#####", "#....", "####.", "....#", "....#", "#...#", ".###."],
    "6": [".###.", "#....", "#....", "####.", "#...#", "#...#", ".###."],
    "7": ["#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."],
    "8": [".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."],
    "9": [".###.", "#...#", "#...#", ".####", "....#", "....#", ".###."],
    ".": [".....", ".....", ".....", ".....", ".....", ".##..", ".##.."],
    "-": [".....", ".....", ".....", ".###.", ".....", ".....", "....."],
    "=": [".....", ".....", "#####", ".....", "#####", ".....", "....."],
    " ": [".....", ".....", ".....", ".....", ".....", ".....", "....."],
    "x": [".....", ".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#"],
    "a": [".....", ".....", ".###.", "....#", ".####", "#...#", ".####"],
    "c": [".....", ".....", ".###.", "#....", "#....", "#...#", ".###."],
    "d": ["....#", "....#", ".####", "#...#", "#...#", "#...#", ".####"],
    "e": [".....", ".....", ".###.", "#...#", "#####", "#....", ".###."],
    "f": ["..##.", ".#..#", ".#...", "###..", ".#...", ".#...", ".#..."],
    "g": [".....", ".####", "#...#", "#...#", ".####", "....#", ".###."],
    "i": ["..#..", ".....", ".##..", "..#..", "..#..", "..#..", ".###."],
    "l": [".##..", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."],
    "m": [".....", ".....", "##.#.", "#.#.#", "#.#.#", "#...#", "#...#"],
    "n": [".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#"],
    "o": [".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###."],
    "r": [".....", ".....", "#.##.", "##..#", "#....", "#....", "#...."],
    "s": [".....", ".....", ".####", "#....", ".###.", "....#", "####."],
    "t": [".#...", ".#...", "###..", ".#...", ".#...", ".#..#", "..##."],
    "u": [".....", ".....", "#...#", "#...#", "#...#", "#..##", ".##.#"],
    "µ": [".....", ".....", "#...#", "#...#", "#...#", "####.", "#...."],
    "ε": [".....", ".....", ".###.", "#....", ".##..", "#....", ".###."],
}
_GLYPH_MASK = {c: np.array([[ch == "#" for ch in row] for row in g]) for c, g in _GLYPHS.items()}


def _text(img, x, y, s, color=_INK, scale=2) -> None:
    """Draw ``s`` with its top-left corner at pixel (x, y) (unknown characters: a space)."""
    h, w, _ = img.shape
    for c in str(s):
        m = _GLYPH_MASK.get(c, _GLYPH_MASK.get(c.lower(), _GLYPH_MASK[" "]))
        big = np.kron(m, np.ones((scale, scale), bool))
        y0, x0 = int(y), int(x)
        ys, xs = np.nonzero(big)
        ys, xs = ys + y0, xs + x0
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        img[ys[ok], xs[ok]] = color
        x += 6 * scale


def _text_width(s, scale=2) -> int:
    return 6 * scale * len(str(s))


def _fill_triangle(img, p0, p1, p2, color) -> None:
    h, w, _ = img.shape
    pts = np.array([p0, p1, p2], float)
    x0, y0 = np.floor(pts.min(axis=0)).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
    if x1 < x0 or y1 < y0:
        return
    yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    px, py = xx + 0.5, yy + 0.5

    def edge(a, b):
        return (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])

    e0, e1, e2 = edge(pts[0], pts[1]), edge(pts[1], pts[2]), edge(pts[2], pts[0])
    inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    img[yy[inside], xx[inside]] = color


def _polyline(img, pts, color, width=2) -> None:
    h, w, _ = img.shape
    pts = np.asarray(pts, float)
    for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
        n = int(max(abs(x1 - x0), abs(y1 - y0))) + 1
        xs, ys = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
        for dx in range(-(width // 2), width - width // 2):
            for dy in range(-(width // 2), width - width // 2):
                xi = np.round(xs + dx).astype(int)
                yi = np.round(ys + dy).astype(int)
                ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
                img[yi[ok], xi[ok]] = color


def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _hull(p: np.ndarray) -> np.ndarray:
    """Convex hull (monotone chain) of 2-D points, counter-clockwise."""
    p = p[np.lexsort((p[:, 1], p[:, 0]))]

    def half(points):
        out: list = []
        for q in points:
            while len(out) >= 2 and _cross2(out[-1] - out[-2], q - out[-2]) <= 0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


class _Camera:
    """Perspective projection from :func:`flexsat_gym.envs.scene.camera`, scaled so that the
    undeformed spacecraft fills about 80 % of the frame's width."""

    def __init__(self, spacecraft, size: int) -> None:
        eye, look = scene.camera(spacecraft)
        f = look - eye
        f /= np.linalg.norm(f)
        r = np.cross(f, [0.0, 0.0, 1.0])
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        self.eye, self.basis, self.size = eye, np.stack([r, u, f]), size
        S = scene.span(spacecraft)
        probe = np.array([[S, 0, 0], [-S, 0, 0], [0, S, 0], [0, -S, 0], [0, 0, 0.6 * S],
                          [0, 0, -0.6 * S]], float)
        c = self._cam(probe)
        extent = np.max(np.abs(c[:, :2] / c[:, 2:3]))
        self.focal = 0.42 * size / extent
        self.look_depth = float(np.linalg.norm(look - eye))

    def _cam(self, p):
        return (np.asarray(p, float) - self.eye) @ self.basis.T

    def project(self, p):
        """``(pixels (..., 2), depth (...))`` of world points ``p`` (..., 3)."""
        c = self._cam(p)
        z = np.maximum(c[..., 2], 1e-6)
        px = np.stack([self.size / 2 + self.focal * c[..., 0] / z,
                       self.size / 2 - self.focal * c[..., 1] / z], axis=-1)
        return px, z


class FrameRenderer:
    """Draws the frames of one env (``render_mode="rgb_array"``); the exaggeration is chosen at
    the first frame of each episode: after :meth:`new_episode`, or when the time ``t`` of a frame
    is not later than the previous frame's (a reset)."""

    def __init__(self, size: int = DEFAULT_SIZE, strain_limit: float = scene.DEFAULT_STRAIN_LIMIT
                 ) -> None:
        if not (isinstance(size, (int, np.integer)) and 64 <= size <= 4096):
            raise ValueError(f"render size: expected an integer 64..4096 [px], found {size!r}")
        self.size = int(size)
        self.strain_limit = float(strain_limit)
        self.exaggeration: float | None = None
        self._last_t: float | None = None
        self._cam: _Camera | None = None
        self._cam_of = None

    def new_episode(self) -> None:
        """Forget the exaggeration: the next frame chooses it again."""
        self.exaggeration = None
        self._last_t = None

    def render(self, model, x, q_target, t: float = 0.0, max_torque=(1.0, 1.0, 1.0)) -> np.ndarray:
        """The ``(size, size, 3)`` uint8 frame of state ``x`` at time ``t`` [s]."""
        sc = model.spacecraft
        if self._last_t is not None and float(t) <= self._last_t:
            self.exaggeration = None                    # time went back: a new episode
        self._last_t = float(t)
        if self.exaggeration is None:
            L = max([a.length for a in sc.appendages], default=1.0)
            self.exaggeration = scene.exaggeration_for(
                scene.predicted_peak_tip(model, x, max_torque), L)
        if self._cam is None or self._cam_of is not sc:
            self._cam, self._cam_of = _Camera(sc, self.size), sc
        return _draw(model, np.asarray(x, float), q_target, float(t), self.exaggeration,
                     self.strain_limit, self._cam, self.size)


def render_rgb(model, x, q_target, size: int = DEFAULT_SIZE, deflection_scale: float | None = None,
               t: float = 0.0, strain_limit: float = scene.DEFAULT_STRAIN_LIMIT,
               max_torque=(1.0, 1.0, 1.0)) -> np.ndarray:
    """One ``(size, size, 3)`` uint8 frame of state ``x`` (nx,); ``deflection_scale`` None:
    chosen from ``x`` and ``max_torque`` as for the first frame of an episode."""
    r = FrameRenderer(size, strain_limit)
    r.exaggeration = None if deflection_scale is None else float(deflection_scale)
    return r.render(model, x, q_target, t, max_torque)


def _draw(model, x, q_target, t, a, limit, cam: _Camera, size: int) -> np.ndarray:
    """The frame: the target outline, the panels and hub (far triangles first), the text."""
    img = np.empty((size, size, 3), np.uint8)
    img[:] = _BG
    R = x[model.sl_R]
    _draw_target(img, model.spacecraft, q_target, R, cam)
    _draw_spacecraft(img, model, x, a, limit, cam)
    _draw_annotations(img, model.spacecraft, t, a, limit, cam, size)
    return img


def _draw_target(img, sc, q_target, R, cam: _Camera) -> None:
    """The target: an outline of the undeformed spacecraft at the target attitude."""
    Ct = quat_to_matrix(np.asarray(q_target, float) / np.linalg.norm(q_target))
    for app in sc.appendages:
        half = 0.5 * scene.panel_width(app) * app.bending_axis
        p0, p1 = app.root, app.root + app.length * app.axis
        ring = np.stack([p0 - half, p1 - half, p1 + half, p0 + half, p0 - half]) @ Ct.T + R
        _polyline(img, cam.project(ring)[0], _GHOST, width=2)


def _draw_spacecraft(img, model, x, a, limit, cam: _Camera) -> None:
    """Triangles of the panels (strain colours, deflection exaggerated by ``a``) and the hub,
    far ones first."""
    sc = model.spacecraft
    C = model.body_to_inertial(x)
    R = x[model.sl_R]
    r_hub = float(sc.hub.radius)
    tris: list[tuple[float, np.ndarray, np.ndarray]] = []
    for k, app in enumerate(sc.appendages):
        s = np.linspace(0.0, app.length, _N_STATIONS)
        verts, tri, mag = scene.panel_mesh(model, x, k, s, a)
        px, z = cam.project(verts @ C.T + R)
        cols = scene.strain_colors(mag, limit)
        for i0, i1, i2 in tri:
            tris.append((float(z[[i0, i1, i2]].mean()), px[[i0, i1, i2]],
                         cols[[i0, i1, i2]].mean(axis=0).astype(np.uint8)))
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    ring = np.stack([r_hub * np.cos(ang), r_hub * np.sin(ang), np.zeros_like(ang)], 1)
    hub = np.concatenate([ring + [0, 0, r_hub], ring - [0, 0, r_hub]]) @ C.T + R
    hpx, hz = cam.project(hub)
    hull = _hull(hpx)
    zc = float(hz.mean())
    for i in range(1, len(hull) - 1):
        tris.append((zc, np.stack([hull[0], hull[i], hull[i + 1]]), _HUB))
    for _, p, c in sorted(tris, key=lambda e: -e[0]):
        _fill_triangle(img, p[0], p[1], p[2], c)
    _polyline(img, np.vstack([hull, hull[:1]]), (_HUB * 0.6).astype(np.uint8), width=1)


def _draw_annotations(img, sc, t, a, limit, cam: _Camera, size: int) -> None:
    """Time and exaggeration; a length scale bar; the strain legend."""
    sc_ = max(1, size // 240)
    _text(img, 8, 8, f"t = {t:.2f} s", scale=sc_)
    _text(img, 8, 8 + 10 * sc_, f"deflection x{a:g}", scale=sc_)
    _text(img, size - 8 - _text_width("target", sc_), 8, "target", _GHOST, scale=sc_)
    bar_m = _nice_length(0.25 * scene.span(sc))
    bar_px = cam.focal * bar_m / cam.look_depth
    y = size - 10 - 8 * sc_
    _polyline(img, [[8, y], [8 + bar_px, y]], _INK, width=max(2, sc_))
    _polyline(img, [[8, y - 4], [8, y + 4]], _INK, width=1)
    _polyline(img, [[8 + bar_px, y - 4], [8 + bar_px, y + 4]], _INK, width=1)
    _text(img, 8, y - 10 * sc_, f"{bar_m:g} m", scale=sc_)
    stops = scene.strain_legend(limit)
    w_bar = int(0.36 * size)
    x0 = size - 8 - w_bar
    u = np.linspace(0.0, 1.0, w_bar)
    mags = limit * 10.0 ** ((u - 1.0) * scene.STRAIN_DECADES)
    img[y - 3 * sc_:y + 3 * sc_, x0:x0 + w_bar] = scene.strain_colors(mags, limit)[None, :, :]
    lo = stops[0][0].replace(" µε", "")
    hi = stops[-1][0].replace(" limit", "")
    _text(img, x0, y - 10 * sc_, lo, scale=sc_)
    _text(img, x0 + w_bar - _text_width(hi, sc_), y - 10 * sc_, hi, scale=sc_)


def _nice_length(v: float) -> float:
    """1, 2 or 5 times a power of ten, at most ``v`` [m]."""
    e = 10.0 ** np.floor(np.log10(max(v, 1e-9)))
    for m in (5.0, 2.0, 1.0):
        if m * e <= v:
            return float(m * e)
    return float(e)
