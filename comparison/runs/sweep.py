"""Ensembles of runs over sizes and seeds, on a Dask cluster, resumable and fault tolerant.

A *sweep* is a folder of ordinary run directories (see :mod:`comparison.runs.driver`),
one per bin width L and seed index i::

    DIR/sweep.json            what was asked, the root seed, every run's seed
    DIR/L010/seed-00/ ...     a run directory (run.json, avalanches.parquet, snapshots/)
    DIR/.locks/               one lock file per run (held while a process writes the run)

A *grid sweep* (``vary``: one or more engine options, each with a list of
values) runs this for every combination of the values, one folder per
combination named by its values, the options in alphabetical order::

    DIR/delta=0.05,update_order=sweep/L040/seed-03/ ...

A value is written as Python writes it (``0.05``, ``1e-05``, ``sweep``); the values
of an option are sorted (numbers ascending, choices in the order of the engine's
table), so the same grid given in another order is the same sweep.  A sweep
without ``vary`` has exactly the layout and ``sweep.json`` (format 1) above; a
grid sweep's ``sweep.json`` is format 2: its request adds ``vary`` (option ->
values), its ``grains`` are given per combination (``{combination: {L: N}}``,
since a varied radius changes the default count), and every run records its
``combination``.

Seeds.  One root seed (``numpy.random.SeedSequence`` entropy) determines the
whole sweep.  Run (L, i) takes the child ``SeedSequence(root, spawn_key=(L, i))``,
which is child i of child L of the root (exactly what
``SeedSequence(root).spawn(L + 1)[L].spawn(n)[i]`` returns), so every run has
an independent stream, and adding a width or more seeds leaves the existing
runs' seeds unchanged.  The run's integer seed, passed to the driver, is
``child.generate_state(1, numpy.uint64)[0] % 2**63``.  In a grid sweep, run
(L, i) of every combination takes this same seed (common random numbers): each
reading starts from the same deposit wherever the varied option does not enter the
deposition (update order, support gap, fall step), and draws the same random
stream, so the differences between combinations are those of the rules, not of
the samples.

Default number of grains.  For width L, a pile about as tall as wide at the
packing of ballistic deposition: for discs of radius R (paper: packing 0.82),
``N = round(0.82 L**2 / (pi R**2))``; for the lattice automata (paper: initial
site density 0.907), ``N = round(0.907 L**2)``.

Execution.  Each run is one Dask task, a pure function of its parameters
(:func:`run_one`) that writes its own run directory; tasks carry unique keys,
so Dask never merges two runs.  By default the sweep starts a
``dask.distributed.LocalCluster`` with one single-threaded worker process per
core (``OMP_NUM_THREADS``, ``NUMBA_NUM_THREADS``, ``MKL_NUM_THREADS`` and
``OPENBLAS_NUM_THREADS`` set to 1 in the workers, so that W workers use W
cores); with ``scheduler=ADDRESS`` the same tasks go to an existing scheduler.
The sweep folder must then be on a file system that the client and every
worker see under the same path.

Resume and faults.  A task whose run directory is complete returns at once; a
half-finished one continues from its checkpoint (``resume=True``), so a sweep
interrupted at any moment continues with the same call, and a task whose
worker process died is run again (the scheduler reschedules it; if it gives up
with ``KilledWorker`` the sweep resubmits it) and ends byte-identical to an
undisturbed run.  A per-run file lock keeps two processes from ever writing the
same run at once (e.g. a task still running on a cluster while a resumed sweep
submits it again).

Worker processes are started with the ``spawn`` method, which imports the
caller's main module again: a script that calls :func:`sweep` must do so under
``if __name__ == "__main__":``.

Numba kernels carry ``cache=True``: the sweep deposits a small pile and runs one
avalanche in the client before submitting, which fills the on-disk cache, so
each worker process loads the compiled kernels instead of compiling them.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import hashlib
import importlib
import inspect
import itertools
import json
import math
import os
import shutil
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from comparison._common import fresh_seed
from comparison._version import __version__
from comparison.paper import INITIAL_DENSITY_LATTICE, INITIAL_PACKING
from comparison.runs import engines
from comparison.runs.io import read_json, write_json
from comparison.runs.options import ENGINE_OPTIONS, EngineOption, check_exclusive
from engine_api import InputError, check_count

__all__ = [
    "DISC_PACKING",
    "LATTICE_DENSITY",
    "WORKER_ENVIRONMENT",
    "SweepProgress",
    "combination_name",
    "default_grains",
    "run_one",
    "run_seed",
    "sweep",
    "sweep_command",
]

SWEEP_FORMAT = 1
#: Format of the ``sweep.json`` of a grid sweep (``vary``); plain sweeps keep format 1.
GRID_SWEEP_FORMAT = 2

#: Area fraction of a fresh disc deposit, the paper's 0.822 at L = 80 to two digits (the
#: default grain counts of every sweep made so far come from 0.82).
DISC_PACKING = round(INITIAL_PACKING.value, 2)
#: Site density of a fresh lattice deposit (paper: 0.907 +- 0.005).
LATTICE_DENSITY = INITIAL_DENSITY_LATTICE.value

#: Environment of every worker process started by the sweep: one thread each.
WORKER_ENVIRONMENT: dict[str, str] = {
    "OMP_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}

#: How many times the sweep resubmits a run whose workers kept dying
#: (each submission is itself retried by the scheduler up to its
#: ``distributed.scheduler.allowed-failures``).
KILLED_WORKER_RESUBMISSIONS = 3

#: Seconds between two progress updates.
PROGRESS_INTERVAL = 1.0


@dataclass(frozen=True)
class SweepProgress:
    """How many runs of a sweep are done, running on a worker, and left to start."""

    done: int
    running: int
    left: int

    def __str__(self) -> str:
        return f"{self.done} done, {self.running} running, {self.left} left"


# --------------------------------------------------------------------------- seeds, sizes


def run_seed(root: int, width: int, index: int) -> int:
    """Integer seed of run (width, index) of a sweep with root seed ``root``.

    Parameters
    ----------
    root : int
        Root entropy of the sweep (``numpy.random.SeedSequence`` entropy, >= 0).
    width : int
        Bin width L in cells.
    index : int
        Seed index i, ``0 <= i < seeds``.

    Returns
    -------
    int
        ``SeedSequence(root, spawn_key=(width, index)).generate_state(1, uint64)[0] % 2**63``,
        in ``[0, 2**63)``; the driver seeds the run's generator with it.
    """
    child = np.random.SeedSequence(root, spawn_key=(width, index))
    return int(child.generate_state(1, np.uint64)[0] % np.uint64(2**63))


def _disc_radius(engine: str, options: Mapping[str, Any]) -> float | None:
    """Disc radius the engine will use, or None for an engine without discs (lattice)."""
    if "radius" in options:
        return float(options["radius"])
    parameters = inspect.signature(engines.engine_class(engine).deposit).parameters
    if "radius" not in parameters:
        return None
    default = parameters["radius"].default
    if default is inspect.Parameter.empty:
        return None
    return float(default)


def default_grains(engine: str, width: int, **options: Any) -> int:
    """Grains for a pile about as tall as it is wide, as freshly deposited.

    Parameters
    ----------
    engine : str
        Engine name (:data:`comparison.runs.engines.ENGINES`).
    width : int
        Bin width L in cells.
    **options
        Engine options; ``radius`` (cells) changes the disc count.

    Returns
    -------
    int
        ``round(0.82 L**2 / (pi R**2))`` for discs of radius R (the packing fraction
        of ballistic deposition with restructuring, paper: 0.822), or
        ``round(0.907 L**2)`` for the lattice automata (paper: initial site density
        0.907); at least 1.
    """
    radius = _disc_radius(engine, options)
    if radius is None:
        return max(1, round(LATTICE_DENSITY * width**2))
    return max(1, round(DISC_PACKING * width**2 / (math.pi * radius**2)))


def run_name(width: int, index: int) -> str:
    """Relative path of run (width, index) inside a sweep folder, e.g. ``L040/seed-03``."""
    return f"L{width:03d}/seed-{index:02d}"


def _value_text(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def combination_name(combination: Mapping[str, Any]) -> str:
    """Folder of one combination of a grid sweep, e.g. ``delta=0.05,update_order=sweep``.

    The options in alphabetical order, each value as Python writes it.
    """
    return ",".join(f"{name}={_value_text(combination[name])}" for name in sorted(combination))


# --------------------------------------------------------------------------- the grid


_OPTIONS_BY_NAME = {option.name: option for option in ENGINE_OPTIONS}


def _engine_choices(option: EngineOption, engine: str) -> list[str] | None:
    """The values ``engine`` accepts for ``option``, in its table's order (None: a number)."""
    if option.choices is None:
        return None
    for module, table, engines_of_table in option.choices:
        if engine in engines_of_table:
            return list(getattr(importlib.import_module(module), table))
    return None


