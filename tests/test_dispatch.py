"""Once compiled, no kernel call of a run goes through Numba's slow dispatch.

Numba's compiled dispatcher matches a call's argument types to a compiled kernel.  A call
it cannot match (seen: ``deposit_one`` called with its default ``max_steps`` left out)
falls back to ``Dispatcher._compile_for_args``, which types every argument in Python and
reloads the kernel from its disk cache: 170 us a call against 7 us, a third of the
event time of a disc run at N = 453.  After the first events of a process every call
must take the compiled path.
"""

from __future__ import annotations

import pytest
from numba.core import dispatcher

import comparison


@pytest.fixture
def slow_dispatches(monkeypatch):
    """The kernels called through the slow path from now on (by qualified name)."""
    calls: list[str] = []
    original = dispatcher.Dispatcher._compile_for_args

    def counting(self, *args, **kwargs):
        calls.append(f"{self.py_func.__module__}.{self.py_func.__qualname__}")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(dispatcher.Dispatcher, "_compile_for_args", counting)
    return calls


@pytest.mark.parametrize(("engine", "options"), [
    ("pseudo", {}),
    ("pseudo", {"roll": "until-contact"}),
    ("pseudo", {"update_order": "synchronous"}),
    ("pseudo", {"support_rule": "lowest", "record_path": "yes"}),
    ("pseudo", {"boundary": "walls"}),
    ("lattice-a", {}),
    ("lattice-b", {"update_order": "queue", "removal": "column"}),
])
def test_the_events_of_a_run_never_take_numbas_slow_dispatch(tmp_path, slow_dispatches,
                                                             engine, options):
    common = {"engine": engine, "width": 16, "grains": 150, "seed": 3, "progress": False,
              **options}
    comparison.run(events=3, out=tmp_path / "first", **common)  # compiles or loads
    slow_dispatches.clear()
    comparison.run(events=40, out=tmp_path / "second", **common)
    assert slow_dispatches == []
