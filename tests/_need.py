"""Optional tools of the integration tests: skipped locally with the reason, a failure in CI
(``FLEXSAT_CI=1``, set by ``.ci/run``, which installs them)."""

from __future__ import annotations

import importlib
import os

import pytest


def need(module: str, why: str = ""):
    """Import ``module`` or skip (locally) / fail (CI) naming what is missing."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        msg = f"{module} is not installed{f' ({why})' if why else ''}: {exc}"
        if os.environ.get("FLEXSAT_CI") == "1":
            pytest.fail(f"CI: {msg}")
        pytest.skip(msg)
