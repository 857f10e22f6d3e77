"""Speed of the LAMMPS reference beside pymunk and the pseudo-dynamics, as ratios.

Each size pours a periodic LAMMPS pile with ``pour="rain"`` in about 15
batches (the pour is set-up, not what is timed), then times ``events``
avalanches in CPU seconds (this process, the LAMMPS fork server and the worker processes
forked from it; the machine is shared, so wall time would measure the other jobs): undermining,
relaxation to rest, re-deposition and its relaxation, all included, with the
default physics (Hookean, k_n = 3e4 mg/d,
mu = 0.5, ``time_step = t_c / 25``, rest speed 0.01).  In the same invocation the disc
pseudo-dynamics (periodic, same N and L) and, up to ``_PYMUNK_MAX_GRAINS``,
the pymunk reference (walls, its only boundary, same N and L) are timed the
same way, and the ratios of avalanches per second are reported: on a shared
machine only ratios measured in one run mean something.  The same avalanches are
also timed from the same checkpoint, in rounds that take every variant in turn on its
next avalanches (:func:`_interleaved`), with one LAMMPS ``run`` per rest check
(``reference.lammps.HALT_BETWEEN_CHECKS`` off, the code before the halt between
checks; the events are bit for bit the same), for the speed-up that gives, and
with the undermined disc released above its first contact and left to roll
(``redeposit="release"``) instead of in its notch: other events, as many, from
the same poured pile, for the speed-up of the notch re-deposition; and with every
worker started as a fresh interpreter instead of forked from the fork server
(``reference._lammps.FORK_SERVER`` off; the same events), for the speed-up of the fork.

The same number of avalanches is also timed at the physics the reference's speed aim was
set at (``AIM_PHYSICS``: k_n = 1e4 mg/d, rest speed 0.05), from a pile poured at that
physics, so that the code is measured against the aim on the aim's terms beside the
defaults (which cost more steps for a smaller overlap at mu = 0.1 and a stricter rest).

Widths follow ``L = 1.65 sqrt(N)`` cells (L = 52 at N = 1000): the pile is
about as tall as it is wide, as in the paper's pictures.
"""

from __future__ import annotations

import json
import math
import resource
import sys
import time
from typing import Any

__all__ = ["benchmarks"]

_FULL_SIZES = (300, 1000, 3000)
_QUICK_SIZES = (100, 300)
_SEED = 20261215
#: pymunk's pour at N = 3000 takes many minutes; beyond this N it is skipped.
_PYMUNK_MAX_GRAINS = 1000
#: The physics of the speed aim of the LAMMPS reference (1.3 avalanches per second at
#: N = 1000): its softer contacts and looser rest test than the defaults.
AIM_PHYSICS = {"stiffness": 1.0e4, "rest_speed": 0.05}
#: Rounds of the interleaved LAMMPS timings (:func:`_interleaved`).
_ROUNDS = 4
#: Pseudo-dynamics avalanches timed per size (they take milliseconds).
_DISC_EVENTS = 200


def _width(grains: int) -> int:
    return round(1.65 * math.sqrt(grains))


def _rain_batch(grains: int) -> int:
    return max(1, grains // 15)


def _cpu_seconds() -> float:
    """CPU time of this process, of its ended children, and of the LAMMPS fork server
    with the workers that ended in it (:func:`reference._lammps.worker_cpu_seconds`)."""
    from reference._lammps import worker_cpu_seconds

    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
            + worker_cpu_seconds())


def _time_avalanches(pile: Any, events: int) -> tuple[float, int]:
    steps_before = getattr(pile, "steps_total", 0)
    start = time.process_time()
    for _ in range(events):
        pile.avalanche()
    return time.process_time() - start, getattr(pile, "steps_total", 0) - steps_before


