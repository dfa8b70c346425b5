"""Open a recording in the bundled rerun web viewer inside headless Chromium and take a
screenshot (the browser test and ``python -m flexsat_gym.cli.screenshots`` use it).

Needs the ``playwright`` Python package and a Chromium binary (Debian: ``apt-get install
chromium``; found as ``chromium``/``chromium-browser`` on PATH, or ``FLEXSAT_CHROMIUM``). WebGL
runs on SwiftShader (software), so no GPU or display is needed.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .web import WebViewer

__all__ = ["find_chromium", "BrowserUnavailable", "capture", "Regions", "region_stats",
           "CHROMIUM_FLAGS"]

#: Flags for a headless, sandbox-free, offline Chromium with software WebGL.
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
    "--disable-dev-shm-usage",
)


class BrowserUnavailable(RuntimeError):
    """No Chromium binary or no playwright package."""


def find_chromium() -> str | None:
    """Path of a Chromium binary: ``$FLEXSAT_CHROMIUM``, else ``chromium`` /
    ``chromium-browser`` on PATH, else None."""
    env = os.environ.get("FLEXSAT_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in ("chromium", "chromium-browser"):
        p = shutil.which(name)
        if p:
            return p
    return None


@dataclass(frozen=True)
class Regions:
    """Where the viewer draws what, as fractions of the page (x0, y0, x1, y1), for the layout of
    :class:`~flexsat_gym.viz.RerunRecorder` (3-D view left, plots right)."""

    view3d: tuple[float, float, float, float] = (0.03, 0.12, 0.55, 0.72)
    plots: tuple[float, float, float, float] = (0.64, 0.12, 0.97, 0.85)


def region_stats(img: np.ndarray, box) -> dict:
    """Pixel statistics of a region of an RGB(A) image: ``std`` (of the grey level), ``colors``
    (distinct colours after quantising to 32 levels a channel), ``busy`` (fraction of pixels
    differing from the region's most common colour by more than 24 grey levels)."""
    h, w = img.shape[:2]
    x0, y0, x1, y1 = box
    r = img[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w), :3].astype(float)
    grey = r.mean(axis=2)
    q = (r // 8).astype(np.int64)
    codes = q[..., 0] * 1024 + q[..., 1] * 32 + q[..., 2]
    vals, counts = np.unique(codes, return_counts=True)
    mode = vals[np.argmax(counts)]
    mode_grey = np.mean([(mode // 1024) * 8, ((mode // 32) % 32) * 8, (mode % 32) * 8])
    return {"std": float(grey.std()), "colors": int(len(vals)),
            "busy": float(np.mean(np.abs(grey - mode_grey) > 24))}


def capture(rrd: str | Path, png: str | Path, *, width: int = 1600, height: int = 900,
            settle_s: float = 20.0, timeout_s: float = 180.0, chromium: str | None = None
            ) -> np.ndarray:
    """Serve ``rrd`` with the web viewer, load it in headless Chromium, wait until the page
    stops changing (at least ``settle_s`` seconds after load), save a ``width`` x ``height``
    screenshot to ``png`` and return it as an ``(h, w, 4)`` uint8 array. The viewer opens the
    recording at its end (the time cursor follows the data as it loads)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise BrowserUnavailable(f"the browser screenshot needs the playwright package ({exc})"
                                 ) from exc
    exe = chromium or find_chromium()
    if exe is None:
        raise BrowserUnavailable("no Chromium found (apt-get install chromium, or set "
                                 "FLEXSAT_CHROMIUM)")
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    with WebViewer(rrd) as web, tempfile.TemporaryDirectory(prefix="flexsat-chromium-") as prof:
        with sync_playwright() as pw:
            browser = pw.chromium.launch_persistent_context(
                prof, executable_path=exe, headless=True, args=list(CHROMIUM_FLAGS),
                viewport={"width": width, "height": height}, device_scale_factor=1)
            try:
                page = browser.new_page()
                page.set_default_timeout(timeout_s * 1000)
                page.goto(web.url, wait_until="load")
                page.wait_for_selector("canvas", state="attached")
                t_end = time.monotonic() + timeout_s
                time.sleep(settle_s)
                prev = None
                while True:
                    page.screenshot(path=str(png))
                    img = _read_png(png)
                    # settled: fewer than 0.05 % of the pixels changed in 3 s (a moving time
                    # cursor changes thousands; the looping time field a few hundred)
                    if prev is not None and np.mean(np.any(img != prev, axis=2)) < 5e-4:
                        break
                    if time.monotonic() > t_end:
                        break
                    prev = img
                    time.sleep(3.0)
            finally:
                browser.close()
    return img


def _read_png(path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))
