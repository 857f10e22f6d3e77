"""``avalanches validate``: run every engine, measure, and write the validation report.

The report (``report.md`` beside its PNG figures) sets each of the paper's
numbers beside the value this code measures, with its error, the system size,
the number of events and a verdict.  Runs are kept under ``OUT/runs/NAME`` and
reused when their parameters match (a second ``validate`` only redoes what
changed; an interrupted one resumes from the checkpoints).

The plan (which runs, by role) is :mod:`comparison.report.plan`; the report's
sections are :mod:`comparison.report.sections`; the paper's numbers and the
verdict rule (agreement within two combined standard errors) are
:mod:`comparison.paper`.

Paths: every command the report prints is relative to the report's folder
(runs in ``runs/NAME``, the paper-scale runs in ``paper-scale/NAME``), so that
the report names no folder of the machine where it was made.
"""

from __future__ import annotations

import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

from comparison._version import __version__
from comparison.report.plan import PLANS, ComparePlan, Plan, RunSpec, paper_scale_folders
from comparison.runs.io import read_json, write_json
from engine_api import InputError

__all__ = ["validate"]

MARKER = "validation.json"


def _run_one(spec: RunSpec, root: str, progress: bool | None) -> str:
    from comparison.runs.driver import run

    out = Path(root) / "runs" / spec.name
    request = {"engine": spec.engine, "width": spec.width, "grains": spec.grains,
               "events": spec.events, "seed": spec.seed, "snapshot_every": spec.snapshot_every,
               "options": dict(sorted(spec.options.items()))}
    if (out / "run.json").is_file():
        if read_json(out / "run.json")["request"] == request:
            run(out=out, resume=True, progress=progress, engine=spec.engine, width=spec.width,
                grains=spec.grains, events=spec.events, seed=spec.seed,
                snapshot_every=spec.snapshot_every, **spec.options)
            return spec.name
        shutil.rmtree(out)  # a cached run with other parameters: ours to redo
    run(out=out, progress=progress, engine=spec.engine, width=spec.width, grains=spec.grains,
        events=spec.events, seed=spec.seed, snapshot_every=spec.snapshot_every, **spec.options)
    return spec.name


def _compare_one(spec: ComparePlan, root: Path) -> Path:
    """Make (or reuse) the plan's comparison in ``root/compare/NAME``.

    Reused when its ``compare.json`` records the same command; otherwise made afresh
    (the comparison is deterministic, so the files are those the printed command makes).
    """
    import json

    from comparison.report.compare import write_compare
    from comparison.runs.compare import compare_deposits

    out = root / "compare" / spec.name
    expected = spec.command(out=spec.name)
    if (out / "compare.json").is_file():
        if json.loads((out / "compare.json").read_text()).get("command") == expected:
            return out
        shutil.rmtree(out)  # another plan's comparison: ours to redo
    out.parent.mkdir(parents=True, exist_ok=True)
    comparison, snapshot = compare_deposits(
        list(spec.engines), grains=spec.grains, width=spec.width, boundary=spec.boundary,
        removals=spec.removals, seed=spec.seed, starts=spec.starts,
        deposit_engine=spec.deposit_engine, threshold=spec.threshold)
    start = {"source": snapshot.source,
             "deposit_seeds": list(range(spec.seed, spec.seed + spec.starts)),
             "grains": snapshot.n, "width": snapshot.width, "boundary": snapshot.boundary}
    return write_compare(comparison, out, command=expected, start=start)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise InputError(f"{out} holds something other than a validation report; "
                         "choose an empty or new folder")


