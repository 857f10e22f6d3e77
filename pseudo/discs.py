"""Hard discs in a bin under the Manna-Khakhar pseudo-dynamics.

:class:`DiscPile` is the disc engine: it builds an initial packing by random
ballistic deposition with restructuring and perturbs it as in the paper (a
random floor disc removed, the avalanche relaxed in time steps of fall-by-delta
and roll-by-theta moves, the disc re-deposited on top).  The motion rules are
in :mod:`pseudo._disc_kernels` (``find_supports``, ``fall_height``, ``roll``); this
module checks inputs, owns the state and draws the random numbers.

Units: lengths in grid cells.  The default radius ``R = 1/sqrt(2) + 1e-6``
puts at most one disc centre in a cell (the cell diagonal sqrt(2) is shorter
than a diameter), so every contact lies in the 5 x 5 cells around a centre.

References
----------
S. S. Manna and D. V. Khakhar, "Internal avalanches in a granular medium" (1998).
W. M. Visscher and M. Bolsterli, Nature 239, 504 (1972).
R. Jullien, P. Meakin and A. Pavlovitch, in *Disorder and Granular Media* (1993).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from engine_api import (
    BOUNDARIES,
    DEFAULT_RADIUS,
    Event,
    Geometry,
    InputError,
    Snapshot,
    check_count,
    check_same_radius,
    drop_position,
    nearest_floor_grain,
    start_geometry,
)
from engine_api.space import minimum_image
from pseudo import _disc_kernels
from pseudo._random import new_state

__all__ = [
    "DEFAULT_DELTA",
    "DEFAULT_RADIUS",
    "RECORD_PATH",
    "ROLLS",
    "SUPPORT_RULES",
    "UPDATE_ORDERS",
    "DiscParameters",
    "DiscPile",
    "ballistic_deposit",
    "max_delta",
]

#: Default step length delta (cell units; about 0.07 diameters).  The paper does
#: not print its value.  Pseudo-dynamics replaces inertia-free motion by small
#: steps, so delta must be small beside a diameter: at 0.1 a disc needs about 14
#: steps to fall one diameter, and a roll step turns it by theta = delta / 2R = 0.07
#: rad (4 degrees).  Smaller values cost time in proportion (sizes and lifetimes
#: both scale like 1/delta); the validation report's dynamics-choices table shows how
#: the steady packing fraction and the exponents move with delta.
DEFAULT_DELTA = 0.1

#: delta may not exceed ``2 - 2R`` (0.586 cells at the default radius): a disc that moves
#: at most delta in a step can only meet discs whose centres lie within ``2R + delta <= 2``
#: of its own, and those are exactly the 5 x 5 cells the kernels search.  A larger step
#: would need a wider search (the paper's 24-neighbour argument no longer holds).
def max_delta(radius: float) -> float:
    """Largest step the 5 x 5 cell search supports for discs of this radius."""
    return 2.0 - 2.0 * radius


#: ``"random"``: random sequential update, a new permutation of the candidates every
#: step (the default).  ``"sweep"``: candidates in order of height ``y``, lowest first;
#: exactly equal heights by ``x`` (left to right, x in [0, L)), then by disc index;
#: deterministic given the configuration.  ``"queue"``: an avalanche list, first in
#: first out: the discs a step's moves disturb are examined in the next step in the
#: order they were disturbed.  ``"synchronous"``: every move of a step decided on the
#: configuration at its start, then applied in a random order, a move dropped when its
#: end would overlap a disc already moved in the step (the dropped disc is examined
#: again in the next step).  The paper does not say which; the precise rules are in
#: :func:`pseudo._disc_kernels.relax` and :func:`pseudo._disc_kernels.relax_readings`.
UPDATE_ORDERS = {"random": _disc_kernels.ORDER_RANDOM, "sweep": _disc_kernels.ORDER_SWEEP,
                 "queue": _disc_kernels.ORDER_QUEUE,
                 "synchronous": _disc_kernels.ORDER_SYNCHRONOUS}

#: ``"vertical"``: on each side, the contact below of least horizontal offset (the
#: default).  ``"lowest"``: on each side, the contact of lowest centre.  The paper only
#: names "the left and right supporting grains".  The two coincide for every
#: configuration without overlaps at the allowed gaps (the proof is in
#: :func:`pseudo._disc_kernels.supports_among`); ``"lowest"`` is there to show it.
SUPPORT_RULES = {"vertical": _disc_kernels.SUPPORT_VERTICAL,
                 "lowest": _disc_kernels.SUPPORT_LOWEST}

#: ``"theta"``: a roll turns by at most theta = delta / 2R per step (the paper).
#: ``"until-contact"``: the roll goes on in the one step until the disc touches a disc
#: or a wall, or reaches the horizontal through its pivot's centre (the deposition's
#: roll, :func:`pseudo._disc_kernels.roll_among`).
ROLLS = {"theta": _disc_kernels.ROLL_THETA, "until-contact": _disc_kernels.ROLL_UNTIL_CONTACT}

#: Whether events carry the path length (``"yes"`` adds the ``path`` column to a run's
#: events table; the default ``"no"`` keeps the table of earlier runs byte for byte).
RECORD_PATH = ("no", "yes")

#: Densest packing of equal discs, pi / (2 sqrt 3), to reject impossible requests.
_HEXAGONAL_FRACTION = math.pi / (2.0 * math.sqrt(3.0))


@dataclass(frozen=True)
class DiscParameters:
    """Every parameter of a disc pile that changes its results.

    Attributes
    ----------
    grains : int
        Number of discs N.
    width : int
        Width L of the bin in cells, at least 7: a deposition roll searches the 7 x 7
        cells around its pivot and compares separations up to 4R = 2.83 by the
        minimum-image rule, which needs both the block's columns to be distinct and
        L/2 > 4R across the periodic boundary.
    radius : float
        Disc radius R in cells, ``1/sqrt(2) < R < 1``.
    boundary : {"periodic", "walls"}
        Periodic in x (the paper), or hard walls at x = 0 and x = L.
    delta : float
        Fall step, and roll arc ``2R theta``, per time step: ``0 < delta <= 2 - 2R``.
    update_order : {"random", "sweep", "queue", "synchronous"}
        Order in which the candidates of a time step are examined (:data:`UPDATE_ORDERS`).
    support_gap : float
        Largest gap (cells) at which a disc below still counts as a support during
        avalanches.  The default, 1e-9, is exact contact up to rounding: every
        displacement of a support, however small, sets the discs it carries moving.
        A finite gap (say 1e-3 to 1e-2 of a diameter) lets displacements smaller
        than it die out, as contact detection with a finite tolerance does; it is a
        dynamics choice to compare, not a correction.  At most 0.1 cells.
    support_rule : {"vertical", "lowest"}
        Which contact below is the support where a side has two (:data:`SUPPORT_RULES`).
    support_gap_per_delta : float or None
        The support gap as a fraction of delta (the gap is then ``fraction * delta``,
        which must lie in ``[1e-9, 0.1]``); None (the default) uses ``support_gap``.
        The paper states no tolerance; a tolerance that scales with the step keeps the
        ratio of the smallest felt displacement to the step fixed when delta changes.
        Not together with a ``support_gap`` other than its default.
    roll : {"theta", "until-contact"}
        How far a roll goes in one step (:data:`ROLLS`).
    record_path : {"no", "yes"}
        Whether each event also reports the length of the path its moves travelled
        (:attr:`engine_api.Event.path`); it does not change the dynamics.
    """

    grains: int
    width: int
    radius: float = DEFAULT_RADIUS
    boundary: str = "periodic"
    delta: float = DEFAULT_DELTA
    update_order: str = "random"
    support_gap: float = _disc_kernels.CONTACT_TOL
    support_rule: str = "vertical"
    support_gap_per_delta: float | None = None
    roll: str = "theta"
    record_path: str = "no"

    def __post_init__(self) -> None:
        check_count(self.grains, "grains", 1, integral_floats=True)
        check_count(self.width, "width", 7, integral_floats=True)
        radius = float(self.radius)
        if not radius > 1.0 / math.sqrt(2.0):
            raise InputError(
                f"radius must exceed 1/sqrt(2) = {1 / math.sqrt(2):.9f} so that a grid cell "
                f"holds at most one disc centre; got {self.radius}"
            )
        if not radius < 1.0:
            raise InputError(
                f"radius must be below 1 so that every contact lies in the 5 x 5 neighbouring "
                f"cells; got {self.radius}"
            )
        if self.boundary not in BOUNDARIES:
            raise InputError(
                f"boundary must be one of {', '.join(BOUNDARIES)}; got {self.boundary!r}"
            )
        delta = float(self.delta)
        largest = max_delta(radius)
        if not (delta > 0.0 and delta <= largest):
            raise InputError(
                f"delta must be positive and at most 2 - 2R = {largest:.6f} cells (a step "
                f"must stay inside the 5 x 5 cell search); got {self.delta}"
            )
        if self.update_order not in UPDATE_ORDERS:
            raise InputError(
                f"update_order must be one of {', '.join(UPDATE_ORDERS)}; "
                f"got {self.update_order!r}"
            )
        support_gap = float(self.support_gap)
        if not (_disc_kernels.CONTACT_TOL <= support_gap <= 0.1):
            raise InputError(f"support_gap must lie in [{_disc_kernels.CONTACT_TOL:g}, 0.1] cells; "
                             f"got {self.support_gap}")
        object.__setattr__(self, "support_gap", support_gap)
        for name, table in (("support_rule", SUPPORT_RULES), ("roll", ROLLS),
                            ("record_path", RECORD_PATH)):
            if getattr(self, name) not in table:
                raise InputError(f"{name} must be one of {', '.join(table)}; "
                                 f"got {getattr(self, name)!r}")
        if self.support_gap_per_delta is not None:
            if support_gap != _disc_kernels.CONTACT_TOL:
                raise InputError("give either support_gap or support_gap_per_delta, not both")
            fraction = float(self.support_gap_per_delta)
            if not (fraction > 0.0 and _disc_kernels.CONTACT_TOL <= fraction * delta <= 0.1):
                raise InputError(
                    f"support_gap_per_delta must be positive, with support_gap_per_delta * "
                    f"delta in [{_disc_kernels.CONTACT_TOL:g}, 0.1] cells; got "
                    f"{self.support_gap_per_delta} (delta = {delta:g})")
            object.__setattr__(self, "support_gap_per_delta", fraction)
        object.__setattr__(self, "grains", int(self.grains))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "delta", delta)

    @property
    def periodic(self) -> bool:
        return self.boundary == "periodic"

    @property
    def gap(self) -> float:
        """The support gap in effect: ``support_gap_per_delta * delta`` or ``support_gap``."""
        if self.support_gap_per_delta is not None:
            return self.support_gap_per_delta * self.delta
        return self.support_gap

    @property
    def default_rules(self) -> bool:
        """Whether these are the default rules of the pseudo-dynamics (the random or sweep
        order, the default support and roll rules, no path recorded): the rules of
        :func:`pseudo._disc_kernels.relax` in every kernel version."""
        return (self.hot_path_rules and self.roll == "theta"
                and self.update_order in ("random", "sweep"))

    @property
    def hot_path_rules(self) -> bool:
        """Whether :func:`pseudo._disc_kernels.relax` runs these parameters: the random,
        sweep or queue order with the support nearest the vertical, either roll, no path."""
        return (self.update_order in ("random", "sweep", "queue")
                and self.support_rule == "vertical" and self.record_path == "no")

    @property
    def synchronous_hot_path(self) -> bool:
        """Whether :func:`pseudo._disc_kernels.relax_synchronous` runs these parameters:
        the synchronous order with the support nearest the vertical, either roll, no path."""
        return (self.update_order == "synchronous" and self.support_rule == "vertical"
                and self.record_path == "no")


def _initial_rows(grains: int, width: int, radius: float) -> int:
    """Grid rows for a pile of ``grains`` discs: room for a packing fraction down to 0.4."""
    height = grains * math.pi * radius**2 / (0.4 * width)
    return int(height) + 16


def _raise_for_status(status: int, where: str) -> None:
    if status == _disc_kernels.ERROR_CELL_OCCUPIED:
        raise RuntimeError(f"{where}: a disc would share a grid cell with another (overlap)")
    if status == _disc_kernels.ERROR_CYCLING:
        raise RuntimeError(
            f"{where}: a disc rolled more times than allowed without coming to rest "
            "(degenerate contacts handing the pivot back and forth)"
        )
    if status != _disc_kernels.OK:
        raise RuntimeError(f"{where}: kernel status {status}")


def ballistic_deposit(x_release: np.ndarray, *, width: int, radius: float = DEFAULT_RADIUS,
                      boundary: str = "periodic", initial_x: np.ndarray | None = None,
                      initial_y: np.ndarray | None = None,
                      max_steps: int = _disc_kernels.MAX_DEPOSITION_STEPS):
    """Deposit discs released at the given x, in order, onto an optional initial set.

    The rule is :func:`pseudo._disc_kernels.deposit_one` (random ballistic deposition with
    restructuring), with the release positions chosen by the caller: this is the
    deterministic core of :meth:`DiscPile.deposit`, and what hand-built tests use.

    Parameters
    ----------
    x_release : array of float, shape (M,)
        Release abscissae in cells.
    width, radius, boundary
        See :class:`DiscParameters`.
    initial_x, initial_y : arrays of float, shape (K,), optional
        Discs already in the bin (not moved; for example a floor layer).
    max_steps : int
        Rolls allowed to one disc before deposition gives up with ``RuntimeError``
        (the guard against endless cycling between degenerate contacts).

    Returns
    -------
    x, y, support_left, support_right : ndarrays, shape (K + M,)
        Centres and the supports each deposited disc came to rest on (initial discs
        get ``NONE``, or ``FLOOR`` when they touch the floor).
    """
    x_release = np.ascontiguousarray(x_release, dtype=np.float64)
    initial_x = np.zeros(0) if initial_x is None else np.asarray(initial_x, dtype=np.float64)
    initial_y = np.zeros(0) if initial_y is None else np.asarray(initial_y, dtype=np.float64)
    if x_release.ndim != 1 or initial_x.shape != initial_y.shape:
        raise InputError("x_release must be 1-d and initial_x, initial_y of equal shape")
    first = initial_x.shape[0]
    params = DiscParameters(grains=first + x_release.shape[0], width=width, radius=radius,
                            boundary=boundary)
    low, high = (0.0, params.width) if params.periodic else (radius, params.width - radius)
    if np.any(x_release < low) or np.any(x_release > high):
        raise InputError(f"release positions must lie in [{low:.6g}, {high:.6g}]")
    pile = DiscPile._on_floor_of(params, initial_x, initial_y)
    on_floor = initial_y <= radius + _disc_kernels.CONTACT_TOL
    pile._support_left[:first] = np.where(on_floor, _disc_kernels.FLOOR, _disc_kernels.NONE)
    pile._support_right[:first] = pile._support_left[:first]
    pile._deposit_sequence(first, x_release, max_steps)
    return pile._x.copy(), pile._y.copy(), pile._support_left.copy(), pile._support_right.copy()


class DiscPile:
    """A bin of hard discs at rest, perturbed by the paper's internal avalanches.

    Build one with :meth:`deposit`.  :meth:`avalanche` performs one perturbation;
    :meth:`snapshot` returns the configuration with supports.

    Examples
    --------
    >>> pile = DiscPile.deposit(grains=400, width=20, rng=1)
    >>> event = pile.avalanche()
    >>> event.size >= event.grains >= 0
    True
    """

    source: ClassVar[str] = "pseudo"
    #: Version of the avalanche arithmetic: the same version, seed and options give the
    #: same bytes.  1: rolls by angles (atan2, acos), with the fixed support-gap roll,
    #: sweep order and balanced disc; 2: rolls by a precomputed rotation and the
    #: two-contact point (:func:`pseudo._disc_kernels.roll_by_theta_among`), equal to 1 up to
    #: rounding.  Recorded in ``run.json``; a run is resumed only by its own version.
    KERNEL_VERSION: ClassVar[int] = 2
    #: The avalanche kernel (a subclass may pick another with the same signature, as
    #: the benchmark does to compare kernels on one pile).
    _relax: ClassVar = staticmethod(_disc_kernels.relax)

    def __init__(self, parameters: DiscParameters, x: np.ndarray, y: np.ndarray,
                 rng: np.random.Generator, *, support_left: np.ndarray | None = None,
                 support_right: np.ndarray | None = None) -> None:
        """A pile at the given centres (which must not overlap); see :meth:`deposit`."""
        n = parameters.grains
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        if x.shape != (n,) or y.shape != (n,):
            raise InputError(f"x and y must have shape ({n},)")
        self._allocate(parameters, rng, rows=int(y.max(initial=0.0)) + 16)
        self._x[:] = x
        self._y[:] = y
        clash = _disc_kernels.build_grid(self._x, self._y, self._cell)
        if clash >= 0:
            raise InputError(f"disc {clash} shares a grid cell with another disc (overlap)")
        if support_left is not None:
            self._support_left[:] = support_left
        if support_right is not None:
            self._support_right[:] = support_right

    def _allocate(self, parameters: DiscParameters, rng: np.random.Generator,
                  rows: int = 0) -> None:
        n = parameters.grains
        self.params = parameters
        self._rng = rng
        self._x = np.zeros(n, dtype=np.float64)
        self._y = np.zeros(n, dtype=np.float64)
        rows = max(rows, _initial_rows(n, parameters.width, parameters.radius))
        self._cell = np.full((rows, parameters.width), -1, dtype=np.int64)
        self._support_left = np.full(n, _disc_kernels.NONE, dtype=np.int64)
        self._support_right = np.full(n, _disc_kernels.NONE, dtype=np.int64)
        # Scratch for the relaxation kernel; not part of the state (see relax()).
        self._mark = np.zeros(n, dtype=np.int64)
        self._moved_once = np.zeros(n, dtype=np.int64)
        self._moved_list = np.empty(n, dtype=np.int64)
        self._token = 0
        #: Per-disc displacement of :meth:`from_snapshot`'s settling (None otherwise).
        self.settling_displacement: np.ndarray | None = None

    # -- construction -------------------------------------------------------------

    @classmethod
    def deposit(cls, *, grains: int, width: int, rng: Any = None,
                radius: float = DEFAULT_RADIUS, boundary: str = "periodic",
                delta: float = DEFAULT_DELTA, update_order: str = "random",
                support_gap: float = _disc_kernels.CONTACT_TOL, support_rule: str = "vertical",
                support_gap_per_delta: float | None = None, roll: str = "theta",
                record_path: str = "no", max_height: float | None = None) -> DiscPile:
        """Build the initial packing by random ballistic deposition with restructuring.

        Discs are released one after another at x uniform on [0, L) (periodic) or
        [R, L - R] (walls) and follow :func:`pseudo._disc_kernels.deposit_one`.

        Parameters
        ----------
        grains, width, radius, boundary, delta, update_order, support_gap, support_rule,
        support_gap_per_delta, roll, record_path
            See :class:`DiscParameters`.
        rng : seed, SeedSequence or Generator
            Passed to ``numpy.random.default_rng``.
        max_height : float, optional
            Height of the bin in cells.  ``ValueError`` if the discs cannot fit below
            it even at the densest packing, or if the deposit ends above it.
        """
        params = DiscParameters(grains=grains, width=width, radius=radius, boundary=boundary,
                                delta=delta, update_order=update_order,
                                support_gap=support_gap, support_rule=support_rule,
                                support_gap_per_delta=support_gap_per_delta, roll=roll,
                                record_path=record_path)
        if max_height is not None:
            max_height = float(max_height)
            capacity = _HEXAGONAL_FRACTION * params.width * max_height / (math.pi * radius**2)
            if not max_height > 2 * radius or params.grains > capacity:
                raise InputError(
                    f"{params.grains} discs of radius {radius:.6g} cannot fit in a bin "
                    f"{params.width} wide and {max_height:g} high (at most {int(capacity)} "
                    "even at hexagonal packing)"
                )
        generator = np.random.default_rng(rng)
        x_release = cls._release_positions(params, generator, params.grains)
        pile = cls.__new__(cls)
        pile._allocate(params, generator)
        pile._deposit_sequence(0, x_release)
        if max_height is not None and pile._y.max() + radius > max_height:
            raise InputError(
                f"the deposit of {params.grains} discs reaches y = {pile._y.max() + radius:.3f}, "
                f"above max_height = {max_height:g}"
            )
        return pile

    @classmethod
    def _on_floor_of(cls, params: DiscParameters, initial_x: np.ndarray,
                     initial_y: np.ndarray) -> DiscPile:
        """An empty pile of ``params.grains`` slots whose first discs are given."""
        pile = cls.__new__(cls)
        pile._allocate(params, np.random.default_rng(0),
                       rows=int(np.max(initial_y, initial=0.0)) + 16)
        for n, (xn, yn) in enumerate(zip(initial_x, initial_y, strict=True)):
            if not _disc_kernels.place(n, float(xn), float(yn), pile._x, pile._y, pile._cell):
                raise InputError(f"initial disc {n} shares a grid cell with another disc")
        return pile

    @classmethod
    def from_snapshot(cls, snapshot: Snapshot, *, rng: Any = None, **options: Any) -> DiscPile:
        """A pile at rest under the pseudo-dynamics, started from any engine's snapshot.

        A DEM packing has contact gaps and overlaps (up to about 1 % of a diameter)
        and discs held by friction; the pseudo-dynamics needs exact contacts and
        two supports.  Every disc is therefore re-deposited, lowest centre first
        (ties by index), by the deposition rule (:func:`pseudo._disc_kernels.deposit_one`)
        released at its own x (for walls clipped into ``[R, L - R]``): it falls onto
        the discs already re-placed and rolls into the nearest pocket, which is its
        own position up to the gaps and overlaps when the snapshot is close to a
        pseudo-dynamics packing.  A snapshot that is already legal (no two discs
        closer than ``2R - 1e-9``, every disc inside the bin and held by a support
        on at least one side within ``support_gap``: a pseudo-dynamics packing,
        including its jammed discs, whose blocking disc lies above them and would
        not be there yet when re-depositing lowest first) is taken as it is.
        Discs keep their indices.  How far
        each disc moved (minimum image) is in ``settling_displacement`` (cell units).

        Parameters
        ----------
        snapshot : Snapshot
            Any disc snapshot (not a lattice one) whose radius and width match.
        rng : seed, SeedSequence or Generator
            The generator of later avalanches.
        **options
            :class:`DiscParameters` fields; ``width``, ``boundary`` and ``radius``, if
            given, must equal the snapshot's (``InputError`` otherwise).
        """
        width, boundary, radius = start_geometry(snapshot, options)
        if not float(width).is_integer():
            raise InputError(f"the disc engine needs an integer width, got {snapshot.width:g}")
        check_same_radius(snapshot, radius)
        params = DiscParameters(grains=snapshot.n, width=int(width), radius=float(radius),
                                boundary=boundary, **options)
        pile = cls.__new__(cls)
        pile._allocate(params, np.random.default_rng(rng),
                       rows=int(np.max(snapshot.y, initial=0.0)) + 16)
        if pile._take_as_given(snapshot):
            pile.settling_displacement = np.zeros(snapshot.n)
            return pile
        pile._cell[:] = -1
        x_release = np.array(snapshot.x, dtype=np.float64)
        if params.periodic:
            x_release = np.mod(x_release, params.width)
            x_release[x_release >= params.width] = 0.0
        else:
            x_release = np.clip(x_release, params.radius, params.width - params.radius)
        top = 0.0
        for n in np.lexsort((np.arange(snapshot.n), snapshot.y)):
            pile._ensure_rows(top)
            status = _disc_kernels.deposit_one(
                int(n), float(x_release[n]), top, pile._x, pile._y, pile._cell,
                pile._support_left, pile._support_right, params.radius, params.width,
                params.periodic, _disc_kernels.MAX_DEPOSITION_STEPS,
            )
            _raise_for_status(status, "settling a snapshot")
            top = max(top, float(pile._y[n]))
        dx = minimum_image(pile._x - snapshot.x, params.width, params.periodic)
        pile.settling_displacement = np.hypot(dx, pile._y - snapshot.y)
        return pile

    def _take_as_given(self, snapshot: Snapshot) -> bool:
        """Place the snapshot's discs as they are if that is a legal state (see from_snapshot)."""
        p = self.params
        x, y = snapshot.x, snapshot.y
        tolerance = _disc_kernels.CONTACT_TOL
        if p.periodic:
            if np.any(x < 0.0) or np.any(x >= p.width):
                return False
        elif np.any(x < p.radius - tolerance) or np.any(x > p.width - p.radius + tolerance):
            return False
        if np.any(y < p.radius - tolerance):
            return False
        self._x[:] = x
        self._y[:] = y
        self._ensure_rows(float(np.max(y, initial=0.0)))
        if _disc_kernels.build_grid(self._x, self._y, self._cell) >= 0:
            return False
        dx = minimum_image(x[:, None] - x[None, :], p.width, p.periodic)
        distance = np.hypot(dx, y[:, None] - y[None, :])
        np.fill_diagonal(distance, np.inf)
        if distance.min(initial=np.inf) < 2.0 * p.radius - _disc_kernels.CONTACT_TOL:
            return False
        left, right = self.supports()
        if np.any((left == _disc_kernels.NONE) & (right == _disc_kernels.NONE)):
            return False
        self._support_left[:] = left
        self._support_right[:] = right
        return True

    @staticmethod
    def _release_positions(params: DiscParameters, rng: np.random.Generator,
                           count: int) -> np.ndarray:
        if params.periodic:
            return rng.uniform(0.0, params.width, size=count)
        return rng.uniform(params.radius, params.width - params.radius, size=count)

    def _ensure_rows(self, top: float) -> None:
        needed = int(top + 2 * self.params.radius + 1.0) + 4
        if needed < self._cell.shape[0]:
            return
        rows = max(needed + 16, int(self._cell.shape[0] * 1.5))
        grown = np.full((rows, self.params.width), -1, dtype=np.int64)
        grown[: self._cell.shape[0]] = self._cell
        self._cell = grown

    def _deposit_sequence(self, first: int, x_release: np.ndarray,
                          max_steps: int = _disc_kernels.MAX_DEPOSITION_STEPS) -> None:
        p = self.params
        top = float(self._y[:first].max()) if first > 0 else 0.0
        done = 0
        while done < x_release.shape[0]:
            self._ensure_rows(top)
            # Deposit in chunks that cannot outgrow the grid: each disc raises the top
            # by at most one diameter.
            room = int((self._cell.shape[0] - 4 - top - 2 * p.radius - 1.0) / (2 * p.radius))
            chunk = max(1, min(x_release.shape[0] - done, room))
            status, count, top = _disc_kernels.deposit_many(
                first + done, x_release[done : done + chunk], top, self._x, self._y,
                self._cell, self._support_left, self._support_right, p.radius, p.width,
                p.periodic, max_steps,
            )
            done += count
            if status == _disc_kernels.ERROR_GRID_FULL:
                continue
            _raise_for_status(status, "deposition")

    # -- the engine interface ---------------------------------------------------

    @property
    def grains(self) -> int:
        return self.params.grains

    def parameters(self) -> dict[str, Any]:
        return {"engine": self.source, **asdict(self.params)}

    def supports(self) -> tuple[np.ndarray, np.ndarray]:
        """Supports of every disc by :func:`pseudo._disc_kernels.find_supports`."""
        p = self.params
        left = np.empty(p.grains, dtype=np.int64)
        right = np.empty(p.grains, dtype=np.int64)
        _disc_kernels.all_supports(self._x, self._y, self._cell, p.radius, p.width, p.periodic,
                                   left, right, p.gap, SUPPORT_RULES[p.support_rule])
        return left, right

    def deposition_supports(self) -> tuple[np.ndarray, np.ndarray]:
        """The supports each disc came to rest on when it was last deposited."""
        return self._support_left.copy(), self._support_right.copy()

    def snapshot(self) -> Snapshot:
        left, right = self.supports()
        p = self.params
        return Snapshot(x=self._x.copy(), y=self._y.copy(), radius=p.radius, width=p.width,
                        boundary=p.boundary, support_left=left, support_right=right,
                        source=self.source, lattice=False)

    def geometry(self) -> Geometry:
        """The centres now, without supports (cheaper than :meth:`snapshot`)."""
        p = self.params
        return Geometry(x=self._x.copy(), y=self._y.copy(), radius=p.radius, width=p.width,
                        boundary=p.boundary)

    def floor_grains(self) -> np.ndarray:
        """Indices of the discs touching the floor."""
        return _disc_kernels.floor_grains(self._y, self._cell, self.params.radius)

    def avalanche(self) -> Event:
        """Remove a random floor disc, relax the avalanche, re-deposit the disc on top.

        The removed disc is chosen uniformly among the discs touching the floor; the
        avalanche runs :func:`pseudo._disc_kernels.relax` (the random, sweep or queue
        order, the support nearest the vertical, either roll),
        :func:`pseudo._disc_kernels.relax_synchronous` (the synchronous order, the same
        support rule) or :func:`pseudo._disc_kernels.relax_readings` (any other reading,
        or the path recorded: the same events where more than one applies); the disc then
        falls from above
        the pile at a uniformly random x (:func:`pseudo._disc_kernels.deposit_one`).
        """
        floor = self.floor_grains()
        if floor.shape[0] == 0:
            raise RuntimeError("no disc touches the floor; nothing to remove")
        removed = int(floor[self._rng.integers(floor.shape[0])])
        update_seed = int(self._rng.integers(2**63))
        x_release = self._release_positions(self.params, self._rng, 1)
        return self._avalanche(removed, update_seed, float(x_release[0]))

    def avalanche_at(self, remove_x: float, drop_x: float) -> Event:
        """:meth:`avalanche` at given places (:class:`engine_api.PositionalPile`).

        The floor disc nearest ``remove_x`` goes; the update order of the avalanche
        still draws from the pile's generator; the disc is re-deposited at
        :func:`engine_api.drop_position` of ``drop_x``.
        """
        p = self.params
        removed = nearest_floor_grain(self.floor_grains(), self._x, remove_x, p.width,
                                      p.periodic)
        update_seed = int(self._rng.integers(2**63))
        return self._avalanche(removed, update_seed,
                               drop_position(drop_x, p.width, p.radius, p.periodic))

    def _avalanche(self, removed: int, update_seed: int, x_release: float) -> Event:
        p = self.params
        hole_x, hole_y = float(self._x[removed]), float(self._y[removed])
        _disc_kernels.lift(removed, self._x, self._y, self._cell)
        status, size, lifetime, distinct, path = self._relax_hole(
            hole_x, hole_y, self._x, self._y, self._cell, update_seed)
        _raise_for_status(status, "avalanche")
        moved = np.sort(self._moved_list[:distinct])
        self._redeposit(removed, x_release)
        return Event(removed=removed, size=int(size), grains=int(distinct),
                     lifetime=int(lifetime), moved=moved, removed_xy=(hole_x, hole_y),
                     replaced_xy=(float(self._x[removed]), float(self._y[removed])),
                     path=None if p.record_path == "no" else float(path) / p.delta)

    def _relax_hole(self, hole_x: float, hole_y: float, x: np.ndarray, y: np.ndarray,
                    cell: np.ndarray, update_seed: int) -> tuple[int, int, int, int, float]:
        """Relax the avalanche of a removed disc: ``_relax`` (the avalanche kernel of this
        kernel version) for the default rules, :func:`pseudo._disc_kernels.relax` for the
        roll until contact, :func:`pseudo._disc_kernels.relax_synchronous` for the
        synchronous order (with the support nearest the vertical, no path),
        :func:`pseudo._disc_kernels.relax_readings` for the others (the same bits where
        more than one applies).

        Returns ``(status, size, lifetime, distinct, path)``, ``path`` in cells (NaN from
        ``relax``, which does not sum it).
        """
        p = self.params
        # The arguments every avalanche kernel starts with.
        common = (hole_x, hole_y, x, y, cell, p.radius, p.width, p.periodic, p.delta,
                  UPDATE_ORDERS[p.update_order], new_state(update_seed), self._mark,
                  self._token, self._moved_once, self._moved_list, p.gap)
        if p.default_rules:
            status, size, lifetime, distinct, self._token = self._relax(*common)
            return status, size, lifetime, distinct, math.nan
        if p.hot_path_rules:
            status, size, lifetime, distinct, self._token = _disc_kernels.relax(
                *common, ROLLS[p.roll])
            return status, size, lifetime, distinct, math.nan
        if p.synchronous_hot_path:
            # The arguments of relax but the order (common[9]): the kernel is the order.
            status, size, lifetime, distinct, self._token = _disc_kernels.relax_synchronous(
                *common[:9], *common[10:], ROLLS[p.roll])
            return status, size, lifetime, distinct, math.nan
        status, size, lifetime, distinct, self._token, path = _disc_kernels.relax_readings(
            *common, SUPPORT_RULES[p.support_rule], ROLLS[p.roll])
        return status, size, lifetime, distinct, path

    def optional_columns(self) -> tuple[str, ...]:
        """The optional event-table columns this pile's events fill (``("path",)`` with
        ``record_path = "yes"``)."""
        return ("path",) if self.params.record_path == "yes" else ()

    def removal_response(self, removed: int, *,
                         update_seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Centres after disc ``removed`` is taken out and the avalanche relaxed once.

        The pile itself is left as it was (the avalanche runs on copies), so that
        every removal starts from the same state; no re-deposition.  The update
        order's random numbers come from ``update_seed`` if given (so that a removal's
        response does not depend on the removals before it), else from the pile's
        generator, which advances.

        Returns
        -------
        x, y : ndarray, shape (N,)
            Centres after the avalanche; the removed disc's are NaN.
        """
        p = self.params
        removed = check_count(removed, "removed", 0)
        if removed >= p.grains:
            raise InputError(f"removed must be below {p.grains}, got {removed}")
        if update_seed is None:
            update_seed = int(self._rng.integers(2**63))
        update_seed = check_count(update_seed, "update_seed", 0)
        x, y, cell = self._x.copy(), self._y.copy(), self._cell.copy()
        hole_x, hole_y = float(x[removed]), float(y[removed])
        _disc_kernels.lift(removed, x, y, cell)
        status = self._relax_hole(hole_x, hole_y, x, y, cell, update_seed)[0]
        _raise_for_status(status, "avalanche")
        x[removed] = np.nan
        y[removed] = np.nan
        return x, y

    def _redeposit(self, n: int, x_release: float) -> None:
        """Drop disc ``n`` (already out of the grid) from above the pile at ``x_release``."""
        p = self.params
        top = float(self._y.max())
        self._ensure_rows(top)
        # Every argument given: a call that leaves out a default can miss Numba's
        # compiled dispatch and retype and reload the kernel from its disk cache on
        # every call (measured: 170 us a call against 7 us;
        # tests/test_dispatch.py).
        status = _disc_kernels.deposit_one(n, x_release, top, self._x, self._y, self._cell,
                                           self._support_left, self._support_right, p.radius,
                                           p.width, p.periodic,
                                           _disc_kernels.MAX_DEPOSITION_STEPS)
        _raise_for_status(status, "re-deposition")

    # -- checkpoints --------------------------------------------------------------

    CHECKPOINT_VERSION: ClassVar[int] = 1

    def checkpoint(self) -> dict[str, np.ndarray]:
        """Everything that determines future events, as arrays (see :meth:`from_checkpoint`)."""
        return {
            "checkpoint_version": np.int64(self.CHECKPOINT_VERSION),
            "parameters": np.str_(json.dumps(asdict(self.params), sort_keys=True)),
            "rng_state": np.str_(json.dumps(self._rng.bit_generator.state)),
            "x": self._x.copy(),
            "y": self._y.copy(),
            "support_left": self._support_left.copy(),
            "support_right": self._support_right.copy(),
        }

    @classmethod
    def from_checkpoint(cls, state: dict[str, np.ndarray]) -> DiscPile:
        if int(state["checkpoint_version"]) != cls.CHECKPOINT_VERSION:
            raise InputError("checkpoint was written by an incompatible version")
        params = DiscParameters(**json.loads(str(state["parameters"])))
        rng = np.random.default_rng()
        rng.bit_generator.state = json.loads(str(state["rng_state"]))
        return cls(params, state["x"], state["y"], rng, support_left=state["support_left"],
                   support_right=state["support_right"])
