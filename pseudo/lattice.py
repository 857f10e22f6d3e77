"""The paper's lattice automata: model A (arches may form) and model B (they may not).

Manna and Khakhar (1998), second half: a square lattice of width ``L``,
periodic in ``x``, gravity along ``-y``, a sticky floor; a site is occupied by
one grain or vacant.  A grain at ``C(i, j)`` sees ``LU(i-1, j+1)``,
``L(i-1, j)``, ``LD(i-1, j-1)``, ``D(i, j-1)``, ``RD(i+1, j-1)``,
``R(i+1, j)``, ``RU(i+1, j+1)`` and falls to ``D`` or rolls to ``LD``/``RD``
by the rules printed in the paper (see :mod:`pseudo._lattice_kernels` for
the rule table, and :func:`site_move` to apply it to one 3x3 neighbourhood).

The engine follows the :class:`engine_api.Pile` protocol, so the run driver,
the files and the analysis treat it like the disc engine.
"""

from __future__ import annotations

import json
from typing import Any, ClassVar

import numpy as np

from engine_api import Event, Geometry, InputError, Snapshot, check_count
from pseudo import _lattice_kernels as kernels
from pseudo._random import new_state

__all__ = [
    "DEPOSITIONS",
    "EXAMINES",
    "MODELS",
    "REMOVALS",
    "UPDATE_ORDERS",
    "LatticePile",
    "site_move",
]

MODELS = {"A": kernels.MODEL_A, "B": kernels.MODEL_B}
UPDATE_ORDERS = {
    "random": kernels.ORDER_RANDOM,
    "sweep": kernels.ORDER_SWEEP,
    "sweep-down": kernels.ORDER_SWEEP_DOWN,
    "parallel": kernels.ORDER_PARALLEL,
    "queue": kernels.ORDER_QUEUE,
}
EXAMINES = {"neighbours": kernels.SCOPE_NEIGHBOURS, "all": kernels.SCOPE_ALL}
#: Deposition rules: name -> (kernel rule, model whose rules it follows; None = the pile's own).
DEPOSITIONS: dict[str, tuple[int, str | None]] = {
    "restructuring": (kernels.DEPOSIT_RESTRUCTURING, None),
    "model": (kernels.DEPOSIT_MODEL, None),
    "rules-a": (kernels.DEPOSIT_MODEL, "A"),
    "rules-b": (kernels.DEPOSIT_MODEL, "B"),
}


def _deposition_codes(deposition: str, model: str) -> tuple[int, int]:
    rule, rules_of = DEPOSITIONS[deposition]
    return rule, MODELS[rules_of or model]


REMOVALS = {"floor": kernels.REMOVE_FLOOR, "column": kernels.REMOVE_COLUMN}

_MOVE_NAMES = {
    kernels.STAY: "stay",
    kernels.FALL: "fall",
    kernels.ROLL_LEFT: "left",
    kernels.ROLL_RIGHT: "right",
}

#: Minimum number of vacant rows kept above the highest grain, so that a
#: re-deposited grain always finds room and ``LU``/``RU`` of the top grains
#: lie inside the grid (rows above the grid count as vacant anyway).
_HEADROOM = 4


def _choice(value: Any, table: dict[str, int], name: str) -> str:
    if not isinstance(value, str) or value not in table:
        raise InputError(f"{name} must be one of {', '.join(map(repr, table))}, got {value!r}")
    return value


def _seed_from(rng: np.random.Generator) -> np.ndarray:
    """A fresh splitmix64 state drawn from ``rng`` (one draw per kernel call)."""
    return new_state(_draw_seed(rng))


#: Bit generators whose ``random_raw()`` is the 64-bit word ``Generator.integers`` consumes.
_RAW_64_BIT = (np.random.PCG64, np.random.PCG64DXSM, np.random.Philox, np.random.SFC64)


def _draw_seed(rng: np.random.Generator) -> int:
    """``int(rng.integers(2**63))``, the same number and the same Generator state after it.

    For the range ``[0, 2**63)`` numpy's bounded draw (Lemire's method) takes one
    64-bit word ``w`` and returns ``w >> 1`` with no rejection, so for a bit
    generator that makes 64-bit words this is ``random_raw() >> 1``, at a fifth of
    the cost (the tests compare the two); any other bit generator is asked through
    ``integers``.
    """
    bit_generator = rng.bit_generator
    if type(bit_generator) in _RAW_64_BIT:
        return bit_generator.random_raw() >> 1
    return int(rng.integers(2**63))


