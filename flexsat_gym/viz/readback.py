"""Read an ``.rrd`` recording back with rerun's own reader (``rerun.chunk.RrdReader``, 0.41).

Used by the tests and handy in scripts::

    rec = read_rrd("out.rrd")
    rec.entity_paths                                   # {'/world/spacecraft', ...}
    t, w = rec.column("/plots/body_rates", "Scalars:scalars")   # t [s] on sim_time, (n, 3)
    rec.properties["env_id"]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .rerun_sdk import require_rerun

__all__ = ["read_rrd", "RrdContents"]


@dataclass
class RrdContents:
    """What a recording holds: per entity and component, its static value and its rows on each
    timeline (values as Python lists, in time order)."""

    path: Path
    application_id: str
    recording_id: str
    n_blueprints: int
    static: dict[tuple[str, str], list] = field(default_factory=dict)
    temporal: dict[tuple[str, str], list[tuple[dict[str, int], object]]] = field(
        default_factory=dict)

    @property
    def entity_paths(self) -> set[str]:
        """Entity paths with data (``/__properties`` ones included)."""
        return {e for e, _ in self.static} | {e for e, _ in self.temporal}

    def components(self, entity: str) -> set[str]:
        """Component columns (``"Archetype:field"``) logged on ``entity``."""
        return {c for e, c in (*self.static, *self.temporal) if e == entity}

    def column(self, entity: str, component: str, timeline: str = "sim_time"):
        """``(times, values)``: the rows of one component on ``timeline``, sorted by time.

        ``times`` are seconds for a duration timeline (``sim_time``), integers for a sequence
        (``step``); ``values`` a float array ``(n, k)`` when every row holds ``k`` numbers, else
        the list of rows."""
        rows = [(tl[timeline], v) for tl, v in self.temporal.get((entity, component), [])
                if timeline in tl]
        rows.sort(key=lambda r: r[0])
        times = np.array([r[0] for r in rows], dtype=np.int64)
        if timeline == "sim_time":
            times = times * 1e-9
        vals = [r[1] for r in rows]
        try:
            arr = np.asarray(vals, dtype=float)
        except (TypeError, ValueError):
            return times, vals
        return times, arr

    @property
    def properties(self) -> dict:
        """The ``/__properties/flexsat`` values (env id, task, seed, policy, ...)."""
        out = {}
        for (e, c), v in self.static.items():
            if e == "/__properties/flexsat":
                out[c] = v[0] if isinstance(v, list) and len(v) == 1 else v
        return out

    @property
    def recording_name(self) -> str | None:
        v = self.static.get(("/__properties", "RecordingInfo:name"))
        return v[0] if v else None


def read_rrd(path: str | Path) -> RrdContents:
    """Read the (first) recording of an ``.rrd`` file into :class:`RrdContents`."""
    rr, _ = require_rerun()
    import pyarrow as pa  # comes with rerun-sdk (the viz extra)

    reader = rr.chunk.RrdReader(str(path))
    recs = reader.recordings()
    if not recs:
        raise ValueError(f"read_rrd: {path} holds no recording")
    out = RrdContents(Path(path), recs[0].application_id, recs[0].recording_id,
                      len(reader.blueprints()))
    store = reader.stream(store=recs[0]).collect()
    for ch in store.stream():
        rb = ch.to_record_batch()
        ent = ch.entity_path
        timelines = [n for n in ch.timeline_names]
        tl_cols = {}
        for n in timelines:
            col = rb.column(n)
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            tl_cols[n] = col.to_pylist()
        for name in rb.schema.names:
            if name in tl_cols or name.startswith("rerun.controls"):
                continue
            vals = rb.column(name).to_pylist()
            if ch.is_static:
                out.static[(ent, name)] = vals[-1]
            else:
                lst = out.temporal.setdefault((ent, name), [])
                for i, v in enumerate(vals):
                    if v is None:
                        continue
                    lst.append(({n: tl_cols[n][i] for n in timelines}, v))
    return out
