"""A rigid-body reference on pymunk: frictional discs poured under gravity, undermined from the floor.

The engine is :class:`reference.pile.RigidPile` (an :class:`engine_api.Pile`);
the physics, units and rules are documented in :mod:`reference.pile`.  The
package is imported lazily by :mod:`comparison.runs.engines` so that the other
engines do not pay for importing pymunk.
"""
