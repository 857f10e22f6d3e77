"""The DEM reference: frictional discs in LAMMPS (GRANULAR), periodic in x, sticky floor.

Units (those of the disc pseudo-dynamics)
-----------------------------------------
Lengths in cells of the search grid, disc radius ``R = 1/sqrt(2) + 1e-6``
(diameter ``d = 2R``), mass ``m = 1``, gravity ``g = 2R`` along ``-y``, so that
the time unit is ``tau = sqrt(2R/g) = 1`` and the speed unit ``sqrt(2Rg)`` is
one diameter per ``tau``.  Stiffnesses are in ``mg/d``, speeds in
``sqrt(2Rg)``, times in ``tau``.

Contacts
--------
Soft discs (LAMMPS ``atom_style sphere`` in ``dimension 2``, integrated by
``fix nve/sphere disc``: moment of inertia ``m R^2 / 2``) with a spring-dashpot
normal force and a tangential spring with history capped by Coulomb friction
(Cundall-Strack):

* ``contact="hooke"`` (default, ``pair_style gran/hooke/history``):
  ``F_n = k_n delta - m_eff gamma_n v_n``, ``k_n = stiffness * mg/d``.
  Linear springs make the contact time independent of the impact speed, so
  one time step fits every collision of a pour or an avalanche.
* ``contact="hertz"`` (``gran/hertz/history``): the same times
  ``sqrt(delta / delta_ref)``, ``delta_ref = mg / k_n`` (the overlap a disc's
  own weight makes under the Hookean spring): equal to the Hookean force at
  ``delta_ref``, stiffer below a loaded pile.

Tangential stiffness ``k_t = 2/7 k_n`` and damping ``gamma_t = gamma_n / 2``
(LAMMPS's defaults; ``2/7`` keeps the normal and tangential oscillations of a
disc in step).  ``gamma_n`` follows from the coefficient of restitution ``e`` of
a binary Hookean contact, ``gamma_n = -2 ln(e) w0 / sqrt(pi^2 + ln(e)^2)``,
``w0 = sqrt(k_n / m_eff)``, ``m_eff = m/2``.  Friction ``mu`` acts in every
disc-disc, disc-floor and disc-wall contact.

Rolling resistance (``rolling_friction = mu_r > 0``) switches to
``pair_style granular`` with the spring-dashpot-slider rolling model ``sds``
(rolling stiffness ``k_t``, damping ``gamma_t``, rolling friction ``mu_r``).
It is off by default: the paper's discs, the pseudo-dynamics and the pymunk
reference have none, and the comparison needs the same physics; frictional
discs without it roll freely over a pile, which is the point of measuring
the option rather than building it in.

Time step: ``time_step`` (tau); by default ``t_c / 25`` where ``t_c`` is the
duration of a binary Hookean contact, ``pi / sqrt(w0^2 - gamma_n^2 / 4)``
(for Hertz, ``t_c`` of the tangent stiffness at an overlap of 1 % of ``d``).
A ``time_step`` above ``t_c / 10`` is refused: velocity Verlet on a
spring-dashpot resolves a contact with a handful of steps only at the edge of
stability, and overlaps then grow without bound.

Geometry
--------
Periodic in x by default (``boundary="periodic"``, the paper's bin); side
walls at ``x = 0`` and ``x = L`` with ``boundary="walls"`` (granular walls
with the discs' contact law).  An integer width in cells is never a whole
number of diameters (``d = sqrt(2)`` nearly), so a periodic bin cannot hold
commensurate hexagonal rows exactly; how close a packing comes to order is
measured, not assumed.  The floor ``y = 0`` is a granular wall and sticky as
in Manna and Khakhar (1998): a disc whose centre is below its radius (it
touches the floor) is frozen at the next rest check (at most
``check_interval`` later; until then it is held by the floor wall's
friction) with its centre set to ``y = R``, and never moves again (excluded
from integration, zero velocity, ``fix freeze``).

Rest criterion
--------------
Every ``check_interval`` the mobile discs are tested; the bin is at rest from
check ``t0`` on if every check in ``[t0, t0 + rest_time]`` finds every mobile
disc slower than ``rest_speed`` and none farther than
``rest_speed * rest_time`` from where it was at ``t0``.  The lifetime is the
number of time steps until ``t0``.  The allowed drift: a disc at rest moves
less than ``rest_speed`` (0.01 d) per tau afterwards (measured at k_n = 1e4: at most
0.0027 d in the 2 tau after an avalanche at N = 1000, L = 52, and 0.0013 d at
N = 60); a rest speed of 0.05 lets slow rolling through (about 0.1 d of drift
in the next tau, enough to miscount an avalanche's grains at the 0.1 d
threshold).  A relaxation that has not come
to rest after ``max_settle_time`` ends there (``last_relaxation`` records it).

Size dispersity
---------------
``dispersity="none"`` (default, the paper's monodisperse discs),
``"bidisperse"`` (50:50, radii in ratio 1.2) or ``"uniform"`` (radii uniform
in ``[0.9 R, 1.1 R]``); ``R`` stays the mean radius and the unit of length,
gravity and time, masses are ``(r_i / R)^2``, and the radii are drawn from the
pile's generator before the pour (:mod:`reference.dispersity`).  Contacts are
at ``r_i + r_j``; the default time step is taken from the contact time of
the lightest pair (two smallest discs), the damping ``gamma_n`` from the
nominal disc (for Hookean contacts LAMMPS multiplies it by each pair's
``m_eff``).  Displacement thresholds, drop gaps and the overlap limit stay
fractions of the nominal diameter ``d = 2R``.

Pouring, undermining, supports
------------------------------
* ``pour="rain"`` (default): ``rain_batch`` discs (default ``L / (4R)``, half a
  row) released at rest at uniform ``x``, each ``drop_gap * d`` above the first
  disc it would meet falling vertically (among the pile and the batch), then
  the bin relaxed to rest; ``pour="sequential"``: one disc at a time (ballistic
  deposition with restructuring; N relaxations, which is why it is not the
  default).
* One :meth:`LammpsPile.avalanche`: a disc chosen uniformly among the frozen
  floor discs is taken out, the bin relaxed to rest (the avalanche: size =
  grains = discs whose centre moved more than ``move_threshold * d``,
  lifetime in time steps), then the same disc is re-deposited at a uniform ``x``
  and the bin relaxed to rest again.  ``redeposit="notch"`` (default): the disc is
  released ``drop_gap * d`` above the notch that falling and rolling over hard discs
  leads to from that ``x`` (:mod:`reference.landing`, the restructuring of the
  paper's ballistic deposition), so it settles where the pseudo-dynamics' grain
  would; ``redeposit="release"``: released above the first contact below ``x`` as
  in the pour, left to roll.  Frictional discs without rolling resistance roll and
  rock over the surface for several tau after such a release (0.3 to 0.7 d per
  tau, back and forth across a notch, at N = 1000): on a fresh pile at N = 1000,
  L = 52, eight re-depositions took 93 773 steps released and 20 777 in the notch
  (4.5x), the avalanche relaxations about the same, so a cycle costs about 1.7x
  less.  Runs and checkpoints made before the option existed re-deposit by release.
* Supports come from the contact network at rest: a contact is a pair whose
  centres are closer than the sum of the radii (exactly where LAMMPS applies a
  force).  For each mobile disc, the candidates on the left are the contacts
  with a lower disc to the left (minimum image), and the left wall; on the right
  those with a lower disc at ``dx >= 0`` and the right wall.  The support on a
  side is the candidate with the largest overlap, which is the largest elastic
  normal force (the damping force vanishes at rest); no candidate gives
  ``SUPPORT_NONE``; frozen discs have ``SUPPORT_FLOOR``.

Exact resume
------------
LAMMPS runs in a worker process of its own per pile (:mod:`reference._lammps`).
A checkpoint is the LAMMPS restart file (positions, velocities, spins, contact
history) plus the generator state; :meth:`LammpsPile.from_checkpoint` starts a
fresh worker and reads it.  Every relaxation starts by rebuilding neighbour
lists and forces ("run pre yes"), in an uninterrupted run as after a restart,
so that the future of a restored pile equals that of the one never saved.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, Self

import numpy as np
from scipy.spatial import cKDTree

from engine_api import (
    BOUNDARIES,
    DEFAULT_RADIUS,
    SUPPORT_FLOOR,
    SUPPORT_NONE,
    SUPPORT_WALL,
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
from reference._lammps import TYPE_FROZEN, Worker
from reference.dispersity import (
    DISPERSITIES,
    check_dispersity,
    disc_masses,
    draw_radii,
    infer_dispersity,
    radius_range,
)
from reference.landing import REDEPOSITS

__all__ = ["CONTACTS", "DEFAULT_RADIUS", "DISPERSITIES", "POURS", "REDEPOSITS",
           "LammpsParameters", "LammpsPile", "Relaxation"]

POURS = ("sequential", "rain")
CONTACTS = ("hooke", "hertz")

#: Largest time step as a fraction of the contact time (module docstring).
MAX_STEP_PER_CONTACT = 0.1
#: Default time step as a fraction of the contact time.
DEFAULT_STEP_PER_CONTACT = 1.0 / 25.0
#: Overlap (fraction of d) at which the Hertzian contact time is taken.
HERTZ_REFERENCE_OVERLAP = 0.01
#: Run the moving part of a relaxation inside LAMMPS up to the next check the rest
#: test acts on (``reference._lammps.Simulation.relax``).  Results do not depend on it;
#: False runs one LAMMPS ``run`` per check (the benchmark and a test compare the two).
HALT_BETWEEN_CHECKS = True


def _check_number(name: str, value: Any, *, low: float, low_open: bool,
                  high: float = math.inf, high_open: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise InputError(f"{name} must be finite, got {value!r}")
    below = number <= low if low_open else number < low
    above = number >= high if high_open else number > high
    if below or above:
        left, right = "(" if low_open else "[", ")" if high_open else "]"
        raise InputError(f"{name} must lie in {left}{low:g}, {high:g}{right}, got {value!r}")
    return number


@dataclass(frozen=True)
class LammpsParameters:
    """Every parameter that changes the LAMMPS reference's results (module docstring).

    Parameters
    ----------
    grains : int
        Number of discs N.
    width : float
        Bin width L (cells).
    friction : float
        Coulomb friction mu (default 0.5, the middle of the friction study
        0.1, 0.5, 1.0 and of glass or steel beads).
    restitution : float
        Coefficient of restitution e of a binary contact, in (0, 1] (default
        0.1: strongly inelastic, close to the critical damping at which piles
        settle fastest, and like the pseudo-dynamics, which has no bouncing).
    stiffness : float
        Normal stiffness k_n in mg/d (default 3e4: a disc's own weight
        overlaps by 3.3e-5 d and the contact time is 0.016 tau).  The default
        is the softest round value that keeps the largest overlap at rest below
        1 % of d over the friction study at N = 1000: on rain pours at
        N = 1000, L = 52 (about 27 rows, seed 1) k_n = 1e4 left largest
        overlaps of 0.52 % of d at mu = 0.5 and 0.62 % at mu = 1.0 but 1.65 %
        at mu = 0.1, where the pour crystallises and the load gathers on a few
        discs wedged between floor discs; 3e4 leaves 0.59 % there (the
        overlap falls as 1/k_n).  The time step falls as 1/sqrt(k_n): 3e4
        costs 1.73 times the steps of 1e4.
    contact : {"hooke", "hertz"}
        Normal contact law (default Hookean, one contact time for every
        collision).
    rolling_friction : float
        Rolling friction mu_r (default 0: none, as in the paper and pymunk).
    boundary : {"periodic", "walls"}
        Side boundary (default periodic, the paper's bin).
    pour : {"sequential", "rain"}
        How the initial packing is made (default rain: a sequential pour
        relaxes the bin once per disc, ``L / (4R)`` times as often as the
        rain, whose pour at N = 1000, L = 52 already takes 40 to 80 s on
        one loaded core).
    rain_batch : int
        Discs per rain batch; 0 means ``max(1, int(L / (4R)))`` (half a row).
    redeposit : {"notch", "release"}
        How the undermined disc is put back on the pile (module docstring; default
        notch: the paper's restructuring, 1.7x faster than letting it roll).
    radius : float
        Disc radius R (cells); the mean radius with size dispersity.
    dispersity : {"none", "bidisperse", "uniform"}
        Size dispersity (module docstring; default none, as in the paper).
    time_step : float
        Integration step (tau); 0 means ``t_c / 25`` (module docstring).
    rest_speed : float
        Rest speed (sqrt(2Rg)); default 0.01, the drift it allows is 0.01 d
        per tau.
    rest_time : float
        Quiet span of the rest criterion (tau); default 0.5, longer than the
        period of a disc rocking in a notch.
    check_interval : float
        Time between rest checks and floor-freeze checks (tau); default 0.05,
        about three contact times: coarse enough to cost nothing, fine enough
        that a disc reaching the floor is frozen within 0.05 d of travel.
    move_threshold : float
        Displacement (fraction of d) above which a disc counts as displaced by
        an avalanche (default 0.1, as in the pymunk reference: ten times the
        drift the rest criterion allows).
    drop_gap : float
        Release height above the first contact below (fraction of d; default
        0.1, as in the pymunk reference: a gentle drop).
    max_settle_time : float
        Longest relaxation (tau) before giving up on rest (default 500).
    skin : float
        Neighbour-list skin (fraction of d; default 0.1: lists rebuilt about
        every 0.05 d of travel).
    """

    grains: int
    width: float
    friction: float = 0.5
    restitution: float = 0.1
    stiffness: float = 3.0e4
    contact: str = "hooke"
    rolling_friction: float = 0.0
    boundary: str = "periodic"
    pour: str = "rain"
    rain_batch: int = 0
    redeposit: str = "notch"
    radius: float = DEFAULT_RADIUS
    dispersity: str = "none"
    time_step: float = 0.0
    rest_speed: float = 0.01
    rest_time: float = 0.5
    check_interval: float = 0.05
    move_threshold: float = 0.1
    drop_gap: float = 0.1
    max_settle_time: float = 500.0
    skin: float = 0.1

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "grains", check_count(self.grains, "grains", 1, integral_floats=True))
        set_(self, "rain_batch", check_count(self.rain_batch, "rain_batch", 0, integral_floats=True))
        for name, low, low_open, high, high_open in (
            ("width", 0.0, True, math.inf, True),
            ("friction", 0.0, False, math.inf, True),
            ("restitution", 0.0, True, 1.0, False),
            ("stiffness", 0.0, True, math.inf, True),
            ("rolling_friction", 0.0, False, math.inf, True),
            ("radius", 0.0, True, math.inf, True),
            ("time_step", 0.0, False, math.inf, True),
            ("rest_speed", 0.0, True, math.inf, True),
            ("rest_time", 0.0, True, math.inf, True),
            ("check_interval", 0.0, True, math.inf, True),
            ("move_threshold", 0.0, True, math.inf, True),
            ("drop_gap", 0.0, False, math.inf, True),
            ("max_settle_time", 0.0, True, math.inf, True),
            ("skin", 0.0, True, math.inf, True),
        ):
            set_(self, name, _check_number(name, getattr(self, name), low=low,
                                           low_open=low_open, high=high, high_open=high_open))
        if self.boundary not in BOUNDARIES:
            raise InputError(f"boundary must be one of {BOUNDARIES}, got {self.boundary!r}")
        if self.pour not in POURS:
            raise InputError(f"pour must be one of {POURS}, got {self.pour!r}")
        if self.redeposit not in REDEPOSITS:
            raise InputError(f"redeposit must be one of {REDEPOSITS}, got {self.redeposit!r}")
        if self.contact not in CONTACTS:
            raise InputError(f"contact must be one of {CONTACTS}, got {self.contact!r}")
        check_dispersity(self.dispersity)
        if not self.width > 2.0 * self.radius_max:
            raise InputError(
                f"width must exceed the largest diameter {2.0 * self.radius_max:g}, "
                f"got {self.width:g}"
            )
        contact_time = self.contact_time
        if self.time_step == 0.0:
            set_(self, "time_step", contact_time * DEFAULT_STEP_PER_CONTACT)
        elif self.time_step > MAX_STEP_PER_CONTACT * contact_time:
            raise InputError(
                f"time_step {self.time_step:g} is unstable for this contact: it must not "
                f"exceed {MAX_STEP_PER_CONTACT:g} x the contact time {contact_time:.4g}"
            )
        if not self.max_settle_time > self.rest_time + self.check_interval:
            raise InputError(
                f"max_settle_time ({self.max_settle_time:g}) must exceed rest_time + "
                f"check_interval ({self.rest_time + self.check_interval:g})"
            )

    # -- derived quantities (module docstring) --------------------------------------

    @property
    def mass(self) -> float:
        return 1.0

    @property
    def gravity(self) -> float:
        """g = 2R, so that tau = sqrt(2R/g) = 1."""
        return 2.0 * self.radius

    @property
    def diameter(self) -> float:
        return 2.0 * self.radius

    @property
    def radius_min(self) -> float:
        """Smallest disc radius the dispersity allows (``radius`` without dispersity)."""
        return radius_range(self.dispersity, self.radius)[0]

    @property
    def radius_max(self) -> float:
        """Largest disc radius the dispersity allows (``radius`` without dispersity)."""
        return radius_range(self.dispersity, self.radius)[1]

    @property
    def kn(self) -> float:
        """Hookean normal stiffness, ``stiffness * m g / d``."""
        return self.stiffness * self.mass * self.gravity / self.diameter

    @property
    def gamma_n(self) -> float:
        """Normal damping (1/tau) giving restitution ``e`` in a binary Hookean contact."""
        omega0 = math.sqrt(self.kn / (0.5 * self.mass))
        log_e = math.log(self.restitution)
        return -2.0 * log_e * omega0 / math.sqrt(math.pi**2 + log_e**2)

    @property
    def contact_time(self) -> float:
        """Duration of a binary contact, ``pi / sqrt(w0^2 - gamma_n^2 / 4)`` (tau).

        Of the lightest pair, two discs of the smallest radius (mass
        ``(r_min / R)^2``), with size dispersity.
        """
        stiffness = self.kn
        if self.contact == "hertz":
            # Tangent stiffness 3/2 k_n sqrt(delta / delta_ref) at 1 % of d.
            reference = self.mass * self.gravity / self.kn
            stiffness *= 1.5 * math.sqrt(HERTZ_REFERENCE_OVERLAP * self.diameter / reference)
        lightest = self.mass if self.dispersity == "none" else \
            self.mass * (self.radius_min / self.radius) ** 2
        omega_sq = stiffness / (0.5 * lightest)
        damping = self.gamma_n
        return math.pi / math.sqrt(omega_sq - 0.25 * damping * damping)

    @property
    def batch(self) -> int:
        """Discs per rain batch."""
        return self.rain_batch or max(1, int(self.width / (4.0 * self.radius)))

    def worker_parameters(self) -> dict[str, Any]:
        """What the LAMMPS worker needs, every derived number computed here."""
        dt = self.time_step
        kn, gamma_n = self.kn, self.gamma_n
        if self.contact == "hertz":
            # LAMMPS Hertz: F = sqrt(delta R_eff) (k delta - m_eff gamma v_n); equal to
            # the Hookean force and damping at delta_ref = mg / k_n.
            reference = self.mass * self.gravity / self.kn
            scale = 1.0 / math.sqrt(0.5 * self.radius * reference)
            kn, gamma_n = kn * scale, gamma_n * scale
        check_steps = max(1, round(self.check_interval / dt))
        rest_steps = check_steps * max(1, math.ceil(self.rest_time / (check_steps * dt) - 1e-9))
        # Room above the pile: a pile at packing fraction 0.4, one rain batch
        # stacked on it, and ten diameters.
        rows_of_batch = self.batch / max(1.0, self.width / self.diameter) + 2.0
        pile_height = self.grains * math.pi * self.radius_max**2 / (0.4 * self.width)
        box_top = pile_height + (rows_of_batch + 10.0) * self.diameter
        return {
            "boundary": self.boundary,
            "width": self.width,
            "radius_max": self.radius_max,
            "dispersed": self.dispersity != "none",
            "mass": self.mass,
            "gravity": self.gravity,
            "contact": self.contact,
            "kn": kn,
            "kt": 2.0 / 7.0 * kn,
            "gamma_n": gamma_n,
            "gamma_t": 0.5 * gamma_n,
            "friction": self.friction,
            "rolling_friction": self.rolling_friction,
            "k_roll": 2.0 / 7.0 * kn,
            "gamma_roll": 0.5 * gamma_n,
            "time_step": dt,
            "skin": self.skin,
            "drop_gap": self.drop_gap,
            "redeposit": self.redeposit,
            "box_top": box_top,
            "check_steps": check_steps,
            "rest_steps": rest_steps,
            "max_settle_steps": check_steps * max(1, math.ceil(
                self.max_settle_time / (check_steps * dt))),
            "rest_speed_abs": self.rest_speed * self.diameter,  # sqrt(2Rg) = d / tau
            "halt_between_checks": HALT_BETWEEN_CHECKS,
        }


@dataclass(frozen=True)
class Relaxation:
    """What one relaxation to rest took: time steps, lifetime (steps until rest), at rest."""

    steps: int
    lifetime: int
    at_rest: bool
    time_step: float

    @property
    def lifetime_time(self) -> float:
        """Time until rest (tau)."""
        return self.lifetime * self.time_step


def _generator_state(rng: np.random.Generator) -> np.ndarray:
    return np.array(json.dumps(rng.bit_generator.state, sort_keys=True))


def _generator_from_state(text: str) -> np.random.Generator:
    state = json.loads(text)
    bit_generator_class = getattr(np.random, str(state.get("bit_generator")), None)
    if bit_generator_class is None:
        raise InputError(f"unknown bit generator {state.get('bit_generator')!r} in checkpoint")
    bit_generator = bit_generator_class()
    bit_generator.state = state
    return np.random.Generator(bit_generator)


def contacts(x: np.ndarray, y: np.ndarray, radius: float | np.ndarray, width: float,
             periodic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every pair of discs closer than the sum of their radii: ``(i, j, dx, overlap)``.

    ``radius`` is one radius or one per disc; ``dx = x_j - x_i``, the minimum
    image when ``periodic``; ``i < j``.
    """
    n = x.size
    if n < 2:
        empty = np.zeros(0, np.int64)
        return empty, empty, np.zeros(0), np.zeros(0)
    radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), x.shape)
    diameter = 2.0 * float(radii.max())
    points = np.column_stack([x, y - min(0.0, float(y.min()))])
    if periodic:
        height = float(points[:, 1].max()) + 4.0 * diameter
        tree = cKDTree(np.mod(points, [width, height * 2.0]), boxsize=[width, height * 2.0])
    else:
        tree = cKDTree(points)
    pairs = tree.query_pairs(diameter, output_type="ndarray")
    i, j = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    dx = x[j] - x[i]
    if periodic:
        dx -= width * np.round(dx / width)
    dy = y[j] - y[i]
    distance = np.hypot(dx, dy)
    reach = radii[i] + radii[j]
    touching = distance < reach
    return i[touching], j[touching], dx[touching], reach[touching] - distance[touching]


