"""The fall and roll rules of the lattice automata A and B on hand-built 3x3 neighbourhoods.

Pictures are drawn as on the page (paper Fig. 3), top row first::

    LU  U  RU
    L   C  R
    LD  D  RD

``1`` is an occupied site, ``0`` a vacant one; ``C`` is always occupied and
``U`` is never looked at.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pseudo.lattice import LatticePile, site_move


def picture(text: str) -> np.ndarray:
    rows = [row.split() for row in text.strip().splitlines()]
    return np.array([[cell == "1" for cell in row] for row in rows])


# ---------------------------------------------------------------- fall rules (D vacant)
FALL_CASES = [
    # (name, picture, move in A, move in B)
    (
        "A(i)/B(i): LD, L, LU vacant, right side full",
        """
        0 0 1
        0 1 1
        0 0 1
        """,
        "fall",
        "fall",
    ),
    (
        "A(ii)/B(ii): RD, R, RU vacant, left side full",
        """
        1 0 0
        1 1 0
        1 0 0
        """,
        "fall",
        "fall",
    ),
    (
        "A(iii)/B(iii): LD and RD vacant, L, R, LU, RU occupied",
        """
        1 0 1
        1 1 1
        0 0 0
        """,
        "fall",
        "fall",
    ),
    (
        "B(i) only: LD, L vacant but LU occupied; right side full (arch LU-RD in A)",
        """
        1 0 1
        0 1 1
        0 0 1
        """,
        "stay",
        "fall",
    ),
    (
        "B(ii) only: RD, R vacant but RU occupied; left side full (arch LD-RU in A)",
        """
        1 0 1
        1 1 0
        1 0 0
        """,
        "stay",
        "fall",
    ),
    (
        "arch LD-RU alone: A holds it, B lets it fall by (ii)",
        """
        0 0 1
        0 1 0
        1 0 0
        """,
        "stay",
        "fall",
    ),
    (
        "arch LU-RD alone: A holds it, B lets it fall by (i)",
        """
        1 0 0
        0 1 0
        0 0 1
        """,
        "stay",
        "fall",
    ),
    (
        "held by L and RD in both models (no fall condition holds)",
        """
        0 0 0
        1 1 0
        0 0 1
        """,
        "stay",
        "stay",
    ),
    (
        "held by LD and RD in both models",
        """
        0 0 0
        0 1 0
        1 0 1
        """,
        "stay",
        "stay",
    ),
    (
        "only LU occupied: A falls by (ii) (and (iii)), B by (ii)",
        """
        1 0 0
        0 1 0
        0 0 0
        """,
        "fall",
        "fall",
    ),
    (
        "all seven vacant: free fall",
        """
        0 0 0
        0 1 0
        0 0 0
        """,
        "fall",
        "fall",
    ),
]


@pytest.mark.parametrize(("name", "drawing", "move_a", "move_b"), FALL_CASES)
def test_fall_rules(name: str, drawing: str, move_a: str, move_b: str) -> None:
    neighbourhood = picture(drawing)
    assert site_move(neighbourhood, model="A", rng=0) == move_a, name
    assert site_move(neighbourhood, model="B", rng=0) == move_b, name


# ---------------------------------------------------------------- roll rules (D occupied)
ROLL_CASES = [
    (
        "(i) LD, L vacant, RD occupied: roll to LD",
        """
        0 0 0
        0 1 0
        0 1 1
        """,
        "left",
    ),
    (
        "(i) LD, L vacant, R occupied (RD vacant): roll to LD",
        """
        0 0 0
        0 1 1
        0 1 0
        """,
        "left",
    ),
    (
        "(ii) RD, R vacant, LD occupied: roll to RD",
        """
        0 0 0
        0 1 0
        1 1 0
        """,
        "right",
    ),
    (
        "(ii) RD, R vacant, L occupied (LD vacant): roll to RD",
        """
        0 0 0
        1 1 0
        0 1 0
        """,
        "right",
    ),
    (
        "LU and RU do not matter for a roll: (i) with both occupied",
        """
        1 0 1
        0 1 0
        0 1 1
        """,
        "left",
    ),
    (
        "stable: LD and RD occupied",
        """
        0 0 0
        0 1 0
        1 1 1
        """,
        "stay",
    ),
    (
        "stable: L and R occupied over vacant LD, RD",
        """
        0 0 0
        1 1 1
        0 1 0
        """,
        "stay",
    ),
    (
        "stable: L and RD occupied",
        """
        0 0 0
        1 1 0
        0 1 1
        """,
        "stay",
    ),
]


@pytest.mark.parametrize(("name", "drawing", "move"), ROLL_CASES)
@pytest.mark.parametrize("model", ["A", "B"])
def test_roll_rules(name: str, drawing: str, move: str, model: str) -> None:
    assert site_move(picture(drawing), model=model, rng=0) == move, name


@pytest.mark.parametrize("model", ["A", "B"])
def test_symmetric_roll_is_a_fair_coin(model: str) -> None:
    # LD, L, RD, R vacant over an occupied D: LD or RD with probability 1/2.
    trials = 4000
    # Tolerance: 5 binomial standard deviations, sqrt(0.25 / 4000) = 0.0079 each.
    tolerance = 5 * np.sqrt(0.25 / trials)
    rng = np.random.default_rng(12345)
    drawing = picture(
        """
        0 0 0
        0 1 0
        0 1 0
        """
    )
    moves = [site_move(drawing, model=model, rng=rng) for _ in range(trials)]
    assert set(moves) == {"left", "right"}
    assert abs(moves.count("left") / trials - 0.5) < tolerance


def paper_rule(sites: dict[str, bool], model: str) -> set[str]:
    """Plain transcription of the paper's text: the set of moves allowed."""
    vacant = {name: not occupied for name, occupied in sites.items()}
    if vacant["D"]:
        if model == "A":
            fall = (
                (vacant["LD"] and vacant["L"] and vacant["LU"])
                or (vacant["RD"] and vacant["R"] and vacant["RU"])
                or (vacant["LD"] and vacant["RD"])
            )
        else:
            fall = (
                (vacant["LD"] and vacant["L"])
                or (vacant["RD"] and vacant["R"])
                or (vacant["LD"] and vacant["RD"])
            )
        return {"fall"} if fall else {"stay"}
    left_pair_vacant = vacant["LD"] and vacant["L"]
    right_pair_vacant = vacant["RD"] and vacant["R"]
    if left_pair_vacant and not right_pair_vacant:
        return {"left"}
    if right_pair_vacant and not left_pair_vacant:
        return {"right"}
    if left_pair_vacant and right_pair_vacant:
        return {"left", "right"}
    return {"stay"}


