"""The LAMMPS bench's interleaved timing: every variant in every round, each going on from
where its last round left it."""

from __future__ import annotations

import pytest

from comparison.bench.lammps import _interleaved


def test_rounds_take_every_variant_in_turn_and_split_the_events():
    calls = []

    def timer(state, count):
        calls.append((state, count))
        return 0.5 * count, 100 * count, state + str(count)

    totals = _interleaved({"a": (timer, "A"), "b": (timer, "B")}, 10)
    # Four rounds of 3, 3, 2 and 2 avalanches, a then b in each, each from where its
    # variant's last round ended.
    assert calls == [("A", 3), ("B", 3), ("A3", 3), ("B3", 3),
                     ("A33", 2), ("B33", 2), ("A332", 2), ("B332", 2)]
    assert totals == {"a": (5.0, 1000), "b": (5.0, 1000)}


def test_fewer_events_than_rounds_time_one_avalanche_a_round():
    calls = []

    def timer(state, count):
        calls.append(count)
        return 1.0, 1, state

    assert _interleaved({"a": (timer, None)}, 2) == {"a": (2.0, 2)}
    assert calls == [1, 1]


def test_a_variant_s_setting_holds_while_it_is_timed_and_is_restored_after(monkeypatch):
    import types

    import comparison.bench.lammps as bench

    module = types.SimpleNamespace(FLAG=True)
    seen = []

    def fake(state, count):
        seen.append((module.FLAG, count))
        if state == "fail":
            raise RuntimeError("a bench that fails")
        return 1.0, 1, state

    monkeypatch.setattr(bench, "_time_lammps", fake)
    timer = bench._timed_with(module, "FLAG", False)
    assert timer("s", 1) == (1.0, 1, "s")
    with pytest.raises(RuntimeError, match="a bench that fails"):
        timer("fail", 2)
    assert seen == [(False, 1), (False, 2)]
    assert module.FLAG is True
