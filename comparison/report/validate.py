"""``avalanches validate``: run every engine, measure, and write the validation report.

The report (``report.md`` beside its PNG figures) sets each of the paper's
numbers beside the value this code measures, with its error, the system size,
the number of events and a verdict.  Runs are kept under ``OUT/runs/NAME`` and
reused when their parameters match (a second ``validate`` only redoes what
changed; an interrupted one resumes from the checkpoints).

Verdict rule: a measured value *agrees* with the paper when it lies within two
combined standard errors, ``|m - p| <= 2 sqrt(sigma_m^2 + sigma_p^2)``.  The
paper quotes its packing fractions with +- 0.005 and its exponents as
"approximately"; for the exponents sigma_p = 0.05 (half a unit of the last
digit printed) is assumed.  A value measured without an error gets no verdict
of agreement ("no error measured"): its error is unknown, not zero.

Paths: every command the report prints is relative to the report's folder
(runs in ``runs/NAME``, the paper-scale runs in ``paper-scale/NAME``), so that
the report names no folder of the machine where it was made.
"""

from __future__ import annotations

import datetime as _dt
import math
import shutil
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison._version import __version__
from comparison.runs.io import read_events, read_json, read_snapshot, write_json

__all__ = ["PLANS", "Plan", "RunSpec", "validate"]

PAPER_EXPONENT_ERROR = 0.05
MARKER = "validation.json"


@dataclass(frozen=True)
class RunSpec:
    """One run of the validation: a name and everything ``comparison.run`` needs."""

    name: str
    engine: str
    width: int
    grains: int
    events: int
    seed: int
    options: dict[str, Any] = field(default_factory=dict)
    snapshot_every: int | None = None

    def command(self, root: Path | str = ".") -> str:
        """The ``avalanches run`` command of this run, its output under ``root/runs``."""
        parts = [f"avalanches run --engine {self.engine} --width {self.width}",
                 f"--grains {self.grains} --events {self.events} --seed {self.seed}"]
        parts += [f"--{k.replace('_', '-')} {v}" for k, v in sorted(self.options.items())]
        if self.snapshot_every:
            parts.append(f"--snapshot-every {self.snapshot_every}")
        parts.append(f"--out {Path(root) / 'runs' / self.name}")
        return " ".join(parts)


@dataclass(frozen=True)
class Plan:
    """The runs of one validation, by role."""

    label: str
    main: dict[str, RunSpec]              # role -> run (discs, walls, lattice A/B, reference)
    choices: list[tuple[str, str, RunSpec]]  # (choice, value, run) for the dynamics table
    scaling: list[RunSpec]                # one engine at several widths
    #: role -> the same run at other seeds (the main run first), for the roles whose
    #: steady state the report gives as a mean over seeds
    replicas: dict[str, list[RunSpec]] = field(default_factory=dict)
    initial_width: int = 80
    initial_seeds: int = 10
    figure1: tuple[int, int, int] = (30, 340, 200)  # width, grains, avalanches before the picture

    def seeds_of(self, role: str) -> list[RunSpec]:
        """The runs of ``role`` at every seed of the plan (only the main run if none)."""
        return self.replicas.get(role, [self.main[role]])

    def runs(self) -> list[RunSpec]:
        unique: dict[str, RunSpec] = {}
        seeds = [spec for group in self.replicas.values() for spec in group]
        for spec in [*self.main.values(), *seeds, *(c[2] for c in self.choices), *self.scaling]:
            unique[spec.name] = spec
        return list(unique.values())


