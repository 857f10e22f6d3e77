"""The readings of the disc rules beside the default: orders, support rule, roll, path.

:func:`pseudo._disc_kernels.relax_readings` runs every reading; the engine runs the default
one and the roll until contact (in the random and sweep orders) by
:func:`pseudo._disc_kernels.relax`, whose default bytes are pinned in ``test_kernel_hash``.
The queue and synchronous orders are compared with plain-Python versions that share no
code with the package (``slow_discs.relax_queue``, ``slow_discs.relax_synchronous``); the
invariants after every event under every reading are in ``test_invariants``.
"""

from __future__ import annotations

import math
import os
import signal

import numpy as np
import pandas as pd
import pytest
from conftest import (
    PACKING_TOTAL_TOLERANCE,
    error_line,
    kernel_columns_digest,
    packing_fraction_total,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from slow_discs import relax_all_discs, relax_queue, relax_synchronous

from comparison.cli import main
from comparison.report.analyze import analyze_run
from comparison.runs.driver import run
from comparison.runs.io import read_events, read_run_events
from pseudo import _disc_kernels
from pseudo._random import new_state
from pseudo.discs import (
    DEFAULT_RADIUS,
    SUPPORT_RULES,
    UPDATE_ORDERS,
    DiscParameters,
    DiscPile,
)

R = DEFAULT_RADIUS
DIAMETER = 2 * R
#: Two evaluations of one angle by different formulas (atan2 of the two radii against
#: atan2 of their cross and dot products) agree to a few ulps of pi.
ANGLE_ROUNDING = 1e-12


def _relax(pile: DiscPile, removed: int, seed: int, *, order: str | None = None,
           readings: bool = True):
    """Lift ``removed`` and relax, by relax_readings (or, ``readings=False``, by the fast
    kernel of the order: relax, or relax_synchronous); the kernel's returns."""
    p = pile.params
    hole = (float(pile._x[removed]), float(pile._y[removed]))
    _disc_kernels.lift(removed, pile._x, pile._y, pile._cell)
    arguments = (hole[0], hole[1], pile._x, pile._y, pile._cell, p.radius, p.width, p.periodic,
                 p.delta, UPDATE_ORDERS[order or p.update_order], new_state(seed),
                 np.zeros(p.grains, np.int64), 0, np.zeros(p.grains, np.int64),
                 np.empty(p.grains, np.int64), p.gap)
    if not readings:
        roll = {"theta": 0, "until-contact": 1}[p.roll]
        if (order or p.update_order) == "synchronous":
            return _disc_kernels.relax_synchronous(*arguments[:9], *arguments[10:], roll)
        return _disc_kernels.relax(*arguments, roll)
    return _disc_kernels.relax_readings(*arguments, SUPPORT_RULES[p.support_rule],
                                        {"theta": 0, "until-contact": 1}[p.roll])


def _steady(seed: int, **options) -> tuple[DiscPile, int]:
    """A small deposit that has seen a few avalanches, and a floor disc holding one up."""
    grains, width = (60, 8) if seed % 2 == 0 else (100, 10)
    pile = DiscPile.deposit(grains=grains, width=width, rng=seed, **options)
    for _ in range(2 * seed):
        pile.avalanche()
    left, right = pile.supports()
    holders = [k for k in pile.floor_grains() if np.any(left == k) or np.any(right == k)]
    return pile, int(holders[seed % len(holders)])


# -- the readings relax knows, through relax_readings ----------------------------------

@pytest.mark.parametrize(("order", "options"), [
    ("random", {}), ("sweep", {}), ("random", {"boundary": "walls", "delta": 0.3}),
    ("sweep", {"support_gap": 0.05}), ("random", {"support_gap": 0.1, "delta": 0.5}),
    ("random", {"roll": "until-contact"}),
    ("sweep", {"roll": "until-contact", "boundary": "walls"}),
    ("random", {"roll": "until-contact", "support_gap": 0.1, "delta": 0.5}),
    ("sweep", {"roll": "until-contact", "support_gap": 0.05, "boundary": "walls"}),
    ("synchronous", {}), ("synchronous", {"boundary": "walls", "delta": 0.3}),
    ("synchronous", {"support_gap": 0.1, "delta": 0.5}),
    ("synchronous", {"roll": "until-contact"}),
    ("synchronous", {"roll": "until-contact", "support_gap": 0.05, "boundary": "walls"}),
    ("queue", {}), ("queue", {"boundary": "walls", "delta": 0.3}),
    ("queue", {"support_gap": 0.1, "delta": 0.5}), ("queue", {"roll": "until-contact"}),
    ("queue", {"roll": "until-contact", "support_gap": 0.05, "boundary": "walls"}),
])
def test_relax_readings_gives_relax_bit_for_bit_where_relax_knows_the_reading(order, options):
    for seed in range(4):
        fast, removed = _steady(seed, update_order=order, **options)
        other = DiscPile.from_checkpoint(fast.checkpoint())
        expected = _relax(fast, removed, seed + 7, readings=False)
        got = _relax(other, removed, seed + 7)
        assert got[:4] == expected[:4]
        np.testing.assert_array_equal(other._x, fast._x)
        np.testing.assert_array_equal(other._y, fast._y)


@pytest.mark.parametrize("order", ["random", "queue", "synchronous"])
@pytest.mark.parametrize("roll", ["theta", "until-contact"])
def test_the_fast_kernels_give_relax_readings_bits_in_the_narrowest_periodic_bin(order, roll):
    # Width 7, the least the engine takes: the 9 x 9 block of the roll until contact wraps
    # onto itself, so the ghost columns of the fast kernels' grid must stand for the same
    # columns as relax_readings' wrap, duplicates included.
    for seed in range(3):
        fast = DiscPile.deposit(grains=35, width=7, rng=seed, update_order=order, roll=roll)
        for _ in range(3):
            fast.avalanche()
        removed = int(fast.floor_grains()[seed])
        other = DiscPile.from_checkpoint(fast.checkpoint())
        expected = _relax(fast, removed, seed + 3, readings=False)
        got = _relax(other, removed, seed + 3)
        assert got[0] == _disc_kernels.OK
        assert got[:4] == expected[:4]
        np.testing.assert_array_equal(other._x, fast._x)
        np.testing.assert_array_equal(other._y, fast._y)


# -- queue and synchronous against plain Python ----------------------------------------

def _pyramid() -> DiscPile:
    """A floor row of four touching discs, three in its pockets, two above, one on top."""
    x, y = [], []
    for row, count in enumerate((4, 3, 2, 1)):
        for k in range(count):
            x.append(3.0 + row * R + k * DIAMETER)
            y.append(R + row * DIAMETER * math.sqrt(3) / 2)
    return DiscPile(DiscParameters(grains=len(x), width=12), np.array(x), np.array(y),
                    np.random.default_rng(0))


def _compare_order(pile: DiscPile, removed: int, seed: int, order: str) -> int:
    p = pile.params
    hole = (float(pile._x[removed]), float(pile._y[removed]))
    x_slow, y_slow = pile._x.copy(), pile._y.copy()
    status, size, lifetime, distinct, _, path = _relax(pile, removed, seed, order=order)
    assert status == _disc_kernels.OK
    if order == "queue":
        half = _disc_kernels.gather_half(p.radius, p.gap, p.delta, 0)
        slow = relax_queue(removed, hole, x_slow, y_slow, p.radius, p.width, p.periodic,
                           p.delta, p.gap, seed, half=half)
    else:
        slow = relax_synchronous(removed, x_slow, y_slow, p.radius, p.width, p.periodic,
                                 p.delta, p.gap, seed)
    assert (size, lifetime, distinct) == slow[:3]
    assert path == pytest.approx(slow[3], rel=ANGLE_ROUNDING, abs=ANGLE_ROUNDING)
    np.testing.assert_array_equal(pile._x, x_slow)
    np.testing.assert_array_equal(pile._y, y_slow)
    return size


@pytest.mark.parametrize("order", ["queue", "synchronous"])
def test_the_order_on_a_hand_placed_pyramid_equals_plain_python(order):
    for seed in range(3):
        sizes = [_compare_order(_pyramid(), removed, seed, order) for removed in range(4)]
        # An outer floor disc takes the side of the pyramid with it; under an inner one the
        # two discs of the second row lean on each other, an arch, and nothing moves.
        assert sizes[0] > 0 and sizes[3] > 0 and sizes[1] == sizes[2] == 0, sizes


@pytest.mark.parametrize("order", ["queue", "synchronous"])
@pytest.mark.parametrize("options", [
    {}, {"boundary": "walls", "delta": 0.3}, {"support_gap": 0.05},
])
def test_the_order_on_small_deposits_equals_plain_python(order, options):
    sizes = []
    for seed in range(4):
        pile, removed = _steady(seed, update_order=order, **options)
        sizes.append(_compare_order(pile, removed, seed + 11, order))
    assert sum(size > 0 for size in sizes) >= 3, sizes


def test_the_orders_differ_from_one_another():
    # The same removal from one state under the four orders: queue and synchronous are
    # other dynamics, not a relabelling of random sequential.
    outcomes = {}
    for order in UPDATE_ORDERS:
        pile, removed = _steady(2)
        size = _relax(pile, removed, 5, order=order)[1]
        assert size > 100  # an avalanche that gives the orders room to differ
        outcomes[order] = (pile._x.tobytes(), pile._y.tobytes())
    assert len(set(outcomes.values())) == len(UPDATE_ORDERS)


# -- the support rule -------------------------------------------------------------------

def _supports(x, y, rule, gap, periodic=True):
    near = np.arange(1, len(x), dtype=np.int64)
    return _disc_kernels.supports_among(x[0], y[0], near, near.size, np.asarray(x, float),
                                        np.asarray(y, float), R, 12, periodic, gap,
                                        SUPPORT_RULES[rule])


def test_lowest_and_vertical_differ_where_two_contacts_could_be_ordered_both_ways():
    # Disc 1 nearer the vertical but higher than disc 2: possible only when 1 and 2
    # overlap (supports_among's docstring), so this pile is not a legal state; it shows
    # the two rules are computed differently.
    x = [6.0, 6.0 - 0.2, 6.0 - 0.5]
    y = [5.0, 5.0 - 1.35, 5.0 - 1.40]
    assert _supports(x, y, "vertical", 0.1)[0] == 1
    assert _supports(x, y, "lowest", 0.1)[0] == 2


@settings(max_examples=300)
@given(a_angle=st.floats(180.0, 270.0), b_angle=st.floats(180.0, 270.0),
       a_gap=st.floats(0.0, 0.1), b_gap=st.floats(0.0, 0.1))
def test_lowest_and_vertical_pick_the_same_of_two_legal_contacts(a_angle, b_angle, a_gap,
                                                                 b_gap):
    """Two discs below-left within the largest gap and not overlapping each other: the
    lowest is the one nearest the vertical, so the rules never differ in a legal pile."""
    x, y = [6.0], [5.0]
    for angle, gap in ((a_angle, a_gap), (b_angle, b_gap)):
        distance = DIAMETER + gap
        x.append(6.0 + distance * math.cos(math.radians(angle)))
        y.append(5.0 + distance * math.sin(math.radians(angle)))
    if math.hypot(x[1] - x[2], y[1] - y[2]) < DIAMETER or min(y[1:]) >= 5.0:
        return
    assert _supports(x, y, "lowest", 0.1) == _supports(x, y, "vertical", 0.1)


# -- the roll until contact -------------------------------------------------------------

def _roller(with_blocker: bool) -> DiscPile:
    """Disc 1 on floor disc 0 at 80 degrees; disc 2 on the floor where disc 1, rolling
    right, first touches it at 30 degrees."""
    contact = (5.0 + DIAMETER * math.cos(math.radians(30)), R + DIAMETER * 0.5)
    x = [5.0, 5.0 + DIAMETER * math.cos(math.radians(80))]
    y = [R, R + DIAMETER * math.sin(math.radians(80))]
    if with_blocker:
        x.append(contact[0] + math.sqrt(DIAMETER**2 - (contact[1] - R) ** 2))
        y.append(R)
    return DiscPile(DiscParameters(grains=len(x), width=12), np.array(x), np.array(y),
                    np.random.default_rng(0))


def _try(pile: DiscPile, n: int, roll: int):
    p = pile.params
    return _disc_kernels.try_move(n, pile._x, pile._y, pile._cell, p.radius, p.width,
                                  p.periodic, p.delta, p.gap, 0, 0, roll)


def test_a_roll_until_contact_goes_past_theta_and_stops_touching_the_blocker():
    pile = _roller(with_blocker=True)
    moved, x_new, y_new = _try(pile, 1, _disc_kernels.ROLL_UNTIL_CONTACT)
    assert moved
    turned = math.radians(80) - math.atan2(y_new - R, x_new - 5.0)
    assert turned == pytest.approx(math.radians(50), abs=ANGLE_ROUNDING)
    assert turned > 10 * pile.params.delta / DIAMETER  # far past theta
    for k in (0, 2):
        assert math.hypot(x_new - pile._x[k], y_new - pile._y[k]) == pytest.approx(
            DIAMETER, abs=1e-12)
    # The paper's roll turns by theta only.
    moved, x_theta, y_theta = _try(pile, 1, _disc_kernels.ROLL_THETA)
    assert math.radians(80) - math.atan2(y_theta - R, x_theta - 5.0) == pytest.approx(
        pile.params.delta / DIAMETER, abs=ANGLE_ROUNDING)


def test_a_free_roll_until_contact_ends_on_the_horizontal_through_its_pivot():
    moved, x_new, y_new = _try(_roller(with_blocker=False), 1, _disc_kernels.ROLL_UNTIL_CONTACT)
    assert moved and y_new == R and x_new == pytest.approx(5.0 + DIAMETER, abs=1e-12)


@pytest.mark.parametrize(("order", "options"), [
    ("random", {}), ("sweep", {"boundary": "walls"}), ("random", {"support_gap": 0.05}),
    ("random", {"boundary": "walls", "delta": 0.3}),
])
def test_avalanches_with_the_roll_until_contact_equal_plain_python(order, options):
    sizes = []
    for seed in range(4):
        pile, removed = _steady(seed, update_order=order, roll="until-contact", **options)
        p = pile.params
        x_slow, y_slow = pile._x.copy(), pile._y.copy()
        status, size, lifetime, distinct, _, _ = _relax(pile, removed, seed + 3)
        assert status == _disc_kernels.OK
        slow = relax_all_discs(removed, x_slow, y_slow, p.radius, p.width, p.periodic, p.delta,
                               p.gap, order == "sweep", seed + 3, kernel_rounding=True,
                               until_contact=True)
        assert (size, lifetime, distinct) == slow
        np.testing.assert_array_equal(pile._x, x_slow)
        np.testing.assert_array_equal(pile._y, y_slow)
        sizes.append(size)
    assert sum(size > 0 for size in sizes) >= 3, sizes


# -- the path length --------------------------------------------------------------------

def _column(delta: float) -> DiscPile:
    """Disc 1 exactly on top of floor disc 0, in a pile recording the path."""
    return DiscPile(DiscParameters(grains=2, width=10, delta=delta, record_path="yes"),
                    np.array([5.0, 5.0]), np.array([R, 3 * R]), np.random.default_rng(0))


def test_a_pure_fall_of_fourteen_steps_has_path_equal_to_size():
    # Disc 0 removed, disc 1 falls 2R in steps of exactly delta = 2R / 14.
    event = _column(DIAMETER / 14).avalanche()
    assert (event.size, event.grains, event.lifetime) == (14, 1, 14)
    assert event.path == pytest.approx(14.0, rel=1e-12)


def test_a_fall_that_ends_short_of_a_step_counts_the_fraction():
    event = _column(0.1).avalanche()
    assert event.size == 15
    assert event.path == pytest.approx(DIAMETER / 0.1, rel=1e-12)


def test_a_roll_by_theta_travels_delta():
    pile = _roller(with_blocker=False)
    p = pile.params
    _, x_new, y_new = _try(pile, 1, _disc_kernels.ROLL_THETA)
    length = _disc_kernels.move_length(pile._x[1], pile._y[1], x_new, y_new, 0, pile._x,
                                       pile._y, p.radius, p.width, p.periodic)
    assert length == pytest.approx(p.delta, rel=1e-12)


def test_the_path_column_is_written_only_when_asked_and_read_back(tmp_path):
    common = {"engine": "pseudo", "width": 10, "grains": 100, "events": 400, "seed": 3,
              "progress": False}
    plain = run(out=tmp_path / "plain", **common)
    with_path = run(out=tmp_path / "path", record_path="yes", **common)
    plain_events = read_run_events(plain)[0]
    path_events = read_run_events(with_path)[0]
    assert "path" not in plain_events.columns
    # The same dynamics: recording the path changes no other column.
    pd.testing.assert_frame_equal(path_events.drop(columns="path"), plain_events)
    moving = path_events["size"] > 0
    assert (path_events["path"][moving] > 0).all() and (path_events["path"][~moving] == 0).all()
    fits = analyze_run(with_path, bootstrap=10)
    steady = path_events.iloc[path_events.shape[0] - fits["fit_events"]:]
    for key, column, discrete in (("tau_path", "path", False), ("tau_grains", "grains", True)):
        fit = fits[key]
        assert fit["error"] is None and fit["discrete"] is discrete, fit
        assert fit["n_total"] == int((steady[column] > 0).sum())
    assert analyze_run(plain, bootstrap=10)["tau_path"] is None


def test_an_interrupted_run_under_a_reading_resumes_to_the_same_bytes(tmp_path):
    """The path column goes through the checkpoint's rows like the others."""
    common = {"engine": "pseudo", "width": 10, "grains": 100, "events": 80, "seed": 5,
              "progress": False, "update_order": "synchronous", "record_path": "yes"}
    reference = run(out=tmp_path / "reference", **common)
    out = tmp_path / "interrupted"

    def interrupt(done: int) -> None:
        if done == 30:  # as Ctrl-C would: the driver checkpoints after the next event
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        run(out=out, on_event=interrupt, **common)
    assert (out / "checkpoint.npz").is_file() and not (out / "avalanches.parquet").exists()
    run(out=out, resume=True, **common)
    for name in ("avalanches.parquet", "snapshots/event-0000080.npz"):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


# -- the options on the command line --------------------------------------------------

@pytest.mark.parametrize(("arguments", "message"), [
    (["--update-order", "spiral"], "argument --update-order: invalid choice: 'spiral'"),
    (["--support-gap", "0.01", "--support-gap-per-delta", "0.1"],
     "give either --support-gap or --support-gap-per-delta, not both"),
    (["--support-gap-per-delta", "-0.1"], "support_gap_per_delta must be positive"),
    (["--roll", "forever"], "argument --roll: invalid choice: 'forever'"),
])
def test_a_bad_reading_is_one_line_exit_2_and_writes_nothing(tmp_cwd, capsys, arguments,
                                                             message):
    status = main(["run", "--engine", "pseudo", "--width", "10", "--grains", "50", "--events",
                   "2", *arguments, "--out", "r", "--quiet"])
    assert status == 2
    assert message in error_line(capsys.readouterr().err)
    assert list(tmp_cwd.iterdir()) == []


@pytest.mark.parametrize(("arguments", "message"), [
    (["--vary", "update_order=random,queue,spiral"],
     "update_order=spiral is not one of random, sweep, queue, synchronous"),
    (["--vary", "support_rule=vertical,lowest,highest"], "support_rule=highest is not one of"),
    (["--support-gap", "0.01", "--vary", "support_gap_per_delta=0.1,0.2"],
     "give either --support-gap or --support-gap-per-delta, not both"),
])
def test_a_bad_reading_grid_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, arguments,
                                                                  message):
    out = tmp_path / "grid"
    status = main(["sweep", "--engine", "pseudo", "--widths", "8", "--seeds", "1", "--events",
                   "5", *arguments, "--out", str(out)])
    assert status == 2
    assert message in error_line(capsys.readouterr().err)
    assert not out.exists()


