"""The run driver: one loop for every engine, with files, checkpoints and progress.

A run is a directory (see ``shared/design.md``)::

    run.json              what was asked, the seed, the version, when; status
    avalanches.parquet    one row per perturbation (written when the run completes)
    snapshots/event-0000000.npz ...   the initial configuration, every M events, the last
    checkpoint.npz        the engine's exact state and the rows so far (while running)
    final-state.npz       the engine's exact state after the last event (once complete)

Resumability: the driver writes ``checkpoint.npz`` (atomically) every
``checkpoint_seconds`` of wall time and on Ctrl-C.  Each engine restores from its
checkpoint to a state that produces the same future events bit for bit, so a run
killed at any moment and resumed ends with the same rows and snapshots, byte for
byte, as a run never interrupted: work since the last checkpoint is redone, never
lost or duplicated.  A run killed before its first checkpoint restarts from its
seed.  A kill between a file's write and its rename leaves the file as it was and a
temporary file beside it, which the resumed run deletes.

Batches: an engine that gives every column of the table from one compiled call (the
lattice, ``avalanches(count, surface_and_band=True)``) is run many events per call
(:func:`next_batch`), which changes no byte of the run.

Extension: a complete run keeps ``final-state.npz``, and ``--resume`` with a larger
``--events`` carries it on (:func:`_extend`); the rows and snapshots are then those
of a run asked for the larger number from the start.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from comparison._common import fresh_seed
from comparison._version import __version__
from comparison.measure.packing import (
    lattice_band_fraction,
    lattice_band_fractions,
    packing_fraction,
)
from comparison.measure.surface import exposed_grains, reaches_surface
from comparison.runs import engines
from comparison.runs.io import (
    CHECKPOINT_ROW_PREFIX,
    EVENT_COLUMNS,
    OPTIONAL_EVENT_COLUMNS,
    checkpoint_rows,
    read_events,
    read_json,
    read_npz,
    remove_unfinished_writes,
    write_events,
    write_json,
    write_npz,
    write_snapshot,
)
from engine_api import InputError, check_count

__all__ = ["RunRequest", "next_batch", "record_event", "record_events", "run", "snapshot_name"]

RUN_FORMAT = 1
#: The engine's state after a complete run's last event (what extends the run).
FINAL_STATE = "final-state.npz"


def snapshot_name(events_done: int) -> str:
    """File name of the snapshot taken after ``events_done`` events."""
    return f"event-{events_done:07d}.npz"


class RunRequest(dict):
    """What a run was asked to do: everything that determines its output.

    A run started from a snapshot file has ``start_sha256``, the SHA-256 of the file's
    bytes (the file, not its name, determines the run).
    """

    @classmethod
    def build(cls, *, engine: str, width: int, grains: int, events: int, seed: int,
              snapshot_every: int | None, options: dict[str, Any],
              start_sha256: str | None = None) -> RunRequest:
        request = cls(engine=engine, width=width, grains=grains, events=events, seed=seed,
                      snapshot_every=snapshot_every, options=dict(sorted(options.items())))
        if start_sha256 is not None:
            request["start_sha256"] = start_sha256
        return request


class _Start:
    """A start snapshot read from a file: the path as given, its hash, the snapshot."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        import zipfile

        from comparison.runs.io import read_snapshot

        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"start snapshot {self.path} is not a file")
        data = self.path.read_bytes()
        self.sha256 = hashlib.sha256(data).hexdigest()
        try:
            self.snapshot = read_snapshot(self.path)
        except (zipfile.BadZipFile, KeyError, OSError, ValueError) as error:
            raise InputError(f"{self.path} is not a snapshot ({type(error).__name__})") \
                from None
        if self.snapshot.lattice:
            raise InputError(f"{self.path} is a lattice snapshot; a disc engine cannot "
                             "start from it")

    def check(self, engine: str, width: int | None, grains: int | None,
              options: dict[str, Any]) -> tuple[int, int]:
        """Width and grain count of the run: the snapshot's, refusing other values asked."""
        cls = engines.engine_class(engine)
        if not hasattr(cls, "from_snapshot"):
            raise InputError(f"engine {engine!r} cannot start from a snapshot")
        snapshot = self.snapshot
        if not float(snapshot.width).is_integer():
            raise InputError(f"the snapshot is {snapshot.width:g} wide; a run needs an "
                             "integer width")
        boundary = options.get("boundary", snapshot.boundary)
        if (width is not None and float(width) != snapshot.width) or \
                boundary != snapshot.boundary:
            asked = f"{float(width if width is not None else snapshot.width):g}"
            raise InputError(f"the snapshot is {snapshot.width:g} wide with "
                             f"{snapshot.boundary} sides, asked for {asked} wide with "
                             f"{boundary} sides")
        if grains is not None and grains != snapshot.n:
            raise InputError(f"the snapshot holds {snapshot.n} grains, asked for {grains}")
        return int(snapshot.width), snapshot.n