def _disc(name, width, grains, events, seed=1, **options) -> RunSpec:
    return RunSpec(name, "pseudo", width, grains, events, seed, options, events // 3)


def _lattice(name, model, width, events, seed=1) -> RunSpec:
    grains = int(0.9 * width * width)
    return RunSpec(name, f"lattice-{model}", width, grains, events, seed, {}, events // 3)


def _reference(name, size, friction=None) -> RunSpec:
    width, grains, events = size
    options = {} if friction is None else {"friction": friction}
    return RunSpec(name, "reference", width, grains, events, 1, options, events)


def _plan(label: str, disc: tuple[int, int, int], lattice: tuple[int, int],
          reference: tuple[int, int, int], scaling_widths: tuple[int, ...],
          scaling_events: int, seeds: tuple[int, ...] = (1, 2)) -> Plan:
    width, grains, events = disc
    base = _disc("discs", width, grains, events)
    walls = _disc("discs-walls", width, grains, events, boundary="walls")
    ref_width, ref_grains, ref_events = reference
    main = {
        "discs": base,
        "discs-walls": walls,
        "lattice-a": _lattice("lattice-a", "a", *lattice),
        "lattice-b": _lattice("lattice-b", "b", *lattice),
        "reference": _reference("reference", reference),
        "discs-walls-reference-size": _disc("discs-walls-small", ref_width, ref_grains,
                                            max(ref_events, 300), boundary="walls"),
    }
    choices = [
        ("delta", "0.05", _disc("discs-delta-0.05", width, grains, events, delta=0.05)),
        ("delta", "0.1 (default)", base),
        ("delta", "0.2", _disc("discs-delta-0.2", width, grains, events, delta=0.2)),
        ("update order", "random (default)", base),
        ("update order", "sweep", _disc("discs-sweep", width, grains, events,
                                        update_order="sweep")),
        ("boundary", "periodic (default)", base),
        ("boundary", "walls", walls),
        ("support gap", "exact contact (default)", base),
        ("support gap", "0.01", _disc("discs-gap-0.01", width, grains, events, support_gap=0.01)),
        ("support gap", "0.05", _disc("discs-gap-0.05", width, grains, events, support_gap=0.05)),
        ("reference friction", "0.1", _reference("reference-mu-0.1", reference, 0.1)),
        ("reference friction", "0.5 (default)", main["reference"]),
        ("reference friction", "1.0", _reference("reference-mu-1.0", reference, 1.0)),
    ]
    scaling = [_lattice(f"lattice-a-L{w}", "a", w, scaling_events) for w in scaling_widths]
    # The main run is seed 1; the others of each role are the same run at other seeds.
    replicas = {
        "discs": [base, *(_disc(f"discs-seed-{s}", width, grains, events, seed=s)
                          for s in seeds if s != 1)],
        "lattice-a": [main["lattice-a"], *(_lattice(f"lattice-a-seed-{s}", "a", *lattice, seed=s)
                                           for s in seeds if s != 1)],
        "lattice-b": [main["lattice-b"], *(_lattice(f"lattice-b-seed-{s}", "b", *lattice, seed=s)
                                           for s in seeds if s != 1)],
    }
    return Plan(label, main, choices, scaling, replicas)


#: ``quick`` finishes in a few minutes on 2 cores; ``full`` is the larger study the
#: checked-in report comes from (see its header for the exact command).
PLANS: dict[str, Callable[[], Plan]] = {
    "quick": lambda: _plan("quick", (30, 600, 1500), (32, 4000), (10, 60, 40), (16, 24, 32),
                           3000, seeds=(1, 2, 3)),
    "full": lambda: _plan("full", (40, 1070, 4000), (64, 20000), (12, 80, 150),
                          (24, 32, 48, 64), 10000, seeds=(1, 2, 3, 4, 5)),
}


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


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise ValueError(f"{out} holds something other than a validation report; "
                         "choose an empty or new folder")


def validate(out: str | Path = "reports/validation", *, quick: bool = False, jobs: int = 1,
             plan: Plan | None = None, progress: bool | None = None,
             paper_scale: list[str] | None = None) -> Path:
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
    """
    out = Path(out)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    _check_out(out)
    pooled = []
    if paper_scale:
        from comparison.report.distributions import group_by_model, pool_runs

        # Read and checked before anything is written.
        pooled = [pool_runs(group) for group in group_by_model(list(paper_scale))]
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
    _say("measuring and drawing the report")
    from comparison.report.sections import write_report

    write_report(out, plan, command=_validate_command(plan.label, paper_scale),
                 paper_scale=pooled)
    _say(f"report: {out / 'report.md'}")
    return out / "report.md"


def paper_scale_folders(paper_scale: list[str] | None) -> dict[str, str]:
    """Each paper-scale run folder -> where the report's commands put it, ``paper-scale/NAME``.

    ``NAME`` is the folder's own name, so that the report does not depend on where
    the runs were kept on the machine that made it.  Folders that share a name are
    numbered ``NAME-1``, ``NAME-2``, ... in the order of their full paths, the same
    whatever order they are given in.
    """
    paths = [str(path) for path in paper_scale or []]
    by_name: dict[str, list[str]] = {}
    for path in sorted(set(paths)):
        by_name.setdefault(Path(path).name or "run", []).append(path)
    folders = {}
    for name, group in by_name.items():
        for index, path in enumerate(group, 1):
            folders[path] = f"paper-scale/{name}" if len(group) == 1 else \
                f"paper-scale/{name}-{index}"
    return {path: folders[path] for path in paths}


def _validate_command(label: str, paper_scale: list[str] | None = None) -> str:
    """The command that remakes the report from the report's own folder."""
    command = f"avalanches validate{' --quick' if label == 'quick' else ''} --out ."
    if paper_scale:
        command += " --paper-scale " + " ".join(paper_scale_folders(paper_scale).values())
    return command


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def verdict(measured: float | None, error: float | None, paper: float,
            paper_error: float) -> str:
    """``agrees`` within two combined standard errors, else by how much it differs.

    Without an error of the measurement there is no verdict, only the difference:
    ``no error measured (difference +0.003)``.
    """
    if measured is None or not math.isfinite(measured):
        return "not measured"
    difference = measured - paper
    if error is None or not math.isfinite(error):
        return f"no error measured (difference {difference:+.3g})"
    combined = math.hypot(error, paper_error)
    if abs(difference) <= 2 * combined:
        return "agrees"
    sigmas = abs(difference) / combined if combined > 0 else math.inf
    return f"differs by {difference:+.3g} ({sigmas:.1f} sigma)"


def load_series(run_dir: Path) -> np.ndarray:
    return read_events(run_dir / "avalanches.parquet")["packing_fraction"].to_numpy()


def last_snapshot(run_dir: Path):
    return read_snapshot(max((run_dir / "snapshots").glob("event-*.npz")))


def first_snapshot(run_dir: Path):
    return read_snapshot(min((run_dir / "snapshots").glob("event-*.npz")))


def today() -> str:
    return _dt.date.today().isoformat()
