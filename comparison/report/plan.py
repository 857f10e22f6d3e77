"""The validation plan: which runs ``avalanches validate`` makes, and how to read them back.

A :class:`Plan` names its runs by role (the main disc run, walls, lattice A and B,
the rigid-body references (pymunk and LAMMPS, walled, at one small size), the LAMMPS
DEM beside the disc pseudo-dynamics at one periodic size, the dynamics choices, the
finite-size scaling widths, the seeds);
:data:`PLANS` holds the ``quick`` and ``full`` plans.  The readers of a run
directory used by the report live here too, so that the module that runs the
plan (:mod:`comparison.report.validate`) and the one that writes the report
(:mod:`comparison.report.sections`) both import this one and not each other.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from comparison.paper import FIG1_GRAINS, FIG1_WIDTH, INITIAL_PACKING_WIDTH
from comparison.runs.io import read_events, read_snapshot

__all__ = ["PLANS", "ComparePlan", "Plan", "RunSpec", "first_snapshot", "last_snapshot", "load_series",
           "paper_scale_folders", "today"]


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
        from comparison.runs.driver import run_command

        return run_command(engine=self.engine, width=self.width, grains=self.grains,
                           events=self.events, seed=self.seed, options=self.options,
                           snapshot_every=self.snapshot_every,
                           out=Path(root) / "runs" / self.name)


@dataclass(frozen=True)
class ComparePlan:
    """The event-by-event comparison of a validation (``avalanches compare`` from deposits).

    ``removals`` per start, from ``starts`` deposits of ``deposit_engine`` with seeds
    ``seed``, ``seed + 1``, ...: a start has only about ``L / 2R`` floor grains.
    """

    name: str
    engines: tuple[str, ...]
    width: int
    grains: int
    boundary: str
    removals: int
    starts: int
    seed: int = 1
    deposit_engine: str = "pseudo"
    threshold: float = 0.1

    def command(self, out: Path | str | None = None) -> str:
        """The ``avalanches compare`` command run from the report's folder (output in
        ``compare/NAME`` unless ``out`` is given; ``compare.json`` records it with the
        folder's name only), in the order the command itself records its words."""
        return " ".join([
            "avalanches compare --engines", ",".join(self.engines),
            f"--grains {self.grains} --deposit-engine {self.deposit_engine}",
            f"--starts {self.starts} --width {self.width} --boundary {self.boundary}",
            f"--seed {self.seed} --removals {self.removals}",
            f"--threshold {self.threshold:g} --out "
            f"{Path('compare') / self.name if out is None else out}"])

    @property
    def total_removals(self) -> int:
        return self.removals * self.starts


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
    initial_width: int = INITIAL_PACKING_WIDTH
    initial_seeds: int = 10
    #: width, grains (the paper's Fig. 1), avalanches before the picture
    figure1: tuple[int, int, int] = (FIG1_WIDTH, FIG1_GRAINS, 200)
    #: the event-by-event comparison of the engines from common starts, if any
    compare: ComparePlan | None = None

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


def _lammps(name, size, **options) -> RunSpec:
    width, grains, events = size
    return RunSpec(name, "lammps", width, grains, events, 1, options, events)


def _plan(label: str, disc: tuple[int, int, int], lattice: tuple[int, int],
          reference: tuple[int, int, int], scaling_widths: tuple[int, ...],
          scaling_events: int, seeds: tuple[int, ...] = (1, 2),
          dem: tuple[int, int, int] | None = None,
          compare: tuple[int, int, int, int] | None = None) -> Plan:
    """The plan of ``label``: sizes are (L, N, events), lattice (L, events).

    ``reference`` is the size of the walled rigid-body runs (pymunk, and LAMMPS
    beside it with the same sequential pour); ``dem``, if given, the periodic size
    at which the LAMMPS DEM (default physics, mu = 0.5) and the disc pseudo-dynamics
    run side by side (roles ``dem`` and ``dem-discs``); ``compare``, if given, the
    (L, N, removals per start, starts) of the walled event-by-event comparison of the
    pseudo-dynamics, pymunk and LAMMPS from pseudo-dynamics deposits.
    """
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
        "reference-lammps": _lammps("lammps-walls", reference, boundary="walls",
                                    pour="sequential"),
    }
    if dem is not None:
        dem_width, dem_grains, dem_events = dem
        main["dem"] = _lammps("lammps", dem)
        main["dem-discs"] = RunSpec("discs-dem-size", "pseudo", dem_width, dem_grains,
                                    dem_events, 1, {}, dem_events)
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
    compared = None
    if compare is not None:
        compare_width, compare_grains, removals, starts = compare
        compared = ComparePlan("compare", ("pseudo", "pymunk", "lammps"), compare_width,
                               compare_grains, "walls", removals, starts)
    return Plan(label, main, choices, scaling, replicas, compare=compared)


#: ``quick`` finishes in a few minutes on 2 cores; ``full`` is the larger study the
#: checked-in report comes from (see its header for the exact command).  The DEM runs
#: cost most: LAMMPS at its default physics makes about 1.2 avalanches per CPU-second
#: at N = 300 and 0.4 at N = 1000 (``avalanches bench``, the undermined disc
#: re-deposited in its notch), so full's 300 events at N = 1000 take about 13
#: CPU-minutes with the pour.  The DEM
#: widths hold no whole number of diameters d = 2R (22 cells = 15.56 d, 52 = 36.77 d),
#: so that hexagonal rows cannot close up around the periodic bin exactly.
PLANS: dict[str, Callable[[], Plan]] = {
    "quick": lambda: _plan("quick", (30, 600, 1500), (32, 4000), (10, 60, 40), (16, 24, 32),
                           3000, seeds=(1, 2, 3), dem=(22, 300, 40), compare=(12, 60, 5, 2)),
    "full": lambda: _plan("full", (40, 1070, 4000), (64, 20000), (12, 80, 150),
                          (24, 32, 48, 64), 10000, seeds=(1, 2, 3, 4, 5), dem=(52, 1000, 300),
                          compare=(12, 80, 5, 12)),
}


def paper_scale_folders(paper_scale: list[str] | None) -> dict[str, str]:
    """Each paper-scale run folder -> where the report's commands put it, ``paper-scale/NAME``.

    ``NAME`` is the folder's own name, so that the report does not depend on where
    the runs were kept on the machine that made it.  Folders that share a name are
    numbered ``NAME-1``, ``NAME-2``, ... in the order of their full paths, the same
    whatever order they are given in.

    >>> paper_scale_folders(["b/seed-1", "a/seed-1", "c/seed-2"])
    {'b/seed-1': 'paper-scale/seed-1-2', 'a/seed-1': 'paper-scale/seed-1-1', 'c/seed-2': 'paper-scale/seed-2'}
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


def load_series(run_dir: Path) -> np.ndarray:
    return read_events(run_dir / "avalanches.parquet")["packing_fraction"].to_numpy()


def last_snapshot(run_dir: Path):
    return read_snapshot(max((run_dir / "snapshots").glob("event-*.npz")))


def first_snapshot(run_dir: Path):
    return read_snapshot(min((run_dir / "snapshots").glob("event-*.npz")))


def today() -> str:
    return _dt.date.today().isoformat()