def _progress_bar(total: int, initial: int, description: str, enabled: bool | None):
    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, initial=initial, desc=description, unit="ev", disable=not enabled,
                dynamic_ncols=True, smoothing=0.05)


def run(*, engine: str, width: int | None = None, grains: int | None = None, events: int,
        out: str | os.PathLike[str], seed: int | None = None,
        snapshot_every: int | None = None, resume: bool = False,
        progress: bool | None = None, checkpoint_seconds: float = 30.0,
        on_event: Callable[[int], None] | None = None,
        start: str | os.PathLike[str] | None = None, **options: Any) -> Path:
    """Run ``events`` perturbations of a fresh packing (or of a given one) and keep
    everything on disk.

    Parameters
    ----------
    engine : str
        Name from :data:`comparison.runs.engines.ENGINES`.
    width, grains : int
        Bin width L (cells) and number of grains N; with ``start`` they default to
        the snapshot's and, if given, must equal them.
    events : int
        Number of perturbations (removal, avalanche, re-deposition), ``>= 0``.
    out : path
        Run directory.  It must not exist unless ``resume`` is true (missing
        parent folders are created).
    seed : int, optional
        Root seed (``numpy.random.SeedSequence`` entropy); a fresh one is drawn and
        recorded in ``run.json`` when omitted.
    snapshot_every : int, optional
        Also keep a snapshot every this many events (the initial and the final
        ones are always kept).
    resume : bool
        Continue the run in ``out`` from its checkpoint; every parameter must match
        ``run.json``, except ``events``, which may be raised (never lowered) to
        extend the run, complete or not.
    progress : bool, optional
        Show a progress bar (default: when standard error is a terminal).
    checkpoint_seconds : float
        Wall time between checkpoints.  Output does not depend on it.
    on_event : callable, optional
        Called with the number of events done after each event (tests use it to
        interrupt a run at a chosen moment); an engine that the driver otherwise runs
        in batches of events (the lattice) then runs one event at a time.
    start : path, optional
        A snapshot file (``.npz``) of any disc engine to start the chain from instead
        of depositing: the engine settles it under its own rules (``from_snapshot``)
        and ``run.json`` records the largest and median settling displacement
        (diameters).  Its width and boundary (``--boundary``, default the snapshot's)
        must be the ones asked.  The SHA-256 of the file is part of the request, so a
        ``resume`` with another file is refused.
    **options
        Engine options (``delta``, ``boundary``, ``update_order``, ``friction``, ...).

    Returns
    -------
    Path
        The run directory.

    Raises
    ------
    ValueError
        Bad parameters, an existing directory without ``resume``, or a ``resume``
        whose parameters differ from ``run.json``.  Nothing is written or changed.
    """
    out = Path(out)
    events = check_count(events, "events", 0)
    engines.engine_class(engine)
    options = {key: value for key, value in options.items() if value is not None}
    start_file = None
    if start is not None:
        start_file = _Start(start)
        width, grains = start_file.check(engine, width, grains, options)
    if width is None or grains is None:
        raise InputError("a run needs a width and a grain count, or a start snapshot")
    width = check_count(width, "width", 1)
    grains = check_count(grains, "grains", 1)
    if snapshot_every is not None:
        snapshot_every = check_count(snapshot_every, "snapshot_every", 1)
    start_sha256 = None if start_file is None else start_file.sha256

    if resume:
        if not (out / "run.json").is_file():
            raise InputError(f"cannot resume: {out} holds no run.json")
        recorded = read_json(out / "run.json")
        if seed is None:
            seed = int(recorded["request"]["seed"])
        request = RunRequest.build(engine=engine, width=width, grains=grains, events=events,
                                   seed=int(seed), snapshot_every=snapshot_every,
                                   options=options, start_sha256=start_sha256)
        expected = json.loads(json.dumps(request))
        differing = sorted(
            key for key in set(expected) | set(recorded["request"])
            if expected.get(key) != recorded["request"].get(key)
        )
        if differing and differing != ["events"]:
            raise InputError(
                f"cannot resume {out}: parameters differ from its run.json ({', '.join(differing)})"
            )
        recorded_events = int(recorded["request"]["events"])
        if events < recorded_events:
            raise InputError(f"cannot resume {out} with --events {events}: it was asked for "
                             f"{recorded_events} events, and a run can grow but not shrink")
        complete = recorded.get("status") == "complete"
        if complete and not differing:
            return out
        current_kernel = getattr(engines.engine_class(engine), "KERNEL_VERSION", None)
        # Runs recorded before kernel versions existed were made by version 1.
        recorded_kernel = recorded.get("kernel_version",
                                       None if current_kernel is None else 1)
        if recorded_kernel != current_kernel:
            raise InputError(f"cannot resume {out}: it was made by kernel version "
                             f"{recorded_kernel}, this code runs version {current_kernel}")
        # A run killed in the middle of writing a file (between the write and the
        # rename) left its temporary file; the write is redone, the file is not needed.
        for folder in (out, out / "snapshots"):
            remove_unfinished_writes(folder)
        if differing:
            _extend(out, recorded, request, start_file, complete)
        return _continue(out, request, progress, checkpoint_seconds, on_event,
                         start=start_file)

    if out.exists():
        raise InputError(f"run directory {out} already exists (use --resume to continue it)")
    if out.parent.exists() and not out.parent.is_dir():
        raise InputError(f"{out.parent} is not a folder")
    seed = fresh_seed() if seed is None else check_count(seed, "seed", 0)
    request = RunRequest.build(engine=engine, width=width, grains=grains, events=events,
                               seed=seed, snapshot_every=snapshot_every, options=options,
                               start_sha256=start_sha256)
    # Build the initial pile before creating anything, so bad options write nothing.
    pile = _deposit(request, start_file)
    out.mkdir(parents=True)
    (out / "snapshots").mkdir()
    metadata = {
        "format": RUN_FORMAT,
        "request": request,
        "parameters": pile.parameters(),
        "package_version": __version__,
        "kernel_version": getattr(pile, "KERNEL_VERSION", None),
        "started": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "status": "running",
        "command": _command_line(request, out, start_file),
    }
    if start_file is not None:
        metadata["start"] = _start_record(start_file, pile)
    write_json(out / "run.json", metadata)
    return _continue(out, request, progress, checkpoint_seconds, on_event, pile=pile,
                     start=start_file)