def site_move(neighbourhood: Any, *, model: str, rng: Any = None) -> str:
    """Apply the rules of ``model`` to the grain at the centre of a 3x3 picture.

    Parameters
    ----------
    neighbourhood : array_like of bool, shape (3, 3)
        Occupation drawn as on the page, top row first::

            [[LU, U, RU],
             [L,  C, R ],
             [LD, D, RD]]

        ``C`` must be occupied; ``U`` is ignored by the rules.  The centre is
        taken to lie above the floor (row 1 of a lattice whose row 0 is the
        bottom row of the picture).
    model : {"A", "B"}
        Which automaton's fall rule applies (the roll rules are shared).
    rng : seed or numpy Generator, optional
        Tosses the fair coin when ``LD, L, RD, R`` are all vacant over an
        occupied ``D`` (paper: "with probability 1/2").

    Returns
    -------
    {"stay", "fall", "left", "right"}
        ``"left"`` is a roll to ``LD``, ``"right"`` a roll to ``RD``.
    """
    picture = np.asarray(neighbourhood)
    if picture.shape != (3, 3):
        raise InputError(f"neighbourhood must have shape (3, 3), got {picture.shape}")
    picture = picture.astype(bool)
    if not picture[1, 1]:
        raise InputError("the centre site C of the neighbourhood must be occupied")
    model_code = MODELS[_choice(model, MODELS, "model")]
    generator = np.random.default_rng(rng)
    # A 5-wide lattice so that the periodic wrap does not fold L onto R.
    grid = np.full((3, 5), kernels.VACANT, dtype=np.int32)
    for row in range(3):
        for column in range(3):
            if picture[row, column]:
                grid[2 - row, column + 1] = 3 * row + column
    code = kernels.decide(grid, 2, 1, model_code, _seed_from(generator))
    return _MOVE_NAMES[int(code)]


