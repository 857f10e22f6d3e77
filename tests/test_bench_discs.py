"""The disc bench's timing of deposition: the least CPU time and the least wall time of the
repeats, each on its own (a repeat slowed by the machine's other load sets neither)."""

from __future__ import annotations

import itertools
import types

import comparison.bench.discs as bench


def test_best_of_takes_the_least_cpu_and_the_least_wall_time_of_the_repeats(monkeypatch):
    # Three repeats lasting 3, 1, 2 s of CPU and 5, 6, 4 s of wall time: the least CPU
    # time is the second repeat's, the least wall time the third's.
    cpu_clock = itertools.chain.from_iterable((start, start + length) for start, length
                                              in ((0.0, 3.0), (10.0, 1.0), (20.0, 2.0)))
    wall_clock = itertools.chain.from_iterable((start, start + length) for start, length
                                               in ((0.0, 5.0), (10.0, 6.0), (20.0, 4.0)))
    clocks = types.SimpleNamespace(process_time=lambda: next(cpu_clock),
                                   perf_counter=lambda: next(wall_clock))
    monkeypatch.setattr(bench, "time", clocks)  # the bench's clocks only, not pytest's
    calls = []
    best = bench._best_of(3, lambda: calls.append(1))
    assert len(calls) == 3
    assert best == {"cpu": 1.0, "wall": 4.0}
