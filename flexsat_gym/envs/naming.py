"""One naming scheme for appendages and strain gauges, used by the sensors, the rerun recorder,
the rgb_array frames and the plots alike.

* An appendage is shown by its own ``name`` (``"wing_+x"``), made unique by :func:`appendage_names`
  (a repeated or empty name gets its index appended).
* A strain gauge is ``<appendage>@<station>L/<direction>``: ``"wing_+x@0L/e2"`` is the surface
  strain at the root of ``wing_+x`` for bending along e2 (:func:`gauge_label`). The root strain the
  recorder plots is the gauge at station 0, so it carries the same label.
* :func:`entity_name` turns a name into a rerun entity-path part (``wing_+x`` -> ``wing_px``); it
  is only used inside paths, never shown as a label.
"""

from __future__ import annotations

import re

__all__ = ["BENDING_DIRECTIONS", "appendage_names", "gauge_label", "entity_name"]

#: The two bending directions of every appendage, in state and gauge order.
BENDING_DIRECTIONS = ("e2", "e3")


def appendage_names(spacecraft) -> list[str]:
    """Display names of ``spacecraft.appendages``, in order, unique (``"appendage_<k>"`` for an
    empty name; ``"<name>_<k>"`` for a repeat)."""
    out: list[str] = []
    for k, a in enumerate(spacecraft.appendages):
        n = str(getattr(a, "name", "") or "").strip() or f"appendage_{k}"
        out.append(n if n not in out else f"{n}_{k}")
    return out


def gauge_label(appendage: str, fraction: float, direction: str) -> str:
    """``"<appendage>@<fraction>L/<direction>"``, e.g. ``gauge_label("wing_+x", 0.5, "e3")`` ->
    ``"wing_+x@0.5L/e3"`` (``fraction``: station / length)."""
    return f"{appendage}@{float(fraction):g}L/{direction}"


def entity_name(name: str, fallback: str) -> str:
    """A rerun entity-path part for a name (letters, digits, ``_ - .`` kept; ``+`` becomes ``p``,
    anything else ``_``); ``fallback`` for an empty result."""
    s = re.sub(r"[^A-Za-z0-9_.\-]", lambda m: "p" if m.group(0) == "+" else "_", str(name))
    return s.strip("._") or fallback
