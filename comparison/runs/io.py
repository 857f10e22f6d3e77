"""The data contract: snapshot files, event tables and run metadata on disk.

Everything that touches the file system for the science lives here, so the
engines and the analysis stay pure.  Every write goes to a temporary file in
the destination folder and is renamed into place, so a reader never sees a
half-written file under its final name, and the same content always gives the
same bytes (zip members carry a fixed timestamp).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from engine_api import InputError, Snapshot

__all__ = [
    "EVENT_COLUMNS",
    "LATER_EVENT_COLUMNS",
    "OPTIONAL_EVENT_COLUMNS",
    "atomic_write_bytes",
    "checkpoint_rows",
    "read_events",
    "read_json",
    "read_npz",
    "read_run_events",
    "read_snapshot",
    "recorded",
    "remove_unfinished_writes",
    "snapshot_arrays",
    "write_events",
    "write_json",
    "write_npz",
    "write_snapshot",
]

#: Columns of ``avalanches.parquet``, in order, with their dtypes.
EVENT_COLUMNS: dict[str, str] = {
    "event": "int64",
    "removed": "int64",
    "size": "int64",
    "grains": "int64",
    "lifetime": "int64",
    "packing_fraction": "float64",
    "reached_surface": "int64",
}

#: Columns added after the first runs were made, with the value an older table or
#: checkpoint gets for them (``reached_surface``: -1, not measured).
LATER_EVENT_COLUMNS: dict[str, int] = {"reached_surface": -1}

#: Columns an engine may add after :data:`EVENT_COLUMNS` (an engine names those it fills
#: with ``optional_columns()``): ``path``, the path length of the moves in units of delta
#: (:attr:`engine_api.Event.path`).  Tables without them, from other engines or earlier
#: runs, read as before.
OPTIONAL_EVENT_COLUMNS: dict[str, str] = {
    "path": "float64",
}

#: In ``checkpoint.npz`` the rows done so far are kept as ``driver_<column>`` arrays.
CHECKPOINT_ROW_PREFIX = "driver_"

_FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    A process killed between the two leaves ``path`` as it was and the temporary
    file beside it (:func:`remove_unfinished_writes` clears it).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def remove_unfinished_writes(folder: str | os.PathLike[str]) -> None:
    """Delete the temporary files that writes in ``folder`` killed before their rename
    left there (``.NAME.tmp-PID``, :func:`atomic_write_bytes`).

    Only for a folder no live process is writing in, such as a run being resumed.
    """
    for path in Path(folder).glob(".*.tmp-*"):
        if path.is_file():
            path.unlink(missing_ok=True)


def npz_bytes(arrays: Mapping[str, Any]) -> bytes:
    """The bytes of an ``.npz`` archive of ``arrays``, identical for identical input.

    ``numpy.savez`` stamps each member with the current time; this writer
    stamps 1980-01-01 so that a file's bytes depend on its content alone.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, value in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_FIXED_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


def write_npz(path: str | os.PathLike[str], arrays: Mapping[str, Any]) -> None:
    atomic_write_bytes(path, npz_bytes(arrays))