@pytest.mark.parametrize("model", ["A", "B"])
def test_all_128_neighbourhoods_match_the_paper(model: str) -> None:
    names = ["LU", "L", "LD", "D", "RD", "R", "RU"]
    rng = np.random.default_rng(7)
    for bits in itertools.product([False, True], repeat=7):
        sites = dict(zip(names, bits, strict=True))
        drawing = np.array(
            [
                [sites["LU"], False, sites["RU"]],
                [sites["L"], True, sites["R"]],
                [sites["LD"], sites["D"], sites["RD"]],
            ]
        )
        allowed = paper_rule(sites, model)
        seen = {site_move(drawing, model=model, rng=rng) for _ in range(8 if len(allowed) > 1 else 1)}
        assert seen == allowed, sites


def test_site_move_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="shape"):
        site_move(np.ones((2, 3), bool), model="A")
    with pytest.raises(ValueError, match="centre"):
        site_move(np.zeros((3, 3), bool), model="A")
    with pytest.raises(ValueError, match="model"):
        site_move(np.ones((3, 3), bool), model="C")


# ---------------------------------------------------------------- on a whole lattice
def triangular_arch() -> tuple[list[int], list[int]]:
    """A full floor row of width 9 and a triangular arch (paper Fig. 4) over a hole.

    Legs (1,1)-(2,2)-(3,3), apex (4,4), legs (5,3)-(6,2)-(7,1); every site
    inside the triangle is vacant.  Each leg grain is held by its diagonal
    neighbours LD and RU (or LU and RD) over a vacant D.
    """
    xs = list(range(9)) + [1, 2, 3, 4, 5, 6, 7]
    ys = [0] * 9 + [1, 2, 3, 4, 3, 2, 1]
    return xs, ys


