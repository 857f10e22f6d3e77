"""The disc bench's timings: the least CPU time and the least wall time of the repeats, each
on its own (a repeat slowed by the machine's other load sets neither), and the driver's
overhead per event from the best round of each loop."""

from __future__ import annotations

import itertools
import types

import pytest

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


def _fake_loops(monkeypatch, avalanche_cpu, driver_cpu, driver_moves=500):
    """The driver bench's two loops replaced by fakes lasting the given CPU seconds in
    turn (alternated as the bench runs them), on a stand-in steady pile."""
    avalanche_times, driver_times = iter(avalanche_cpu), iter(driver_cpu)
    monkeypatch.setattr(bench, "_steady_pile",
                        lambda *_: types.SimpleNamespace(checkpoint=dict))
    monkeypatch.setattr(bench.DiscPile, "from_checkpoint", classmethod(lambda *_: None))
    monkeypatch.setattr(bench, "_time_avalanches",
                        lambda *_: {"cpu": next(avalanche_times), "moves": 500})
    monkeypatch.setattr(bench, "_driver_events",
                        lambda *_: {"cpu": next(driver_times), "moves": driver_moves})


def test_the_driver_overhead_is_the_best_driver_loop_less_the_best_avalanche_loop(monkeypatch):
    # Avalanche loops of 3, 2, 4 s, driver loops of 5, 6, 3.5 s over 100 events: the
    # bests are 2 s and 3.5 s, from different rounds; 15 ms of overhead per event.
    _fake_loops(monkeypatch, [3.0, 2.0, 4.0], [5.0, 6.0, 3.5])
    row = bench._driver_overhead(453, 40, 10, 100, 3)
    assert row["value"] == 100 / 3.5
    assert row["avalanche_microseconds_per_event"] == 1e6 * 2.0 / 100
    assert row["driver_overhead_microseconds_per_event"] == 1e6 * 1.5 / 100
    assert row["mean_size"] == 5.0


def test_the_driver_bench_refuses_loops_that_made_other_events(monkeypatch):
    _fake_loops(monkeypatch, [1.0], [2.0], driver_moves=499)
    with pytest.raises(RuntimeError, match="other events"):
        bench._driver_overhead(453, 40, 10, 100, 1)