def test_the_gap_per_delta_is_the_gap_in_effect_and_recorded(tmp_path):
    out = run(engine="pseudo", width=10, grains=80, events=3, seed=1, progress=False,
              out=tmp_path / "r", support_gap_per_delta=0.1, delta=0.2)
    from comparison.runs.io import read_json

    meta = read_json(out / "run.json")
    assert meta["request"]["options"]["support_gap_per_delta"] == 0.1
    assert meta["parameters"]["support_gap_per_delta"] == 0.1
    assert "--support-gap-per-delta 0.1" in meta["command"]
    parameters = DiscParameters(grains=80, width=10, delta=0.2, support_gap_per_delta=0.1)
    assert parameters.gap == pytest.approx(0.02)


# -- change detectors -----------------------------------------------------------------

#: sha256 of the engine's integer event columns and the path
#: (``conftest.kernel_columns_digest`` without the packing fraction), and the sum of the
#: packing fractions, of a 300-event run (L = 15, N = 200, seed 1, the path recorded) under
#: each reading.  Taken from the kernels' own output: a change detector, not an
#: independent truth.  The packing fraction left the hash because its last bits depend on
#: the CPU (see ``test_kernel_hash``): with it, gap per delta hashed to 8170dc90... on a
#: machine without AVX-512 against f78ecbe0... where it was pinned first; these values
#: were taken on the second machine.  Earlier pins of the same runs: the table files
#: (queue 0012c197..., synchronous 366f5d25..., until-contact 4678111f..., gap per delta
#: ae777a02...) and the columns with the packing fraction (82aab98a..., b2959039...,
#: 95c0257b..., f78ecbe0...).  A change of these bytes is a change of the reading's
#: dynamics (or of the path's arithmetic) and needs a statistical comparison.
READING_HASHES = {
    "queue": ({"update_order": "queue"},
              "83e55ea13be2a428daa69ee04e47ebafee99d26e1fd5602a09805b8ab9ae5407",
              226.813616712715),
    "synchronous": ({"update_order": "synchronous"},
                    "3bff3f233f334f3c4b4d8131ad43f5d2410cba12f2da5b1c1543136e4b0869a0",
                    228.95017815414775),
    "until-contact": ({"roll": "until-contact"},
                      "b6ebf4541bdda0e6028353d9357ebf9b6613207317a4360a88f0de85d13795db",
                      230.46599613503437),
    "gap-per-delta": ({"support_gap_per_delta": 0.1},
                      "4a11245af86cd4788f800554fb7baa066f3f1aee570f137d40c8852ee57d3b85",
                      226.25860696271826),
}