@pytest.mark.parametrize("order", ["random", "sweep", "parallel"])
def test_arch_stands_in_model_a_and_falls_in_model_b(order: str) -> None:
    xs, ys = triangular_arch()
    pile_a = LatticePile.from_sites(xs, ys, width=9, model="A", update_order=order, rng=1)
    assert pile_a.unstable_count() == 0
    event_a = pile_a.relax()
    assert event_a.size == 0
    assert pile_a.sites()[1].tolist() == ys

    pile_b = LatticePile.from_sites(xs, ys, width=9, model="B", update_order=order, rng=1)
    # The four leg grains between feet and apex have RD, R (or LD, L) vacant: B (ii)/(i).
    assert pile_b.unstable_count() == 4
    event_b = pile_b.relax()
    assert event_b.size > 0
    assert event_b.lifetime > 0
    assert pile_b.unstable_count() == 0
    x_after, y_after = pile_b.sites()
    assert np.unique(y_after * 9 + x_after).size == len(xs)
    # The apex comes down: nothing in B can hold it over the emptied triangle.
    assert y_after.max() < 4


def test_floor_grain_never_moves_and_row_one_rolls_into_row_zero() -> None:
    # Floor row with a gap at x=1; a grain at (2,1) on (2,0) with LD (1,0) and L (1,1)
    # vacant and RD (3,0) occupied rolls to LD = (1,0), onto the floor row.
    xs = [0, 2, 3, 4, 2]
    ys = [0, 0, 0, 0, 1]
    pile = LatticePile.from_sites(xs, ys, width=6, model="A", rng=0)
    event = pile.relax()
    x_after, y_after = pile.sites()
    assert (x_after[4], y_after[4]) == (1, 0)
    assert event.size == 1
    assert event.lifetime == 1
    assert x_after[:4].tolist() == xs[:4]
    assert y_after[:4].tolist() == ys[:4]


# ---------------------------------------------------------------- full-lattice sweeps
def brute_force_sweep(xs, ys, width, model, order, seed):
    """Plain-Python raster sweep over every site, every step, until nothing moves.

    The reference for ``examine="all"`` with a fixed sweep: rows bottom-up
    (``"sweep"``) or top-down (``"sweep-down"``), left to right within a row,
    each grain examined against the current lattice and moving at most once
    per step.  The fair coin comes from the same splitmix64 stream as the
    kernel's (seeded the same way), drawn at the same examinations.
    """
    from pseudo import _lattice_kernels as kernels
    from pseudo.lattice import MODELS, _seed_from

    height = max(ys) + 8
    grid = np.full((height, width), -1, dtype=np.int32)
    for k, (x, y) in enumerate(zip(xs, ys, strict=True)):
        grid[y, x] = k
    state = _seed_from(np.random.default_rng(seed))
    rows = range(height) if order == "sweep" else range(height - 1, -1, -1)
    size = lifetime = 0
    while True:
        moved_now = set()
        for y in rows:
            for x in range(width):
                grain = int(grid[y, x])
                if grain < 0 or grain in moved_now:
                    continue
                code = kernels.move_code(grid, x, y, MODELS[model])
                if code == -1:
                    code = kernels.ROLL_LEFT if kernels.uniform01(state) < 0.5 else kernels.ROLL_RIGHT
                if code == kernels.STAY:
                    continue
                nx, ny = kernels.target_site(x, y, code, width)
                grid[y, x] = -1
                grid[ny, nx] = grain
                moved_now.add(grain)
        if not moved_now:
            break
        lifetime += 1
        size += len(moved_now)
    return grid, size, lifetime


@pytest.mark.parametrize("order", ["sweep", "sweep-down"])
@pytest.mark.parametrize("model", ["A", "B"])
def test_examine_all_equals_a_sweep_over_the_whole_lattice(model: str, order: str) -> None:
    rng = np.random.default_rng(99)
    for trial in range(6):
        width, height = 9, 9
        occupied = rng.random((height, width)) < 0.55
        ys, xs = np.nonzero(occupied)
        seed = 1000 + trial
        expected_grid, expected_size, expected_lifetime = brute_force_sweep(
            xs.tolist(), ys.tolist(), width, model, order, seed
        )
        pile = LatticePile.from_sites(
            xs, ys, width=width, model=model, update_order=order, examine="all", rng=seed
        )
        event = pile.relax()
        x_after, y_after = pile.sites()
        grid = np.full_like(expected_grid, -1)
        grid[y_after, x_after] = np.arange(x_after.size)
        assert np.array_equal(grid, expected_grid), trial
        assert (event.size, event.lifetime) == (expected_size, expected_lifetime)
        assert pile.unstable_count() == 0
