"""Snapshots as extended XYZ, the text format OVITO and ASE open.

One frame: the grain count, a comment line of ``key=value`` pairs, one line per
grain.  The comment line carries

* ``Lattice``: the cell as three vectors, ``L 0 0``, ``0 H 0``, ``0 0 1``, with ``L`` the
  bin width and ``H`` the height of the highest grain top (plus one radius) ;
* ``Properties=species:S:1:pos:R:3:radius:R:1:support_left:I:1:support_right:I:1``;
* ``pbc="T F F"`` for a periodic bin, ``"F F F"`` with walls;
* ``source``, ``boundary`` and ``lattice`` of the snapshot.

Positions are ``x y 0`` in cell units (``z = 0``: the packing is two-dimensional);
the radius column is each grain's own (size-dispersed snapshots) or the one radius;
supports are grain indices (0-based) or the codes of :mod:`engine_api`
(``-1`` floor, ``-2`` wall, ``-3`` none).  Every grain has species ``X``, the
placeholder element of ASE (atomic number 0) that OVITO reads as a particle type.

Example
-------
>>> from engine_api import Snapshot
>>> snap = Snapshot(x=[1.0, 2.5], y=[0.75, 1.9], radius=0.75, width=10.0,
...                 boundary="periodic", support_left=[-1, 0], support_right=[-1, -3],
...                 source="by hand")
>>> print(extxyz_text(snap))  # doctest: +NORMALIZE_WHITESPACE
2
Lattice="10 0 0 0 3.4 0 0 0 1" Properties=species:S:1:pos:R:3:radius:R:1:support_left:I:1:support_right:I:1 pbc="T F F" source=by_hand boundary=periodic lattice=F
X 1 0.75 0 0.75 -1 -1
X 2.5 1.9 0 0.75 0 -3
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from comparison.runs.io import atomic_write_bytes
from engine_api import InputError, Snapshot

__all__ = ["extxyz_text", "write_extxyz"]

_PROPERTIES = "species:S:1:pos:R:3:radius:R:1:support_left:I:1:support_right:I:1"


def _number(value: float) -> str:
    """Shortest text that reads back as the same float64 (``repr``), ints without ``.0``."""
    text = repr(float(value))
    return text.removesuffix(".0")


def _word(text: str) -> str:
    """``text`` as one bare word of the comment line (extended XYZ splits it at blanks)."""
    return "_".join(text.split()) or "unknown"


def extxyz_text(snapshot: Snapshot) -> str:
    """The extended-XYZ text of ``snapshot`` (one frame, ending without a newline)."""
    radii = snapshot.grain_radii()
    top = float(np.max(snapshot.y + 2.0 * radii)) if snapshot.n else 2.0 * snapshot.radius
    header = (f'Lattice="{_number(snapshot.width)} 0 0 0 {_number(round(top, 12))} 0 0 0 1" '
              f"Properties={_PROPERTIES} "
              f'pbc="{"T" if snapshot.periodic else "F"} F F" '
              f"source={_word(snapshot.source)} boundary={snapshot.boundary} "
              f"lattice={'T' if snapshot.lattice else 'F'}")
    lines = [str(snapshot.n), header]
    lines += [f"X {_number(x)} {_number(y)} 0 {_number(radius)} {int(left)} {int(right)}"
              for x, y, radius, left, right in zip(snapshot.x, snapshot.y, radii,
                                                   snapshot.support_left,
                                                   snapshot.support_right, strict=True)]
    return "\n".join(lines)


def write_extxyz(snapshot: Snapshot, path: str | os.PathLike[str]) -> Path:
    """Write ``snapshot`` to ``path`` as extended XYZ; refuses to overwrite a file."""
    path = Path(path)
    if path.exists():
        raise InputError(f"{path} already exists")
    if not path.parent.is_dir():
        raise InputError(f"the folder {path.parent} does not exist")
    atomic_write_bytes(path, (extxyz_text(snapshot) + "\n").encode())
    return path
