"""The ``avalanches`` command line: a friendly outer layer over the Python API.

Every subcommand is a thin wrapper over a Python call.  Bad input (from argparse,
after the usage line, or from the strict inner layer, which raises
:class:`engine_api.InputError`) gives one error line on standard error and exit
status 2, before anything is written; ``--debug`` shows its traceback.  Any other
exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import traceback
from pathlib import Path

from comparison._common import fresh_seed
from comparison.runs.options import add_engine_options, engine_options
from engine_api import InputError

__all__ = ["main"]

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class UsageError(InputError):
    """Bad input found by the command line itself (the message is complete)."""


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are the usage line, one error line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.format_usage()}{self.prog}: error: {message}")


def _version() -> str:
    from comparison._version import __version__

    return __version__


def _engine_names() -> list[str]:
    from comparison.runs.engines import ENGINES

    return list(ENGINES)


def _add_pile_arguments(parser: argparse.ArgumentParser, *, start: bool = False) -> None:
    parser.add_argument("--engine", required=True, help=f"one of {', '.join(_engine_names())}")
    if start:
        parser.add_argument("--from", dest="start", default=None, metavar="SNAPSHOT",
                            help="start the chain from this snapshot (.npz, any disc engine), "
                                 "settled by the engine, instead of depositing; --width, "
                                 "--grains and --boundary default to the snapshot's and must "
                                 "equal them if given")
    suffix = " (default with --from: the snapshot's)" if start else ""
    parser.add_argument("--width", type=int, required=not start,
                        help=f"bin width L in grid cells{suffix}")
    parser.add_argument("--grains", type=int, required=not start,
                        help=f"number of grains N{suffix}")
    parser.add_argument("--seed", type=int, default=None,
                        help="root seed (a fresh one is drawn and recorded if omitted)")
    add_engine_options(parser)


def _parse_widths(text: str) -> list[int]:
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise InputError(f"--widths must be integers separated by commas, got {text!r}") \
            from None


def _parse_grains(text: str | None) -> int | dict[int, int] | None:
    if text is None:
        return None
    try:
        if ":" in text:
            pairs = (part.split(":") for part in text.split(",") if part.strip())
            return {int(width): int(count) for width, count in pairs}
        return int(text)
    except ValueError:
        raise InputError(f"--grains must be N or WIDTH:N,WIDTH:N,..., got {text!r}") from None


def _parse_vary(items: list[str] | None) -> dict[str, list[str]] | None:
    """``["delta=0.05,0.1", ...]`` -> ``{"delta": ["0.05", "0.1"]}`` (typed by the sweep)."""
    if not items:
        return None
    grid: dict[str, list[str]] = {}
    for item in items:
        name, equals, values = item.partition("=")
        name = name.strip().lstrip("-").replace("-", "_")
        if not equals or not name or not values.strip():
            raise InputError(f"--vary must be NAME=V1,V2,..., got {item!r}")
        if name in grid:
            raise InputError(f"--vary {name} is given twice; list all its values once")
        grid[name] = [value.strip() for value in values.split(",")]
    return grid


def _add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--engine", required=True, help="engine name")
    parser.add_argument("--widths", required=True,
                        help="bin widths L in cells, separated by commas (e.g. 20,40,80)")
    parser.add_argument("--seeds", type=int, required=True, help="runs per width")
    parser.add_argument("--events", type=int, required=True, help="perturbations per run")
    parser.add_argument("--grains", default=None,
                        help="grains per run: N, or WIDTH:N,... (default: a pile about as "
                             "tall as wide, round(0.82 L^2 / (pi R^2)) discs)")
    parser.add_argument("--seed", type=int, default=None,
                        help="root seed (default: the one in DIR/sweep.json, else fresh)")
    parser.add_argument("--out", required=True, help="sweep folder (new, or a sweep to continue)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a running Dask scheduler (default: a local cluster)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--snapshot-every", type=int, default=None,
                        help="keep a snapshot every M events in each run")
    parser.add_argument("--checkpoint-seconds", type=float, default=30.0,
                        help="wall time between a run's checkpoints (output does not depend on it)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument("--vary", action="append", default=None, metavar="NAME=V1,V2,...",
                        help="an engine option and its values (e.g. delta=0.05,0.1); repeat "
                             "for a grid over every combination, one folder per combination "
                             "(DIR/delta=0.05,update_order=sweep/L040/seed-00), the same "
                             "seeds in every combination")
    add_engine_options(parser)


def _build_parser() -> _Parser:
    parser = _Parser(prog="avalanches", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an input error too")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    deposit = commands.add_parser("deposit", help="build an initial packing and save a snapshot")
    _add_pile_arguments(deposit)
    deposit.add_argument("--max-height", type=float, default=None,
                         help="bin height; refuse more grains than fit below it")
    deposit.add_argument("--out", required=True, help="snapshot file to write (.npz)")

    run = commands.add_parser("run", help="perturb a packing K times, keeping every event")
    _add_pile_arguments(run, start=True)
    run.add_argument("--events", type=int, required=True, help="number of perturbations K")
    run.add_argument("--snapshot-every", type=int, default=None,
                     help="keep a snapshot every M events")
    run.add_argument("--out", required=True, help="run directory (must not exist)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out (a larger --events extends it, "
                          "complete or not)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--checkpoint-seconds", type=float, default=30.0,
                     help="wall time between checkpoints (output does not depend on it)")

    analyze = commands.add_parser("analyze", help="measure packing, exponents and arches of runs")
    analyze.add_argument("paths", nargs="+", help="run directories")
    analyze.add_argument("--json", action="store_true", help="print the JSON document")
    analyze.add_argument("--bootstrap", type=int, default=200,
                         help="bootstrap resamples of each exponent fit (default: %(default)s)")
    analyze.add_argument("--seed", type=int, default=0,
                         help="seed of the bootstraps (default: %(default)s; recorded in the "
                              "JSON)")
    analyze.add_argument("--plateau-start", type=int, default=None, metavar="EVENT",
                         help="first steady event of every run, instead of the MSER-5 rule")

    distributions = commands.add_parser(
        "distributions", help="pool the steady-state avalanches of runs of one model (Fig. 2)")
    distributions.add_argument("paths", nargs="+", help="run directories (complete or running)")
    distributions.add_argument("--out", required=True, help="folder for distributions.md/json/png")

    side = commands.add_parser(
        "side-by-side", help="groups of runs (an engine and its options, several seeds) "
                             "measured alike, one column each")
    side.add_argument("groups", nargs="+", metavar="NAME=RUN[,RUN...]",
                      help="a group: its name and run directories of one model (complete "
                           "or running), or deposit files of avalanches deposit")
    side.add_argument("--out", required=True, help="folder for side-by-side.md/json/png")
    side.add_argument("--title", help="the report's title")
    readings = commands.add_parser(
        "readings", help="the readings map: every reading of grid sweeps against the paper")
    readings.add_argument("paths", nargs="+",
                          help="sweep folders (avalanches sweep --vary) and run folders "
                               "(avalanches run)")
    readings.add_argument("--out", default="reports/readings",
                          help="folder for map.md, map.json and the figures "
                               "(default: %(default)s)")
    readings.add_argument("--bootstrap", type=int, default=100,
                          help="bootstrap resamples of each fit (default: %(default)s)")
    readings.add_argument("--seed", type=int, default=0,
                          help="seed of the bootstraps (default: %(default)s)")
    readings.add_argument("--heights", action="store_true",
                          help="instead of the map: the plateau of every reading against "
                               "pile height and width, at any sizes (heights.md/json/png)")

    validate = commands.add_parser("validate", help="run every engine and write the report")
    validate.add_argument("--quick", action="store_true",
                          help="small systems: a few minutes on 2 cores")
    validate.add_argument("--out", default="reports/validation", help="report folder")
    validate.add_argument("--jobs", type=int, default=1, help="runs executed at once")
    validate.add_argument("--compares", nargs="+", default=None, metavar="DIR",
                          help="avalanches compare folders made beforehand (larger sizes) "
                               "to set beside the plan's comparison")
    validate.add_argument("--paper-scale", nargs="+", default=None, metavar="RUN",
                          help="disc runs at the paper's N (made with avalanches run) to pool "
                               "into Fig. 2 at the paper's size")

    sweep = commands.add_parser("sweep", help="runs over sizes and seeds on Dask, resumable")
    _add_sweep_arguments(sweep)

    export = commands.add_parser(
        "export", help="write a snapshot as extended XYZ (opens in OVITO and ASE)")
    export.add_argument("snapshot", help="snapshot file (.npz) of any engine")
    export.add_argument("--format", choices=["xyz"], default="xyz",
                        help="output format (default: %(default)s, extended XYZ)")
    export.add_argument("--out", default=None,
                        help="file to write (default: the snapshot's name with .xyz)")

    compare = commands.add_parser(
        "compare", help="every engine's response to the same removals from one packing",
        description="Every engine's response to the same removals from one packing.  An "
                    "engine option (--delta, --stiffness, ...) applies to every listed "
                    "engine that takes it and is refused only if none does; an option "
                    "written into one engine (pseudo:delta=0.05) applies to that reading "
                    "only and wins over the common one.")
    compare.add_argument("--engines", required=True,
                         help="comma-separated engines among pseudo, lammps, pymunk; an "
                              "engine may carry options of its own reading, "
                              "NAME:OPTION=VALUE[:OPTION=VALUE...] (e.g. "
                              "pseudo,pseudo:delta=0.05,pseudo:update_order=sweep,lammps "
                              "compares three readings of the pseudo-dynamics with the DEM); "
                              "an engine given twice is a second pile of it (label NAME#2)")
    start = compare.add_mutually_exclusive_group(required=True)
    start.add_argument("--from", dest="start", default=None, metavar="SNAPSHOT",
                       help="start snapshot (.npz) of any disc engine")
    start.add_argument("--grains", type=int, default=None,
                       help="deposit a start of this many grains (with --width, --seed)")
    compare.add_argument("--width", type=int, default=None,
                         help="bin width; with --from it must equal the snapshot's")
    compare.add_argument("--boundary", choices=["periodic", "walls"], default=None,
                         help="with --from it must equal the snapshot's; for a deposit the "
                              "default is periodic, or walls when pymunk is compared")
    compare.add_argument("--deposit-engine", choices=["pseudo", "lammps", "pymunk"],
                         default="pseudo", help="engine that deposits the start "
                                                "(default: %(default)s)")
    compare.add_argument("--seed", type=int, default=0,
                         help="seeds the deposit, the draw of removals and every engine "
                              "(default: %(default)s)")
    compare.add_argument("--removals", type=int, default=None,
                         help="number of independent removals K (per start), each from "
                              "the same settled state; required unless --chain is given")
    compare.add_argument("--chain", type=int, default=None, metavar="EVENTS",
                         help="also (or only) a chained comparison of EVENTS events: each "
                              "engine follows its own chain from the start, event k "
                              "removing the floor grain nearest a drawn x and re-dropping "
                              "it at a drawn x, the same draws for every engine")
    compare.add_argument("--same-place", type=float, default=0.1, metavar="D",
                         help="with --chain: distance (diameters) within which a grain is "
                              "at the same place in two chains (default: %(default)s)")
    compare.add_argument("--starts", type=int, default=1,
                         help="with --grains: deposits with seeds seed, seed + 1, ...; K "
                              "removals from each (a start has about L / 2R floor grains)")
    compare.add_argument("--threshold", type=float, default=0.1,
                         help="displacement (diameters) above which a grain counts as "
                              "displaced (default: %(default)s)")
    compare.add_argument("--out", required=True, help="output folder (must not exist)")
    compare.add_argument("--workers", type=int, default=None,
                         help="spread the independent removals over a local Dask cluster "
                              "of W single-threaded worker processes (as sweep does; each "
                              "settles its own piles, a LAMMPS pile in a process of its "
                              "own); default: every removal in this process")
    compare.add_argument("--scheduler", default=None,
                         help="address of a running Dask scheduler to spread the "
                              "removals over instead")
    # The start fixes the geometry, so --boundary is compare's own and --radius is the
    # start's; the lattice automata cannot start from a snapshot.  Every other engine
    # option applies to each listed engine that takes it.
    add_engine_options(compare, exclude=("boundary", "radius", "examine", "deposition",
                                         "removal"))

    bench = commands.add_parser("bench", help="measure the speed of the engines and analyses")
    bench.add_argument("--json", action="store_true", help="print JSON instead of a table")
    bench.add_argument("--quick", action="store_true", help="smaller sizes (for a smoke test)")
    bench.add_argument("--variant", action="append", metavar="FILE",
                       help="instead of the benchmarks, time this changed copy of the "
                            "engine's kernel module against the kernel in use on the same "
                            "steady events, and check its bits (repeatable)")
    bench.add_argument("--engine", default=None, help="the engine of --variant: pseudo "
                       "(a copy of pseudo/_disc_kernels.py, the default), lattice-a or "
                       "lattice-b (of pseudo/_lattice_kernels.py)")
    bench.add_argument("--rounds", type=int, default=None,
                       help="alternated rounds of --variant (default 3)")
    return parser


def _deposit(args: argparse.Namespace) -> int:
    import numpy as np

    from comparison.measure.packing import packing_fraction
    from comparison.runs import engines
    from comparison.runs.io import snapshot_arrays, write_npz

    out = Path(args.out)
    if out.suffix != ".npz":
        raise UsageError(f"avalanches deposit: error: --out must end in .npz, got {out}")
    if not out.parent.is_dir():
        raise UsageError(f"avalanches deposit: error: the folder {out.parent} does not exist")
    if out.exists():
        raise UsageError(f"avalanches deposit: error: {out} already exists")
    seed = args.seed if args.seed is not None else fresh_seed()
    if seed < 0:
        raise UsageError("avalanches deposit: error: --seed must be non-negative")
    options = engine_options(args, args.engine)
    if args.max_height is not None:
        options["max_height"] = args.max_height
    pile = engines.deposit(args.engine, grains=args.grains, width=args.width,
                           rng=np.random.default_rng(np.random.SeedSequence(seed)), **options)
    snapshot = pile.snapshot()
    arrays = snapshot_arrays(snapshot)
    arrays["seed"] = np.str_(str(seed))
    arrays["parameters"] = np.str_(json.dumps(pile.parameters(), sort_keys=True))
    write_npz(out, arrays)
    phi = packing_fraction(snapshot)
    print(f"{args.engine}: {snapshot.n} grains, L = {args.width}, seed {seed}: "
          f"packing fraction {phi:.4f} -> {out}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from comparison.runs.driver import run

    if args.start is None and (args.width is None or args.grains is None):
        raise UsageError("avalanches run: error: --width and --grains are required "
                         "(unless the run starts --from a snapshot)")
    out = run(engine=args.engine, width=args.width, grains=args.grains, events=args.events,
              seed=args.seed, snapshot_every=args.snapshot_every, out=args.out,
              resume=args.resume, progress=False if args.quiet else None,
              checkpoint_seconds=args.checkpoint_seconds, start=args.start,
              **engine_options(args, args.engine))
    print(f"run complete: {out}")
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from comparison.report.analyze import analyze, format_text
    from comparison.report.ensemble import (
        analyze_grid,
        analyze_sweep,
        format_grid,
        is_grid_sweep,
        is_sweep,
    )
    from comparison.report.ensemble import format_text as format_sweep

    if len(args.paths) == 1 and is_sweep(args.paths[0]):
        if args.bootstrap < 0 or args.seed < 0:
            raise UsageError("avalanches analyze: error: --bootstrap and --seed must be "
                             "non-negative")
        if args.plateau_start is not None:
            raise UsageError("avalanches analyze: error: --plateau-start applies to run "
                             "directories, not to a sweep (its runs' plateaus start by MSER-5)")
        if is_grid_sweep(args.paths[0]):
            grid = analyze_grid(args.paths[0], bootstrap=args.bootstrap, rng=args.seed)
            if args.json:
                print(json.dumps(grid.to_dict(), indent=2, sort_keys=True))
            else:
                print(format_grid(grid), end="")
            return 0
        result = analyze_sweep(args.paths[0], bootstrap=args.bootstrap, rng=args.seed)
        print(json.dumps(result.to_dict(), indent=2, sort_keys=True) if args.json
              else format_sweep(result))
        return 0
    for path in args.paths:
        if not (Path(path) / "run.json").is_file():
            raise UsageError(f"avalanches analyze: error: {path} is not a run directory "
                             "(no run.json)")
    if args.bootstrap < 0 or args.seed < 0:
        raise UsageError("avalanches analyze: error: --bootstrap and --seed must be "
                         "non-negative")
    result = analyze([str(p) for p in args.paths], bootstrap=args.bootstrap, rng=args.seed,
                     plateau_start=args.plateau_start)
    print(json.dumps(result, indent=2, sort_keys=True) if args.json else format_text(result))
    return 0


def _distributions(args: argparse.Namespace) -> int:
    from comparison.report.distributions import write_distributions

    command = " ".join(["avalanches distributions", *args.paths, "--out", args.out])
    out = write_distributions(args.paths, args.out, command=command)
    print((out / "distributions.md").read_text())
    return 0


def _side_by_side(args: argparse.Namespace) -> int:
    import shlex

    from comparison.report.side_by_side import write_side_by_side

    command = shlex.join(["avalanches", "side-by-side", *args.groups, "--out", args.out,
                          *(["--title", args.title] if args.title else [])])
    out = write_side_by_side(args.groups, args.out, command=command, title=args.title)
    print((out / "side-by-side.md").read_text())
    return 0


def _readings(args: argparse.Namespace) -> int:
    from comparison.report.readings import write_map

    if args.heights:
        from comparison.report.readings import write_heights

        print((write_heights(args.paths, args.out) / "heights.md").read_text())
        return 0
    if args.bootstrap < 2:
        raise UsageError("avalanches readings: error: --bootstrap must be at least 2")
    out = write_map(args.paths, args.out, bootstrap=args.bootstrap, rng=args.seed)
    print((out / "map.md").read_text())
    return 0


def _validate(args: argparse.Namespace) -> int:
    from comparison.report.validate import validate

    validate(args.out, quick=args.quick, jobs=args.jobs, paper_scale=args.paper_scale,
             compares=args.compares)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import time

    from comparison.runs.io import read_json
    from comparison.runs.sweep import sweep

    started = time.monotonic()
    out = sweep(engine=args.engine, widths=_parse_widths(args.widths), seeds=args.seeds,
                events=args.events, grains=_parse_grains(args.grains), seed=args.seed,
                out=args.out, scheduler=args.scheduler, workers=args.workers,
                snapshot_every=args.snapshot_every, progress=not args.quiet,
                checkpoint_seconds=args.checkpoint_seconds, vary=_parse_vary(args.vary),
                **engine_options(args, args.engine))
    runs = len(read_json(out / "sweep.json")["runs"])
    print(f"sweep complete: {runs} runs in {out} ({time.monotonic() - started:.1f} s)")
    return 0


def _export(args: argparse.Namespace) -> int:
    import zipfile

    from comparison.runs.io import read_snapshot
    from comparison.runs.xyz import write_extxyz

    source = Path(args.snapshot)
    if not source.is_file():
        raise UsageError(f"avalanches export: error: {source} is not a file")
    try:
        snapshot = read_snapshot(source)
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as error:
        raise UsageError(f"avalanches export: error: {source} is not a snapshot "
                         f"({type(error).__name__}: {error})") from None
    out = write_extxyz(snapshot, args.out or source.with_suffix(".xyz"))
    print(f"{snapshot.n} grains -> {out}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    import zipfile

    from comparison.report.compare import check_out, write_compare
    from comparison.runs.compare import (
        chain,
        compare,
        compare_deposits,
        deposit_start,
        parse_engines,
        reading_options,
    )
    from comparison.runs.io import read_snapshot

    engines = [name.strip() for name in args.engines.split(",") if name.strip()]
    common = _given_engine_options(args)
    specs = parse_engines(engines)
    reading_options(specs, common)
    check_out(args.out)
    if args.threshold is not None and not args.threshold > 0:
        raise InputError(f"--threshold must be positive, got {args.threshold}")
    if args.removals is None and args.chain is None:
        raise InputError("give --removals K, --chain EVENTS, or both")
    if args.removals is not None and args.removals < 1:
        raise InputError(f"--removals must be at least 1, got {args.removals}")
    if args.chain is not None and args.chain < 1:
        raise InputError(f"--chain must be at least 1, got {args.chain}")
    if not args.same_place > 0:
        raise InputError(f"--same-place must be positive, got {args.same_place}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise InputError("give --workers (a local cluster) or --scheduler, not both")
    if args.chain is not None and args.starts > 1:
        raise InputError("--chain follows one start; --starts more than 1 only without it")
    if args.start is not None:
        source = Path(args.start)
        if not source.is_file():
            raise InputError(f"{source} is not a file")
        try:
            snapshot = read_snapshot(source)
        except (zipfile.BadZipFile, KeyError, OSError, ValueError) as error:
            raise InputError(f"{source} is not a snapshot ({type(error).__name__})") from None
        if args.width is not None and float(args.width) != snapshot.width:
            raise InputError(f"the snapshot is {snapshot.width:g} wide, asked for {args.width}")
        if args.boundary is not None and args.boundary != snapshot.boundary:
            raise InputError(f"the snapshot has {snapshot.boundary} sides, asked for "
                             f"{args.boundary}")
        start = {"path": source.name, "source": snapshot.source}
    else:
        if args.width is None:
            raise InputError("--grains needs --width")
        with_pymunk = any(spec.name == "pymunk" for spec in specs)
        boundary = args.boundary or ("walls" if with_pymunk else "periodic")
        if with_pymunk and boundary != "walls":
            raise InputError("pymunk has side walls only: compare it with --boundary walls")
    if args.starts < 1 or (args.starts > 1 and args.start is not None):
        raise InputError("--starts must be at least 1, and more than 1 only with --grains")
    comparison = None
    with contextlib.ExitStack() as stack:
        client = None
        if args.removals is not None and (args.workers is not None or
                                          args.scheduler is not None):
            from comparison.runs.sweep import dask_client

            client = stack.enter_context(dask_client(args.scheduler, args.workers or 1))
        if args.start is None:
            start = {"source": args.deposit_engine,
                     "deposit_seeds": list(range(args.seed, args.seed + args.starts))}
            if args.removals is not None:
                comparison, snapshot = compare_deposits(
                    engines, grains=args.grains, width=args.width, boundary=boundary,
                    removals=args.removals, seed=args.seed, starts=args.starts,
                    deposit_engine=args.deposit_engine, threshold=args.threshold,
                    options=common, client=client)
            else:
                snapshot = deposit_start(args.deposit_engine, grains=args.grains,
                                         width=args.width, boundary=boundary, seed=args.seed)
        else:
            if any(spec.name == "pymunk" for spec in specs) and snapshot.boundary != "walls":
                raise InputError("pymunk has side walls only: the start must have walls")
            if args.removals is not None:
                comparison = compare(engines, snapshot, removals=args.removals,
                                     seed=args.seed, threshold=args.threshold,
                                     options=common, client=client)
    chained = None
    if args.chain is not None:
        chained = chain(engines, snapshot, events=args.chain, seed=args.seed,
                        threshold=args.threshold, same_place=args.same_place, options=common)
    start.update(source=snapshot.source, grains=snapshot.n, width=snapshot.width,
                 boundary=snapshot.boundary)
    # The snapshot as given when relative (the command is rerun from the same folder);
    # an absolute path of this machine is shortened to its name.
    start_path = Path(args.start).name if args.start and Path(args.start).is_absolute() \
        else args.start
    given = [f"--from {start_path}"] if args.start else [
        f"--grains {args.grains}", f"--deposit-engine {args.deposit_engine}",
        f"--starts {args.starts}"]
    given += [f"--width {args.width}"] if args.width is not None else []
    given += [f"--boundary {args.boundary}"] if args.boundary else []
    given += [f"--{key.replace('_', '-')} {value}" for key, value in sorted(common.items())]
    given += [f"--seed {args.seed}"]
    given += [f"--removals {args.removals}"] if args.removals is not None else []
    given += [f"--chain {args.chain} --same-place {args.same_place:g}"] \
        if args.chain is not None else []
    command = " ".join(["avalanches compare --engines", ",".join(engines), *given,
                        f"--threshold {args.threshold:g} --out {Path(args.out).name}"])
    out = write_compare(comparison, args.out, command=command, start=start, chain=chained)
    text = (out / "compare.md").read_text()
    print(text.split("## Pairs", 1)[0].split("## Chained comparison", 1)[0].rstrip())
    if chained is not None:
        print("\n" + text.split("## Chained comparison", 1)[1].split("![chain]", 1)[0].strip())
    return 0


def _given_engine_options(args: argparse.Namespace) -> dict:
    """The engine options given on a compare command line (checked per engine later);
    ``--boundary`` there is compare's own (the start's geometry)."""
    from comparison.runs.compare import GEOMETRY_OPTIONS
    from comparison.runs.options import ENGINE_OPTIONS

    return {option.name: getattr(args, option.name) for option in ENGINE_OPTIONS
            if option.name not in GEOMETRY_OPTIONS
            and getattr(args, option.name, None) is not None}


def _bench(args: argparse.Namespace) -> int:
    from comparison.bench import format_table, run_benchmarks

    if args.variant is None:
        if args.engine is not None or args.rounds is not None:
            raise InputError("--engine and --rounds go with --variant")
    else:
        from comparison.bench.variants import compare_variants, format_variants

        rounds = 3 if args.rounds is None else args.rounds
        if rounds < 1:
            raise InputError(f"--rounds must be at least 1, got {rounds}")
        rows = compare_variants(args.variant, args.engine or "pseudo", quick=args.quick,
                                rounds=rounds,
                                progress=lambda line: print(line, file=sys.stderr))
        print(json.dumps(rows, indent=2) if args.json else format_variants(rows))
        return 0
    results = run_benchmarks(quick=args.quick)
    print(json.dumps(results, indent=2) if args.json else format_table(results))
    return 0


_COMMANDS = {"deposit": _deposit, "run": _run, "analyze": _analyze,
             "distributions": _distributions, "side-by-side": _side_by_side, "readings": _readings, "validate": _validate, "sweep": _sweep,
             "export": _export, "compare": _compare, "bench": _bench}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``avalanches`` console script; returns the exit status."""
    parser = _build_parser()
    arguments = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in arguments[:1]
    try:
        args, unknown = parser.parse_known_args(arguments)
        if unknown:
            # Reported by the subcommand's parser, so that its usage line is the one shown.
            commands = next(a for a in parser._actions
                            if isinstance(a, argparse._SubParsersAction))
            commands.choices[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
        return _COMMANDS[args.command](args)
    except InputError as error:
        if debug:
            traceback.print_exc()
        if isinstance(error, UsageError):
            print(str(error).rstrip("\n"), file=sys.stderr)
        else:
            command = f"avalanches {args.command}" if "args" in locals() else "avalanches"
            print(f"{command}: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ImportError as error:
        # A reference engine whose library cannot be loaded: one line, not a traceback.
        from reference._lammps import LammpsUnavailableError

        if not isinstance(error, LammpsUnavailableError):
            raise
        print(f"avalanches: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if "args" in locals() and args.command == "sweep":
            print("avalanches: interrupted; rerun the same command to continue the sweep",
                  file=sys.stderr)
        else:
            print("avalanches: interrupted; a run continues with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