def _parse_value(option: EngineOption, value: Any) -> Any:
    if option.type is float:
        if isinstance(value, bool):
            raise InputError(f"vary: {option.name} takes numbers, got {value!r}")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InputError(f"vary: {option.name} takes numbers, got {value!r}") from None
        if not math.isfinite(number):
            raise InputError(f"vary: {option.name} must be finite, got {value!r}")
        return number
    if not isinstance(value, str):
        raise InputError(f"vary: {option.name} takes names, got {value!r}")
    return option.type(value)


def _check_vary(engine: str, vary: Any, fixed: Mapping[str, Any]) -> dict[str, list[Any]]:
    """The grid in its canonical form: options sorted by name, values sorted, typed.

    Refuses an unknown option, one the engine does not take, one also given as a fixed
    option, no values, a value of the wrong type or outside the engine's choices, and a
    repeated value.  (A number outside the engine's range is refused when the sweep
    builds a small pile of every combination, before anything is written.)
    """
    if not isinstance(vary, Mapping):
        raise InputError(f"vary must map option names to lists of values, got {vary!r}")
    grid: dict[str, list[Any]] = {}
    for name in sorted(vary):
        option = _OPTIONS_BY_NAME.get(name)
        if option is None:
            raise InputError(f"vary: unknown engine option {name!r}; the options are "
                             f"{', '.join(sorted(_OPTIONS_BY_NAME))}")
        if engine not in option.engines:
            raise InputError(f"vary: {name} applies to {', '.join(option.engines)}, "
                             f"not to {engine}")
        if name in fixed:
            raise InputError(f"vary: {name} is also given as a fixed option "
                             f"({name}={fixed[name]!r}); give it once")
        values = vary[name]
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
            raise InputError(f"vary: {name} needs a list of values, got {values!r}")
        if len(values) == 0:
            raise InputError(f"vary: {name} has no values")
        parsed = [_parse_value(option, value) for value in values]
        repeated = sorted({_value_text(v) for v in parsed if parsed.count(v) > 1})
        if repeated:
            raise InputError(f"vary: {name} repeats {', '.join(repeated)}")
        choices = _engine_choices(option, engine)
        if choices is None:
            grid[name] = sorted(parsed)
            continue
        outside = [value for value in parsed if value not in choices]
        if outside:
            raise InputError(f"vary: {name}={outside[0]} is not one of {', '.join(choices)} "
                             f"(engine {engine})")
        grid[name] = sorted(parsed, key=choices.index)
    check_exclusive({**fixed, **grid})
    return grid