def validate(out: str | Path = "reports/validation", *, quick: bool = False, jobs: int = 1,
             plan: Plan | None = None, progress: bool | None = None,
             paper_scale: list[str] | None = None, compares: list[str] | None = None) -> Path:
    """Run the plan, analyse every run, write ``report.md`` and its figures into ``out``.

    Parameters
    ----------
    out : path
        Output folder: new, empty, or a previous validation's (its runs are reused).
    quick : bool
        The small plan (a few minutes on 2 cores) instead of the full one.
    jobs : int
        Runs executed at once (processes).
    plan : Plan, optional
        Override the plan (tests use a tiny one).
    progress : bool, optional
        Progress bars for the runs (default: when standard error is a terminal).
    paper_scale : list of str, optional
        Run directories of the disc engine at the paper's size (N = 10000), made
        beforehand with ``avalanches run`` because they take hours.  Runs of one
        model (they differ only in their seed) are pooled
        (:mod:`comparison.report.distributions`); each model gets its summary rows and its
        Fig. 2 at the paper's size.  Runs still going are read up to their last
        checkpoint.
    compares : list of str, optional
        Output folders of ``avalanches compare`` made beforehand (larger sizes than the
        plan's); each gets its rows in the report, with its command.
    """
    out = Path(out)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"jobs must be a positive integer, got {jobs!r}")
    _check_out(out)
    pooled = []
    if paper_scale:
        from comparison.report.distributions import group_by_model, pool_runs

        # Read and checked before anything is written.
        pooled = [pool_runs(group) for group in group_by_model(list(paper_scale))]
    extra = [(f"compares/{Path(folder).name}", _read_compare(folder))
             for folder in compares or ()]
    plan = plan or PLANS["quick" if quick else "full"]()
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / MARKER, {"plan": plan.label, "package_version": __version__,
                              "runs": [asdict(s) for s in plan.runs()]})
    specs = plan.runs()
    _say(f"validate ({plan.label}): {len(specs)} runs into {out / 'runs'}")
    if jobs == 1:
        for index, spec in enumerate(specs, 1):
            _say(f"[{index}/{len(specs)}] {spec.name}: {spec.engine} L={spec.width} "
                 f"N={spec.grains}, {spec.events} events")
            _run_one(spec, str(out), progress)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_run_one, spec, str(out), False) for spec in specs]
            for index, future in enumerate(futures, 1):
                _say(f"[{index}/{len(specs)}] {future.result()} done")
    if plan.compare is not None:
        _say(f"{plan.compare.name}: {', '.join(plan.compare.engines)} from the same starts, "
             f"{plan.compare.total_removals} removals")
        _compare_one(plan.compare, out)
    _say("measuring and drawing the report")
    from comparison.report.sections import write_report

    write_report(out, plan, command=_validate_command(plan.label, paper_scale, compares),
                 paper_scale=pooled, compares=extra)
    _say(f"report: {out / 'report.md'}")
    return out / "report.md"


def _validate_command(label: str, paper_scale: list[str] | None = None,
                      compares: list[str] | None = None) -> str:
    """The command that remakes the report from the report's own folder."""
    command = f"avalanches validate{' --quick' if label == 'quick' else ''} --out ."
    if paper_scale:
        command += " --paper-scale " + " ".join(paper_scale_folders(paper_scale).values())
    if compares:
        command += " --compares " + " ".join(f"compares/{Path(f).name}" for f in compares)
    return command


def _read_compare(folder: str) -> dict:
    """The ``compare.json`` of an ``avalanches compare`` folder (InputError if there is none)."""
    import json

    path = Path(folder) / "compare.json"
    if not path.is_file():
        raise InputError(f"{folder}: not an avalanches compare folder (no compare.json)")
    document = json.loads(path.read_text())
    # A start snapshot kept in a run directory (RUN/snapshots/event-N.npz, relative to the
    # folder the comparison was made in): that run's command makes the start.
    parts = document["command"].split()
    if "--from" in parts:
        snapshot = Path(parts[parts.index("--from") + 1])
        run_json = Path(folder).parent / snapshot.parent.parent / "run.json"
        if snapshot.parent.name == "snapshots" and run_json.is_file():
            document["start_command"] = read_json(run_json).get("command")
    return document


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)