class LatticePile:
    """A pile of grains on the square lattice, relaxed by model A or model B.

    Build one with :meth:`deposit` (random ballistic deposition with
    restructuring) or :meth:`from_sites` (a hand-built configuration).

    Deposition rule (initial pattern and every re-deposition), ``deposition=``:

    ``"model"`` (default): random ballistic deposition with restructuring by
    the automaton itself.  A grain is released above a uniformly random
    column; it enters just above the pile (the lowest row above every grain of
    its column and both neighbouring columns, since higher up all seven
    neighbours are vacant and it falls under any rule) and then moves down by
    its model's fall and roll rules, every other grain fixed, until it stays.
    On the way down it can be held over a vacant site by its side
    neighbours, which leaves the holes of the pattern.  For a lone grain
    the A and B rules give the same path (the rules differ only when ``LU``
    or ``RU`` is occupied over a vacant ``L``/``R`` pair, which a grain
    coming down from above does not meet in practice; the tests check the
    patterns agree), so the initial pattern is the same for both models for
    one seed, as the paper says, and its density is about 0.91 (paper:
    0.907 +- 0.005).

    ``"rules-a"``, ``"rules-b"``: the same with the rules of model A or B
    whatever the pile's model.

    ``"restructuring"``: the grain falls vertically until the site directly
    below it is occupied (or it reaches row 0), then follows the steepest
    descent: it rolls to ``LD`` if ``LD`` and ``L`` are vacant, to ``RD`` if
    ``RD`` and ``R`` are vacant (a fair coin if both), falls whenever the site
    below is vacant, and stops when neither roll is open.  Every grain then
    rests on the grain below it, so the pattern is solid columns of density
    exactly 1; it is kept to measure what the choice does to the plateau.

    Avalanche (:meth:`avalanche`): a grain is taken from the bottom
    (``removal="floor"``: a uniformly random occupied site of row 0;
    ``"column"``: the lowest grain of a uniformly random non-empty column),
    the lattice relaxes in time steps (see ``update_order`` and ``examine``),
    then the same grain index is re-deposited at a uniformly random column.

    Randomness: every kernel call (the whole initial deposition, each
    avalanche) runs on its own splitmix64 stream (:mod:`pseudo._random`)
    seeded by one ``rng.integers(2**63)`` draw from the pile's Generator, so
    the Generator's state is the whole random state of the pile and a
    checkpoint of it makes the future exact.

    Parameters (keyword, to :meth:`deposit`)
    ----------------------------------------
    model : {"A", "B"}
        Fall rule (A: ``LD, L, LU`` or ``RD, R, RU`` or ``LD, RD`` vacant;
        B: ``LD, L`` or ``RD, R`` or ``LD, RD`` vacant).
    update_order : {"random", "sweep", "sweep-down", "parallel", "queue"}
        Within one time step every examined grain is examined once and moves
        at most once.  ``"random"`` (default): random sequential, a fresh
        random order each step, each grain against the current lattice.
        ``"sweep"`` / ``"sweep-down"``: the same in a fixed raster order,
        bottom (top) row first, left to right within a row.  ``"parallel"``:
        synchronous; all examined grains decide against the lattice at the
        start of the step, two grains aiming at one site are resolved by a
        uniformly random winner and the losers stay (they try again next step).
        ``"queue"``: sequential in the order the candidates were found (first
        found, first examined; only with ``examine="neighbours"``).
    examine : {"neighbours", "all"}
        Which grains a time step examines.  ``"neighbours"`` (default): the
        grains next to a change made in the previous step (the first step:
        next to the removed grain); a grain made unstable during a step waits
        for the next step.  ``"all"``: each step is a sweep over every grain of
        the lattice, so a grain made unstable during the step moves in the
        same step if its turn in the sweep is still to come (emulated exactly
        at the cost of the grains near changes; see
        ``pseudo._lattice_kernels._relax_steps_all``).  With
        ``update_order="parallel"`` the two are the same dynamics.
    boundary : {"periodic"}
        The paper's lattice is periodic in ``x``; walls are not implemented.
    deposition : {"model", "rules-a", "rules-b", "restructuring"}
        Deposition rule, as above (default ``"model"``).
    removal : {"floor", "column"}
        Which bottom grain an avalanche removes, as above.

    Notes
    -----
    Site ``(x, y)`` is reported as the float centre ``(x, y)`` with radius 0.5,
    so neighbouring sites touch.  Avalanche size ``s`` is the total number of
    moves (one fall or roll moves a grain by one site), ``grains`` the number
    of distinct grains moved, ``lifetime`` the number of time steps with at
    least one move.
    """

    #: The batch kernel of :meth:`avalanches` (a subclass may pick another with the same
    #: signature, as ``avalanches bench --variant`` does to time a changed kernel module).
    _avalanche_batch: ClassVar = staticmethod(kernels.avalanche_batch)

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        *,
        width: int,
        model: str,
        update_order: str,
        deposition: str,
        removal: str,
        rng: np.random.Generator,
        examine: str = "neighbours",
        events: int = 0,
    ) -> None:
        self.width = width
        self.model = model
        self.update_order = update_order
        self.examine = examine
        self.deposition = deposition
        self.removal = removal
        self.boundary = "periodic"
        self.source = f"lattice-{model.lower()}"
        self._rng = rng
        self.events = events
        self._gx = np.ascontiguousarray(x, dtype=np.int64).copy()
        self._gy = np.ascontiguousarray(y, dtype=np.int64).copy()
        n = self._gx.shape[0]
        self._grid = np.full((0, width), kernels.VACANT, dtype=np.int32)
        self._top = int(self._gy.max(initial=0))
        self._ensure_headroom(minimum_height=3 * (n // width + 1) + 16)
        self._work = np.zeros((9, n + 1), dtype=np.int64)  # see kernels.relax
        self._times = np.zeros((2, max(n, 1)), dtype=np.float64)
        self._stamps = np.zeros(3, dtype=np.int64)
        self._moved = np.zeros(max(n, 1), dtype=np.int64)
        self._out = np.zeros(8, dtype=np.int64)
        self._state = np.zeros(1, dtype=np.uint64)

    # ------------------------------------------------------------------ building
    @classmethod
    def _check_options(
        cls,
        model: Any,
        update_order: Any,
        boundary: Any,
        deposition: Any,
        removal: Any,
        examine: Any,
    ) -> tuple[str, str, str, str, str]:
        model = _choice(model, MODELS, "model")
        update_order = _choice(update_order, UPDATE_ORDERS, "update_order")
        if boundary != "periodic":
            raise InputError(
                f"boundary must be 'periodic' for the lattice automata, got {boundary!r}"
            )
        deposition = _choice(deposition, DEPOSITIONS, "deposition")
        removal = _choice(removal, REMOVALS, "removal")
        examine = _choice(examine, EXAMINES, "examine")
        if update_order == "queue" and examine != "neighbours":
            raise InputError(
                "update_order='queue' needs examine='neighbours' (a sweep has no queue)"
            )
        return model, update_order, deposition, removal, examine

    @classmethod
    def deposit(
        cls,
        *,
        grains: int,
        width: int,
        rng: Any = None,
        model: str = "A",
        update_order: str = "random",
        boundary: str = "periodic",
        deposition: str = "model",
        removal: str = "floor",
        examine: str = "neighbours",
        **unknown: Any,
    ) -> LatticePile:
        """Build the initial pattern by random ballistic deposition with restructuring.

        Parameters
        ----------
        grains : int
            Number of grains N (>= 1).
        width : int
            Lattice width L in sites (>= 3, so that ``L`` and ``R`` differ).
        rng : seed or numpy Generator
            All randomness of the pile (deposition and every later avalanche)
            comes from this Generator.
        model, update_order, boundary, deposition, removal, examine
            See the class docstring.  Any other option (for example the disc
            engine's ``delta`` or ``radius``) is a ``ValueError``.
        """
        if unknown:
            names = ", ".join(sorted(unknown))
            raise InputError(f"the lattice engine has no option {names}")
        grains = check_count(grains, "grains", 1)
        width = check_count(width, "width", 3)
        model, update_order, deposition, removal, examine = cls._check_options(
            model, update_order, boundary, deposition, removal, examine
        )
        generator = np.random.default_rng(rng)
        empty = np.zeros(0, dtype=np.int64)
        pile = cls(
            empty,
            empty,
            width=width,
            model=model,
            update_order=update_order,
            deposition=deposition,
            removal=removal,
            rng=generator,
            examine=examine,
        )
        pile._gx = np.zeros(grains, dtype=np.int64)
        pile._gy = np.zeros(grains, dtype=np.int64)
        pile._work = np.zeros((9, grains + 1), dtype=np.int64)
        pile._times = np.zeros((2, grains), dtype=np.float64)
        pile._moved = np.zeros(grains, dtype=np.int64)
        # Room for a column holding every grain: deposition cannot run out of rows.
        pile._grid = np.full((grains + _HEADROOM + 2, width), kernels.VACANT, dtype=np.int32)
        done = kernels.deposit_all(
            pile._grid,
            pile._gx,
            pile._gy,
            np.zeros(width, dtype=np.int64),
            np.zeros(pile._grid.shape[0], dtype=np.int64),
            _deposition_codes(deposition, model)[1],
            _deposition_codes(deposition, model)[0],
            _seed_from(generator),
        )
        if done != grains:  # pragma: no cover - the grid holds a full column
            msg = f"deposition ran out of rows after {done} grains"
            raise RuntimeError(msg)
        pile._rebuild_grid(3 * (grains // width + 1) + 16)
        return pile

    @classmethod
    def from_sites(
        cls,
        x: Any,
        y: Any,
        *,
        width: int,
        rng: Any = None,
        model: str = "A",
        update_order: str = "random",
        boundary: str = "periodic",
        deposition: str = "model",
        removal: str = "floor",
        examine: str = "neighbours",
    ) -> LatticePile:
        """A pile with grain ``k`` on site ``(x[k], y[k])``, as given (not relaxed).

        Raises ``ValueError`` for sites outside ``0 <= x < width``, ``y >= 0``
        or two grains on one site.
        """
        width = check_count(width, "width", 3)
        model, update_order, deposition, removal, examine = cls._check_options(
            model, update_order, boundary, deposition, removal, examine
        )
        xs = np.asarray(x)
        ys = np.asarray(y)
        if xs.ndim != 1 or xs.shape != ys.shape or xs.shape[0] == 0:
            raise InputError("x and y must be non-empty one-dimensional arrays of one length")
        if not (np.issubdtype(xs.dtype, np.integer) or np.all(xs == np.round(xs))) or not (
            np.issubdtype(ys.dtype, np.integer) or np.all(ys == np.round(ys))
        ):
            raise InputError("site coordinates x and y must be integers")
        xs = xs.astype(np.int64)
        ys = ys.astype(np.int64)
        if xs.min() < 0 or xs.max() >= width or ys.min() < 0:
            raise InputError(f"sites must have 0 <= x < {width} and y >= 0")
        if np.unique(ys * width + xs).shape[0] != xs.shape[0]:
            raise InputError("two grains on one site")
        return cls(
            xs,
            ys,
            width=width,
            model=model,
            update_order=update_order,
            deposition=deposition,
            removal=removal,
            rng=np.random.default_rng(rng),
            examine=examine,
        )

    # ------------------------------------------------------------------ grid upkeep
    def _rebuild_grid(self, height: int) -> None:
        self._top = int(self._gy.max(initial=0))
        height = max(height, self._top + _HEADROOM + 2)
        self._grid = np.full((height, self.width), kernels.VACANT, dtype=np.int32)
        self._grid[self._gy, self._gx] = np.arange(self._gx.shape[0], dtype=np.int32)
        # Column heights and grains per row, which the kernels keep up to date.
        self._heights = np.zeros(self.width, dtype=np.int64)
        np.maximum.at(self._heights, self._gx, self._gy + 1)
        self._row_count = np.bincount(self._gy, minlength=height).astype(np.int64)
        # Per-site scratch of the sequential move loop (kernels._relax_sequential),
        # with a spare row after the grid's.
        self._marks = np.zeros((height + 1, self.width, 3), dtype=np.int64)

    def _ensure_headroom(self, minimum_height: int = 0) -> None:
        """Grow the grid so that vacant rows remain above the highest grain.

        The grid height never changes a result (rows above it count as
        vacant), so growing it is invisible to the dynamics.
        """
        # Grains only move down in an avalanche; only a re-deposited grain can
        # rise above the previous top, so the caller raises ``_top`` after it.
        top = self._top
        if self._grid.shape[0] < max(minimum_height, top + _HEADROOM + 2):
            self._rebuild_grid(max(minimum_height, 2 * self._grid.shape[0], top + 64))

    # ------------------------------------------------------------------ protocol
    @property
    def n(self) -> int:
        """Number of grains."""
        return int(self._gx.shape[0])

    def sites(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the integer site coordinates ``(x, y)`` of every grain."""
        return self._gx.copy(), self._gy.copy()

    def occupation(self) -> np.ndarray:
        """Boolean occupation ``[y, x]`` up to the highest occupied row."""
        top = int(self._gy.max(initial=0)) + 1
        return self._grid[:top] != kernels.VACANT

    def snapshot(self) -> Snapshot:
        """The configuration now, with ``lattice=True`` and radius 0.5.

        Supports: a floor grain (row 0) has ``-1`` (floor) on both sides; a
        grain over an occupied ``D`` rests on it, and ``D``'s index is given
        on both sides; a grain over a vacant ``D`` (held in an arch) has on
        each side the first occupied site of ``LD, L, LU`` (left) and
        ``RD, R, RU`` (right), or ``-3`` if that side is empty.
        """
        left = np.empty(self.n, dtype=np.int64)
        right = np.empty(self.n, dtype=np.int64)
        kernels.supports(self._grid, self._gx, self._gy, left, right)
        return Snapshot(
            x=self._gx.astype(np.float64),
            y=self._gy.astype(np.float64),
            radius=0.5,
            width=float(self.width),
            boundary=self.boundary,
            support_left=left,
            support_right=right,
            source=self.source,
            lattice=True,
        )

    def geometry(self) -> Geometry:
        """The occupied sites now, without supports (cheaper than :meth:`snapshot`)."""
        return Geometry(x=self._gx.astype(np.float64), y=self._gy.astype(np.float64),
                        radius=0.5, width=float(self.width), boundary=self.boundary,
                        lattice=True)

    def site_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the grains per row (up to the highest grain) and the column heights.

        ``row_counts[y]`` is the number of grains in row ``y``; ``heights[x]`` is one
        more than the highest occupied row of column ``x`` (0 if empty).  The kernels
        keep both move by move, so this costs O(height + L), not O(N); it is what
        :func:`comparison.measure.packing.lattice_packing_fraction` reads.
        """
        return self._row_count[: self._top + 2].copy(), self._heights.copy()

    def band_counts(self) -> tuple[int, int]:
        """``(h_min, grains)``: the lowest column height and the grains in rows
        ``1 .. h_min - 2``, what :func:`comparison.measure.packing.lattice_band_fraction`
        turns into the bulk packing fraction; one compiled pass, without the copies of
        :meth:`site_counts` (the driver asks after every event)."""
        lowest, grains = kernels.band_counts(self._row_count, self._heights)
        return int(lowest), int(grains)

    def surface_mask(self) -> np.ndarray:
        """Which grains are seen from above (bool, N): those of :meth:`surface_grains`."""
        mask = np.zeros(self._gx.shape[0], dtype=bool)
        kernels.mark_surface(self._grid, self._heights, mask)
        return mask

    def surface_grains(self) -> np.ndarray:
        """Indices of the highest grain of every non-empty column (int64), in O(L).

        The grains seen from above (:mod:`comparison.measure.surface`), read from the
        column heights the kernels keep instead of from all N sites.
        """
        top = np.empty(self.width, dtype=np.int64)
        return top[: kernels.surface_grains(self._grid, self._heights, top)]

    def unstable_count(self) -> int:
        """How many grains the rules of the pile's model would move now (0 at rest)."""
        return int(kernels.count_unstable(self._grid, self._gx, self._gy, MODELS[self.model]))

    def relax(self, hole: tuple[int, int] | None = None) -> Event:
        """Relax the lattice as it stands (no removal, no re-deposition).

        For hand-built configurations (:meth:`from_sites`): every grain is a
        candidate in the first step (``hole=None``), or only the neighbours of
        site ``hole`` as after a removal.
        """
        state = _seed_from(self._rng)
        if hole is None:
            s, d, t = kernels.relax_from_all(
                self._grid,
                self._gx,
                self._gy,
                self._heights,
                self._row_count,
                MODELS[self.model],
                UPDATE_ORDERS[self.update_order],
                EXAMINES[self.examine],
                state,
                self._work,
                self._times,
                self._stamps,
                self._moved,
                self._marks,
            )
            return Event(
                removed=-1,
                size=int(s),
                grains=int(d),
                lifetime=int(t),
                moved=self._moved[:d].copy(),
            )
        hx, hy = int(hole[0]), int(hole[1])
        if not (0 <= hx < self.width and 0 <= hy < self._grid.shape[0]):
            raise InputError(f"hole {hole} lies outside the lattice")
        if self._grid[hy, hx] != kernels.VACANT:
            raise InputError(f"hole {hole} is occupied")
        s, d, t = kernels.relax(
            self._grid,
            self._gx,
            self._gy,
            self._heights,
            self._row_count,
            MODELS[self.model],
            UPDATE_ORDERS[self.update_order],
            EXAMINES[self.examine],
            hx,
            hy,
            state,
            self._work,
            self._times,
            self._stamps,
            self._moved,
            self._marks,
        )
        return Event(
            removed=-1, size=int(s), grains=int(d), lifetime=int(t), moved=self._moved[:d].copy()
        )

    def _perturbation_codes(self) -> tuple[int, ...]:
        """The kernel codes of the rules, order, removal and deposition, as the
        avalanche kernels take them."""
        return (MODELS[self.model], UPDATE_ORDERS[self.update_order], EXAMINES[self.examine],
                REMOVALS[self.removal], *_deposition_codes(self.deposition, self.model))

    def avalanche(self) -> Event:
        """Remove a bottom grain, relax in time steps, re-deposit it at a random column."""
        self._ensure_headroom()
        # The stream of this event, seeded as _seed_from does, in an array kept for it.
        self._state[0] = _draw_seed(self._rng)
        ok = kernels.avalanche(
            self._grid,
            self._gx,
            self._gy,
            self._heights,
            self._row_count,
            *self._perturbation_codes(),
            self._state,
            self._work,
            self._times,
            self._stamps,
            self._moved,
            self._marks,
            self._out,
        )
        if not ok:  # pragma: no cover - headroom is ensured and row 0 is never empty
            msg = "no grain could be removed or re-deposited"
            raise RuntimeError(msg)
        removed, hole_x, hole_y, size, distinct, lifetime, x, y = self._out.tolist()
        self.events += 1
        if y > self._top:
            self._top = y
        return Event(
            removed=removed,
            size=size,
            grains=distinct,
            lifetime=lifetime,
            moved=self._moved[:distinct].copy(),
            removed_xy=(float(hole_x), float(hole_y)),
            replaced_xy=(float(x), float(y)),
        )

    def avalanches(self, count: int, *, surface_and_band: bool = False) -> dict[str, np.ndarray]:
        """``count`` avalanches in one kernel call: the same events as ``count`` calls of
        :meth:`avalanche`, without the per-event Python cost.

        The per-event seeds are drawn as ``rng.integers(2**63, size=count)``,
        which consumes the Generator exactly as ``count`` single draws do, so
        the events, the final pile and the Generator state are bit-identical
        to a loop over :meth:`avalanche` (the tests check it).

        Parameters
        ----------
        count : int
        surface_and_band : bool
            Also return, per event, what the run driver records besides the event:
            ``reached_surface`` (1 if one of the grains seen from above before the
            event, :meth:`surface_mask`, moved in it) and ``band_lowest``,
            ``band_grains`` (:meth:`band_counts` after it).

        Returns
        -------
        dict of int64 arrays, shape (count,)
            ``removed``, ``size``, ``grains``, ``lifetime``, and the sites
            ``removed_x``, ``removed_y``, ``replaced_x``, ``replaced_y``.
            The moved grains of each event are not kept.

        Examples
        --------
        >>> pile = LatticePile.deposit(grains=400, width=20, model="A", rng=1)
        >>> events = pile.avalanches(5, surface_and_band=True)
        >>> events["size"].shape, pile.events
        ((5,), 5)
        """
        count = check_count(count, "count", 0)
        names = ["removed", "removed_x", "removed_y", "size", "grains", "lifetime",
                 "replaced_x", "replaced_y"]
        if surface_and_band:
            names += ["reached_surface", "band_lowest", "band_grains"]
        table = np.zeros((count, len(names)), dtype=np.int64)
        surface_mask = np.zeros(self._gx.shape[0], dtype=bool)
        tops = np.empty(self.width, dtype=np.int64)
        # Chunks bound the rows the grid must hold above the pile: each event
        # raises the top by one row at most.
        chunk = 256
        done = 0
        while done < count:
            todo = min(chunk, count - done)
            seeds = self._rng.integers(2**63, size=todo)
            self._ensure_headroom(minimum_height=self._top + todo + _HEADROOM + 2)
            finished = self._avalanche_batch(
                self._grid,
                self._gx,
                self._gy,
                self._heights,
                self._row_count,
                *self._perturbation_codes(),
                seeds,
                self._work,
                self._times,
                self._stamps,
                self._moved,
                self._marks,
                table[done : done + todo],
                surface_and_band,
                surface_mask,
                tops,
            )
            if finished != todo:  # pragma: no cover - headroom is ensured
                msg = "no grain could be removed or re-deposited"
                raise RuntimeError(msg)
            self._top = max(self._top, int(table[done : done + todo, 7].max()))
            self.events += todo
            done += todo
        return {name: table[:, column].copy() for column, name in enumerate(names)}

    def parameters(self) -> dict[str, Any]:
        """Every parameter that changes results (JSON-able)."""
        return {
            "engine": self.source,
            "model": self.model,
            "width": self.width,
            "grains": self.n,
            "update_order": self.update_order,
            "boundary": self.boundary,
            "deposition": self.deposition,
            "removal": self.removal,
            "examine": self.examine,
        }

    def checkpoint(self) -> dict[str, np.ndarray]:
        """Everything a restored pile needs to continue bit for bit."""
        return {
            "x": self._gx.copy(),
            "y": self._gy.copy(),
            "parameters": np.array(json.dumps(self.parameters(), sort_keys=True)),
            "rng": np.array(json.dumps(self._rng.bit_generator.state, sort_keys=True)),
            "events": np.array(self.events, dtype=np.int64),
        }

    @classmethod
    def from_checkpoint(cls, state: dict[str, np.ndarray]) -> LatticePile:
        """The pile saved by :meth:`checkpoint`, ready to produce the same future events."""
        for key in ("x", "y", "parameters", "rng"):
            if key not in state:
                raise InputError(f"checkpoint lacks {key!r}")
        parameters = json.loads(str(state["parameters"][()]))
        rng_state = json.loads(str(state["rng"][()]))
        bit_generator = getattr(np.random, rng_state["bit_generator"])()
        bit_generator.state = rng_state
        pile = cls.from_sites(
            state["x"],
            state["y"],
            width=int(parameters["width"]),
            rng=np.random.Generator(bit_generator),
            model=parameters["model"],
            update_order=parameters["update_order"],
            boundary=parameters["boundary"],
            deposition=parameters["deposition"],
            removal=parameters["removal"],
            examine=parameters["examine"],
        )
        pile.events = int(state["events"][()]) if "events" in state else 0
        return pile