def _combinations(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of the grid's values, the last option varying fastest."""
    names = sorted(grid)
    return [dict(zip(names, values, strict=True))
            for values in itertools.product(*(grid[name] for name in names))]


# --------------------------------------------------------------------------- the plan


def _check_widths(widths: Any) -> list[int]:
    if isinstance(widths, np.ndarray) and widths.ndim == 1:
        widths = widths.tolist()
    if isinstance(widths, (str, bytes)) or not isinstance(widths, Sequence):
        raise InputError(f"widths must be a sequence of integers, got {widths!r}")
    if len(widths) == 0:
        raise InputError("widths is empty: give at least one bin width")
    checked = [check_count(width, "each width", 1) for width in widths]
    if len(set(checked)) != len(checked):
        raise InputError(f"widths repeat a value: {checked}")
    return checked


def _resolve_grains(grains: Any, engine: str, widths: list[int],
                    options: Mapping[str, Any]) -> dict[int, int]:
    if grains is None:
        return {width: default_grains(engine, width, **options) for width in widths}
    if isinstance(grains, Mapping):
        keys = {check_count(key, "each width in grains", 1) for key in grains}
        if keys != set(widths):
            raise InputError(f"grains gives widths {sorted(keys)} but the sweep has "
                             f"widths {sorted(widths)}")
        lookup = {int(key): value for key, value in grains.items()}
        return {width: check_count(lookup[width], f"grains for width {width}", 1)
                for width in widths}
    if callable(grains):
        return {width: check_count(grains(width), f"grains({width})", 1) for width in widths}
    return dict.fromkeys(widths, check_count(grains, "grains", 1))


def _plan(*, engine: str, widths: Any, seeds: Any, events: Any, grains: Any,
          snapshot_every: Any, seed: Any, options: dict[str, Any],
          vary: Any = None) -> dict[str, Any]:
    """The request part of ``sweep.json``: everything that determines the sweep's files."""
    engines.engine_class(engine)
    widths = _check_widths(widths)
    seeds = check_count(seeds, "seeds", 1)
    events = check_count(events, "events", 0)
    if snapshot_every is not None:
        snapshot_every = check_count(snapshot_every, "snapshot_every", 1)
    root = check_count(seed, "seed", 0)
    if vary is not None:
        grid = _check_vary(engine, vary, options)
        grains_of = {}
        for combination in _combinations(grid):
            per_width = _resolve_grains(grains, engine, widths, {**options, **combination})
            grains_of[combination_name(combination)] = {str(width): per_width[width]
                                                        for width in widths}
        return {
            "engine": engine,
            "widths": widths,
            "seeds": seeds,
            "events": events,
            "grains": grains_of,
            "snapshot_every": snapshot_every,
            "options": dict(sorted(options.items())),
            "vary": grid,
            "root_seed": root,
        }
    per_width = _resolve_grains(grains, engine, widths, options)
    return {
        "engine": engine,
        "widths": widths,
        "seeds": seeds,
        "events": events,
        "grains": {str(width): per_width[width] for width in widths},
        "snapshot_every": snapshot_every,
        "options": dict(sorted(options.items())),
        "root_seed": root,
    }


def sweep_command(request: Mapping[str, Any], out: Any) -> str:
    """The ``avalanches sweep`` command that makes the sweep of ``request`` in ``out``.

    The grains are written out per width (``--grains W:N,...``) when every combination
    has the same ones; otherwise they came from the default rule and are left out.
    """
    grains = request["grains"]
    if "vary" in request:
        per_combination = list(grains.values())
        grains = per_combination[0] if all(g == per_combination[0] for g in per_combination) \
            else None
    parts = [f"avalanches sweep --engine {request['engine']}",
             f"--widths {','.join(str(w) for w in request['widths'])}"]
    if grains is not None:
        parts.append("--grains " + ",".join(f"{w}:{grains[str(w)]}" for w in request["widths"]))
    parts.append(f"--seeds {request['seeds']} --events {request['events']} "
                 f"--seed {request['root_seed']}")
    parts += [f"--{key.replace('_', '-')} {value}"
              for key, value in sorted(request["options"].items())]
    for name, values in sorted(request.get("vary", {}).items()):
        parts.append(f"--vary {name}={','.join(str(v) for v in values)}")
    if request.get("snapshot_every"):
        parts.append(f"--snapshot-every {request['snapshot_every']}")
    parts.append(f"--out {out}")
    return " ".join(parts)


def _runs(request: Mapping[str, Any]) -> list[dict[str, Any]]:
    if "vary" in request:
        # Common random numbers: run (L, i) has the same seed in every combination.
        return [
            {"combination": combination, "width": width, "index": index,
             "path": f"{combination_name(combination)}/{run_name(width, index)}",
             "grains": request["grains"][combination_name(combination)][str(width)],
             "seed": run_seed(request["root_seed"], width, index)}
            for combination in _combinations(request["vary"])
            for width in request["widths"] for index in range(request["seeds"])
        ]
    return [
        {"width": width, "index": index, "path": run_name(width, index),
         "grains": request["grains"][str(width)],
         "seed": run_seed(request["root_seed"], width, index)}
        for width in request["widths"] for index in range(request["seeds"])
    ]


def _differences(expected: Mapping[str, Any], recorded: Mapping[str, Any]) -> list[str]:
    return sorted(key for key in set(expected) | set(recorded)
                  if expected.get(key) != recorded.get(key))


def _check_engine_accepts(request: Mapping[str, Any]) -> None:
    """Deposit a small pile at every width (of every combination) and run one avalanche,
    before writing anything.

    This raises the engine's own ``ValueError`` for a width or option it refuses
    (e.g. a disc bin narrower than 7 cells, a fall step out of range), and fills the
    numba cache so that worker processes load compiled kernels instead of compiling them.
    """
    if "vary" in request:
        readings = [(request["grains"][combination_name(combination)],
                     {**request["options"], **combination})
                    for combination in _combinations(request["vary"])]
    else:
        readings = [(request["grains"], request["options"])]
    for grains_of, options in readings:
        for width in request["widths"]:
            grains = min(grains_of[str(width)], 2 * width)
            try:
                pile = engines.deposit(request["engine"], grains=grains, width=width,
                                       rng=np.random.default_rng(0), **options)
            except InputError as error:
                if "vary" not in request:
                    raise
                varied = {name: options[name] for name in request["vary"]}
                raise InputError(f"vary: {combination_name(varied)}: {error}") from None
        # What the driver calls for every event: compiles (and caches) every kernel.
        pile.avalanche()
        pile.snapshot()
        pile.checkpoint()


# --------------------------------------------------------------------------- one task


@contextlib.contextmanager
def _exclusive(lock_path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``lock_path`` (released when the process dies)."""
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def run_one(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Run, continue or skip one run of a sweep: the Dask task.

    A pure function of ``spec``: it writes the run directory ``spec["out"]`` and
    nothing else (besides its lock file), and the directory's final bytes depend on
    ``spec`` alone, however often the task is interrupted and run again.

    Parameters
    ----------
    spec : mapping
        ``out`` (run directory), ``lock`` (lock file), ``engine``, ``width``,
        ``grains``, ``events``, ``seed``, ``snapshot_every``, ``options``,
        ``checkpoint_seconds``.

    Returns
    -------
    dict
        ``out``, ``started_as`` (``"new"``, ``"resumed"`` or ``"complete"``), ``pid``.
    """
    from comparison.runs.driver import run

    out = Path(spec["out"])
    arguments = {
        "engine": spec["engine"], "width": spec["width"], "grains": spec["grains"],
        "events": spec["events"], "seed": spec["seed"], "out": out,
        "snapshot_every": spec["snapshot_every"], "progress": False,
        "checkpoint_seconds": spec["checkpoint_seconds"], **spec["options"],
    }
    with _exclusive(Path(spec["lock"])):
        if (out / "run.json").is_file():
            started_as = ("complete" if read_json(out / "run.json").get("status") == "complete"
                          else "resumed")
            run(resume=True, **arguments)
        else:
            # A writer killed between creating the folder and writing run.json left
            # at most empty folders and temporary files: start the run afresh.
            if out.exists():
                shutil.rmtree(out)
            started_as = "new"
            run(resume=False, **arguments)
    return {"out": str(out), "started_as": started_as, "pid": os.getpid()}


def _running(client, keys: list[str]) -> int | None:
    """How many of ``keys`` a worker thread is executing now (None if not known).

    ``Client.call_stack`` asks only the workers holding these tasks, and lists
    the tasks in a worker thread, not those queued behind them.
    """
    if not keys:
        return 0
    try:
        stacks = client.call_stack(keys=keys)
    except (OSError, KeyError):
        # A worker that died while asked, or a task the scheduler just forgot:
        # the next update will know.
        return None
    return sum(len(tasks) for tasks in stacks.values())


# --------------------------------------------------------------------------- the sweep


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int) -> Iterator[Any]:
    # Dask is imported when a sweep runs, not when the CLI builds its parser.
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    # No dashboard; the scheduler's HTTP server (health checks) still starts, so
    # give it a free port rather than 8787, which another cluster may hold.
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                      env=dict(WORKER_ENVIRONMENT)) as cluster, \
            Client(cluster) as client:
        yield client