def read_npz(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def snapshot_arrays(snapshot: Snapshot) -> dict[str, np.ndarray]:
    """The arrays of the snapshot file format (see ``shared/design.md``).

    A size-dispersed snapshot adds ``radii`` (one per grain); a monodisperse one
    has no such entry, so its file is what it always was.
    """
    arrays = {
        "x": snapshot.x,
        "y": snapshot.y,
        "radius": np.float64(snapshot.radius),
        "width": np.float64(snapshot.width),
        "boundary": np.str_(snapshot.boundary),
        "support_left": snapshot.support_left,
        "support_right": snapshot.support_right,
        "source": np.str_(snapshot.source),
        "lattice": np.bool_(snapshot.lattice),
    }
    if snapshot.radii is not None:
        arrays["radii"] = snapshot.radii
    return arrays


def write_snapshot(path: str | os.PathLike[str], snapshot: Snapshot) -> None:
    write_npz(path, snapshot_arrays(snapshot))


def read_snapshot(path: str | os.PathLike[str]) -> Snapshot:
    data = read_npz(path)
    return Snapshot(
        x=data["x"],
        y=data["y"],
        radius=float(data["radius"]),
        width=float(data["width"]),
        boundary=str(data["boundary"]),
        support_left=data["support_left"],
        support_right=data["support_right"],
        source=str(data["source"]),
        lattice=bool(data["lattice"]),
        radii=data.get("radii"),
    )


def events_table_bytes(columns: Mapping[str, np.ndarray]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = len(columns["event"])
    names = [*EVENT_COLUMNS, *(name for name in OPTIONAL_EVENT_COLUMNS if name in columns)]
    dtypes = {**EVENT_COLUMNS, **OPTIONAL_EVENT_COLUMNS}
    # A column added later that the caller does not measure is written as "not measured".
    arrays = [pa.array(np.asarray(columns[name], dtype=dtypes[name]) if name in columns
                       else np.full(rows, LATER_EVENT_COLUMNS[name], dtype=dtypes[name]))
              for name in names]
    table = pa.Table.from_arrays(arrays, names=names)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd", write_statistics=True)
    return sink.getvalue().to_pybytes()


def write_events(path: str | os.PathLike[str], columns: Mapping[str, np.ndarray]) -> None:
    """Write the event table (``avalanches.parquet``) atomically: the columns of
    :data:`EVENT_COLUMNS`, then those of :data:`OPTIONAL_EVENT_COLUMNS` in ``columns``."""
    atomic_write_bytes(path, events_table_bytes(columns))


def read_events(path: str | os.PathLike[str]):
    """The event table as a ``pandas.DataFrame`` (a column added later, missing from an
    older table, filled with its :data:`LATER_EVENT_COLUMNS` value)."""
    import pandas as pd

    table = pd.read_parquet(path)
    for name, missing in LATER_EVENT_COLUMNS.items():
        if name not in table.columns:
            table[name] = np.full(len(table), missing, dtype=EVENT_COLUMNS[name])
    return table


def read_run_events(directory: str | os.PathLike[str]):
    """The events of a run directory, whole or so far: ``(DataFrame, complete)``.

    A complete run has ``avalanches.parquet``.  A run still going (or killed and
    not yet resumed) has only ``checkpoint.npz``, whose rows are every event up to
    its last checkpoint: those are returned with ``complete = False``, so a long
    run can be looked at while it runs.  ``ValueError`` if there is neither.
    """
    import pandas as pd

    directory = Path(directory)
    table = directory / "avalanches.parquet"
    if table.is_file():
        return read_events(table), True
    checkpoint = directory / "checkpoint.npz"
    if not checkpoint.is_file():
        raise InputError(f"{directory}: no avalanches.parquet and no checkpoint.npz "
                         "(is this a run directory?)")
    with np.load(checkpoint, allow_pickle=False) as data:
        columns = checkpoint_rows(data, checkpoint)
    return pd.DataFrame(columns), False


def checkpoint_rows(data: Mapping[str, np.ndarray], where: str | os.PathLike[str]
                    ) -> dict[str, np.ndarray]:
    """The event rows kept in a checkpoint's arrays (``driver_<column>``), by column.

    A column added later that an older checkpoint lacks gets its
    :data:`LATER_EVENT_COLUMNS` value; any other missing column is an InputError.  The
    optional columns (:data:`OPTIONAL_EVENT_COLUMNS`) come back when they were kept.
    """
    missing = [name for name in EVENT_COLUMNS if CHECKPOINT_ROW_PREFIX + name not in data
               and name not in LATER_EVENT_COLUMNS]
    if missing:
        raise InputError(f"{where}: no rows for {', '.join(missing)}")
    done = len(data[CHECKPOINT_ROW_PREFIX + "event"])
    rows = {name: (np.asarray(data[CHECKPOINT_ROW_PREFIX + name], dtype=dtype)
                   if CHECKPOINT_ROW_PREFIX + name in data
                   else np.full(done, LATER_EVENT_COLUMNS[name], dtype=dtype))
            for name, dtype in EVENT_COLUMNS.items()}
    rows.update({name: np.asarray(data[CHECKPOINT_ROW_PREFIX + name], dtype=dtype)
                 for name, dtype in OPTIONAL_EVENT_COLUMNS.items()
                 if CHECKPOINT_ROW_PREFIX + name in data})
    return rows


def write_json(path: str | os.PathLike[str], payload: Any) -> None:
    atomic_write_bytes(path, (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode())


def read_json(path: str | os.PathLike[str]) -> Any:
    return json.loads(Path(path).read_text())


def recorded(meta: Mapping[str, Any], name: str) -> Any:
    """The value of ``name`` in a ``run.json`` document, or None.

    The run driver writes what was asked under ``"request"`` and the engine's full
    parameter set under ``"parameters"``; older or hand-made runs may keep the same
    keys at the top level.  The first of request, top level, parameters wins.
    """
    for key in ("request", None, "parameters"):
        source = meta if key is None else meta.get(key)
        if isinstance(source, Mapping) and name in source:
            return source[name]
    return None
