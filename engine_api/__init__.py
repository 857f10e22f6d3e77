"""The in-memory types every engine returns, and the shape every engine has.

The three sources of packings (the disc pseudo-dynamics and the lattice
automata in :mod:`pseudo`, the rigid-body reference in :mod:`reference`) know
nothing of each other, of files or of plots.  They meet here: each returns a
:class:`Snapshot` of its configuration and an :class:`Event` per perturbation,
and each is a :class:`Pile`, so that one driver (:mod:`comparison.runs.driver`)
runs any of them and one analysis (:mod:`comparison.measure`) measures them alike.
Boundary geometry (the periodic minimum image) is in :mod:`engine_api.space`.

Conventions
-----------
Lengths are in units of the cell of the search grid.  For discs the default
radius is ``R = 1/sqrt(2) + 1e-6`` (one disc centre per cell at most, so the
24 neighbouring cells hold every possible contact; Manna and Khakhar 1998).
For the lattice automata ``x`` and ``y`` are integer site coordinates and the
radius is 0.5.  The floor is the line ``y = 0``.

Size dispersity: a snapshot may carry one radius per grain (``radii``); without it
(``radii is None``) every grain has ``radius``.  The disc pseudo-dynamics and the
lattice automata are monodisperse; the two references can draw dispersed radii.
Measurements take :meth:`Snapshot.grain_radii` and work for both.

Support codes, used in ``support_left`` / ``support_right``:

* ``>= 0``: index of the supporting grain,
* ``SUPPORT_FLOOR = -1``: the floor,
* ``SUPPORT_WALL = -2``: a side wall,
* ``SUPPORT_NONE = -3``: nothing on that side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "BOUNDARIES",
    "DEFAULT_RADIUS",
    "SUPPORT_FLOOR",
    "SUPPORT_NONE",
    "SUPPORT_WALL",
    "Event",
    "Geometry",
    "InputError",
    "Pile",
    "PositionalPile",
    "Snapshot",
    "check_count",
    "check_number",
    "check_same_radius",
    "drop_position",
    "nearest_floor_grain",
    "start_geometry",
]

SUPPORT_FLOOR = -1
SUPPORT_WALL = -2
SUPPORT_NONE = -3

BOUNDARIES = ("periodic", "walls")

#: Disc radius in cell units, ``R = 1/sqrt(2) + 1e-6`` (the paper's ``1/sqrt(2) +``): a
#: cell holds at most one centre and the 24 neighbouring cells hold every contact.
DEFAULT_RADIUS = 1.0 / math.sqrt(2.0) + 1e-6


class InputError(ValueError):
    """Bad input from a user: a parameter out of range, a file that is not what it should be.

    The command line turns this (and only this) into one line on standard error and exit
    status 2; any other exception is a bug and keeps its traceback.  It is a ``ValueError``
    so that Python callers catching ``ValueError`` keep working.
    """


def check_count(value: Any, name: str, minimum: int, *, integral_floats: bool = False) -> int:
    """``value`` as an int at least ``minimum``, else :class:`InputError` naming ``name``.

    Booleans are refused.  With ``integral_floats``, a float such as ``300.0`` is
    taken as the integer it equals (parameters read back from JSON are floats).
    """
    if integral_floats and isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise InputError(f"{name} must be at least {minimum}, got {value}")
    return int(value)


def check_number(value: Any, name: str, *, positive: bool) -> float:
    """``value`` as a finite float, positive (or, without ``positive``, non-negative).

    Booleans and non-numbers are refused with :class:`InputError` naming ``name``.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise InputError(f"{name} must be finite, got {value!r}")
    if positive and not number > 0:
        raise InputError(f"{name} must be positive, got {value!r}")
    if not positive and number < 0:
        raise InputError(f"{name} must be non-negative, got {value!r}")
    return number


def start_geometry(snapshot: Snapshot, options: dict[str, Any]) -> tuple[Any, str, Any]:
    """Width, boundary and radius for a disc pile started from ``snapshot``.

    Pops ``width``, ``boundary`` and ``radius`` from ``options`` (defaults: the
    snapshot's width and boundary, :data:`DEFAULT_RADIUS`) and refuses, with
    :class:`InputError`, a lattice snapshot or a width or boundary other than the
    snapshot's.  The radius is checked by :func:`check_same_radius`.
    """
    if snapshot.lattice:
        raise InputError("a lattice snapshot cannot start a disc pile")
    width = options.pop("width", snapshot.width)
    boundary = options.pop("boundary", snapshot.boundary)
    radius = options.pop("radius", DEFAULT_RADIUS)
    if float(width) != snapshot.width or boundary != snapshot.boundary:
        raise InputError(
            f"the snapshot is {snapshot.width:g} wide with {snapshot.boundary} sides, "
            f"asked for {float(width):g} wide with {boundary} sides"
        )
    return width, boundary, radius


