"""The two references put an undermined disc back alike (``redeposit``).

Floor discs at x = 2 (the one removed, nothing on it) and at 5 and 5 + 2.5 R (a
notch narrower than a disc).  Released just above its notch (``redeposit="notch"``,
the default), the disc comes to rest where falling and rolling over hard discs take
it (:mod:`reference.landing`); released above its first contact and left to roll
(``"release"``), it gets into the same notch later, or, dropped over the outer side
of a floor disc, rolls on past the point where it touches down.
"""

from __future__ import annotations

import math

import pytest

from reference.lammps import DEFAULT_RADIUS, LammpsPile
from reference.pile import RigidPile

R = DEFAULT_RADIUS
D = 2.0 * R
LEFT, RIGHT = 5.0, 5.0 + 2.5 * R
#: Where the geometry says the disc ends: in the notch, or on the floor left of it.
REST = {"between": (0.5 * (LEFT + RIGHT), R + math.sqrt(D * D - (1.25 * R) ** 2)),
        "left": (LEFT - D, R)}
#: Within this fraction of d of the geometric rest position: LAMMPS's overlap under a
#: disc's weight is 3.3e-5 d at the default stiffness; Chipmunk resolves contacts
#: with its collision slop (1e-3 d) plus solver error (1.3e-3 d seen here), and 1 %
#: of d is the project's bound on overlaps at rest (tests/test_reference.py).
CLOSE = {"lammps": 1.0e-3, "pymunk": 1.0e-2}


def _pile(engine: str, redeposit: str):
    cls = {"lammps": LammpsPile, "pymunk": RigidPile}[engine]
    return cls.from_positions([2.0, LEFT, RIGHT], [R, R, R], width=10.0,
                              frozen=[True, True, True], redeposit=redeposit)


@pytest.mark.parametrize("engine", ["pymunk", "lammps"])
@pytest.mark.parametrize(("drop_x", "case"), [(5.3, "between"), (6.2, "between"),
                                              (4.7, "left")])
def test_a_re_dropped_disc_comes_to_rest_where_falling_and_rolling_take_it(engine, drop_x,
                                                                           case):
    lifetimes = {}
    for redeposit in ("notch", "release"):
        pile = _pile(engine, redeposit)
        try:
            event = pile.avalanche_at(2.0, drop_x)
            assert event.removed == 0 and event.size == 0
            relaxation = pile.last_relaxation["redeposit"]
            assert relaxation.at_rest
            lifetimes[redeposit] = relaxation.lifetime
            x, y = pile.geometry().x[0], pile.geometry().y[0]
        finally:
            getattr(pile, "close", lambda: None)()
        assert abs(y - REST[case][1]) < CLOSE[engine] * D, (redeposit, y)
        if redeposit == "notch" or case == "between":
            assert abs(x - REST[case][0]) < CLOSE[engine] * D, (redeposit, x)
        else:
            assert x < REST[case][0], (redeposit, x)
    assert lifetimes["notch"] < lifetimes["release"]
