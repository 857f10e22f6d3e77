"""The run driver: one loop for every engine, with files, checkpoints and progress.

A run is a directory (see ``shared/design.md``)::

    run.json              what was asked, the seed, the version, when; status
    avalanches.parquet    one row per perturbation (written when the run completes)
    snapshots/event-0000000.npz ...   the initial configuration, every M events, the last
    checkpoint.npz        the engine's exact state and the rows so far (while running)

Resumability: the driver writes ``checkpoint.npz`` (atomically) every
``checkpoint_seconds`` of wall time and on Ctrl-C.  Each engine restores from its
checkpoint to a state that produces the same future events bit for bit, so a run
killed at any moment and resumed ends with the same rows and snapshots, byte for
byte, as a run never interrupted: work since the last checkpoint is redone, never
lost or duplicated.  A run killed before its first checkpoint restarts from its
seed.
"""

from __future__ import annotations

import datetime as _dt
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
from comparison.measure.packing import packing_fraction
from comparison.runs import engines
from comparison.runs.io import (
    CHECKPOINT_ROW_PREFIX,
    EVENT_COLUMNS,
    read_json,
    read_npz,
    write_events,
    write_json,
    write_npz,
    write_snapshot,
)
from engine_api import InputError, check_count

__all__ = ["RunRequest", "run", "snapshot_name"]

RUN_FORMAT = 1


def snapshot_name(events_done: int) -> str:
    """File name of the snapshot taken after ``events_done`` events."""
    return f"event-{events_done:07d}.npz"


class RunRequest(dict):
    """What a run was asked to do: everything that determines its output."""

    @classmethod
    def build(cls, *, engine: str, width: int, grains: int, events: int, seed: int,
              snapshot_every: int | None, options: dict[str, Any]) -> RunRequest:
        return cls(engine=engine, width=width, grains=grains, events=events, seed=seed,
                   snapshot_every=snapshot_every, options=dict(sorted(options.items())))


def _progress_bar(total: int, initial: int, description: str, enabled: bool | None):
    from tqdm.auto import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, initial=initial, desc=description, unit="ev", disable=not enabled,
                dynamic_ncols=True, smoothing=0.05)