@pytest.mark.parametrize("order", ["queue", "synchronous"])
def test_a_run_without_the_path_has_the_events_of_one_with_it(tmp_path, order):
    """Without the path the engine runs relax (queue) or relax_synchronous, with it
    relax_readings."""
    tables, snapshots = [], []
    for record_path in ("yes", "no"):
        out = run(engine="pseudo", width=15, grains=200, events=300, seed=1,
                  out=tmp_path / record_path, progress=False, record_path=record_path,
                  update_order=order)
        tables.append(read_events(out / "avalanches.parquet"))
        with np.load(out / "snapshots" / "event-0000300.npz") as snapshot:
            snapshots.append((snapshot["x"], snapshot["y"]))
    assert kernel_columns_digest(tables[1], packing=False) == kernel_columns_digest(
        tables[0], packing=False)
    np.testing.assert_array_equal(tables[1]["packing_fraction"], tables[0]["packing_fraction"])
    np.testing.assert_array_equal(snapshots[1][0], snapshots[0][0])
    np.testing.assert_array_equal(snapshots[1][1], snapshots[0][1])


@pytest.mark.parametrize("reading", sorted(READING_HASHES))
def test_a_300_event_run_under_a_reading_keeps_its_bytes(tmp_path, reading):
    options, digest, packing_total = READING_HASHES[reading]
    out = run(engine="pseudo", width=15, grains=200, events=300, seed=1, out=tmp_path / "r",
              progress=False, record_path="yes", **options)
    table = read_events(out / "avalanches.parquet")
    assert kernel_columns_digest(table, extra=("path",), packing=False) == digest
    assert packing_fraction_total(table) == pytest.approx(packing_total, rel=0,
                                                          abs=PACKING_TOTAL_TOLERANCE)
