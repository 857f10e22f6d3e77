"""Registry of engines: one name on the command line, one class behind it.

Each entry names the module and class of a :class:`engine_api.Pile` and the
fixed options the name implies (``lattice-a`` is the lattice engine with
``model="A"``).  Modules are imported on first use so that, for example, the
lattice engine does not pay for importing pymunk.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from engine_api import InputError, Pile

ENGINES: dict[str, tuple[str, str, dict[str, Any]]] = {
    "pseudo": ("pseudo.discs", "DiscPile", {}),
    "lattice-a": ("pseudo.lattice", "LatticePile", {"model": "A"}),
    "lattice-b": ("pseudo.lattice", "LatticePile", {"model": "B"}),
    "reference": ("reference.pile", "RigidPile", {}),
    "pymunk": ("reference.pile", "RigidPile", {}),
    "lammps": ("reference.lammps", "LammpsPile", {}),
}


def engine_class(name: str) -> type:
    """The class behind an engine name; ``ValueError`` for an unknown name."""
    if name not in ENGINES:
        raise InputError(f"unknown engine {name!r}; choose one of {', '.join(ENGINES)}")
    module_name, class_name, _ = ENGINES[name]
    return getattr(importlib.import_module(module_name), class_name)


def fixed_options(name: str) -> dict[str, Any]:
    engine_class(name)
    return dict(ENGINES[name][2])


def deposit(name: str, *, grains: int, width: int, rng: Any = None, **options: Any) -> Pile:
    """Build the initial packing of engine ``name`` (``ValueError`` on bad input)."""
    cls = engine_class(name)
    accepted = inspect.signature(cls.deposit).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in accepted.values()):
        unknown = sorted(set(options) - set(accepted))
        if unknown:
            raise InputError(f"engine {name!r} has no option {', '.join(unknown)}")
    merged = {**options, **fixed_options(name)}
    return cls.deposit(grains=grains, width=width, rng=rng, **merged)