def _start_record(start: _Start, pile: Any) -> dict[str, Any]:
    """What ``run.json`` says of a start snapshot and of its settling by the engine."""
    diameter = 2.0 * start.snapshot.radius
    settling = np.asarray(pile.settling_displacement, dtype=np.float64) / diameter
    return {"file": str(start.path), "sha256": start.sha256, "source": start.snapshot.source,
            "settling_largest_diameters": float(settling.max(initial=0.0)),
            "settling_median_diameters": float(np.median(settling)) if settling.size else 0.0}


def run_command(*, engine: str, width: int, grains: int, events: int, seed: int,
                options: dict[str, Any], snapshot_every: int | None, out: Any,
                start: Any = None) -> str:
    """The ``avalanches run`` command of a run, as recorded in ``run.json`` and printed by
    the report: the start snapshot if any, options in name order, then the snapshot
    interval, then ``--out``."""
    parts = [f"avalanches run --engine {engine} --width {width}",
             f"--grains {grains} --events {events} --seed {seed}"]
    if start is not None:
        parts.append(f"--from {start}")
    parts += [f"--{key.replace('_', '-')} {value}" for key, value in sorted(options.items())]
    if snapshot_every:
        parts.append(f"--snapshot-every {snapshot_every}")
    parts.append(f"--out {out}")
    return " ".join(parts)


def _command_line(request: dict[str, Any], out: Path, start: _Start | None = None) -> str:
    return run_command(engine=request["engine"], width=request["width"],
                       grains=request["grains"], events=request["events"],
                       seed=request["seed"], options=request["options"],
                       snapshot_every=request["snapshot_every"], out=out,
                       start=None if start is None else start.path)


