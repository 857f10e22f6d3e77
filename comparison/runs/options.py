"""Engine options on the command line, shared by ``run``, ``deposit`` and ``sweep``.

One table of flags, so that every subcommand offers the same engine options with
the same help, and passes on only those the user gave (each engine keeps its
own defaults and refuses options it does not have).
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["ENGINE_OPTIONS", "add_engine_options", "engine_options"]

#: (attribute, argparse keyword arguments) for every engine option.
ENGINE_OPTIONS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("boundary", {"choices": ["periodic", "walls"],
                  "help": "side boundary (engine default if omitted)"}),
    ("radius", {"type": float, "help": "disc radius in cells (must exceed 1/sqrt(2))"}),
    ("delta", {"type": float, "help": "pseudo-dynamics step length delta in cells"}),
    ("update_order", {"help": "order of updates within a time step (e.g. random, sweep)"}),
    ("support_gap", {"type": float,
                     "help": "largest gap (cells) at which a disc still supports another "
                             "during avalanches (disc engine; default exact contact)"}),
    ("examine", {"help": "lattice engines: which grains a step examines (neighbours, all)"}),
    ("deposition", {"help": "lattice engines: deposition rule (model, rules-a, rules-b, "
                            "restructuring)"}),
    ("removal", {"help": "lattice engines: removal rule (floor, column)"}),
    ("friction", {"type": float, "help": "Coulomb friction coefficient (reference engine)"}),
    ("pour", {"help": "reference engine: sequential (one disc at a time) or rain (batches)"}),
    ("contact", {"help": "lammps engine: normal contact law (hooke, hertz)"}),
    ("restitution", {"type": float, "help": "lammps engine: coefficient of restitution"}),
    ("stiffness", {"type": float, "help": "lammps engine: normal stiffness in mg/d"}),
    ("rolling_friction", {"type": float, "help": "lammps engine: rolling friction (0: none)"}),
    ("time_step", {"type": float, "help": "reference engines: time step in tau"}),
)


def add_engine_options(parser: argparse.ArgumentParser) -> None:
    """Add every engine option to ``parser`` (all default to None: the engine's default)."""
    for name, keywords in ENGINE_OPTIONS:
        parser.add_argument(f"--{name.replace('_', '-')}", default=None, **keywords)


def engine_options(args: argparse.Namespace) -> dict[str, Any]:
    """The engine options the user gave, by keyword."""
    return {name: getattr(args, name) for name, _ in ENGINE_OPTIONS
            if getattr(args, name, None) is not None}
