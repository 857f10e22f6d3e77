"""The rigid-body reference: frictional discs poured under gravity, undermined from the floor.

Discs of radius ``R`` and mass 1 under gravity ``g = 2R`` (time unit ``tau = sqrt(2R/g) = 1``)
with rigid frictional contacts (Chipmunk2D through pymunk), side walls, and a sticky
floor (a disc touching it is frozen there), poured sequentially or as rain and undermined
like the disc engine: a floor disc removed, the bin relaxed to rest, the disc re-dropped.
Size = grains = discs displaced by more than ``move_threshold * 2R``; lifetime = time
steps to rest.  The physics, the rest criterion (displacements over sliding windows, not
speeds), the pours, exact resume and the support rule are set out in
``docs/reference-pymunk.md``.  Size dispersity (``dispersity``, off by default) is
that of the LAMMPS reference, :mod:`reference.dispersity`: ``R`` the mean radius,
masses ``(r_i / R)^2``, radii drawn from the pile's generator before the pour.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import numpy as np

from engine_api import (
    DEFAULT_RADIUS,
    SUPPORT_FLOOR,
    SUPPORT_NONE,
    SUPPORT_WALL,
    Event,
    Geometry,
    InputError,
    Snapshot,
    check_count,
    check_number,
    check_same_radius,
    drop_position,
    nearest_floor_grain,
    start_geometry,
)
from reference._chipmunk import PARTNER_FLOOR, PARTNER_WALL_LEFT, PARTNER_WALL_RIGHT, Bin
from reference._lammps import top_contact_height
from reference.dispersity import (
    check_dispersity,
    disc_masses,
    draw_radii,
    infer_dispersity,
    radius_range,
)
from reference.landing import REDEPOSITS, landing_position

__all__ = ["DEFAULT_RADIUS", "POURS", "Relaxation", "RigidParameters", "RigidPile"]

POURS = ("sequential", "rain")


@dataclass(frozen=True)
class RigidParameters:
    """Every parameter that changes the reference's results.

    Parameters
    ----------
    grains : int
        Number of discs N.
    width : float
        Bin width L between the walls (cell units).
    friction : float
        Coulomb friction coefficient mu of disc-disc and disc-wall contacts.
    radius : float
        Disc radius R (cell units).
    pour : {"sequential", "rain"}
        How the initial packing is made (module docstring).
    rain_batch : int
        Discs per batch for ``pour="rain"``; 0 means ``max(1, int(L / (4R)))``.
    time_step : float
        Time step (units of tau = sqrt(2R/g)); the unit of the lifetime.
    substeps : int
        Chipmunk steps per time step.
    iterations : int
        Chipmunk solver iterations per Chipmunk step.
    slop : float
        Chipmunk collision slop as a fraction of the diameter 2R.
    rest_speed : float
        Rest speed (units of sqrt(2Rg)): at rest, no disc moves farther than
        ``rest_speed * sqrt(2Rg) * rest_time`` within ``rest_time``.
    rest_time : float
        Length of the quiet window of the rest criterion (units of tau).
    move_threshold : float
        Displacement (fraction of the diameter) above which a disc counts as
        displaced by an avalanche.
    drop_gap : float
        Release height above the first contact below, as a fraction of the
        diameter.
    redeposit : {"notch", "release"}
        Where the undermined disc is released: ``drop_gap`` above the notch that
        falling and rolling over hard discs leads to from the drawn ``x``
        (:mod:`reference.landing`, default), or above the first contact below it,
        left to roll (as the pour; what checkpoints from before the option mean).
        The same choice, and the same default, as the LAMMPS reference
        (:mod:`reference.lammps`), so that the two references undermine alike.
    max_settle_time : float
        Longest relaxation (units of tau) before giving up on rest.
    boundary : str
        Always ``"walls"`` (pymunk has no periodic boundary).
    dispersity : {"none", "bidisperse", "uniform"}
        Size dispersity (module docstring; default none).
    """

    grains: int
    width: float
    friction: float = 0.5
    radius: float = DEFAULT_RADIUS
    pour: str = "sequential"
    rain_batch: int = 0
    time_step: float = 0.01
    substeps: int = 1
    iterations: int = 20
    slop: float = 1.0e-3
    rest_speed: float = 0.05
    rest_time: float = 0.5
    move_threshold: float = 0.1
    drop_gap: float = 0.1
    max_settle_time: float = 500.0
    boundary: str = "walls"
    dispersity: str = "none"
    redeposit: str = "notch"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "grains", check_count(self.grains, "grains", 1))
        set_(self, "width", check_number(self.width, "width", positive=True))
        set_(self, "friction", check_number(self.friction, "friction", positive=False))
        set_(self, "radius", check_number(self.radius, "radius", positive=True))
        if self.pour not in POURS:
            raise InputError(f"pour must be one of {POURS}, got {self.pour!r}")
        set_(self, "rain_batch", check_count(self.rain_batch, "rain_batch", 0))
        set_(self, "time_step", check_number(self.time_step, "time_step", positive=True))
        set_(self, "substeps", check_count(self.substeps, "substeps", 1))
        set_(self, "iterations", check_count(self.iterations, "iterations", 1))
        set_(self, "slop", check_number(self.slop, "slop", positive=False))
        set_(self, "rest_speed", check_number(self.rest_speed, "rest_speed", positive=True))
        set_(self, "rest_time", check_number(self.rest_time, "rest_time", positive=True))
        set_(
            self,
            "move_threshold",
            check_number(self.move_threshold, "move_threshold", positive=True),
        )
        set_(self, "drop_gap", check_number(self.drop_gap, "drop_gap", positive=False))
        set_(
            self,
            "max_settle_time",
            check_number(self.max_settle_time, "max_settle_time", positive=True),
        )
        if self.boundary != "walls":
            raise InputError(
                f"the reference engine has side walls only (pymunk has no periodic "
                f"boundary): boundary must be 'walls', got {self.boundary!r}"
            )
        check_dispersity(self.dispersity)
        if self.redeposit not in REDEPOSITS:
            raise InputError(f"redeposit must be one of {REDEPOSITS}, got {self.redeposit!r}")
        largest = radius_range(self.dispersity, self.radius)[1]
        if not self.width > 2.0 * largest:
            raise InputError(
                f"width must exceed the largest diameter {2.0 * largest}, got {self.width}"
            )
        if not self.max_settle_time > self.rest_time:
            raise InputError(
                f"max_settle_time ({self.max_settle_time}) must exceed rest_time "
                f"({self.rest_time})"
            )

    @property
    def gravity(self) -> float:
        """g = 2R (cell units per tau squared), so that tau = sqrt(2R/g) = 1."""
        return 2.0 * self.radius

    @property
    def batch(self) -> int:
        """Discs per rain batch."""
        return self.rain_batch or max(1, int(self.width / (4.0 * self.radius)))


@dataclass(frozen=True)
class Relaxation:
    """What one relaxation to rest took.

    Parameters
    ----------
    steps : int
        Time steps simulated, including the final quiet span ``2 rest_time``.
    lifetime : int
        Time steps until rest, ``t0`` of the rest criterion (``steps`` minus
        the quiet span; all of ``steps`` if rest was not reached).
    at_rest : bool
        False if ``max_settle_time`` ran out first.
    time_step : float
        Time step (tau).
    """

    steps: int
    lifetime: int
    at_rest: bool
    time_step: float

    @property
    def lifetime_time(self) -> float:
        """Physical time until rest (units of tau)."""
        return self.lifetime * self.time_step


def _generator_state(rng: np.random.Generator) -> np.ndarray:
    return np.array(json.dumps(rng.bit_generator.state, sort_keys=True))


def _generator_from_state(text: str) -> np.random.Generator:
    state = json.loads(text)
    name = state.get("bit_generator")
    bit_generator_class = getattr(np.random, str(name), None)
    if bit_generator_class is None:
        raise InputError(f"unknown bit generator {name!r} in checkpoint")
    bit_generator = bit_generator_class()
    bit_generator.state = state
    return np.random.Generator(bit_generator)


class RigidPile:
    """Frictional rigid discs in a walled bin with a sticky floor (pymunk 7).

    Build one with :meth:`deposit` (or :meth:`from_checkpoint`); see the module
    docstring for the physics, units and rules.

    Attributes
    ----------
    source : str
        ``"reference"``.
    last_relaxation : dict
        For the last :meth:`avalanche`: ``avalanche`` and ``redeposit``
        :class:`Relaxation` records (time steps, lifetime, at rest).
    steps_total : int
        Time steps simulated since the deposit started (all phases).
    """

    source: ClassVar[str] = "reference"

    def __init__(
        self,
        params: RigidParameters,
        *,
        x: np.ndarray,
        y: np.ndarray,
        frozen: np.ndarray,
        support_left: np.ndarray,
        support_right: np.ndarray,
        rng: np.random.Generator,
        events: int = 0,
        steps_total: int = 0,
        radii: np.ndarray | None = None,
    ) -> None:
        n = params.grains
        self.params = params
        #: Per-disc radii of a size-dispersed pile (None: every disc has ``radius``).
        self._radii = None if radii is None else np.array(radii, dtype=np.float64)
        if self._radii is not None and self._radii.shape != (n,):
            raise InputError(f"radii must have shape ({n},), got {self._radii.shape}")
        self._x = np.array(x, dtype=np.float64)
        self._y = np.array(y, dtype=np.float64)
        self._frozen = np.array(frozen, dtype=bool)
        self._support_left = np.array(support_left, dtype=np.int64)
        self._support_right = np.array(support_right, dtype=np.int64)
        for name, array in (
            ("x", self._x),
            ("y", self._y),
            ("frozen", self._frozen),
            ("support_left", self._support_left),
            ("support_right", self._support_right),
        ):
            if array.shape != (n,):
                raise InputError(f"{name} must have shape ({n},), got {array.shape}")
        self._rng = rng
        self.events = int(events)
        self.steps_total = int(steps_total)
        self.last_relaxation: dict[str, Relaxation] = {}
        #: Per-disc displacement of :meth:`from_snapshot`'s settling (None otherwise).
        self.settling_displacement: np.ndarray | None = None

    # -- construction ---------------------------------------------------------------

    @classmethod
    def deposit(
        cls,
        *,
        grains: int,
        width: float,
        rng: Any = None,
        friction: float = 0.5,
        boundary: str = "walls",
        pour: str = "sequential",
        radius: float = DEFAULT_RADIUS,
        rain_batch: int = 0,
        time_step: float = 0.01,
        substeps: int = 1,
        iterations: int = 20,
        slop: float = 1.0e-3,
        rest_speed: float = 0.05,
        rest_time: float = 0.5,
        move_threshold: float = 0.1,
        drop_gap: float = 0.1,
        max_settle_time: float = 500.0,
        max_height: float | None = None,
        dispersity: str = "none",
        redeposit: str = "notch",
        **unknown: Any,
    ) -> RigidPile:
        """Pour ``grains`` discs into a bin of width ``width`` and let them settle.

        Parameters
        ----------
        grains : int
            Number of discs N.
        width : float
            Bin width L (cell units).
        rng : None, int, SeedSequence or Generator
            Source of randomness (``np.random.default_rng(rng)``).
        friction, boundary, pour, radius, rain_batch, time_step, substeps, iterations, \
