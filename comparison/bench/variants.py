"""A changed avalanche kernel timed against the one in use: ``avalanches bench --variant``.

For speed work on the kernels.  A variant is a Python file, as a rule a copy of
``pseudo/_disc_kernels.py`` (engine ``pseudo``) or ``pseudo/_lattice_kernels.py``
(``lattice-a``, ``lattice-b``) with a change.  Its ``relax`` (the disc avalanche kernel,
:attr:`pseudo.discs.DiscPile._relax`) or its ``avalanche_batch`` (the lattice's,
:attr:`pseudo.lattice.LatticePile._avalanche_batch`) takes the place of the kernel's in a
pile, and the same steady events are made by the kernel and by every variant in
alternated rounds within one process, so that a change of the machine's load falls on all
of them.  Reported per kernel: moves per CPU second summed over the rounds, the ratio to
the kernel in use, and whether it made the same bits (a digest of every event's size and
of the final pile: a kernel meant to keep the bits must give the kernel's digest).

The steady piles have the sizes of ``avalanches bench`` (discs: N = 10^4, L = 140 after
2000 avalanches, about a minute; lattice: N = 10^4, L = 105 after 2 N avalanches), or
smaller with ``quick``.  Differences of a few per cent are within the noise of a shared
machine: an unchanged copy of the kernel module, timed beside the variant, shows how much.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from comparison.bench import discs as disc_bench
from comparison.bench import lattice as lattice_bench
from engine_api import InputError
from pseudo.discs import DiscPile
from pseudo.lattice import LatticePile

__all__ = ["DISC_SIZES", "ENGINES", "LATTICE_SIZES", "compare_variants", "format_variants",
           "load_variant"]

#: The engines a variant can be timed on, and the kernel function a variant must define.
ENGINES = {"pseudo": "relax", "lattice-a": "avalanche_batch", "lattice-b": "avalanche_batch"}

def load_variant(path: str | Path, engine: str) -> Any:
    """The module of the file ``path``, checked to define the kernel ``engine`` runs.

    Raises :class:`engine_api.InputError` for a path that is not a Python file or a module
    without that kernel; an error inside the file is the variant's and keeps its traceback.
    """
    if engine not in ENGINES:
        raise InputError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    path = Path(path)
    if not path.is_file() or path.suffix != ".py":
        raise InputError(f"--variant {path} is not a Python file")
    # Registered under a name fixed by the file: Numba's disk cache of a kernel compiled
    # with cache=True (as in a plain copy of a kernel module) names its module, and
    # another process loading the cached kernel imports it by that name.
    name = "_avalanche_kernel_variant_" + hashlib.sha1(
        str(path.resolve()).encode()).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py file always has one
        raise InputError(f"--variant {path} cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    kernel = ENGINES[engine]
    if not callable(getattr(module, kernel, None)):
        raise InputError(f"--variant {path} defines no {kernel}, which the {engine} engine "
                         f"runs (a variant is a changed copy of the engine's kernel module)")
    return module


#: The sizes of ``avalanches bench``'s steady piles, and its quick ones:
#: (grains, width, warm-up avalanches, events per round).
DISC_SIZES = {False: (10_000, 140, 2_000, 15), True: (600, 30, 600, 200)}
LATTICE_SIZES = {False: (10_000, 105, 20_000, 20_000), True: (600, 26, 1_200, 2_000)}


def _steady_pile(engine: str, grains: int, width: int, warm_up: int) -> dict[str, np.ndarray]:
    """The checkpoint of a pile of ``engine`` after ``warm_up`` avalanches on a fresh
    deposit, made as the bench makes its steady piles."""
    if engine == "pseudo":
        return disc_bench._steady_pile(grains, width, warm_up).checkpoint()
    return lattice_bench._steady_state(engine[-1].upper(), grains, width, 1, warm_up)


def _disc_round(pile_class: type, checkpoint: dict, events: int) -> tuple[float, int, str]:
    pile = pile_class.from_checkpoint(checkpoint)
    sizes = np.zeros(events, dtype=np.int64)
    cpu = time.process_time()
    for row in range(events):
        sizes[row] = pile.avalanche().size
    cpu = time.process_time() - cpu
    final = pile.checkpoint()
    digest = hashlib.sha1(sizes.tobytes() + final["x"].tobytes() + final["y"].tobytes())
    return cpu, int(sizes.sum()), digest.hexdigest()


def _lattice_round(pile_class: type, checkpoint: dict, events: int) -> tuple[float, int, str]:
    pile = pile_class.from_checkpoint(checkpoint)
    cpu = time.process_time()
    table = pile.avalanches(events, surface_and_band=True)
    cpu = time.process_time() - cpu
    digest = hashlib.sha1()
    for name in sorted(table):
        digest.update(table[name].tobytes())
    final = pile.checkpoint()
    digest.update(final["x"].tobytes() + final["y"].tobytes())
    return cpu, int(table["size"].sum()), digest.hexdigest()


def compare_variants(paths: list[str | Path], engine: str = "pseudo", *, quick: bool = False,
                     rounds: int = 3, sizes: tuple[int, int, int, int] | None = None,
                     progress: Callable[[str], None] | None = None) -> list[dict]:
    """Time the kernel in use and each variant in ``paths`` on the same steady events.

    ``sizes`` is ``(grains, width, warm_up, events)``: the steady pile (``warm_up``
    avalanches on a fresh deposit) and the events of each round; by default those of
    :data:`DISC_SIZES` or :data:`LATTICE_SIZES` (``quick`` picks the smaller).
    ``progress``, if given, is called with a line as each stage starts (the steady pile
    at N = 10^4 takes about a minute, each variant's compilation some seconds).

    Returns one row per kernel (the kernel in use first): ``name``, ``value`` (moves per
    CPU second over all rounds), ``unit``, ``ratio`` (to the kernel in use),
    ``same_bits`` (its digest is the kernel's), ``digest`` and the sizes.
    """
    modules = {str(path): load_variant(path, engine) for path in paths}
    if sizes is None:
        sizes = (DISC_SIZES if engine == "pseudo" else LATTICE_SIZES)[quick]
    grains, width, warm_up, events = sizes
    if engine == "pseudo":
        classes = {"kernel": DiscPile, **{
            path: type("VariantDiscPile", (DiscPile,), {"_relax": staticmethod(module.relax)})
            for path, module in modules.items()}}
        timed = _disc_round
    else:
        classes = {"kernel": LatticePile, **{
            path: type("VariantLatticePile", (LatticePile,),
                       {"_avalanche_batch": staticmethod(module.avalanche_batch)})
            for path, module in modules.items()}}
        timed = _lattice_round
    say = progress or (lambda _line: None)
    say(f"steady pile: {engine} N={grains} L={width}, {warm_up} avalanches")
    steady = _steady_pile(engine, grains, width, warm_up)
    for label, pile_class in classes.items():  # compile (or load) each kernel before timing
        say(f"compiling {label}")
        timed(pile_class, steady, 2)
    seconds = dict.fromkeys(classes, 0.0)
    moves = dict.fromkeys(classes, 0)
    digests: dict[str, str] = {}
    for done in range(rounds):
        say(f"round {done + 1} of {rounds}")
        for label, pile_class in classes.items():
            cpu, made, digest = timed(pile_class, steady, events)
            seconds[label] += cpu
            moves[label] += made
            digests[label] = digest
    rate = {label: moves[label] / seconds[label] for label in classes}
    return [{"name": label, "value": rate[label], "unit": "moves/s (cpu)",
             "ratio": rate[label] / rate["kernel"],
             "same_bits": digests[label] == digests["kernel"], "digest": digests[label],
             "moves": moves[label], "seconds": seconds[label], "engine": engine,
             "grains": grains, "width": width, "warm_up": warm_up,
             "events_per_round": events, "rounds": rounds,
             "clock": "process CPU time, summed over alternated rounds"}
            for label in classes]


def format_variants(rows: list[dict]) -> str:
    """The rows of :func:`compare_variants` as a table."""
    first = rows[0]
    lines = [f"{first['engine']} N={first['grains']} L={first['width']} steady, "
             f"{first['rounds']} alternated rounds of {first['events_per_round']} events"]
    width = max(len(row["name"]) for row in rows)
    for row in rows:
        bits = "same bits" if row["same_bits"] else "OTHER BITS"
        lines.append(f"{row['name']:<{width}}  {row['value']:>11.4g} {row['unit']}  "
                     f"{row['ratio']:6.3f}x  {bits}")
    return "\n".join(lines)