def _time_lammps(state: dict[str, Any], events: int) -> tuple[float, int, dict[str, Any]]:
    """CPU seconds and steps of ``events`` LAMMPS avalanches from checkpoint ``state``,
    and the checkpoint after them.

    The workers run in processes of their own, one per avalanche (the pile goes
    through a restart after each), so their CPU time is counted as they end: from
    before the pile is restored to after it is closed.  That includes reading the
    restart in the first worker and starting each spare worker, real costs of the
    reference; not the wall time, which on a shared machine measures the others.
    """
    from reference.lammps import LammpsPile

    start = _cpu_seconds()
    pile = LammpsPile.from_checkpoint(state)
    try:
        steps_before = pile.steps_total
        for _ in range(events):
            pile.avalanche()
        steps = pile.steps_total - steps_before
        after = pile.checkpoint()  # the restart of the last cycle: nothing is computed
    finally:
        pile.close()
    return _cpu_seconds() - start, steps, after


def _interleaved(variants: dict[str, tuple[Any, dict[str, Any]]],
                 events: int) -> dict[str, tuple[float, int]]:
    """CPU seconds and steps of each variant's ``events`` avalanches, taken in rounds.

    ``variants`` maps a name to ``(timer, checkpoint)``, ``timer(checkpoint, count)``
    returning ``(seconds, steps, checkpoint after)`` of ``count`` avalanches.  Each round
    times every variant in turn on its next avalanches (from where its last round left
    it), so that a change of the machine's load during the bench falls on every variant
    alike: timed one after the other in whole, the ratios moved by 2x between runs on
    this shared machine.
    """
    rounds = max(1, min(_ROUNDS, events))
    totals = {name: [0.0, 0] for name in variants}
    states = {name: state for name, (_, state) in variants.items()}
    for round_index in range(rounds):
        count = events // rounds + (1 if round_index < events % rounds else 0)
        for name, (timer, _) in variants.items():
            seconds, steps, states[name] = timer(states[name], count)
            totals[name][0] += seconds
            totals[name][1] += steps
    return {name: (seconds, steps) for name, (seconds, steps) in totals.items()}


def _timed_with(module: Any, attribute: str, value: Any):
    """:func:`_time_lammps` with ``module.attribute`` set to ``value`` while it runs."""

    def timer(state: dict[str, Any], count: int):
        saved = getattr(module, attribute)
        setattr(module, attribute, value)
        try:
            return _time_lammps(state, count)
        finally:
            setattr(module, attribute, saved)

    return timer


def _with_redeposit(state: dict[str, Any], redeposit: str) -> dict[str, Any]:
    """A LAMMPS checkpoint whose pile re-deposits by ``redeposit`` from then on."""
    import numpy as np

    parameters = json.loads(str(np.asarray(state["parameters"])[()]))
    parameters["redeposit"] = redeposit
    return {**state, "parameters": np.array(json.dumps(parameters, sort_keys=True))}


