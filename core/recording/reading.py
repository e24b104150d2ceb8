"""Reading a recording back (tests, ``lfp view`` without a viewer), with Rerun's own reader."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import rerun as rr

from lfp_baxter.core.recording.entities import SIM_TIME, STEP


def _python_column(column: pa.Array) -> list:
    if pa.types.is_duration(column.type):
        return [None if v is None else v / 1e9 for v in column.cast(pa.int64()).to_pylist()]
    if pa.types.is_timestamp(column.type):
        return column.cast(pa.int64()).to_pylist()
    return column.to_pylist()


def _chunks(path: str | Path):
    """(recording id, chunk) for every chunk of every recording in the file (a merged file has several)."""
    reader = rr.chunk.RrdReader(Path(path))
    for store in reader.recordings():
        for chunk in reader.stream(store=store):
            yield store.recording_id, chunk


def read_rows(path: str | Path, entity: str) -> list[dict]:
    """Every row logged to ``entity`` in the recording(s) at ``path``: a dict of its timelines
    (``sim_time`` in seconds), its components (``"Scalars:scalars"``, ``"TextLog:text"``, ...) as
    Rerun's own reader returns them, and ``recording_id``; sorted by recording (in file order),
    step and sim_time."""
    wanted = "/" + entity.strip("/")
    rows, order = [], {}
    for recording_id, chunk in _chunks(path):
        order.setdefault(recording_id, len(order))
        if chunk.entity_path != wanted:
            continue
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        columns = [_python_column(batch.column(n)) for n in names]
        rows += [{**dict(zip(names, values)), "recording_id": recording_id} for values in zip(*columns)]
    return sorted(rows, key=lambda r: (order[r["recording_id"]], r.get(STEP) or 0, r.get(SIM_TIME) or 0.0))


def summarise_recording(path: str | Path) -> dict[str, dict]:
    """``{entity: {"rows", "static", "timelines"}}`` over every recording in the file."""
    summary: dict[str, dict] = {}
    for _, chunk in _chunks(path):
        entry = summary.setdefault(chunk.entity_path, {"rows": 0, "static": True, "timelines": set()})
        entry["rows"] += chunk.num_rows
        entry["static"] &= chunk.is_static
        entry["timelines"] |= set(chunk.timeline_names) - {"log_time"}
    return {entity: {**e, "timelines": sorted(e["timelines"])} for entity, e in sorted(summary.items())}
