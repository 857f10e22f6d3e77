"""The LAMMPS workers: forked from a server, the same numbers as fresh interpreters; the
server and its workers end with their parent; the server's CPU accounting."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import reference._lammps as workers
from reference.lammps import LammpsPile


def _gone(pid: int, timeout: float = 20.0) -> bool:
    """True once ``pid`` has ended (no process, or a zombie: an orphan whose new parent
    has not waited for it yet)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as stat:
                state = stat.read().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        if state == "Z":
            return True
        time.sleep(0.05)
    return False


def _run_pile():
    with LammpsPile.deposit(grains=40, width=9, rng=11) as pile:
        events = [(e.removed, e.size, e.lifetime) for e in (pile.avalanche() for _ in range(2))]
        snapshot = pile.snapshot()
        restart = np.asarray(pile.checkpoint()["restart"]).tobytes()
    return events, snapshot.x.tobytes() + snapshot.y.tobytes(), restart


def test_forked_workers_give_the_bits_of_fresh_interpreters(monkeypatch):
    forked = _run_pile()
    monkeypatch.setattr(workers, "FORK_SERVER", False)
    assert _run_pile() == forked


def _pile_cpu_seconds(counter) -> float:
    before = counter()
    with LammpsPile.deposit(grains=40, width=9, rng=12) as pile:
        pile.avalanche()
    return counter() - before


def _ended_children_cpu_seconds() -> float:
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return children.ru_utime + children.ru_stime


def test_a_forked_worker_s_cpu_time_is_counted_once_it_has_ended(monkeypatch):
    forked = _pile_cpu_seconds(workers.worker_cpu_seconds)
    monkeypatch.setattr(workers, "FORK_SERVER", False)
    fresh = _pile_cpu_seconds(_ended_children_cpu_seconds)
    # The same pour and avalanche in workers started as fresh interpreters, counted by
    # the operating system as this process's children: the forked ones skip the
    # interpreter's start and imports (about 0.2 CPU-s each, three workers) and
    # nothing else, so they cost most of it, not a sliver.
    assert 0.3 * fresh < forked < fresh


def test_a_killed_server_is_started_again():
    worker = workers.Worker()
    worker.close()
    (server,) = [s for key, s in workers._servers.items() if key[0] == os.getpid()
                 and key == workers._server_key()]
    server._process.send_signal(signal.SIGKILL)
    server._process.wait(timeout=20)
    worker = workers.Worker()
    try:
        with pytest.raises(RuntimeError, match="no worker method 'missing'"):
            worker.call("missing")
    finally:
        worker.close()


_PARENT = """
import json, os, sys, time
import reference._lammps as workers
from reference.lammps import LammpsPile
pile = LammpsPile.deposit(grains=20, width=8, rng=1)
(server,) = [s for key, s in workers._servers.items() if key[0] == os.getpid()]
print(json.dumps([server._process.pid, pile._worker._pid, pile._spare._pid]), flush=True)
time.sleep(600)
"""


def test_the_server_and_its_workers_end_with_a_killed_parent():
    with subprocess.Popen([sys.executable, "-c", _PARENT], stdout=subprocess.PIPE,
                          text=True) as parent:
        try:
            pids = json.loads(parent.stdout.readline())
        finally:
            parent.send_signal(signal.SIGKILL)
            parent.wait(timeout=20)
    assert len(set(pids)) == 3
    for pid in pids:
        assert _gone(pid), f"process {pid} outlived its killed parent"