#: The cluster a sweep runs on, for other commands that spread independent work the
#: same way (``compare --workers``).
dask_client = _client


def _reporter(progress: bool | Callable[[SweepProgress], Any] | None,
              out: Path) -> Callable[[SweepProgress], None]:
    if callable(progress):
        return progress
    enabled = sys.stderr.isatty() if progress is None else bool(progress)
    last: list[SweepProgress] = []

    def report(state: SweepProgress) -> None:
        if enabled and (not last or state != last[0]):
            print(f"sweep {out}: {state}", file=sys.stderr, flush=True)
            last[:] = [state]

    return report


def sweep(*, engine: str, widths: Sequence[int], seeds: int, events: int,
          out: str | os.PathLike[str], grains: int | Mapping[int, int] | Callable[[int], int]
          | None = None, seed: int | None = None, scheduler: str | None = None,
          workers: int | None = None, snapshot_every: int | None = None,
          progress: bool | Callable[[SweepProgress], Any] | None = None,
          checkpoint_seconds: float = 30.0, vary: Mapping[str, Sequence[Any]] | None = None,
          **engine_options: Any) -> Path:
    """Run ``seeds`` independent runs at every width, on Dask, into one sweep folder.

    With ``vary``, do so for every combination of the given values of engine options
    (a grid sweep, one folder per combination; see the module docstring).

    Parameters
    ----------
    engine : str
        Engine name (:data:`comparison.runs.engines.ENGINES`).
    widths : sequence of int
        Bin widths L in cells, distinct, at least one.
    seeds : int
        Runs per width, ``>= 1``.
    events : int
        Perturbations per run, ``>= 0``.
    out : path
        Sweep folder.  A new (or empty) folder starts a sweep; a folder holding the
        ``sweep.json`` of the same request continues it (finished runs are skipped,
        half-finished ones resume from their checkpoints).
    grains : int, mapping or callable, optional
        Grains per run: one number for every width, ``{width: grains}``, or a
        function of the width.  Default :func:`default_grains` (a pile about as
        tall as wide).
    seed : int, optional
        Root seed (``SeedSequence`` entropy, ``>= 0``).  Default: the one recorded in
        ``out/sweep.json`` when continuing, else a fresh one (then recorded).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).  Default: a
        ``LocalCluster`` of ``workers`` single-threaded worker processes.
    workers : int, optional
        Worker processes of the local cluster (default: one per core, at most one
        per run).  Not allowed with ``scheduler``, whose workers are its own.
    snapshot_every : int, optional
        Each run also keeps a snapshot every this many events.
    progress : bool or callable, optional
        Print "done, running, left" to standard error when it changes (default:
        when standard error is a terminal), or call this function with a
        :class:`SweepProgress` about once a second.
    checkpoint_seconds : float
        Wall time between a run's checkpoints.  Output does not depend on it.
    vary : mapping, optional
        Engine option name -> values (``{"delta": [0.05, 0.1]}``): a grid sweep over
        every combination.  Values are numbers or names as the option takes
        (strings are parsed by the option's type); an option may not also be
        given in ``engine_options``.  Run (L, i) has the same seed in every
        combination.  Empty or None: a plain sweep.
    **engine_options
        Engine options, as for :func:`comparison.runs.driver.run` (``delta``, ...).

    Returns
    -------
    Path
        The sweep folder, with every run complete.

    Raises
    ------
    ValueError
        Unknown engine, empty or repeated widths, a count below its minimum, an
        option or width the engine refuses, a bad grid (unknown option, one the
        engine does not take or also fixed, a value of the wrong type, outside the
        choices or the engine's range, repeated), ``workers`` with ``scheduler``, or
        an ``out`` that is not a sweep folder of this request.  Nothing is written.
    """
    out = Path(out).absolute()
    engine_options = {key: value for key, value in engine_options.items() if value is not None}
    if vary is not None and isinstance(vary, Mapping) and len(vary) == 0:
        vary = None
    if scheduler is not None and workers is not None:
        raise InputError("workers applies to the local cluster only; an existing scheduler "
                         "(--scheduler) brings its own workers")
    if workers is not None:
        workers = check_count(workers, "workers", 1)
    if not (isinstance(checkpoint_seconds, (int, float)) and checkpoint_seconds > 0):
        raise InputError(f"checkpoint_seconds must be positive, got {checkpoint_seconds!r}")

    recorded = None
    if out.exists():
        if not out.is_dir():
            raise InputError(f"{out} exists and is not a folder")
        if (out / "sweep.json").is_file():
            recorded = read_json(out / "sweep.json")
        elif any(out.iterdir()):
            raise InputError(f"{out} exists, is not empty and holds no sweep.json: "
                             "not a sweep folder")
    if seed is None:
        seed = recorded["request"]["root_seed"] if recorded is not None else fresh_seed()
    request = _plan(engine=engine, widths=widths, seeds=seeds, events=events, grains=grains,
                    snapshot_every=snapshot_every, seed=seed, options=engine_options,
                    vary=vary)
    request = json.loads(json.dumps(request))
    if recorded is not None and recorded.get("request") != request:
        differing = _differences(request, recorded.get("request", {}))
        raise InputError(f"{out} holds a different sweep (sweep.json differs in "
                         f"{', '.join(differing)}); choose another folder")
    _check_engine_accepts(request)

    runs = _runs(request)
    if recorded is None:
        out.mkdir(parents=True, exist_ok=True)
        seeding = ("run (L, i) uses SeedSequence(root_seed, spawn_key=(L, i)), i.e. "
                   "SeedSequence(root_seed).spawn(L + 1)[L].spawn(seeds)[i]; its integer "
                   "seed is generate_state(1, uint64)[0] % 2**63")
        if "vary" in request:
            seeding += ("; every combination of the grid uses the same seed for run (L, i) "
                        "(common random numbers)")
        write_json(out / "sweep.json", {
            "format": GRID_SWEEP_FORMAT if "vary" in request else SWEEP_FORMAT,
            "request": request,
            "runs": runs,
            "seeding": seeding,
            "package_version": __version__,
            "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        })

    specs = [{
        "out": str(out / item["path"]),
        "lock": str(out / ".locks" / (item["path"].replace("/", "-") + ".lock")),
        "engine": request["engine"], "width": item["width"], "grains": item["grains"],
        "events": request["events"], "seed": item["seed"],
        "snapshot_every": request["snapshot_every"],
        "options": {**request["options"], **item.get("combination", {})},
        "checkpoint_seconds": float(checkpoint_seconds),
    } for item in runs]
    token = hashlib.sha256(json.dumps([str(out), request], sort_keys=True).encode()).hexdigest()
    keys = [f"avalanches-run-{token[:12]}-{item['path'].replace('/', '-')}" for item in runs]
    if workers is None:
        workers = min(_default_workers(), len(specs))
    with _client(scheduler, workers) as client:
        _execute(client, specs, keys, _reporter(progress, out))
    return out


def _execute(client, specs: list[dict[str, Any]], keys: list[str],
             report: Callable[[SweepProgress], None]) -> None:
    """Submit every run, wait for all of them, resubmit those whose workers died."""
    from distributed import TimeoutError as DaskTimeoutError
    from distributed import wait
    from distributed.scheduler import KilledWorker

    def submit(index: int, attempt: int):
        key = keys[index] if attempt == 0 else f"{keys[index]}-again-{attempt}"
        return client.submit(run_one, specs[index], key=key, pure=False)

    pending = {submit(index, 0): (index, 0) for index in range(len(specs))}
    done = 0
    last_running = 0
    try:
        while pending:
            try:
                finished, _ = wait(list(pending), timeout=PROGRESS_INTERVAL,
                                   return_when="FIRST_COMPLETED")
            except DaskTimeoutError:
                finished = set()
            for future in finished:
                index, attempt = pending.pop(future)
                if future.status == "finished":
                    done += 1
                    continue
                error = future.exception()
                if isinstance(error, KilledWorker) and attempt < KILLED_WORKER_RESUBMISSIONS:
                    pending[submit(index, attempt + 1)] = (index, attempt + 1)
                    continue
                raise RuntimeError(f"run {specs[index]['out']} failed: {error!r}") from error
            counted = _running(client, [future.key for future in pending])
            running = last_running if counted is None else counted
            last_running = min(running, len(pending))
            report(SweepProgress(done=done, running=last_running,
                                 left=len(pending) - last_running))
    finally:
        for future in pending:
            future.cancel()