def _measure(grains: int, events: int, pymunk_events: int) -> list[dict[str, Any]]:
    import reference._lammps
    import reference.lammps
    from pseudo.discs import DiscPile
    from reference.lammps import LammpsPile
    from reference.pile import RigidPile

    width = _width(grains)
    batch = _rain_batch(grains)
    start = _cpu_seconds()
    with LammpsPile.deposit(grains=grains, width=width, rng=_SEED, pour="rain",
                            rain_batch=batch) as pile:
        poured = pile.checkpoint()
    deposit_seconds = _cpu_seconds() - start
    with LammpsPile.deposit(grains=grains, width=width, rng=_SEED, pour="rain",
                            rain_batch=batch, **AIM_PHYSICS) as pile:
        aim_poured = pile.checkpoint()
    timed = _interleaved({
        "default": (_time_lammps, poured),
        "per_check": (_timed_with(reference.lammps, "HALT_BETWEEN_CHECKS", False), poured),
        "release": (_time_lammps, _with_redeposit(poured, "release")),
        "fresh": (_timed_with(reference._lammps, "FORK_SERVER", False), poured),
        "aim": (_time_lammps, aim_poured),
    }, events)
    seconds, steps = timed["default"]
    lammps_rate = events / seconds
    per_check_seconds, _ = timed["per_check"]
    release_seconds, release_steps = timed["release"]
    fresh_seconds, _ = timed["fresh"]
    aim_seconds, aim_steps = timed["aim"]
    details = {"grains": grains, "width": width, "events": events, "seed": _SEED,
               "pour": "rain", "rain_batch": batch, "time": "CPU seconds"}
    results = [
        {"name": f"lammps avalanches per CPU-second, N={grains}", "value": lammps_rate,
         "unit": "avalanches/s", "engine": "lammps", "seconds": seconds, "steps": steps,
         "deposit_seconds": deposit_seconds, **details},
        {"name": f"lammps speed-up of running between checks inside LAMMPS, N={grains}",
         "value": per_check_seconds / seconds, "unit": "ratio", "engine": "lammps",
         "seconds": seconds, "per_check_seconds": per_check_seconds, **details},
        {"name": f"lammps speed-up of the notch re-deposition over release, N={grains}",
         "value": release_seconds / seconds, "unit": "ratio", "engine": "lammps",
         "seconds": seconds, "release_seconds": release_seconds, "steps": steps,
         "release_steps": release_steps, **details},
        {"name": f"lammps speed-up of forking the workers from a server, N={grains}",
         "value": fresh_seconds / seconds, "unit": "ratio", "engine": "lammps",
         "seconds": seconds, "fresh_interpreter_seconds": fresh_seconds, **details},
        {"name": f"lammps avalanches per CPU-second at the aim's physics "
                 f"(k_n 1e4, rest speed 0.05), N={grains}",
         "value": events / aim_seconds, "unit": "avalanches/s", "engine": "lammps",
         "seconds": aim_seconds, "steps": aim_steps, "physics": AIM_PHYSICS,
         "over_default": seconds / aim_seconds, **details},
        {"name": f"lammps microseconds per disc-step, N={grains}",
         "value": 1e6 * seconds / (steps * grains), "unit": "us", "engine": "lammps",
         "seconds": seconds, "steps": steps, **details},
    ]
    disc = DiscPile.deposit(grains=grains, width=width, rng=_SEED, boundary="periodic")
    disc_seconds, _ = _time_avalanches(disc, _DISC_EVENTS)
    results.append({"name": f"pseudo over lammps avalanches per second, N={grains}",
                    "value": (_DISC_EVENTS / disc_seconds) / lammps_rate, "unit": "ratio",
                    "engine": "pseudo", "pseudo_events": _DISC_EVENTS,
                    "pseudo_avalanches_per_second": _DISC_EVENTS / disc_seconds, **details})
    if grains <= _PYMUNK_MAX_GRAINS:
        rigid = RigidPile.deposit(grains=grains, width=float(width), rng=_SEED, pour="rain",
                                  rain_batch=batch)
        rigid_seconds, _ = _time_avalanches(rigid, pymunk_events)
        results.append({"name": f"lammps over pymunk avalanches per second, N={grains}",
                        "value": lammps_rate / (pymunk_events / rigid_seconds),
                        "unit": "ratio", "engine": "pymunk", "pymunk_events": pymunk_events,
                        "pymunk_avalanches_per_second": pymunk_events / rigid_seconds,
                        "pymunk_boundary": "walls", **details})
    return results


def benchmarks(quick: bool = False) -> list[dict[str, Any]]:
    """Avalanches per second of the LAMMPS reference and its ratios to the others.

    Parameters
    ----------
    quick : bool
        N = 100 and 300 with 2 avalanches each (a smoke run); otherwise
        N = 300, 1000, 3000 with 10, 8, 4 LAMMPS avalanches and 3 pymunk
        avalanches (about ten minutes on one loaded core, mostly the pours).

    Returns
    -------
    list of dict
        Per size: LAMMPS avalanches per second, microseconds per disc-step,
        the pseudo-dynamics over LAMMPS ratio and (N <= 1000) the LAMMPS over
        pymunk ratio, each with ``name``, ``value``, ``unit`` and details.
    """
    from pseudo.discs import DiscPile

    DiscPile.deposit(grains=50, width=10, rng=0).avalanche()  # compile first
    results: list[dict[str, Any]] = []
    if quick:
        for grains in _QUICK_SIZES:
            results.extend(_measure(grains, 2, 2))
        return results
    for grains, events in zip(_FULL_SIZES, (10, 8, 4), strict=True):
        results.extend(_measure(grains, events, 3))
    return results


if __name__ == "__main__":
    print(json.dumps(benchmarks(quick="--quick" in sys.argv[1:]), indent=2))
