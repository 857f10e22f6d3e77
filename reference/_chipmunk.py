"""A small adapter between the reference engine and pymunk 7 (Chipmunk2D 7).

Everything that touches pymunk lives here, so that :mod:`reference.pile`
works with numpy arrays only.  Per-step reads of velocities and the read of
the contact network go through ``pymunk.batch``, which pymunk marks as
experimental; its use is confined to :meth:`Bin.body_states` and
:meth:`Bin.contacts`, so a change in that module is a change in two
functions.

The bin
-------
* Discs of radius ``R`` and unit mass (moment ``R**2 / 2``, a uniform disc),
  or of their own radius and mass (size dispersity, :meth:`Bin.add_disc`),
  elasticity 0, shape friction ``sqrt(mu)``: Chipmunk multiplies the two
  shapes' frictions, so every disc-disc and disc-wall contact has Coulomb
  coefficient ``mu``.
* Gravity ``g`` along ``-y``.
* The floor is the segment ``y = 0`` on the space's own static body.  A
  dynamic disc that touches it is frozen at once (after the step in which
  the contact begins): its body is made static, its velocity zeroed and its
  centre put at ``y = R``, the paper's sticky floor.
* Side walls are segments ``x = 0`` and ``x = L`` on static bodies of their
  own, so that a contact with a wall can be told from a contact with the
  floor by the body id.
* One thread, a fixed number of solver iterations, the default
  ``SolverMode.BASELINE`` and the default bounding-box-tree index; bodies
  are added in grain-index order.  Chipmunk is then deterministic: the same
  sequence of calls gives the same bits.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch

__all__ = ["Bin"]

#: Collision types (Chipmunk tags) of the shapes in the bin.
_DISC = 1
_FLOOR = 2
_WALL = 3

#: Partner codes returned by :meth:`Bin.contacts` for non-disc partners
#: (same values as ``engine_api.SUPPORT_FLOOR`` / ``SUPPORT_WALL``).
PARTNER_FLOOR = -1
PARTNER_WALL_LEFT = -2
PARTNER_WALL_RIGHT = -4

_BODY_FIELDS = (
    pymunk.batch.BodyFields.BODY_ID
    | pymunk.batch.BodyFields.POSITION
    | pymunk.batch.BodyFields.VELOCITY
    | pymunk.batch.BodyFields.ANGULAR_VELOCITY
)
_ARBITER_FIELDS = (
    pymunk.batch.ArbiterFields.BODY_A_ID
    | pymunk.batch.ArbiterFields.BODY_B_ID
    | pymunk.batch.ArbiterFields.TOTAL_IMPULSE
    | pymunk.batch.ArbiterFields.NORMAL
)


class Bin:
    """A pymunk space holding the discs of one pile, built from positions.

    Parameters
    ----------
    width : float
        Bin width L (cell units); walls at ``x = 0`` and ``x = L``.
    radius : float
        Disc radius R (cell units).
    friction : float
        Coulomb coefficient mu of disc-disc and disc-wall contacts.
    gravity : float
        Magnitude g of gravity (cell units per time unit squared).
    time_step : float
        Length of one Chipmunk step (time units).
    iterations : int
        Chipmunk solver iterations per step.
    slop : float
        Chipmunk ``collision_slop``: overlap left uncorrected (cell units).
    grains : int
        Number of grain indices (slots), ``0 .. grains-1``.
    """

    def __init__(
        self,
        *,
        width: float,
        radius: float,
        friction: float,
        gravity: float,
        time_step: float,
        iterations: int,
        slop: float,
        grains: int,
    ) -> None:
        self.width = float(width)
        self.radius = float(radius)
        self.shape_friction = math.sqrt(friction)
        self.time_step = float(time_step)
        self.space = pymunk.Space(threaded=False)
        self.space.threads = 1
        self.space.iterations = int(iterations)
        self.space.gravity = (0.0, -float(gravity))
        self.space.collision_slop = float(slop)
        self.space.damping = 1.0
        # Chipmunk's own sleeping is off (the default, infinite threshold):
        # rest is decided by the engine from the velocities, every step.
        self.space.sleep_time_threshold = math.inf

        height = 1.0e6  # walls far above any pile
        floor = pymunk.Segment(self.space.static_body, (-width, 0.0), (2.0 * width, 0.0), 0.0)
        floor.collision_type = _FLOOR
        floor.friction = self.shape_friction
        floor.elasticity = 0.0
        self.left_wall_body = pymunk.Body(body_type=pymunk.Body.STATIC)
        self.right_wall_body = pymunk.Body(body_type=pymunk.Body.STATIC)
        left = pymunk.Segment(self.left_wall_body, (0.0, 0.0), (0.0, height), 0.0)
        right = pymunk.Segment(self.right_wall_body, (width, 0.0), (width, height), 0.0)
        for wall in (left, right):
            wall.collision_type = _WALL
            wall.friction = self.shape_friction
            wall.elasticity = 0.0
        self.space.add(floor, self.left_wall_body, left, self.right_wall_body, right)

        self.bodies: list[pymunk.Body | None] = [None] * int(grains)
        self.frozen = np.zeros(int(grains), dtype=bool)
        self.radii = np.full(int(grains), self.radius)
        self._index_of_id: dict[int, int] = {}
        # Sorted body ids and their grain indices (-1 for the floor and wall
        # bodies), rebuilt after a disc is added or removed, so that each
        # step maps Chipmunk's body order to grain indices in numpy.
        self._lookup: tuple[np.ndarray, np.ndarray] | None = None
        self._body_buffer = pymunk.batch.Buffer()
        self._arbiter_buffer = pymunk.batch.Buffer()
        self.space.on_collision(_DISC, _FLOOR, begin=self._touch_floor)

    # -- building ---------------------------------------------------------------

    def add_disc(self, index: int, x: float, y: float, frozen: bool,
                 radius: float | None = None, mass: float = 1.0) -> None:
        """Put grain ``index`` at ``(x, y)`` at rest; static if ``frozen``.

        ``radius`` defaults to the bin's; ``mass`` to 1.
        """
        radius = self.radius if radius is None else float(radius)
        if frozen:
            body = pymunk.Body(body_type=pymunk.Body.STATIC)
        else:
            moment = pymunk.moment_for_circle(float(mass), 0.0, radius)
            body = pymunk.Body(float(mass), moment)
        body.position = (float(x), float(y))
        shape = pymunk.Circle(body, radius)
        shape.collision_type = _DISC
        shape.friction = self.shape_friction
        shape.elasticity = 0.0
        self.space.add(body, shape)
        self.bodies[index] = body
        self.radii[index] = radius
        self.frozen[index] = frozen
        self._index_of_id[body.id] = index
        self._lookup = None

    def _touch_floor(self, arbiter: pymunk.Arbiter, space: pymunk.Space, _data: object) -> None:
        body = next(b for b in arbiter.bodies if b.body_type == pymunk.Body.DYNAMIC)
        # The type of a body cannot change inside the step: do it right after.
        space.add_post_step_callback(self._freeze, body.id, body)

    def _freeze(self, space: pymunk.Space, _key: int, body: pymunk.Body) -> None:
        body.body_type = pymunk.Body.STATIC
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        body.position = (body.position.x, float(self.radii[self._index_of_id[body.id]]))
        space.reindex_shapes_for_body(body)
        self.frozen[self._index_of_id[body.id]] = True

    # -- stepping and reading ------------------------------------------------------

    def step(self) -> None:
        """Advance the space by one Chipmunk step of ``time_step``."""
        self.space.step(self.time_step)

    def body_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices and ``(x, y, vx, vy, omega)`` rows of the discs in the bin.

        Returns
        -------
        index : ndarray of int64, shape (M,)
            Grain indices, increasing.
        state : ndarray of float64, shape (M, 5)
            Centre, velocity and angular velocity of each of them.
        """
        buffer = self._body_buffer
        buffer.clear()
        pymunk.batch.get_space_bodies(self.space, _BODY_FIELDS, buffer)
        ids = np.frombuffer(buffer.int_buf(), dtype=np.uintp)
        rows = np.frombuffer(buffer.float_buf(), dtype=np.float64).reshape(-1, 5)
        lookup = self._index_of_id
        index = np.array([lookup.get(int(i), -1) for i in ids], dtype=np.int64)
        keep = index >= 0
        index = index[keep]
        rows = rows[keep]
        order = np.argsort(index, kind="stable")
        return index[order], rows[order].copy()

    def positions(self) -> np.ndarray:
        """Centres of all grain slots, shape (grains, 2); NaN for a slot not in the bin."""
        if self._lookup is None:
            ids = list(self._index_of_id)
            indices = [self._index_of_id[i] for i in ids]
            ids += [self.space.static_body.id, self.left_wall_body.id, self.right_wall_body.id]
            indices += [-1, -1, -1]
            keys = np.array(ids, dtype=np.uint64)
            order = np.argsort(keys)
            self._lookup = (keys[order], np.array(indices, dtype=np.int64)[order])
        keys, indices = self._lookup
        buffer = self._body_buffer
        buffer.clear()
        pymunk.batch.get_space_bodies(self.space, _BODY_FIELDS, buffer)
        ids = np.frombuffer(buffer.int_buf(), dtype=np.uintp).astype(np.uint64)
        rows = np.frombuffer(buffer.float_buf(), dtype=np.float64).reshape(-1, 5)
        index = indices[np.searchsorted(keys, ids)]
        keep = index >= 0
        result = np.full((self.frozen.size, 2), np.nan)
        result[index[keep]] = rows[keep, :2]
        return result

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The contacts of the last step, seen from each dynamic disc.

        Returns
        -------
        disc : ndarray of int64, shape (K,)
            Grain index of a dynamic (not frozen) disc in contact.
        partner : ndarray of int64, shape (K,)
            Grain index of the other disc, or ``PARTNER_FLOOR``,
            ``PARTNER_WALL_LEFT``, ``PARTNER_WALL_RIGHT``.
        normal_impulse : ndarray of float64, shape (K,)
            Magnitude of the normal component of the impulse the contact
            applied in the last step (mass x cell units / time unit).
        A contact between two dynamic discs appears twice, once from each.
        """
        buffer = self._arbiter_buffer
        buffer.clear()
        pymunk.batch.get_space_arbiters(self.space, _ARBITER_FIELDS, buffer)
        ints = np.frombuffer(buffer.int_buf(), dtype=np.uintp).reshape(-1, 2)
        floats = np.frombuffer(buffer.float_buf(), dtype=np.float64).reshape(-1, 4)
        codes = {
            self.space.static_body.id: PARTNER_FLOOR,
            self.left_wall_body.id: PARTNER_WALL_LEFT,
            self.right_wall_body.id: PARTNER_WALL_RIGHT,
        }
        lookup = self._index_of_id

        def code(body_id: int) -> int:
            return lookup[body_id] if body_id in lookup else codes[body_id]

        a = np.array([code(int(i)) for i in ints[:, 0]], dtype=np.int64)
        b = np.array([code(int(i)) for i in ints[:, 1]], dtype=np.int64)
        impulse = np.abs(floats[:, 0] * floats[:, 2] + floats[:, 1] * floats[:, 3])
        frozen = self.frozen
        a_dynamic = (a >= 0) & ~frozen[np.maximum(a, 0)]
        b_dynamic = (b >= 0) & ~frozen[np.maximum(b, 0)]
        disc = np.concatenate([a[a_dynamic], b[b_dynamic]])
        partner = np.concatenate([b[a_dynamic], a[b_dynamic]])
        normal_impulse = np.concatenate([impulse[a_dynamic], impulse[b_dynamic]])
        return disc, partner, normal_impulse
