"""Reading a job recording back (tests, benchmarks, the API's checks): rows per entity and component.

Works on complete files and on files whose writer died before the footer (chunks are streamed).

>>> content = read_recording("recordings/job42.rrd")        # doctest: +SKIP
>>> content.latest("search/tree", "GraphNodes:node_ids")      # doctest: +SKIP
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
from rerun.chunk import RrdReader

CONTROL_COLUMNS = ("rerun.controls.RowId",)


@dataclass
class Row:
    times: dict[str, Any]  # timeline -> value (durations as numpy timedelta/ints, sequences as ints)
    components: dict[str, Any]  # "Archetype:field" -> python value (list per instance)
    static: bool
    row_id: bytes = b""  # the SDK's row id: later rows compare greater (it starts with a timestamp)


@dataclass
class RecordingContent:
    application_id: str
    recording_id: str
    rows: dict[str, list[Row]] = field(default_factory=dict)  # entity path (no leading /) -> rows
    complete: bool = True  # False: the writer died before the footer (the rows it wrote are still here)

    @property
    def entities(self) -> set[str]:
        return set(self.rows)

    def column(self, entity: str, component: str, timeline: str | None = None) -> list[tuple[Any, Any]]:
        """(time on ``timeline`` or None, value) for every row of ``entity`` holding ``component``,
        sorted by time (static rows first)."""
        out = [
            (r.times.get(timeline) if timeline else None, r.components[component])
            for r in self.rows.get(entity, [])
            if component in r.components
            and r.components[component] is not None
            and (timeline is None or timeline in r.times or r.static)
        ]
        return sorted(out, key=lambda tv: (tv[0] is not None, tv[0] if tv[0] is not None else 0))

    def latest(self, entity: str, component: str, timeline: str | None = None) -> Any:
        col = self.column(entity, component, timeline)
        return col[-1][1] if col else None

    def latest_at(self, entity: str, component: str, timeline: str, t: float) -> Any:
        """What the viewer shows at ``t`` on ``timeline``: the value of the row with the greatest time at
        or before ``t``, the later-logged one among rows at that time (a static row wins outright)."""
        best: tuple[float, bytes] | None = None
        value = None
        for r in self.rows.get(entity, []):
            if r.components.get(component) is None:
                continue
            if r.static:
                return r.components[component]
            rt = r.times.get(timeline)
            if rt is None or rt > t + 1e-9:
                continue
            key = (rt, r.row_id)
            if best is None or key > best:
                best, value = key, r.components[component]
        return value


def _seconds(value: Any) -> Any:
    return value


def _pylist(col: pa.Array) -> list[Any]:
    """Python values; durations and timestamps become seconds (float), as the SDK's ``duration=``."""
    if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
        scale = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[col.type.unit]
        return [None if v is None else v * scale for v in col.cast(pa.int64()).to_pylist()]
    values: list[Any] = col.to_pylist()
    return values


def read_recording(path: Path | str, *, blueprint: bool = False) -> RecordingContent:
    """All rows of the first recording store in ``path`` (a ``.rrd``), or of its blueprint (the layout)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = RrdReader(path)
    complete = not any("no footer" in str(w.message) for w in caught)
    recs = reader.blueprints() if blueprint else reader.recordings()
    if not recs:
        raise ValueError(f"{path} holds no {'blueprint' if blueprint else 'recording'}")
    content = RecordingContent(recs[0].application_id, recs[0].recording_id, complete=complete)
    rows: dict[str, list[Row]] = defaultdict(list)
    for chunk in reader.stream(store=recs[0]):
        batch = chunk.to_record_batch()
        timelines = set(chunk.timeline_names)
        data = {name: _pylist(batch.column(name)) for name in batch.schema.names}
        entity = chunk.entity_path.lstrip("/")
        ids = data.get(CONTROL_COLUMNS[0]) or [b""] * batch.num_rows
        for i in range(batch.num_rows):
            times = {t: _seconds(data[t][i]) for t in timelines if t in data}
            comps = {k: v[i] for k, v in data.items() if k not in timelines and k not in CONTROL_COLUMNS}
            rows[entity].append(Row(times, comps, chunk.is_static, ids[i] or b""))
    content.rows = dict(rows)
    return content