def check_same_radius(snapshot: Snapshot, radius: Any, *, dispersed: bool = False) -> None:
    """:class:`InputError` unless the pile's ``radius`` is the snapshot's (to 1e-12).

    A snapshot with per-grain ``radii`` is refused unless ``dispersed`` (an engine
    that takes one radius per disc); its ``radius`` must still match.
    """
    if snapshot.radii is not None and not dispersed:
        raise InputError("the snapshot's discs have several radii (size dispersity); this "
                         "engine's discs all have one radius")
    if abs(snapshot.radius - float(radius)) > 1e-12:
        raise InputError(f"the snapshot's discs have radius {snapshot.radius:.9g}, "
                         f"the pile's {float(radius):.9g}")


def _as_array(value: Any, dtype: Any, name: str, n: int | None = None) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=dtype)
    if array.ndim != 1:
        raise InputError(f"{name} must be one-dimensional, got shape {array.shape}")
    if n is not None and array.shape[0] != n:
        raise InputError(f"{name} must have length {n}, got {array.shape[0]}")
    array.setflags(write=False)
    return array


def _set_geometry_fields(obj: Any) -> int:
    """Check and normalise the fields a Snapshot and a Geometry share; returns N."""
    x = _as_array(obj.x, np.float64, "x")
    object.__setattr__(obj, "x", x)
    object.__setattr__(obj, "y", _as_array(obj.y, np.float64, "y", x.shape[0]))
    if obj.boundary not in BOUNDARIES:
        raise InputError(f"boundary must be one of {BOUNDARIES}, got {obj.boundary!r}")
    if not obj.radius > 0:
        raise InputError(f"radius must be positive, got {obj.radius}")
    if not obj.width > 0:
        raise InputError(f"width must be positive, got {obj.width}")
    object.__setattr__(obj, "radius", float(obj.radius))
    object.__setattr__(obj, "width", float(obj.width))
    object.__setattr__(obj, "lattice", bool(obj.lattice))
    n = int(x.shape[0])
    if obj.radii is not None:
        radii = _as_array(obj.radii, np.float64, "radii", n)
        if obj.lattice:
            raise InputError("lattice sites have no per-grain radii")
        if not np.all(np.isfinite(radii) & (radii > 0)):
            raise InputError("radii must be positive and finite")
        object.__setattr__(obj, "radii", radii)
    return n


def _grain_radii(obj: Any) -> np.ndarray:
    if obj.radii is not None:
        return obj.radii
    radii = np.full(obj.n, obj.radius)
    radii.setflags(write=False)
    return radii


@dataclass(frozen=True)
class Snapshot:
    """A configuration of grains at rest (or at any moment the engine is asked).

    Parameters
    ----------
    x, y : ndarray of float64, shape (N,)
        Centres, in cell units.  For a periodic bin ``0 <= x < width``.
    radius : float
        Grain radius in cell units (0.5 for the lattice automata).
    width : float
        Width L of the bin in cell units.
    boundary : {"periodic", "walls"}
        Side boundary.
    support_left, support_right : ndarray of int64, shape (N,)
        Supporting grain on each side, or one of the ``SUPPORT_*`` codes.
    source : str
        Which engine made it (``"pseudo"``, ``"lattice-a"``, ``"lattice-b"``,
        ``"reference"``, or anything a user builds by hand).
    lattice : bool
        True for the lattice automata: ``x``, ``y`` are integer site coordinates.
    radii : ndarray of float64, shape (N,), or None
        Per-grain radii of a size-dispersed packing; None (the default) when every
        grain has ``radius``.  With ``radii``, ``radius`` is the engine's nominal
        radius R, the unit its dispersity is drawn around.
    """

    x: np.ndarray
    y: np.ndarray
    radius: float
    width: float
    boundary: str
    support_left: np.ndarray
    support_right: np.ndarray
    source: str
    lattice: bool = False
    radii: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = _set_geometry_fields(self)
        object.__setattr__(
            self, "support_left", _as_array(self.support_left, np.int64, "support_left", n)
        )
        object.__setattr__(
            self, "support_right", _as_array(self.support_right, np.int64, "support_right", n)
        )
        object.__setattr__(self, "source", str(self.source))

    @property
    def n(self) -> int:
        """Number of grains."""
        return int(self.x.shape[0])

    @property
    def periodic(self) -> bool:
        return self.boundary == "periodic"

    @property
    def dispersed(self) -> bool:
        """True when the grains carry radii of their own (``radii`` is not None)."""
        return self.radii is not None

    def grain_radii(self) -> np.ndarray:
        """Radius of every grain (``radii``, or ``radius`` repeated); read-only."""
        return _grain_radii(self)