slop, rest_speed, rest_time, move_threshold, drop_gap, max_settle_time, dispersity, \
redeposit
            See :class:`RigidParameters`.
        max_height : float, optional
            Height of the bin (cell units): ``ValueError`` if N discs cannot fit
            below it even at hexagonal packing, or if the pour ends above it.

        Returns
        -------
        RigidPile
            The poured packing at rest, with supports.

        Raises
        ------
        ValueError
            For an unknown option or a value out of range.
        """
        if unknown:
            raise InputError(
                f"unknown option(s) for the reference engine: {', '.join(sorted(unknown))}"
            )
        params = RigidParameters(
            grains=grains,
            width=width,
            friction=friction,
            radius=radius,
            pour=pour,
            rain_batch=rain_batch,
            time_step=time_step,
            substeps=substeps,
            iterations=iterations,
            slop=slop,
            rest_speed=rest_speed,
            rest_time=rest_time,
            move_threshold=move_threshold,
            drop_gap=drop_gap,
            max_settle_time=max_settle_time,
            boundary=boundary,
            dispersity=dispersity,
            redeposit=redeposit,
        )
        if max_height is not None:
            max_height = check_number(max_height, "max_height", positive=True)
            hexagonal = math.pi / (2.0 * math.sqrt(3.0))
            capacity = hexagonal * params.width * max_height / (math.pi * params.radius**2)
            if not max_height > 2.0 * params.radius or params.grains > capacity:
                raise InputError(
                    f"{params.grains} discs of radius {params.radius:.6g} cannot fit in a bin "
                    f"{params.width:g} wide and {max_height:g} high (at most {int(capacity)} "
                    "even at hexagonal packing)"
                )
        generator = np.random.default_rng(rng)
        n = params.grains
        pile = cls(
            params,
            x=np.full(n, np.nan),
            y=np.full(n, np.nan),
            frozen=np.zeros(n, dtype=bool),
            support_left=np.full(n, SUPPORT_NONE, dtype=np.int64),
            support_right=np.full(n, SUPPORT_NONE, dtype=np.int64),
            rng=generator,
            radii=draw_radii(params.dispersity, n, params.radius, generator),
        )
        pile._pour()
        if max_height is not None and float(np.max(pile._y)) + params.radius > max_height:
            raise InputError(
                f"the poured pile reaches {float(np.max(pile._y)) + params.radius:.4g}, "
                f"above max_height {max_height:g}"
            )
        return pile

    @classmethod
    def from_positions(
        cls,
        x: Any,
        y: Any,
        *,
        width: float,
        frozen: Any = None,
        radii: Any = None,
        rng: Any = None,
        **options: Any,
    ) -> RigidPile:
        """A pile with discs placed by hand (not yet relaxed; call :meth:`settle`).

        Parameters
        ----------
        x, y : array_like of float, shape (N,)
            Centres (cell units), inside the walls and above the floor.
        width : float
            Bin width L (cell units).
        frozen : array_like of bool, shape (N,), optional
            Discs stuck on the floor (their ``y`` is set to their radius).
            Default: none.
        radii : array_like of float, shape (N,), optional
            Per-disc radii (size dispersity); the ``dispersity`` option is
            inferred from them when not given.
        rng : None, int, SeedSequence or Generator
            Source of randomness for later avalanches.
        **options
            Any :class:`RigidParameters` field except ``grains`` and ``width``.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64).copy()
        if x.ndim != 1 or y.shape != x.shape:
            raise InputError(f"x and y must be 1-d of equal length, got {x.shape}, {y.shape}")
        names = {f.name for f in fields(RigidParameters)} - {"grains", "width"}
        unknown = sorted(set(options) - names)
        if unknown:
            raise InputError(f"unknown option(s) for the reference engine: {', '.join(unknown)}")
        if radii is not None:
            radii = np.asarray(radii, dtype=np.float64)
            if radii.shape != x.shape or not np.all(np.isfinite(radii) & (radii > 0)):
                raise InputError(f"radii must be {x.size} positive numbers")
            options.setdefault("dispersity", infer_dispersity(
                radii, float(options.get("radius", DEFAULT_RADIUS))))
        params = RigidParameters(grains=x.size, width=width, **options)
        frozen = np.zeros(x.size, dtype=bool) if frozen is None else np.asarray(frozen, bool)
        if frozen.shape != x.shape:
            raise InputError(f"frozen must have shape {x.shape}, got {frozen.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise InputError("x and y must be finite")
        r = params.radius if radii is None else radii
        if radii is not None:
            low, high = radius_range(params.dispersity, params.radius)
            if np.any(radii < low * (1 - 1e-12)) or np.any(radii > high * (1 + 1e-12)):
                raise InputError(f"radii must lie in [{low:.6g}, {high:.6g}] for dispersity "
                                 f"{params.dispersity!r}")
        if np.any(x < r) or np.any(x > params.width - r) or np.any(y < r):
            raise InputError("every disc must lie inside the walls and above the floor")
        y[frozen] = r if radii is None else radii[frozen]
        n = x.size
        return cls(
            params,
            x=x,
            y=y,
            frozen=frozen,
            support_left=np.full(n, SUPPORT_NONE, dtype=np.int64),
            support_right=np.full(n, SUPPORT_NONE, dtype=np.int64),
            rng=np.random.default_rng(rng),
            radii=radii,
        )

    @classmethod
    def from_snapshot(cls, snapshot: Snapshot, *, rng: Any = None, **options: Any) -> RigidPile:
        """A pile at rest under this engine's rules, started from any engine's snapshot.

        Discs whose centre is within ``1e-9`` of ``y = R`` (on the floor in every
        engine) are frozen there; discs pressed into a wall are moved to touch it
        (``x`` clipped into ``[R, L - R]``); then the bin is relaxed to rest
        (:meth:`settle`), which pushes overlapping discs apart and lets discs
        with gaps fall.  How far each disc moved is in ``settling_displacement``
        (cell units); the relaxation in ``last_relaxation["settle"]``.

        ``options`` are :class:`RigidParameters` fields; ``width``, ``boundary`` and
        ``radius``, if given, must equal the snapshot's (``InputError`` otherwise).
        """
        _, boundary, radius = start_geometry(snapshot, options)
        check_same_radius(snapshot, radius, dispersed=True)
        if boundary != "walls":
            raise InputError("the reference engine has side walls only: a periodic snapshot "
                             "cannot start it")
        radii = snapshot.grain_radii()
        x = np.clip(snapshot.x, radii, snapshot.width - radii)
        y = np.maximum(snapshot.y, radii)
        frozen = snapshot.y <= radii + 1e-9
        pile = cls.from_positions(x, y, width=snapshot.width, frozen=frozen, rng=rng,
                                  radii=snapshot.radii, radius=radius, **options)
        pile.last_relaxation = {"settle": pile.settle()}
        pile.settling_displacement = np.hypot(pile._x - snapshot.x, pile._y - snapshot.y)
        return pile

    def settle(self) -> Relaxation:
        """Rebuild the space from the stored state at rest and relax it to rest.

        Positions, frozen flags and supports are updated; no random number is
        drawn.  On a pile already at rest this measures what the rebuild
        alone does (the loss of Chipmunk's warm-start impulses).

        Returns
        -------
        Relaxation
            Time steps, lifetime and whether rest was reached.
        """
        space_bin = self._build_bin(exclude=-1)
        relaxation = self._relax(space_bin)
        self._read_positions(space_bin)
        self._read_supports(space_bin)
        return relaxation

    def _new_bin(self) -> Bin:
        p = self.params
        return Bin(
            width=p.width,
            radius=p.radius,
            friction=p.friction,
            gravity=p.gravity,
            time_step=p.time_step / p.substeps,
            iterations=p.iterations,
            slop=p.slop * 2.0 * p.radius,
            grains=p.grains,
        )

    def _build_bin(self, exclude: int) -> Bin:
        """A fresh space from the stored positions, all at rest, without ``exclude``."""
        space_bin = self._new_bin()
        for index in range(self.params.grains):
            if index != exclude:
                self._add_disc(space_bin, index, self._x[index], self._y[index],
                               self._frozen[index])
        return space_bin

    def _disc_radius(self, index: int) -> float:
        return self.params.radius if self._radii is None else float(self._radii[index])

    def _add_disc(self, space_bin: Bin, index: int, x: float, y: float, frozen: bool) -> None:
        if self._radii is None:
            space_bin.add_disc(index, x, y, frozen)
            return
        radius = float(self._radii[index])
        space_bin.add_disc(index, x, y, frozen, radius=radius,
                           mass=float(disc_masses(radius, self.params.radius)))

    def _drop_height(self, present: np.ndarray, x0: float, index: int) -> float:
        """Centre height of disc ``index`` falling at ``x0`` at its first contact."""
        radii = None if self._radii is None else self._radii[present]
        return top_contact_height(self._x[present], self._y[present], x0,
                                  self._disc_radius(index), None, radii=radii)

    def _pour(self) -> None:
        p = self.params
        space_bin = self._new_bin()
        placed = np.zeros(p.grains, dtype=bool)
        batch = 1 if p.pour == "sequential" else p.batch
        gap = p.drop_gap * 2.0 * p.radius
        next_index = 0
        # The pour is one call: no checkpoint falls inside it, so one space
        # (with its warm-started contacts) serves the whole pour.
        while next_index < p.grains:
            count = min(batch, p.grains - next_index)
            for _ in range(count):
                r = self._disc_radius(next_index)
                x0 = float(self._rng.uniform(r, p.width - r))
                # Above the pile and above the discs already released in this
                # batch, so that no two discs start in contact.
                y0 = self._drop_height(placed, x0, next_index) + gap
                self._add_disc(space_bin, next_index, x0, y0, False)
                self._x[next_index] = x0
                self._y[next_index] = y0
                placed[next_index] = True
                next_index += 1
            self._relax(space_bin)
            self._read_positions(space_bin)
        self._read_supports(space_bin)

    # -- relaxation ------------------------------------------------------------------

    def _relax(self, space_bin: Bin) -> Relaxation:
        """Step until rest (module docstring) or ``max_settle_time``."""
        p = self.params
        window = max(1, math.ceil(p.rest_time / p.time_step - 1e-9))
        # sqrt(2Rg) = 2R / tau with g = 2R: the rest distance is the path of
        # a disc at the rest speed during rest_time.
        rest_distance = p.rest_speed * 2.0 * p.radius * (window * p.time_step)
        max_steps = math.ceil(p.max_settle_time / p.time_step - 1e-9)
        history = np.empty((window + 1, p.grains, 2))
        history[0] = space_bin.positions()
        steps = quiet_steps = 0
        at_rest = False
        while steps < max_steps:
            for _ in range(p.substeps):
                space_bin.step()
            steps += 1
            now = space_bin.positions()
            history[steps % (window + 1)] = now
            if steps >= window:
                before = history[(steps - window) % (window + 1)]
                shift = np.hypot(now[:, 0] - before[:, 0], now[:, 1] - before[:, 1])
                present = np.isfinite(shift)
                if not present.any() or shift[present].max() <= rest_distance:
                    quiet_steps += 1
                else:
                    quiet_steps = 0
                # Quiet at every lag-window ending in [t0 + W, t0 + 2W]: a disc
                # rocking in a notch passes a single check at a turning point.
                if quiet_steps > window:
                    at_rest = True
                    break
        self.steps_total += steps
        lifetime = steps - 2 * window if at_rest else steps
        return Relaxation(steps, lifetime, at_rest, p.time_step)

    def _read_positions(self, space_bin: Bin) -> None:
        index, state = space_bin.body_states()
        self._x[index] = state[:, 0]
        self._y[index] = state[:, 1]
        self._frozen[index] = space_bin.frozen[index]

    def _read_supports(self, space_bin: Bin) -> None:
        """Supports from the last step's contacts (rule in the module docstring)."""
        n = self.params.grains
        left = np.full(n, SUPPORT_NONE, dtype=np.int64)
        right = np.full(n, SUPPORT_NONE, dtype=np.int64)
        disc, partner, impulse = space_bin.contacts()
        side = np.full(disc.shape, -1, dtype=np.int64)  # 0 left, 1 right, -1 not a support
        code = partner.copy()
        is_disc = partner >= 0
        safe = np.where(is_disc, partner, 0)
        below = self._y[safe] < self._y[disc]
        side[is_disc & below] = np.where(self._x[safe] < self._x[disc], 0, 1)[is_disc & below]
        side[partner == PARTNER_WALL_LEFT] = 0
        side[partner == PARTNER_WALL_RIGHT] = 1
        code[(partner == PARTNER_WALL_LEFT) | (partner == PARTNER_WALL_RIGHT)] = SUPPORT_WALL
        # A mobile disc on the floor segment exists only within the step it
        # freezes in; it is held by the floor on both sides.
        on_floor = partner == PARTNER_FLOOR
        left[disc[on_floor]] = SUPPORT_FLOOR
        right[disc[on_floor]] = SUPPORT_FLOOR
        keep = side >= 0
        disc, side, code, impulse = disc[keep], side[keep], code[keep], impulse[keep]
        # Largest normal impulse first within each (disc, side); ties (in
        # practice unloaded contacts, impulse 0) go to the lower partner code:
        # the wall (SUPPORT_WALL < 0), then the lower grain index.
        order = np.lexsort((code, -impulse, side, disc))
        disc, side, code = disc[order], side[order], code[order]
        first = np.ones(disc.shape, dtype=bool)
        first[1:] = (disc[1:] != disc[:-1]) | (side[1:] != side[:-1])
        for target, which in ((left, 0), (right, 1)):
            chosen = first & (side == which)
            target[disc[chosen]] = code[chosen]
        left[self._frozen] = SUPPORT_FLOOR
        right[self._frozen] = SUPPORT_FLOOR
        self._support_left = left
        self._support_right = right

    # -- the Pile protocol ---------------------------------------------------------

    def geometry(self) -> Geometry:
        """The centres now, without supports."""
        return Geometry(x=self._x.copy(), y=self._y.copy(), radius=self.params.radius,
                        width=self.params.width, boundary="walls", radii=self.radii)

    @property
    def radii(self) -> np.ndarray | None:
        """Per-disc radii of a size-dispersed pile (None if monodisperse); a copy."""
        return None if self._radii is None else self._radii.copy()

    def snapshot(self) -> Snapshot:
        """The configuration at rest: centres, supports, geometry (cell units)."""
        return Snapshot(
            x=self._x.copy(),
            y=self._y.copy(),
            radius=self.params.radius,
            width=self.params.width,
            boundary="walls",
            support_left=self._support_left.copy(),
            support_right=self._support_right.copy(),
            source=self.source,
            lattice=False,
            radii=self.radii,
        )

    @property
    def frozen(self) -> np.ndarray:
        """Which discs are stuck on the floor (bool, shape (N,)); a copy."""
        return self._frozen.copy()

    def avalanche(self) -> Event:
        """Remove a random floor disc, relax to rest, re-deposit it on top.

        Returns
        -------
        Event
            ``size = grains`` = discs displaced by more than
            ``move_threshold * 2R``; ``lifetime`` = time steps until rest;
            ``moved`` the displaced discs;
            ``removed_xy`` where the disc was taken from, ``replaced_xy``
            where it came to rest after re-deposition.
        """
        p = self.params
        floor = np.flatnonzero(self._frozen)
        if floor.size == 0:
            raise RuntimeError("no disc on the floor to remove")
        removed = int(floor[self._rng.integers(floor.size)])
        # The relaxation draws no random number: the drop is drawn here, in the order
        # the generator has always been used.
        r = self._disc_radius(removed)
        x0 = float(self._rng.uniform(r, p.width - r))
        return self._avalanche(removed, x0)

    def avalanche_at(self, remove_x: float, drop_x: float) -> Event:
        """:meth:`avalanche` at given places (:class:`engine_api.PositionalPile`): the
        frozen floor disc nearest ``remove_x`` goes, and is re-dropped at ``drop_x``
        clipped into ``[r, L - r]`` (r its radius); no random number is drawn."""
        p = self.params
        removed = nearest_floor_grain(np.flatnonzero(self._frozen), self._x, remove_x,
                                      p.width, periodic=False)
        return self._avalanche(removed, drop_position(drop_x, p.width,
                                                      self._disc_radius(removed), False))

    def _avalanche(self, removed: int, x0: float) -> Event:
        p = self.params
        removed_xy = (float(self._x[removed]), float(self._y[removed]))
        x_before = self._x.copy()
        y_before = self._y.copy()

        space_bin = self._build_bin(exclude=removed)
        self._frozen[removed] = False
        avalanche = self._relax(space_bin)
        self._read_positions(space_bin)
        self._x[removed] = np.nan
        self._y[removed] = np.nan
        displacement = np.hypot(self._x - x_before, self._y - y_before)
        displacement[removed] = 0.0
        moved = np.flatnonzero(displacement > p.move_threshold * 2.0 * p.radius)

        present = np.ones(p.grains, dtype=bool)
        present[removed] = False
        if p.redeposit == "notch":
            radius = self._disc_radius(removed)
            radii = np.full(p.grains, p.radius) if self._radii is None else self._radii
            x0, y0 = landing_position(self._x[present], self._y[present], radii[present], x0,
                                      radius, width=p.width, periodic=False)
        else:
            y0 = self._drop_height(present, x0, removed)
        self._add_disc(space_bin, removed, x0, y0 + p.drop_gap * 2.0 * p.radius, False)
        redeposit = self._relax(space_bin)
        self._read_positions(space_bin)
        self._read_supports(space_bin)
        self.last_relaxation = {"avalanche": avalanche, "redeposit": redeposit}
        self.events += 1
        return Event(
            removed=removed,
            size=int(moved.size),
            grains=int(moved.size),
            lifetime=int(avalanche.lifetime),
            moved=moved.astype(np.int64),
            removed_xy=removed_xy,
            replaced_xy=(float(self._x[removed]), float(self._y[removed])),
        )

    def removal_response(self, removed: int, *,
                         update_seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Centres after disc ``removed`` is taken out and the bin relaxed once to rest.

        The pile itself is left as it was (the relaxation runs in a space built
        from the stored state, as :meth:`avalanche` does), so that every removal
        starts from the same state; no re-deposition, no random number drawn
        (``update_seed``, the pseudo-dynamics' update order, has nothing to seed here
        and is ignored).

        Returns
        -------
        x, y : ndarray, shape (N,)
            Centres at rest after the removal; the removed disc's are NaN.
        """
        del update_seed
        removed = check_count(removed, "removed", 0)
        if removed >= self.params.grains:
            raise InputError(f"removed must be below {self.params.grains}, got {removed}")
        space_bin = self._build_bin(exclude=removed)
        self.last_relaxation = {"avalanche": self._relax(space_bin)}
        index, state = space_bin.body_states()
        x = self._x.copy()
        y = self._y.copy()
        x[index] = state[:, 0]
        y[index] = state[:, 1]
        x[removed] = np.nan
        y[removed] = np.nan
        return x, y

    #: What a parameter added later meant before it existed (checkpoints and
    #: ``run.json`` files that lack it): the undermined disc was released.
    LEGACY_DEFAULTS: ClassVar[dict[str, Any]] = {"redeposit": "release"}

    _CHECKPOINT_KEYS: ClassVar[tuple[str, ...]] = (
        "x",
        "y",
        "frozen",
        "support_left",
        "support_right",
        "rng_state",
        "parameters",
        "events",
        "steps_total",
    )

    def checkpoint(self) -> dict[str, np.ndarray]:
        """Everything the future events depend on, as numpy arrays.

        The generator state and the parameters are JSON strings in 0-d str
        arrays; a size-dispersed pile adds ``radii``.
        """
        state = {
            "x": self._x.copy(),
            "y": self._y.copy(),
            "frozen": self._frozen.copy(),
            "support_left": self._support_left.copy(),
            "support_right": self._support_right.copy(),
            "rng_state": _generator_state(self._rng),
            "parameters": np.array(json.dumps(self.parameters(), sort_keys=True)),
            "events": np.array(self.events, dtype=np.int64),
            "steps_total": np.array(self.steps_total, dtype=np.int64),
        }
        if self._radii is not None:
            state["radii"] = self._radii.copy()
        return state

    @classmethod
    def from_checkpoint(cls, state: dict[str, np.ndarray]) -> RigidPile:
        """The pile saved by :meth:`checkpoint`; it continues bit for bit."""
        missing = [key for key in cls._CHECKPOINT_KEYS if key not in state]
        if missing:
            raise InputError(f"reference checkpoint lacks {', '.join(missing)}")
        params_dict = {**cls.LEGACY_DEFAULTS,
                       **json.loads(str(np.asarray(state["parameters"])[()]))}
        names = {f.name for f in fields(RigidParameters)}
        unknown = sorted(set(params_dict) - names)
        if unknown:
            raise InputError(f"unknown parameter(s) in reference checkpoint: {', '.join(unknown)}")
        params = RigidParameters(**params_dict)
        return cls(
            params,
            x=np.asarray(state["x"], dtype=np.float64),
            y=np.asarray(state["y"], dtype=np.float64),
            frozen=np.asarray(state["frozen"], dtype=bool),
            support_left=np.asarray(state["support_left"], dtype=np.int64),
            support_right=np.asarray(state["support_right"], dtype=np.int64),
            rng=_generator_from_state(str(np.asarray(state["rng_state"])[()])),
            events=int(np.asarray(state["events"])[()]),
            steps_total=int(np.asarray(state["steps_total"])[()]),
            radii=None if "radii" not in state else np.asarray(state["radii"], np.float64),
        )

    def parameters(self) -> dict[str, Any]:
        """Every parameter that changes results (JSON-able; valid ``deposit`` keywords)."""
        return asdict(self.params)