class LammpsPile:
    """Frictional soft discs in LAMMPS, periodic in x (or walled), sticky floor.

    Build one with :meth:`deposit`, :meth:`from_positions` or
    :meth:`from_checkpoint`; see the module docstring for the physics.

    Attributes
    ----------
    source : str
        ``"lammps"``.
    last_relaxation : dict
        For the last :meth:`avalanche`: ``avalanche`` and ``redeposit``
        :class:`Relaxation` records.
    steps_total : int
        Time steps simulated since the deposit started (all phases).
    """

    source: ClassVar[str] = "lammps"
    #: The parameters dataclass: ``deposit`` takes its fields as ``**options``.
    PARAMETERS: ClassVar[type] = LammpsParameters

    def __init__(self, params: LammpsParameters, worker: Worker, rng: np.random.Generator,
                 *, events: int = 0, steps_total: int = 0) -> None:
        self.params = params
        self._worker = worker
        self._rng = rng
        self.events = int(events)
        self.steps_total = int(steps_total)
        self.last_relaxation: dict[str, Relaxation] = {}
        #: Per-disc displacement of :meth:`from_snapshot`'s settling (None otherwise).
        self.settling_displacement: np.ndarray | None = None
        # The restart every removal_response starts from (written at the first one).
        self._removal_start: bytes | None = None
        #: The restart the worker was last started from (None once the state moved on).
        self._restart: bytes | None = None
        # A worker started ahead, for the next cycle.
        self._spare: Worker | None = None
        self._read_state()

    def _cycle(self) -> None:
        """Write a restart and go on in a fresh worker that has read it.

        Writing a restart re-initialises LAMMPS, re-maps the atoms into the box and,
        with ``newton on``, repacks the contact history of pairs across the periodic
        boundary, which changes what the same instance computes next (forces off
        by 1e-3 mg on the discs at x = L after one step, seen at k_n = 3e4), and
        an instance that reads the restart differs again.  Going through a
        restart after every pour and avalanche, resumed or not, makes a run
        saved at any moment, or never, the same run.  The next worker is
        started ahead, while the current one computes.
        """
        restart = self._worker.call("write_restart")
        if self.params.rolling_friction > 0:
            # A pile with rolling resistance (pair granular) read back from a
            # restart loses discs in its next avalanche (seen at N = 30); until
            # that is understood it goes on in the worker that wrote the restart.
            self._restart = restart
            return
        worker = self._spare if self._spare is not None else Worker()
        self._spare = None
        try:
            worker.call("restore", params=self.params.worker_parameters(), restart=restart)
        except BaseException:
            worker.close()
            raise
        self._worker.close()
        self._worker = worker
        self._restart = restart
        self._spare = Worker()

    # -- construction ---------------------------------------------------------------

    @classmethod
    def deposit(cls, *, grains: int, width: float, rng: Any = None, **options: Any) -> LammpsPile:
        """Pour ``grains`` discs into a bin of width ``width`` (module docstring).

        ``options`` are :class:`LammpsParameters` fields; ``ValueError`` on bad
        input, before any process is started.
        """
        params = cls._parameters(grains=grains, width=width, **options)
        generator = np.random.default_rng(rng)
        radii = draw_radii(params.dispersity, params.grains, params.radius, generator)
        worker = Worker()
        try:
            worker.call("start", params=params.worker_parameters())
            pile = cls(params, worker, generator)
            pile._pour(np.full(params.grains, params.radius) if radii is None else radii)
            pile._cycle()
        except BaseException:
            worker.close()
            raise
        return pile

    @classmethod
    def from_positions(cls, x: Any, y: Any, *, width: float, frozen: Any = None,
                       radii: Any = None, rng: Any = None, **options: Any) -> LammpsPile:
        """Discs placed by hand at rest (not relaxed; call :meth:`settle`).

        ``frozen`` marks discs stuck on the floor (their ``y`` must be their
        radius).  ``radii`` (one per disc) must lie in the range of the
        ``dispersity`` option, which is inferred from them when not given
        (:func:`reference.dispersity.infer_dispersity`).
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.ndim != 1 or y.shape != x.shape:
            raise InputError(f"x and y must be 1-d of equal length, got {x.shape}, {y.shape}")
        nominal = float(options.get("radius", DEFAULT_RADIUS))
        if radii is not None:
            radii = np.asarray(radii, dtype=np.float64)
            if radii.shape != x.shape or not np.all(np.isfinite(radii) & (radii > 0)):
                raise InputError(f"radii must be {x.size} positive numbers")
            options.setdefault("dispersity", infer_dispersity(radii, nominal))
        params = cls._parameters(grains=x.size, width=width, **options)
        r = np.full(x.size, params.radius) if radii is None else radii
        low, high = params.radius_min, params.radius_max
        if np.any(r < low * (1 - 1e-12)) or np.any(r > high * (1 + 1e-12)):
            raise InputError(f"radii must lie in [{low:.6g}, {high:.6g}] for dispersity "
                             f"{params.dispersity!r}")
        frozen = np.zeros(x.size, bool) if frozen is None else np.asarray(frozen, bool)
        if np.any(y < r - 1e-12) or (params.boundary == "walls" and (
                np.any(x < r) or np.any(x > params.width - r))):
            raise InputError("every disc must lie inside the walls and above the floor")
        worker = Worker()
        try:
            worker.call("start", params=params.worker_parameters())
            worker.call("add_discs_at", x=x.tolist(), y=y.tolist(), frozen=frozen.tolist(),
                        radius=r.tolist(), mass=disc_masses(r, params.radius).tolist())
            return cls(params, worker, np.random.default_rng(rng))
        except BaseException:
            worker.close()
            raise

    @classmethod
    def from_snapshot(cls, snapshot: Snapshot, *, rng: Any = None, **options: Any) -> LammpsPile:
        """A pile at rest under this engine's rules, started from any engine's snapshot.

        Discs whose centre is within ``1e-9`` of ``y = R`` (on the floor in every
        engine) are frozen there; with walls, discs pressed into a wall are moved to
        touch it (``x`` clipped into ``[R, L - R]``); every disc starts at rest and
        the bin is relaxed (:meth:`settle`): exact contacts of a pseudo-dynamics
        packing are loaded until the springs carry the weight (overlaps of order
        ``mg / k_n``), discs held by a friction the receiving engine lacks move.
        How far each disc moved (minimum image) is in ``settling_displacement``
        (cell units); the relaxation in ``last_relaxation["settle"]``.  A
        size-dispersed snapshot keeps its radii.

        ``options`` are :class:`LammpsParameters` fields; ``width``, ``boundary`` and
        ``radius``, if given, must equal the snapshot's (``InputError`` otherwise).
        """
        _, boundary, radius = start_geometry(snapshot, options)
        check_same_radius(snapshot, radius, dispersed=True)
        radii = snapshot.grain_radii()
        x = np.array(snapshot.x, dtype=np.float64)
        if boundary == "walls":
            x = np.clip(x, radii, snapshot.width - radii)
        frozen = snapshot.y <= radii + 1e-9
        y = np.where(frozen, radii, np.maximum(snapshot.y, radii))
        pile = cls.from_positions(x, y, width=snapshot.width, frozen=frozen, rng=rng,
                                  radii=snapshot.radii, boundary=boundary, radius=radius,
                                  **options)
        try:
            pile.last_relaxation = {"settle": pile.settle()}
        except BaseException:
            pile.close()
            raise
        pile.settling_displacement = pile._displacement(snapshot.x, snapshot.y, pile._x, pile._y)
        return pile

    @staticmethod
    def _parameters(**options: Any) -> LammpsParameters:
        names = {f.name for f in fields(LammpsParameters)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise InputError(f"unknown option(s) for the lammps engine: {', '.join(unknown)}")
        return LammpsParameters(**options)

    def close(self) -> None:
        """End the LAMMPS worker processes (also done when the pile is collected)."""
        self._worker.close()
        if self._spare is not None:
            self._spare.close()
            self._spare = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- running ----------------------------------------------------------------------

    def _drop_x(self, radius: float) -> float:
        p = self.params
        if p.boundary == "periodic":
            return float(self._rng.uniform(0.0, p.width))
        return float(self._rng.uniform(radius, p.width - radius))

    def _relaxation(self, record: dict[str, Any]) -> Relaxation:
        self.steps_total += int(record["steps"])
        return Relaxation(int(record["steps"]), int(record["lifetime"]),
                          bool(record["at_rest"]), self.params.time_step)

    def _pour(self, radii: np.ndarray) -> None:
        p = self.params
        batch = 1 if p.pour == "sequential" else p.batch
        placed = 0
        while placed < p.grains:
            count = min(batch, p.grains - placed)
            radius = radii[placed:placed + count]
            x0 = [self._drop_x(float(r)) for r in radius]
            self._worker.call("add_discs", x0=x0, radius=radius.tolist(),
                              mass=disc_masses(radius, p.radius).tolist())
            self._relaxation(self._worker.call("relax"))
            placed += count
        self._read_state()

    def settle(self) -> Relaxation:
        """Relax the bin to rest as it is (no random number drawn)."""
        relaxation = self._relaxation(self._worker.call("relax"))
        self._read_state()
        return relaxation

    def advance(self, time: float) -> None:
        """Run ``time`` (tau) without rest or floor checks (to measure drift after rest)."""
        self._worker.call("advance", steps=max(1, round(time / self.params.time_step)))
        self._read_state()

    def _read_state(self, state: dict[str, np.ndarray] | None = None) -> None:
        if state is None:
            state = self._worker.call("state")
        # The state changed: the next removal_response saves it afresh, and so
        # does the next checkpoint.
        self._removal_start = None
        self._restart = None
        self._x = state["x"]
        self._y = state["y"]
        self._radii = state["radius"]
        self._type = state["type"]
        self._velocity = state["v"]
        self._supports()

    def _supports(self) -> None:
        """Supports from the contact network (module docstring)."""
        p = self.params
        n = self._x.size
        left = np.full(n, SUPPORT_NONE, dtype=np.int64)
        right = np.full(n, SUPPORT_NONE, dtype=np.int64)
        i, j, dx, overlap = contacts(self._x, self._y, self._radii, p.width,
                                     p.boundary == "periodic")
        # Each contact as seen from its upper disc: (disc, partner, side, overlap).
        i_upper = self._y[i] > self._y[j]
        disc = np.where(i_upper, i, j)
        partner = np.where(i_upper, j, i)
        dx_partner = np.where(i_upper, dx, -dx)
        side = np.where(dx_partner < 0.0, 0, 1)
        code = partner.copy()
        if p.boundary == "walls":
            r = self._radii
            for on_wall, wall_side, depth in (
                (self._x < r, 0, r - self._x),
                (self._x > p.width - r, 1, self._x - (p.width - r)),
            ):
                touching = np.flatnonzero(on_wall)
                disc = np.concatenate([disc, touching])
                partner = np.concatenate([partner, np.full(touching.size, -1)])
                side = np.concatenate([side, np.full(touching.size, wall_side)])
                code = np.concatenate([code, np.full(touching.size, SUPPORT_WALL)])
                overlap = np.concatenate([overlap, depth[touching]])
        # Largest overlap first within each (disc, side); ties to the lower code.
        order = np.lexsort((code, -overlap, side, disc))
        disc, side, code = disc[order], side[order], code[order]
        first = np.ones(disc.shape, dtype=bool)
        first[1:] = (disc[1:] != disc[:-1]) | (side[1:] != side[:-1])
        for target, which in ((left, 0), (right, 1)):
            chosen = first & (side == which)
            target[disc[chosen]] = code[chosen]
        frozen = self._type == TYPE_FROZEN
        left[frozen] = SUPPORT_FLOOR
        right[frozen] = SUPPORT_FLOOR
        self._support_left = left
        self._support_right = right

    def _displacement(self, x_before: np.ndarray, y_before: np.ndarray,
                      x_after: np.ndarray, y_after: np.ndarray) -> np.ndarray:
        dx = x_after - x_before
        if self.params.boundary == "periodic":
            dx -= self.params.width * np.round(dx / self.params.width)
        return np.hypot(dx, y_after - y_before)

    def avalanche(self) -> Event:
        """Take a random floor disc out, relax to rest, re-drop it on top, relax.

        Returns
        -------
        Event
            ``size = grains`` = discs displaced by more than ``move_threshold * d``
            by the avalanche; ``lifetime`` = its time steps until rest.
        """
        floor = np.flatnonzero(self._type == TYPE_FROZEN)
        if floor.size == 0:
            raise RuntimeError("no disc on the floor to remove")
        removed = int(floor[self._rng.integers(floor.size)])
        return self._avalanche(removed, self._drop_x(float(self._radii[removed])))

    def avalanche_at(self, remove_x: float, drop_x: float) -> Event:
        """:meth:`avalanche` at given places (:class:`engine_api.PositionalPile`): the
        frozen floor disc nearest ``remove_x`` goes and is re-dropped at
        :func:`engine_api.drop_position` of ``drop_x`` (for its own radius); no random
        number is drawn."""
        p = self.params
        periodic = p.boundary == "periodic"
        removed = nearest_floor_grain(np.flatnonzero(self._type == TYPE_FROZEN), self._x,
                                      remove_x, p.width, periodic)
        return self._avalanche(removed, drop_position(drop_x, p.width,
                                                      float(self._radii[removed]), periodic))

    def _avalanche(self, removed: int, x0: float) -> Event:
        p = self.params
        removed_xy = (float(self._x[removed]), float(self._y[removed]))
        x_before, y_before = self._x, self._y
        result = self._worker.call("avalanche", index=removed, x0=x0)
        after = result["after_avalanche"]
        displacement = self._displacement(x_before, y_before, after["x"], after["y"])
        displacement[removed] = 0.0
        moved = np.flatnonzero(displacement > p.move_threshold * p.diameter).astype(np.int64)
        self.last_relaxation = {"avalanche": self._relaxation(result["avalanche"]),
                                "redeposit": self._relaxation(result["redeposit"])}
        self._read_state(result["after_redeposit"])
        self._cycle()
        self.events += 1
        return Event(removed=removed, size=int(moved.size), grains=int(moved.size),
                     lifetime=self.last_relaxation["avalanche"].lifetime, moved=moved,
                     removed_xy=removed_xy,
                     replaced_xy=(float(self._x[removed]), float(self._y[removed])))

    def removal_response(self, removed: int, *,
                         update_seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Centres after disc ``removed`` is taken out and the bin relaxed once to rest.

        The pile itself is left as it was: the bin is saved as a restart before
        and restored from it after, and the first removal of a pile is preceded
        by the same restore, so that every removal starts from the same restart
        (positions, velocities, contact history); no re-deposition, no random
        number drawn (``update_seed``, the pseudo-dynamics' update order, has nothing
        to seed here and is ignored).

        Returns
        -------
        x, y : ndarray, shape (N,)
            Centres at rest after the removal; the removed disc's are NaN.
        """
        del update_seed
        n = self._x.size
        if isinstance(removed, bool) or not isinstance(removed, int | np.integer) or \
                not 0 <= removed < n:
            raise InputError(f"removed must be an integer in [0, {n}), got {removed!r}")
        if self._removal_start is None:
            self._removal_start = self._worker.call("write_restart")
        params = self.params.worker_parameters()
        self._worker.call("restore", params=params, restart=self._removal_start)
        try:
            self._worker.call("take_out", index=int(removed))
            self.last_relaxation = {"avalanche": self._relaxation(self._worker.call("relax"))}
            after = self._worker.call("state")
        finally:
            self._worker.call("restore", params=params, restart=self._removal_start)
        x = np.array(after["x"], dtype=np.float64)
        y = np.array(after["y"], dtype=np.float64)
        x[removed] = np.nan
        y[removed] = np.nan
        return x, y

    # -- the Pile protocol -------------------------------------------------------------

    def _snapshot_radii(self) -> np.ndarray | None:
        """Per-disc radii for a snapshot: None for monodisperse discs."""
        if self.params.dispersity == "none" and np.all(self._radii == self.params.radius):
            return None
        return self._radii.copy()

    def geometry(self) -> Geometry:
        """The centres now, without supports."""
        return Geometry(x=self._x.copy(), y=self._y.copy(), radius=self.params.radius,
                        width=self.params.width, boundary=self.params.boundary,
                        radii=self._snapshot_radii())

    def snapshot(self) -> Snapshot:
        """The configuration at rest: centres, supports, geometry (cell units)."""
        return Snapshot(x=self._x.copy(), y=self._y.copy(), radius=self.params.radius,
                        width=self.params.width, boundary=self.params.boundary,
                        support_left=self._support_left.copy(),
                        support_right=self._support_right.copy(), source=self.source,
                        radii=self._snapshot_radii())

    @property
    def radii(self) -> np.ndarray:
        """Radius of every disc (cells); a copy."""
        return self._radii.copy()

    @property
    def frozen(self) -> np.ndarray:
        """Which discs are stuck on the floor (bool, shape (N,)); a copy."""
        return self._type == TYPE_FROZEN

    @property
    def velocities(self) -> np.ndarray:
        """Velocities (units of sqrt(2Rg)), shape (N, 2); a copy."""
        return self._velocity / self.params.diameter

    def max_overlap(self) -> float:
        """Largest overlap between two discs or a disc and the floor or a wall (fraction of d).

        ``d = 2R`` the nominal diameter.
        """
        p = self.params
        r = self._radii
        _, _, _, overlap = contacts(self._x, self._y, r, p.width, p.boundary == "periodic")
        depths = [overlap, r - self._y]
        if p.boundary == "walls":
            depths += [r - self._x, self._x - (p.width - r)]
        return max(0.0, float(np.max(np.concatenate(depths)))) / p.diameter

    #: What a parameter added later meant before it existed (checkpoints and
    #: ``run.json`` files that lack it): the undermined disc was released.
    LEGACY_DEFAULTS: ClassVar[dict[str, Any]] = {"redeposit": "release"}

    _CHECKPOINT_KEYS: ClassVar[tuple[str, ...]] = (
        "restart", "rng_state", "parameters", "events", "steps_total",
    )

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The LAMMPS restart file (bytes as uint8), the generator state and counters.

        The restart is the one the pile went through at the end of its last
        pour or avalanche (:meth:`_cycle`), so a pile resumed from it continues
        from exactly the state the saved pile continued from.
        """
        if self._restart is None:
            self._cycle()
        restart = self._restart
        return {
            "restart": np.frombuffer(restart, dtype=np.uint8).copy(),
            "rng_state": _generator_state(self._rng),
            "parameters": np.array(json.dumps(self.parameters(), sort_keys=True)),
            "events": np.array(self.events, dtype=np.int64),
            "steps_total": np.array(self.steps_total, dtype=np.int64),
        }

    @classmethod
    def from_checkpoint(cls, state: dict[str, np.ndarray]) -> LammpsPile:
        """The pile saved by :meth:`checkpoint`, in a fresh LAMMPS process."""
        missing = [key for key in cls._CHECKPOINT_KEYS if key not in state]
        if missing:
            raise InputError(f"lammps checkpoint lacks {', '.join(missing)}")
        recorded = json.loads(str(np.asarray(state["parameters"])[()]))
        params = cls._parameters(**{**cls.LEGACY_DEFAULTS, **recorded})
        restart = np.asarray(state["restart"], dtype=np.uint8).tobytes()
        worker = Worker()
        try:
            worker.call("restore", params=params.worker_parameters(), restart=restart)
            pile = cls(params, worker,
                       _generator_from_state(str(np.asarray(state["rng_state"])[()])),
                       events=int(np.asarray(state["events"])[()]),
                       steps_total=int(np.asarray(state["steps_total"])[()]))
        except BaseException:
            worker.close()
            raise
        pile._restart = restart
        return pile

    def parameters(self) -> dict[str, Any]:
        """Every parameter that changes results (JSON-able; valid ``deposit`` keywords).

        ``time_step`` is the step actually used (resolved from the contact time
        when it was left at 0).
        """
        return asdict(self.params)