@dataclass(frozen=True)
class Geometry:
    """Where the grains are, without their supports: all a packing fraction needs.

    The fields mean what they mean in :class:`Snapshot`.  Engines hand this out
    after every event (:meth:`Pile.geometry`) because finding every grain's
    supports costs as much as a small avalanche.
    """

    x: np.ndarray
    y: np.ndarray
    radius: float
    width: float
    boundary: str
    lattice: bool = False
    radii: np.ndarray | None = None

    def __post_init__(self) -> None:
        _set_geometry_fields(self)

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @property
    def periodic(self) -> bool:
        return self.boundary == "periodic"

    @property
    def dispersed(self) -> bool:
        return self.radii is not None

    def grain_radii(self) -> np.ndarray:
        """Radius of every grain (``radii``, or ``radius`` repeated); read-only."""
        return _grain_radii(self)


@dataclass(frozen=True)
class Event:
    """What one perturbation did: a floor grain removed, the avalanche, re-deposition.

    Parameters
    ----------
    removed : int
        Index of the grain taken from the floor (it keeps its index when it is
        re-deposited on the top surface).
    size : int
        Total number of grain displacements (moves) during the avalanche.
    grains : int
        Number of distinct grains that moved.
    lifetime : int
        Number of time steps with at least one move.
    moved : ndarray of int64
        Indices of the distinct grains that moved (for pictures such as the
        paper's Fig. 1; not written to the event table).
    removed_xy, replaced_xy : tuple of float
        Where the removed grain was taken from and where it was re-deposited.
    path : float or None
        Total length of the paths the moves travelled, in units of the step delta
        (a fall by delta or a roll by theta is 1); None when the engine does not
        record it (the ``path`` column of the event table is then absent).
    """

    removed: int
    size: int
    grains: int
    lifetime: int
    moved: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    removed_xy: tuple[float, float] = (np.nan, np.nan)
    replaced_xy: tuple[float, float] = (np.nan, np.nan)
    path: float | None = None

    COLUMNS: ClassVar[tuple[str, ...]] = ("removed", "size", "grains", "lifetime")


@runtime_checkable
class Pile(Protocol):
    """The shape of every engine.

    An engine is built by a classmethod ``deposit(grains=..., width=..., rng=..., **options)``
    that makes the initial packing.  Its state can be saved and restored exactly
    (``checkpoint`` / ``from_checkpoint``), which is what makes killed runs resumable
    with identical output: the restored pile must produce the same future
    events, bit for bit, as the pile that was never saved.
    """

    source: str

    def snapshot(self) -> Snapshot: ...

    def geometry(self) -> Geometry: ...

    def avalanche(self) -> Event: ...

    def checkpoint(self) -> dict[str, np.ndarray]: ...

    @classmethod
    def from_checkpoint(cls, state: dict[str, np.ndarray]) -> Pile: ...

    def parameters(self) -> dict[str, Any]: ...


def nearest_floor_grain(floor: np.ndarray, x: np.ndarray, at: float, width: float,
                        periodic: bool) -> int:
    """The grain of ``floor`` (indices) whose centre is nearest ``x = at`` along the floor.

    Distances by the minimum image in a periodic bin; equal distances go to the lower
    index, so that the choice depends on the positions only.  ``RuntimeError`` when
    ``floor`` is empty (a pile with no floor grain is a broken state, not bad input).
    """
    floor = np.sort(np.asarray(floor, dtype=np.int64))
    if floor.size == 0:
        raise RuntimeError("no grain on the floor to remove")
    dx = np.asarray(x, dtype=np.float64)[floor] - float(at)
    if periodic:
        dx = dx - width * np.round(dx / width)
    return int(floor[int(np.argmin(np.abs(dx)))])


def drop_position(at: float, width: float, radius: float, periodic: bool) -> float:
    """Where a grain asked to be dropped at ``x = at`` is released.

    Periodic: ``at`` folded into ``[0, L)``; walls: clipped into ``[R, L - R]``, where
    a disc centre fits between the walls.
    """
    at = float(at)
    if not math.isfinite(at):
        raise InputError(f"drop x must be finite, got {at!r}")
    if periodic:
        folded = at % width
        return 0.0 if folded >= width else float(folded)
    return float(min(max(at, radius), width - radius))


@runtime_checkable
class PositionalPile(Protocol):
    """A pile that can be perturbed at given places (the chained comparison).

    ``avalanche_at(remove_x, drop_x)`` is :meth:`Pile.avalanche` with the two random
    places given instead of drawn: the floor grain nearest ``remove_x``
    (:func:`nearest_floor_grain`, by the engine's own floor) is removed, the bin
    relaxed, and the grain re-deposited from above at ``drop_position(drop_x)``.
    Other random numbers of the dynamics (the pseudo-dynamics' update order) still
    come from the pile's generator.  Engines that follow the same sequence of places
    from the same start can then be compared event by event.
    """

    def avalanche_at(self, remove_x: float, drop_x: float) -> Event: ...