def run(*, engine: str, width: int, grains: int, events: int, out: str | os.PathLike[str],
        seed: int | None = None, snapshot_every: int | None = None, resume: bool = False,
        progress: bool | None = None, checkpoint_seconds: float = 30.0,
        on_event: Callable[[int], None] | None = None, **options: Any) -> Path:
    """Run ``events`` perturbations of a fresh packing and keep everything on disk.

    Parameters
    ----------
    engine : str
        Name from :data:`comparison.runs.engines.ENGINES`.
    width, grains : int
        Bin width L (cells) and number of grains N.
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
        ``run.json``.
    progress : bool, optional
        Show a progress bar (default: when standard error is a terminal).
    checkpoint_seconds : float
        Wall time between checkpoints.  Output does not depend on it.
    on_event : callable, optional
        Called with the number of events done after each event (tests use it to
        interrupt a run at a chosen moment).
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
    width = check_count(width, "width", 1)
    grains = check_count(grains, "grains", 1)
    if snapshot_every is not None:
        snapshot_every = check_count(snapshot_every, "snapshot_every", 1)
    engines.engine_class(engine)
    options = {key: value for key, value in options.items() if value is not None}

    if resume:
        if not (out / "run.json").is_file():
            raise InputError(f"cannot resume: {out} holds no run.json")
        recorded = read_json(out / "run.json")
        if seed is None:
            seed = int(recorded["request"]["seed"])
        request = RunRequest.build(engine=engine, width=width, grains=grains, events=events,
                                   seed=int(seed), snapshot_every=snapshot_every,
                                   options=options)
        expected = json.loads(json.dumps(request))
        if recorded["request"] != expected:
            differing = sorted(
                key for key in set(expected) | set(recorded["request"])
                if expected.get(key) != recorded["request"].get(key)
            )
            raise InputError(
                f"cannot resume {out}: parameters differ from its run.json ({', '.join(differing)})"
            )
        if recorded.get("status") == "complete":
            return out
        current_kernel = getattr(engines.engine_class(engine), "KERNEL_VERSION", None)
        # Runs recorded before kernel versions existed were made by version 1.
        recorded_kernel = recorded.get("kernel_version",
                                       None if current_kernel is None else 1)
        if recorded_kernel != current_kernel:
            raise InputError(f"cannot resume {out}: it was made by kernel version "
                             f"{recorded_kernel}, this code runs version {current_kernel}")
        return _continue(out, request, progress, checkpoint_seconds, on_event)

    if out.exists():
        raise InputError(f"run directory {out} already exists (use --resume to continue it)")
    if out.parent.exists() and not out.parent.is_dir():
        raise InputError(f"{out.parent} is not a folder")
    seed = fresh_seed() if seed is None else check_count(seed, "seed", 0)
    request = RunRequest.build(engine=engine, width=width, grains=grains, events=events,
                               seed=seed, snapshot_every=snapshot_every, options=options)
    # Build the initial pile before creating anything, so bad options write nothing.
    pile = _deposit(request)
    out.mkdir(parents=True)
    (out / "snapshots").mkdir()
    write_json(out / "run.json", {
        "format": RUN_FORMAT,
        "request": request,
        "parameters": pile.parameters(),
        "package_version": __version__,
        "kernel_version": getattr(pile, "KERNEL_VERSION", None),
        "started": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "status": "running",
        "command": _command_line(request, out),
    })
    return _continue(out, request, progress, checkpoint_seconds, on_event, pile=pile)


def run_command(*, engine: str, width: int, grains: int, events: int, seed: int,
                options: dict[str, Any], snapshot_every: int | None, out: Any) -> str:
    """The ``avalanches run`` command of a run, as recorded in ``run.json`` and printed by
    the report: options in name order, then the snapshot interval, then ``--out``."""
    parts = [f"avalanches run --engine {engine} --width {width}",
             f"--grains {grains} --events {events} --seed {seed}"]
    parts += [f"--{key.replace('_', '-')} {value}" for key, value in sorted(options.items())]
    if snapshot_every:
        parts.append(f"--snapshot-every {snapshot_every}")
    parts.append(f"--out {out}")
    return " ".join(parts)


def _command_line(request: dict[str, Any], out: Path) -> str:
    return run_command(engine=request["engine"], width=request["width"],
                       grains=request["grains"], events=request["events"],
                       seed=request["seed"], options=request["options"],
                       snapshot_every=request["snapshot_every"], out=out)


def _deposit(request: dict[str, Any]):
    rng = np.random.default_rng(np.random.SeedSequence(request["seed"]))
    return engines.deposit(request["engine"], grains=request["grains"], width=request["width"],
                           rng=rng, **request["options"])


def _continue(out: Path, request: dict[str, Any], progress: bool | None,
              checkpoint_seconds: float, on_event: Callable[[int], None] | None,
              pile=None) -> Path:
    total = request["events"]
    every = request["snapshot_every"]
    columns = {name: np.zeros(total, dtype=dtype) for name, dtype in EVENT_COLUMNS.items()}
    checkpoint_path = out / "checkpoint.npz"
    done = 0
    if pile is None and checkpoint_path.is_file():
        state = read_npz(checkpoint_path)
        done = int(state.pop("driver_events_done"))
        for name in EVENT_COLUMNS:
            columns[name][:done] = state.pop(CHECKPOINT_ROW_PREFIX + name)
        pile = engines.engine_class(request["engine"]).from_checkpoint(state)
    elif pile is None:
        pile = _deposit(request)
        _check_same_parameters(out, pile)
    snapshots = out / "snapshots"
    if done == 0:
        write_snapshot(snapshots / snapshot_name(0), pile.snapshot())

    def save_checkpoint() -> None:
        state = dict(pile.checkpoint())
        state["driver_events_done"] = np.int64(done)
        for name in EVENT_COLUMNS:
            state[CHECKPOINT_ROW_PREFIX + name] = columns[name][:done]
        write_npz(checkpoint_path, state)

    last_checkpoint = time.monotonic()
    bar = _progress_bar(total, done, f"{request['engine']} L={request['width']} "
                        f"N={request['grains']}", progress)
    with _deferred_interrupt() as interrupted:
        try:
            while done < total:
                event = pile.avalanche()
                columns["event"][done] = done
                columns["removed"][done] = event.removed
                columns["size"][done] = event.size
                columns["grains"][done] = event.grains
                columns["lifetime"][done] = event.lifetime
                # Supports are only needed for the snapshots kept, not for the packing
                # fraction of every event.
                columns["packing_fraction"][done] = _safe_packing_fraction(pile.geometry())
                done += 1
                if (every is not None and done % every == 0) or done == total:
                    write_snapshot(snapshots / snapshot_name(done), pile.snapshot())
                bar.update(1)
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
    metadata = read_json(out / "run.json")
    metadata["status"] = "complete"
    metadata["finished"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    write_json(out / "run.json", metadata)
    checkpoint_path.unlink(missing_ok=True)
    return out


def _check_same_parameters(out: Path, pile) -> None:
    """Refuse to redo a run (resumed before its first checkpoint) with other parameters.

    A checkpoint carries the parameters it was made with; a run killed before
    its first one is poured again from its request, and an engine default that
    changed since (say the LAMMPS stiffness) would silently give another run
    than the one ``run.json`` describes.  Keys ``run.json`` lacks (parameters
    added later) are not compared.
    """
    recorded = read_json(out / "run.json").get("parameters")
    if not isinstance(recorded, dict):
        return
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
    """Hold Ctrl-C until the event in progress is complete.

    An interrupt in the middle of an event would leave the pile half-updated (a
    grain lifted, not yet re-deposited); the driver checks the flag between events,
    saves a checkpoint of a whole state, and only then stops.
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


def _safe_packing_fraction(geometry) -> float:
    """The bulk packing fraction, or NaN when the pile is too low for a bulk band."""
    try:
        return packing_fraction(geometry)
    except ValueError:
        return math.nan