def _deposit(request: dict[str, Any], start: _Start | None = None):
    """The initial pile: deposited, or ``start`` settled by the engine (same generator)."""
    rng = np.random.default_rng(np.random.SeedSequence(request["seed"]))
    if start is not None:
        cls = engines.engine_class(request["engine"])
        return cls.from_snapshot(start.snapshot, rng=rng,
                                 **{**request["options"], **engines.fixed_options(
                                     request["engine"])})
    return engines.deposit(request["engine"], grains=request["grains"], width=request["width"],
                           rng=rng, **request["options"])


def _continue(out: Path, request: dict[str, Any], progress: bool | None,
              checkpoint_seconds: float, on_event: Callable[[int], None] | None,
              pile=None, start: _Start | None = None) -> Path:
    total = request["events"]
    every = request["snapshot_every"]
    checkpoint_path = out / "checkpoint.npz"
    done = 0
    state = None
    if pile is None and checkpoint_path.is_file():
        state = read_npz(checkpoint_path)
        done = int(state.pop("driver_events_done"))
        rows = checkpoint_rows(state, checkpoint_path)
        for name in rows:
            state.pop(CHECKPOINT_ROW_PREFIX + name, None)
        pile = engines.engine_class(request["engine"]).from_checkpoint(state)
        # A table or final state left by a completion or an extension that was
        # killed before it ended describes fewer events than the run will have.
        (out / "avalanches.parquet").unlink(missing_ok=True)
        (out / FINAL_STATE).unlink(missing_ok=True)
    elif pile is None:
        pile = _deposit(request, start)
        _check_same_parameters(out, pile)
    # The optional columns the engine fills (none for most engines).
    optional = {name: OPTIONAL_EVENT_COLUMNS[name]
                for name in getattr(pile, "optional_columns", lambda: ())()}
    columns = {name: np.zeros(total, dtype=dtype)
               for name, dtype in {**EVENT_COLUMNS, **optional}.items()}
    if state is not None:
        for name, column in columns.items():
            # An optional column a checkpoint of an earlier version lacks: not measured.
            column[:done] = rows.get(name, np.nan)
    snapshots = out / "snapshots"
    if done == 0:
        write_snapshot(snapshots / snapshot_name(0), pile.snapshot())

    def save_checkpoint() -> None:
        state = dict(pile.checkpoint())
        state["driver_events_done"] = np.int64(done)
        for name in columns:
            state[CHECKPOINT_ROW_PREFIX + name] = columns[name][:done]
        write_npz(checkpoint_path, state)

    last_checkpoint = time.monotonic()
    bar = _progress_bar(total, done, f"{request['engine']} L={request['width']} "
                        f"N={request['grains']}", progress)
    batched = _advances_in_batches(pile, optional, on_event)
    # The grains seen from above before each event, to tell whether its avalanche
    # reached the surface (comparison.measure.surface); a batch tells it itself.
    exposed = None if batched else surface_mask(pile)
    batch = 1
    with _deferred_interrupt() as interrupted:
        try:
            while done < total:
                if batched:
                    todo = min(batch, total - done)
                    if every is not None:
                        todo = min(todo, every - done % every)
                    started = time.monotonic()
                    record_events(columns, done,
                                  pile.avalanches(todo, surface_and_band=True), pile.width)
                    batch = next_batch(todo, time.monotonic() - started)
                else:
                    todo = 1
                    exposed = record_event(columns, done, pile.avalanche(), pile, exposed)
                done += todo
                if (every is not None and done % every == 0) or done == total:
                    write_snapshot(snapshots / snapshot_name(done), pile.snapshot())
                bar.update(todo)
                if interrupted():
                    save_checkpoint()
                    raise KeyboardInterrupt
                if time.monotonic() - last_checkpoint > checkpoint_seconds and done < total:
                    save_checkpoint()
                    last_checkpoint = time.monotonic()
                if on_event is not None:
                    on_event(done)
        finally:
            bar.close()
    write_events(out / "avalanches.parquet", columns)
    # The engine's state after the last event, so that the run can be extended.
    final_state = dict(pile.checkpoint())
    final_state["driver_events_done"] = np.int64(done)
    write_npz(out / FINAL_STATE, final_state)
    metadata = read_json(out / "run.json")
    metadata["status"] = "complete"
    metadata["finished"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    write_json(out / "run.json", metadata)
    checkpoint_path.unlink(missing_ok=True)
    return out


def _extend(out: Path, recorded: dict[str, Any], request: RunRequest, start: _Start | None,
            complete: bool) -> None:
    """Raise the events of the run in ``out`` to ``request["events"]``.

    A run still going only needs its new target in ``run.json``: its checkpoint holds
    every row so far and the columns are sized from the request.  A complete run is
    turned back into a run in progress at its last event: a checkpoint is made of its
    final state (:data:`FINAL_STATE`) and the rows of its table, then ``run.json``
    says "running" with the new target, then the table and the final state go.  Each
    step leaves a folder that a ``--resume`` takes up again, and the events that
    follow are those of an engine restored from a checkpoint, which are the events of
    a run never interrupted (the module docstring): the extended run's table and
    snapshots are the bytes of a run asked for the larger number from the start (its
    folder also keeps the snapshot of the old last event).
    """
    if complete:
        final_path = out / FINAL_STATE
        if not final_path.is_file():
            raise InputError(f"cannot extend {out}: it holds no {FINAL_STATE} (a run "
                             "completed by an older version of this package)")
        state = read_npz(final_path)
        table = read_events(out / "avalanches.parquet")
        done = int(state["driver_events_done"])
        if len(table) != done:
            raise InputError(f"cannot extend {out}: its table has {len(table)} rows, its "
                             f"final state {done} events")
        for name in table.columns:
            state[CHECKPOINT_ROW_PREFIX + name] = table[name].to_numpy()
        write_npz(out / "checkpoint.npz", state)
    metadata = dict(recorded)
    metadata["request"] = json.loads(json.dumps(request))
    metadata["status"] = "running"
    metadata.pop("finished", None)
    metadata["command"] = _command_line(request, out, start)
    metadata["extended"] = [*recorded.get("extended", []), {
        "from_events": int(recorded["request"]["events"]), "to_events": request["events"],
        "at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "package_version": __version__}]
    write_json(out / "run.json", metadata)
    if complete:
        (out / "avalanches.parquet").unlink(missing_ok=True)
        (out / FINAL_STATE).unlink(missing_ok=True)


def record_event(columns: dict[str, np.ndarray], row: int, event: Any, pile: Any,
                 exposed_before: np.ndarray) -> np.ndarray:
    """Write ``event`` and the pile's bulk packing fraction after it to row ``row`` of the
    event table: all the driver does per event besides the avalanche itself.

    ``exposed_before`` is :func:`surface_mask` of the pile before the event (whether
    the avalanche reached the surface); returns the mask after it, for the next event.
    """
    columns["event"][row] = row
    columns["removed"][row] = event.removed
    columns["size"][row] = event.size
    columns["grains"][row] = event.grains
    columns["lifetime"][row] = event.lifetime
    columns["reached_surface"][row] = reaches_surface(exposed_before, event.moved)
    for name in OPTIONAL_EVENT_COLUMNS:
        if name in columns:
            columns[name][row] = getattr(event, name)
    # Supports are only needed for the snapshots kept, not for the packing
    # fraction of every event.  An engine that keeps its band's counts and its top
    # grains (the lattice) answers both in O(height + L).
    if getattr(pile, "band_counts", None) is not None:
        columns["packing_fraction"][row] = _safe_packing_fraction(pile)
        return pile.surface_mask()
    geometry = pile.geometry()
    columns["packing_fraction"][row] = _safe_geometry_fraction(geometry)
    return exposed_grains(geometry)


#: Wall time a batch of events aims at (:func:`next_batch`): short enough that a
#: Ctrl-C, a checkpoint and the progress bar wait no longer, long enough that the
#: Python cost of a batch is nothing beside it.
BATCH_SECONDS = 0.2
#: The most events of one batch (a batch's table is 11 int64 columns).
MAX_BATCH = 1 << 16


def _advances_in_batches(pile: Any, optional: dict[str, str],
                         on_event: Callable[[int], None] | None) -> bool:
    """Whether the driver runs ``pile`` many events per call: an engine whose
    ``avalanches(count, surface_and_band=True)`` gives every column of the table (the
    lattice, whose Python cost per event was larger than its avalanche), unless it
    fills optional columns or ``on_event`` is to be called after each event.
    """
    return (on_event is None and not optional and callable(getattr(pile, "avalanches", None))
            and getattr(pile, "band_counts", None) is not None)


def next_batch(done: int, seconds: float) -> int:
    """The events of the next batch after ``done`` events took ``seconds``: about
    :data:`BATCH_SECONDS` of work at that rate, at most 8 times the last batch, at
    least 1, at most :data:`MAX_BATCH`.  Which events form a batch changes no result.

    >>> next_batch(100, 0.4), next_batch(100, 0.0), next_batch(1, 10.0)
    (50, 800, 1)
    """
    wanted = done * BATCH_SECONDS / seconds if seconds > 0.0 else math.inf
    return int(max(1, min(wanted, 8 * done, MAX_BATCH)))


def record_events(columns: dict[str, np.ndarray], first_row: int,
                  events: dict[str, np.ndarray], width: int) -> None:
    """Write the rows from ``first_row`` on of the event table from one batch of events,
    ``pile.avalanches(count, surface_and_band=True)`` of a lattice pile ``width`` wide:
    the values :func:`record_event` writes one event at a time."""
    rows = slice(first_row, first_row + events["size"].shape[0])
    columns["event"][rows] = np.arange(rows.start, rows.stop)
    for name in ("removed", "size", "grains", "lifetime", "reached_surface"):
        columns[name][rows] = events[name]
    columns["packing_fraction"][rows] = lattice_band_fractions(
        events["band_lowest"], events["band_grains"], width)


def surface_mask(pile: Any) -> np.ndarray:
    """Which grains are seen from above now (:func:`comparison.measure.surface.exposed_grains`).

    An engine that knows its top grains (the lattice) answers by its own
    ``surface_mask`` in O(L); any other is measured from its geometry.
    """
    own_mask = getattr(pile, "surface_mask", None)
    if own_mask is None:
        return exposed_grains(pile.geometry())
    return own_mask()


def _check_same_parameters(out: Path, pile) -> None:
    """Refuse to redo a run (resumed before its first checkpoint) with other parameters.

    A checkpoint carries the parameters it was made with; a run killed before
    its first one is poured again from its request, and an engine default that
    changed since (say the LAMMPS stiffness) would silently give another run
    than the one ``run.json`` describes.  Keys ``run.json`` lacks (parameters
    added later) are compared at the engine's ``LEGACY_DEFAULTS`` if it has one,
    and not at all otherwise.
    """
    recorded = read_json(out / "run.json").get("parameters")
    if not isinstance(recorded, dict):
        return
    # A parameter added later has, in a run that predates it, the value the engine
    # had before (an engine's LEGACY_DEFAULTS), not its new default.
    recorded = {**getattr(pile, "LEGACY_DEFAULTS", {}), **recorded}
    current = json.loads(json.dumps(pile.parameters()))
    differing = sorted(key for key in recorded if current.get(key) != recorded[key])
    if differing:
        close = getattr(pile, "close", None)
        if close is not None:
            close()
        raise InputError(
            f"cannot resume {out}: this code's engine defaults differ from its run.json ("
            + ", ".join(f"{key} {recorded[key]!r} there, {current.get(key)!r} here"
                        for key in differing) + ")")


class _deferred_interrupt:
    """Hold Ctrl-C until the event (or the batch of events, at most about
    :data:`BATCH_SECONDS`) in progress is complete.

    An interrupt in the middle of an event would leave the pile half-updated (a
    grain lifted, not yet re-deposited); the driver checks the flag between events
    and batches, saves a checkpoint of a whole state, and only then stops.
    """

    def __enter__(self):
        self._requested = False
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return lambda: self._requested

    def _handle(self, signum, frame) -> None:
        del signum, frame
        self._requested = True

    def __exit__(self, *exc_info) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _safe_packing_fraction(pile) -> float:
    """The bulk packing fraction of an engine that keeps its band's counts (the
    lattice's ``band_counts``, O(height)), or NaN when the pile is too low for a bulk
    band.  The same value as the O(N) measurement from its geometry
    (``lattice_packing_fraction``).
    """
    try:
        return lattice_band_fraction(*pile.band_counts(), pile.width)
    except ValueError:
        return math.nan


def _safe_geometry_fraction(geometry) -> float:
    try:
        return packing_fraction(geometry)
    except ValueError:
        return math.nan
