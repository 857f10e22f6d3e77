"""The physics references: frictional discs poured under gravity, undermined from the floor.

Two engines (each an :class:`engine_api.Pile`): :class:`reference.pile.RigidPile`
(rigid discs on pymunk, side walls; engine names ``pymunk`` and ``reference``)
and :class:`reference.lammps.LammpsPile` (soft frictional discs in LAMMPS's
GRANULAR package, periodic in x; engine name ``lammps``).  Their physics, units
and rules are documented in :mod:`reference.pile` and :mod:`reference.lammps`.
The modules are imported lazily by :mod:`comparison.runs.engines` so that the other
engines do not pay for importing pymunk or starting LAMMPS.
"""
