"""The LAMMPS reference: contacts, sticky floor, supports, rest, periodic wrap, exact resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import error_line

import comparison
from comparison.cli import main
from comparison.measure.packing import packing_fraction
from comparison.runs.io import read_json
from engine_api import SUPPORT_FLOOR, SUPPORT_NONE, Pile
from reference.lammps import DEFAULT_RADIUS, LammpsParameters, LammpsPile, contacts

R = DEFAULT_RADIUS
D = 2.0 * R
#: Largest overlap at rest, fraction of a diameter (the engine's stated bound).
MAX_OVERLAP = 0.01
#: A contact at rest is within this fraction of d of touching (overlap under a
#: few discs' weight is 3.3e-5 d each at the default stiffness).
TOUCHING = 1.0e-3


@pytest.fixture(scope="module")
def poured() -> LammpsPile:
    pile = LammpsPile.deposit(grains=60, width=10, rng=3)
    yield pile
    pile.close()


def _minimum_image(dx: np.ndarray, width: float) -> np.ndarray:
    return dx - width * np.round(dx / width)


def _distance(pile: LammpsPile, i: int, j: int) -> float:
    g = pile.geometry()
    dx = g.x[j] - g.x[i]
    if g.periodic:
        dx = _minimum_image(dx, g.width)
    return float(np.hypot(dx, g.y[j] - g.y[i]))


def test_is_a_pile_and_its_pour_is_valid(poured):
    assert isinstance(poured, Pile)
    snapshot = poured.snapshot()
    assert snapshot.n == 60 and snapshot.periodic and snapshot.source == "lammps"
    assert np.all((snapshot.x >= 0) & (snapshot.x < 10))
    assert np.all(snapshot.y >= R - 1e-12)
    # A poured monodisperse pile lies between random loose packing of discs
    # and the hexagonal crystal.
    assert 0.7 < packing_fraction(snapshot) < 0.9069
    assert poured.max_overlap() < MAX_OVERLAP


def _two_floor_discs_and_one_above(width: float, left: float, right: float, drop: float):
    return LammpsPile.from_positions([left, right, drop], [R, R, 4.0], width=width,
                                     frozen=[True, True, False], rng=0)


def test_disc_dropped_between_two_floor_discs_rests_touching_both():
    with _two_floor_discs_and_one_above(10.0, 4.0, 4.0 + 1.6 * R, 4.0 + 0.8 * R) as pile:
        relaxation = pile.settle()
        assert relaxation.at_rest
        for floor_disc in (0, 1):
            assert abs(_distance(pile, 2, floor_disc) - D) < TOUCHING * D
        snapshot = pile.snapshot()
        assert (snapshot.support_left[2], snapshot.support_right[2]) == (0, 1)
        assert list(snapshot.support_left[:2]) == [SUPPORT_FLOOR, SUPPORT_FLOOR]
        np.testing.assert_array_equal(snapshot.x[:2], [4.0, 4.0 + 1.6 * R])
        np.testing.assert_array_equal(snapshot.y[:2], [R, R])
        # At rest is at rest: relaxing again takes no time and moves nothing.
        again = pile.settle()
        assert again.at_rest and again.lifetime == 0
        assert np.hypot(*(pile.geometry().x[2] - snapshot.x[2],
                          pile.geometry().y[2] - snapshot.y[2])) < 1e-3 * D


def test_periodic_wrap_a_disc_across_x_equal_l_rests_on_its_neighbour_at_x_zero():
    width = 10.0
    # Floor discs at x = 0.5 and x = L - 0.5 are 1.0 apart across the boundary
    # (less than d, so the dropped disc cannot fall between them); the disc is
    # dropped at x = 0.
    with LammpsPile.from_positions([0.5, width - 0.5, 0.0], [R, R, 4.0], width=width,
                                   frozen=[True, True, False], rng=0) as pile:
        assert pile.settle().at_rest
        snapshot = pile.snapshot()
        assert not snapshot.support_left[2] == snapshot.support_right[2] == SUPPORT_NONE
        assert (snapshot.support_left[2], snapshot.support_right[2]) == (1, 0)
        for floor_disc in (0, 1):
            assert abs(_distance(pile, 2, floor_disc) - D) < TOUCHING * D
        # It rests above the boundary, not on the floor between the two.
        assert snapshot.y[2] > 2.0 * R
        assert min(snapshot.x[2], width - snapshot.x[2]) < 1e-6


def test_with_walls_the_same_disc_falls_to_the_floor():
    width = 10.0
    # Without the wrap the two floor discs are far apart: the disc reaches the floor.
    with LammpsPile.from_positions([0.5 + R, width - 0.5 - R, 5.0], [R, R, 4.0], width=width,
                                   frozen=[True, True, False], boundary="walls",
                                   rng=0) as pile:
        assert pile.settle().at_rest
        assert pile.frozen[2]


def test_removing_the_only_support_makes_the_stacked_disc_fall():
    # Disc 2 rests on floor discs 0 and 1; whichever of them is removed, it was
    # the only support on its side.
    with _two_floor_discs_and_one_above(10.0, 4.0, 4.0 + 1.6 * R, 4.0 + 0.8 * R) as pile:
        pile.settle()
        y_before = pile.geometry().y[2]
        event = pile.avalanche()
        assert event.removed in (0, 1)
        assert 2 in event.moved and event.size == 1
        assert pile.last_relaxation["avalanche"].lifetime > 0
        # It fell at least to the floor level of the disc left behind.
        assert pile.frozen[2] or pile.geometry().y[2] < y_before - 0.1 * D


def test_a_checkpoint_from_before_the_redeposit_option_re_deposits_by_release():
    import json

    with LammpsPile.deposit(grains=12, width=8, rng=2) as pile:
        state = dict(pile.checkpoint())
    assert json.loads(str(state["parameters"]))["redeposit"] == "notch"
    older = json.loads(str(state["parameters"]))
    del older["redeposit"]
    state["parameters"] = np.array(json.dumps(older, sort_keys=True))
    with LammpsPile.from_checkpoint(state) as pile:
        assert pile.params.redeposit == "release"


def test_floor_discs_never_move_and_grains_are_conserved():
    with LammpsPile.deposit(grains=60, width=10, rng=5) as pile:
        for _ in range(4):
            before = pile.geometry()
            frozen_before = pile.frozen
            event = pile.avalanche()
            after = pile.geometry()
            assert after.n == 60 and np.all(np.isfinite(after.x)) and np.all(np.isfinite(after.y))
            assert np.all((after.x >= 0) & (after.x < 10)) and np.all(after.y >= R - 1e-12)
            stayed = frozen_before.copy()
            stayed[event.removed] = False
            assert np.all(pile.frozen[stayed])
            np.testing.assert_array_equal(after.x[stayed], before.x[stayed])
            np.testing.assert_array_equal(after.y[stayed], before.y[stayed])
            assert pile.max_overlap() < MAX_OVERLAP
            assert pile.last_relaxation["avalanche"].at_rest
            assert pile.last_relaxation["redeposit"].at_rest


def test_supports_are_real_contacts_below(poured):
    snapshot = poured.snapshot()
    mobile = ~poured.frozen
    assert mobile.sum() > 30
    i, j, _, _ = contacts(snapshot.x, snapshot.y, R, snapshot.width, True)
    touching = set(zip(i.tolist(), j.tolist(), strict=True))
    supported = 0
    for disc in np.flatnonzero(mobile):
        for side, support in ((0, snapshot.support_left[disc]), (1, snapshot.support_right[disc])):
            if support < 0:
                assert support == SUPPORT_NONE
                continue
            supported += 1
            assert (min(disc, support), max(disc, support)) in touching
            assert _distance(poured, int(disc), int(support)) < D
            assert snapshot.y[support] < snapshot.y[disc]
            dx = _minimum_image(snapshot.x[support] - snapshot.x[disc], snapshot.width)
            assert (dx < 0) == (side == 0)
    # Every mobile disc at rest stands on something: at least one support each.
    assert np.all((snapshot.support_left[mobile] >= 0) | (snapshot.support_right[mobile] >= 0))
    assert supported > mobile.sum()


def test_rest_is_rest_the_drift_afterwards_stays_below_the_allowed_speed():
    # The criterion allows rest_speed * d per tau of drift once at rest; after
    # each avalanche of this pile, two more tau move no disc farther than that
    # (so the 0.1 d threshold that counts grains is not crossed by creep).
    with LammpsPile.deposit(grains=60, width=10, rng=7) as pile:
        allowed = pile.params.rest_speed * D * 2.0
        for _ in range(3):
            pile.avalanche()
            before = pile.geometry()
            pile.advance(2.0)
            after = pile.geometry()
            shift = np.hypot(_minimum_image(after.x - before.x, 10.0), after.y - before.y)
            assert shift.max() < allowed


def test_same_seed_same_bytes_and_different_seed_differs():
    def events(seed):
        with LammpsPile.deposit(grains=40, width=9, rng=seed) as pile:
            rows = [pile.avalanche() for _ in range(2)]
            snapshot = pile.snapshot()
        return ([(e.removed, e.size, e.lifetime) for e in rows],
                snapshot.x.tobytes() + snapshot.y.tobytes() + snapshot.support_left.tobytes())

    first, second, other = events(11), events(11), events(12)
    assert first == second
    assert first[1] != other[1]


def test_checkpoint_in_a_fresh_process_continues_bit_for_bit():
    with LammpsPile.deposit(grains=40, width=9, rng=2) as pile:
        pile.avalanche()
        state = pile.checkpoint()
        expected = [pile.avalanche() for _ in range(2)]
        final = pile.snapshot()
    with LammpsPile.from_checkpoint(state) as restored:
        got = [restored.avalanche() for _ in range(2)]
        again = restored.snapshot()
    assert [(e.removed, e.size, e.lifetime) for e in got] == \
        [(e.removed, e.size, e.lifetime) for e in expected]
    assert again.x.tobytes() == final.x.tobytes() and again.y.tobytes() == final.y.tobytes()
    assert restored.steps_total == pile.steps_total


def test_parameters_are_json_and_rebuild_the_same_parameters(poured):
    parameters = poured.parameters()
    assert parameters["time_step"] == pytest.approx(poured.params.contact_time / 25)
    assert LammpsParameters(**parameters) == poured.params


def test_restitution_sets_the_damping_of_a_binary_contact():
    # gamma_n from e for m_eff = m/2: the damped oscillator's amplitude ratio
    # over half a period is exp(-gamma_n t_c / 2) = e.
    for e in (0.1, 0.5, 0.9):
        p = LammpsParameters(grains=1, width=10, restitution=e)
        assert np.exp(-0.5 * p.gamma_n * p.contact_time) == pytest.approx(e, rel=1e-12)


@pytest.mark.parametrize("options", [
    {"contact": "hertz"},
    {"rolling_friction": 0.1},
    {"boundary": "walls", "pour": "sequential"},
])
def test_other_contact_laws_and_geometries_give_valid_piles(options):
    with LammpsPile.deposit(grains=30, width=8, rng=1, **options) as pile:
        event = pile.avalanche()
        assert pile.geometry().n == 30 and event.grains == event.size
        assert pile.max_overlap() < MAX_OVERLAP
        assert pile.last_relaxation["avalanche"].at_rest
        assert packing_fraction(pile.geometry()) > 0.6


@pytest.mark.parametrize(("options", "message"), [
    ({"friction": -0.5}, "friction"),
    ({"stiffness": 1.0e6, "time_step": 0.001}, "unstable"),
    ({"boundary": "wallz"}, "boundary"),
    ({"restitution": 0.0}, "restitution"),
    ({"contact": "jkr"}, "contact"),
    ({"pour": "avalanche"}, "pour"),
    ({"redeposit": "catapult"}, "redeposit"),
    ({"colour": "blue"}, "colour"),
])
def test_bad_input_raises_value_error_before_any_process(options, message):
    with pytest.raises(ValueError, match=message):
        LammpsPile.deposit(grains=10, width=8, rng=0, **options)


RUN = ["--engine", "lammps", "--width", "9", "--grains", "40", "--seed", "21",
       "--snapshot-every", "4"]


@pytest.mark.parametrize(("extra", "message"), [
    (["--friction", "-0.5"], "friction"),
    (["--stiffness", "1e6", "--time-step", "0.001"], "unstable"),
    (["--boundary", "wallz"], "boundary"),
    (["--redeposit", "catapult"], "redeposit"),
])
def test_bad_run_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "run"
    status = main(["run", *RUN, "--events", "3", *extra, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    assert message in error_line(err)
    assert list(tmp_path.iterdir()) == []


def _tree_bytes(run_dir: Path) -> dict[str, bytes]:
    files = {"avalanches.parquet": (run_dir / "avalanches.parquet").read_bytes()}
    for path in sorted((run_dir / "snapshots").iterdir()):
        files[f"snapshots/{path.name}"] = path.read_bytes()
    return files


def _cli(*args: str, cwd: Path, stderr: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    with open(stderr, "w") as handle:
        return subprocess.Popen([sys.executable, "-m", "comparison.cli", *args], cwd=cwd,
                                env=env, stdout=subprocess.DEVNULL, stderr=handle)


@pytest.mark.slow
def test_killed_run_resumes_in_a_fresh_process_to_identical_bytes(tmp_path):
    events = 24
    reference = tmp_path / "reference"
    comparison.run(engine="lammps", width=9, grains=40, events=events, seed=21,
                   snapshot_every=4, out=reference, progress=False)
    out = tmp_path / "killed"
    log = tmp_path / "stderr.txt"
    process = _cli("run", *RUN, "--events", str(events), "--out", str(out), "--quiet",
                   "--checkpoint-seconds", "0.2", cwd=tmp_path, stderr=log)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if (out / "checkpoint.npz").exists() and (out / "snapshots" /
                                                  "event-0000008.npz").exists():
            break
        if process.poll() is not None:
            pytest.fail(f"run ended before it could be killed: {log.read_text()}")
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=60)
    assert not (out / "avalanches.parquet").exists()
    assert read_json(out / "run.json")["status"] == "running"
    resumed = _cli("run", *RUN, "--events", str(events), "--out", str(out), "--quiet",
                   "--resume", cwd=tmp_path, stderr=log)
    assert resumed.wait(timeout=600) == 0, log.read_text()
    assert _tree_bytes(out) == _tree_bytes(reference)


@pytest.mark.slow
def test_a_lammps_sweep_with_a_killed_dask_worker_equals_serial_runs(tmp_path):
    import threading

    from distributed import Client, LocalCluster

    from comparison.runs.io import read_npz
    from comparison.runs.sweep import run_seed, sweep

    request = {"engine": "lammps", "widths": [8, 9], "seeds": 1, "events": 30, "grains": 40,
               "seed": 5}
    serial = tmp_path / "serial"
    for width in request["widths"]:
        comparison.run(engine="lammps", width=width, grains=40, events=30,
                       seed=run_seed(5, width, 0), out=serial / f"L{width:03d}" / "seed-00",
                       progress=False)
    out = tmp_path / "sweep"
    killed: dict[str, object] = {}
    stop = threading.Event()

    def in_the_middle(run_dir: Path) -> bool:
        if (run_dir / "avalanches.parquet").exists():
            return False
        try:
            return int(read_npz(run_dir / "checkpoint.npz")["driver_events_done"]) <= 15
        except FileNotFoundError:
            return False

    # One Dask worker (one LAMMPS process at a time); its nanny restarts it.
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                      ) as cluster, Client(cluster) as client:

        def kill_the_worker_in_the_middle_of_a_run() -> None:
            while not stop.is_set():
                if any(in_the_middle(run_dir) for run_dir in sorted(out.glob("L*/seed-*"))):
                    pids = client.run(os.getpid, on_error="ignore")
                    for pid in pids.values():
                        os.kill(pid, signal.SIGKILL)
                        killed["pid"] = pid
                    return
                time.sleep(0.02)

        killer = threading.Thread(target=kill_the_worker_in_the_middle_of_a_run)
        killer.start()
        try:
            sweep(**request, out=out, scheduler=cluster.scheduler_address,
                  checkpoint_seconds=0.2, progress=False)
        finally:
            stop.set()
            killer.join()
    assert killed, "no worker was caught in the middle of a run"
    for width in request["widths"]:
        relative = Path(f"L{width:03d}") / "seed-00"
        assert read_json(out / relative / "run.json")["status"] == "complete"
        assert _tree_bytes(out / relative) == _tree_bytes(serial / relative)


def test_engine_names_say_what_they_are_and_reference_stays_the_pymunk_alias():
    from comparison.runs.engines import engine_class
    from reference.pile import RigidPile

    assert engine_class("lammps") is LammpsPile
    assert engine_class("pymunk") is RigidPile
    assert engine_class("reference") is RigidPile


def test_a_missing_lammps_library_is_one_line(tmp_path, monkeypatch, capsys):
    # A 'lammps' module that fails as the wheel does without its MPI library,
    # ahead of the real one on the worker's path.
    fake = tmp_path / "fake" / "lammps"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(
        "raise ImportError('libmpi.so.12: cannot open shared object file')\n")
    monkeypatch.setenv("PYTHONPATH", str(fake.parent))
    out = tmp_path / "run"
    status = main(["run", *RUN, "--events", "3", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert status == 1
    assert err.count("\n") == 1 and "cannot load LAMMPS" in err and "libmpi.so.12" in err
    assert not out.exists()


def _softer_then(parameters):
    parameters["stiffness"] = 1.0e4


def _before_redeposit(parameters):
    del parameters["redeposit"]


@pytest.mark.parametrize(("made_then", "message"), [
    # Made when the default stiffness was 1e4: pouring it again with today's default
    # would be another run.
    (_softer_then, r"stiffness 10000\.0 there, 30000\.0 here"),
    # Made before the redeposit option, when the disc was released: today's notch
    # default would be another run than the one its run.json describes.
    (_before_redeposit, r"redeposit 'release' there, 'notch' here"),
])
def test_a_run_killed_before_its_first_checkpoint_with_an_older_default_is_refused(
        tmp_path, made_then, message):
    from comparison.runs.driver import run
    from comparison.runs.io import write_json

    out = run(engine="lammps", width=9, grains=20, events=1, seed=3, out=tmp_path / "run",
              progress=False)
    metadata = read_json(out / "run.json")
    metadata["status"] = "running"
    made_then(metadata["parameters"])
    write_json(out / "run.json", metadata)
    (out / "avalanches.parquet").unlink()
    (out / "final-state.npz").unlink()
    for snapshot in (out / "snapshots").glob("event-*.npz"):
        snapshot.unlink()
    before = sorted((path.name, path.read_bytes()) for path in out.rglob("*") if path.is_file())
    with pytest.raises(ValueError, match=message):
        run(engine="lammps", width=9, grains=20, events=1, seed=3, out=out, resume=True,
            progress=False)
    after = sorted((path.name, path.read_bytes()) for path in out.rglob("*") if path.is_file())
    assert after == before


def test_running_between_checks_inside_lammps_changes_no_bit(monkeypatch):
    import reference.lammps

    def events():
        with LammpsPile.deposit(grains=40, width=9, rng=5, dispersity="uniform") as pile:
            rows = [pile.avalanche() for _ in range(2)]
            snapshot = pile.snapshot()
            return ([(e.removed, e.size, e.lifetime) for e in rows], pile.steps_total,
                    snapshot.x.tobytes() + snapshot.y.tobytes())

    halted = events()
    monkeypatch.setattr(reference.lammps, "HALT_BETWEEN_CHECKS", False)
    assert events() == halted


def test_checkpoints_taken_or_not_and_a_resume_give_the_same_run():
    # Seed 21 at N = 40 has a state (after the fourth avalanche) whose restart,
    # written from a live instance and read back, once changed the next forces
    # on the discs across x = L by 1e-3 mg: the pile now goes through a restart
    # after every avalanche, so saving it (or not) cannot change the run.
    def events(mode):
        pile = LammpsPile.deposit(grains=40, width=9, rng=21)
        try:
            rows = []
            for event in range(6):
                if mode == "every":
                    pile.checkpoint()
                if mode == "resume" and event == 4:
                    state = pile.checkpoint()
                    pile.close()
                    pile = LammpsPile.from_checkpoint(state)
                rows.append(pile.avalanche())
            snapshot = pile.snapshot()
        finally:
            pile.close()
        return [(e.removed, e.size, e.lifetime) for e in rows], snapshot.x.tobytes()

    never = events("never")
    assert events("every") == never
    assert events("resume") == never
