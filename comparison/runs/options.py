"""Engine options on the command line, shared by ``run``, ``deposit`` and ``sweep``.

One table of flags, so that every subcommand offers the same engine options with the
same help.  Each option names the engines it applies to; ``--help`` shows them in one
argument group per engine family, with the choices and defaults read from the engines'
own tables (so the help cannot drift from the code).  Only the options a user gave are
passed on, each engine keeps its own defaults, and an option given for an engine it does
not apply to is refused with a message naming the engines it is for.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from engine_api import InputError

__all__ = ["ENGINE_OPTIONS", "EXCLUSIVE", "GROUPS", "EngineOption", "add_engine_options",
           "check_exclusive", "engine_defaults", "engine_options", "option_value",
           "options_for_engines"]

DISCS = ("pseudo", "pymunk", "reference", "lammps")
LATTICE = ("lattice-a", "lattice-b")
REFERENCES = ("pymunk", "reference", "lammps")


@dataclass(frozen=True)
class EngineOption:
    """One engine option: its keyword, the engines that take it, its help and its type.

    ``choices`` names where the allowed values live, as ``(module, table, engines)``
    triples: the keys (or items) of ``module.table`` are the values ``engines`` accept;
    ``None`` for a number.
    """

    name: str
    engines: tuple[str, ...]
    help: str
    type: Callable[[str], Any] = str
    choices: tuple[tuple[str, str, tuple[str, ...]], ...] | None = None

    @property
    def flag(self) -> str:
        return f"--{self.name.replace('_', '-')}"

    def allowed(self) -> list[str] | None:
        """Every value some engine accepts, in the order the tables give them."""
        if self.choices is None:
            return None
        values: list[str] = []
        for module, table, _ in self.choices:
            for value in getattr(importlib.import_module(module), table):
                if value not in values:
                    values.append(value)
        return values

    def choices_text(self) -> str:
        """Which engine takes which values, when the engines differ (else empty)."""
        if self.choices is None or len(self.choices) == 1:
            return ""
        parts = [f"{', '.join(e for e in engines if e != 'reference')}: "
                 f"{', '.join(getattr(importlib.import_module(module), table))}"
                 for module, table, engines in self.choices]
        return "; ".join(parts) + "; "


ENGINE_OPTIONS: tuple[EngineOption, ...] = (
    EngineOption("boundary", (*DISCS, *LATTICE), "side boundary: periodic in x, or walls",
                 choices=(("engine_api", "BOUNDARIES", (*DISCS, *LATTICE)),)),
    EngineOption("radius", DISCS, "disc radius in cells (the pseudo-dynamics needs "
                 "1/sqrt(2) < R < 1)", float),
    EngineOption("update_order", ("pseudo", *LATTICE),
                 "order in which the grains of a time step are examined",
                 choices=(("pseudo.discs", "UPDATE_ORDERS", ("pseudo",)),
                          ("pseudo.lattice", "UPDATE_ORDERS", LATTICE))),
    EngineOption("delta", ("pseudo",), "fall step delta in cells (the roll is theta = "
                 "delta / 2R)", float),
    EngineOption("support_gap", ("pseudo",), "largest gap (cells) at which a disc still "
                 "supports another during avalanches", float),
    EngineOption("support_gap_per_delta", ("pseudo",), "the support gap as a fraction of "
                 "delta, instead of --support-gap", float),
    EngineOption("support_rule", ("pseudo",), "which contact below a side's support is "
                 "where it has two: the one nearest the vertical, or the lowest",
                 choices=(("pseudo.discs", "SUPPORT_RULES", ("pseudo",)),)),
    EngineOption("roll", ("pseudo",), "a roll's reach per step: at most theta = delta / 2R "
                 "(the paper), or on until the disc meets a disc, a wall or the horizontal "
                 "through its pivot", choices=(("pseudo.discs", "ROLLS", ("pseudo",)),)),
    EngineOption("record_path", ("pseudo",), "add the events' path length in units of delta "
                 "(column 'path')", choices=(("pseudo.discs", "RECORD_PATH", ("pseudo",)),)),
    EngineOption("examine", LATTICE, "which grains a step examines",
                 choices=(("pseudo.lattice", "EXAMINES", LATTICE),)),
    EngineOption("deposition", LATTICE, "deposition rule of the initial packing",
                 choices=(("pseudo.lattice", "DEPOSITIONS", LATTICE),)),
    EngineOption("removal", LATTICE, "which grain an avalanche removes",
                 choices=(("pseudo.lattice", "REMOVALS", LATTICE),)),
    EngineOption("friction", REFERENCES, "Coulomb friction coefficient mu", float),
    EngineOption("pour", REFERENCES, "initial packing: one disc at a time, or rain "
                 "in batches", choices=(("reference.pile", "POURS", ("pymunk", "reference")),
                          ("reference.lammps", "POURS", ("lammps",)))),
    EngineOption("redeposit", REFERENCES, "how the undermined disc goes back: released "
                 "just above the notch it would fall and roll into, or above the first "
                 "disc below and left to roll", choices=(("reference.landing", "REDEPOSITS",
                                                          REFERENCES),)),
    EngineOption("dispersity", REFERENCES, "size dispersity: none, a 50:50 mixture of radii "
                 "in ratio 1.2, or radii uniform in [0.9 R, 1.1 R] (R the mean radius)",
                 choices=(("reference.dispersity", "DISPERSITIES", REFERENCES),)),
    EngineOption("time_step", REFERENCES, "time step in tau = sqrt(2R/g) (lammps: 0 = "
                 "contact time / 25)", float),
    EngineOption("contact", ("lammps",), "normal contact law (tangential history in both)",
                 choices=(("reference.lammps", "CONTACTS", ("lammps",)),)),
    EngineOption("restitution", ("lammps",), "normal coefficient of restitution", float),
    EngineOption("stiffness", ("lammps",), "normal stiffness in m g / d", float),
    EngineOption("rolling_friction", ("lammps",), "rolling friction coefficient "
                 "(0: none)", float),
)

#: Argument groups of ``--help``: a title and the options shown in it.
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("every engine", ("boundary",)),
    ("disc engines (pseudo, pymunk, lammps)", ("radius",)),
    ("disc pseudo-dynamics and lattice automata (pseudo, lattice-a, lattice-b)",
     ("update_order",)),
    ("disc pseudo-dynamics (pseudo)", ("delta", "support_gap", "support_gap_per_delta",
                                       "support_rule", "roll", "record_path")),
    ("lattice automata (lattice-a, lattice-b)", ("examine", "deposition", "removal")),
    ("rigid-body references (pymunk, lammps)", ("friction", "pour", "redeposit", "dispersity",
                                                "time_step")),
    ("LAMMPS DEM reference (lammps)", ("contact", "restitution", "stiffness",
                                       "rolling_friction")),
)

_BY_NAME = {option.name: option for option in ENGINE_OPTIONS}

#: Options that say one thing two ways: at most one of each pair may be given.
EXCLUSIVE: tuple[tuple[str, str], ...] = (("support_gap", "support_gap_per_delta"),)


def engine_defaults(engine: str) -> dict[str, Any]:
    """The default of every option of ``engine``, from its ``deposit`` signature or, where
    ``deposit`` takes ``**options``, from the fields of its parameters dataclass."""
    from comparison.runs.engines import ENGINES, engine_class

    cls = engine_class(engine)
    defaults = {name: parameter.default
                for name, parameter in inspect.signature(cls.deposit).parameters.items()
                if parameter.default is not inspect.Parameter.empty}
    parameters = getattr(cls, "PARAMETERS", None)
    if parameters is not None:
        defaults.update({field.name: field.default for field in dataclasses.fields(parameters)
                         if field.default is not dataclasses.MISSING})
    defaults.update(ENGINES[engine][2])
    return defaults


def _default_text(option: EngineOption) -> str:
    by_value: dict[str, list[str]] = {}
    for engine in option.engines:
        if engine == "reference":  # the pymunk alias
            continue
        value = engine_defaults(engine).get(option.name)
        by_value.setdefault(f"{value:g}" if isinstance(value, float) else str(value),
                            []).append(engine)
    if len(by_value) == 1:
        return f"default {next(iter(by_value))}"
    return "defaults: " + "; ".join(f"{', '.join(engines)} {value}"
                                    for value, engines in by_value.items())


def add_engine_options(parser: argparse.ArgumentParser, *,
                       exclude: Sequence[str] = ()) -> None:
    """Add every engine option to ``parser``, one argument group per engine family.

    All default to None (the engine's own default, shown in the help).  Options named
    in ``exclude`` are left out (a subcommand that gives one its own meaning).
    """
    from comparison.runs.presets import PRESETS

    for title, group_names in GROUPS:
        names = tuple(name for name in group_names if name not in exclude)
        if not names:
            continue
        group = parser.add_argument_group(f"options of {title}")
        if title == GROUPS[0][0]:
            group.add_argument("--preset", default=None, choices=sorted(PRESETS) or None,
                               help="a named reading (comparison.runs.presets; 'paper': the "
                                    "readings map's closest); options given beside it win")
        for name in names:
            option = _BY_NAME[name]
            keywords: dict[str, Any] = {"default": None, "type": option.type}
            allowed = option.allowed()
            if allowed is not None:
                keywords["choices"] = allowed
            group.add_argument(option.flag, **keywords,
                               help=f"{option.help} ({option.choices_text()}{_default_text(option)})")


def check_exclusive(options: dict[str, Any]) -> None:
    """Refuse two options of one :data:`EXCLUSIVE` pair given together."""
    for first, second in EXCLUSIVE:
        if first in options and second in options:
            raise InputError(f"give either {_BY_NAME[first].flag} or {_BY_NAME[second].flag}, "
                             "not both")


def engine_options(args: argparse.Namespace, engine: str | None = None) -> dict[str, Any]:
    """The engine options the user gave, by keyword.

    With ``engine``, an option that does not apply to it is refused
    (:class:`engine_api.InputError` naming the engines it applies to).
    """
    given = {option.name: getattr(args, option.name) for option in ENGINE_OPTIONS
             if getattr(args, option.name, None) is not None}
    check_exclusive(given)
    from comparison.runs.engines import ENGINES

    if engine in ENGINES:  # an unknown engine is refused where the pile is built
        for name in given:
            option = _BY_NAME[name]
            if engine not in option.engines:
                raise InputError(f"{option.flag} applies to {', '.join(option.engines)}, "
                                 f"not to {engine}")
    preset = getattr(args, "preset", None)
    if preset is not None and engine is not None:
        from comparison.runs.presets import PRESETS, apply_preset

        given = apply_preset(preset, engine, given)
        print(PRESETS[preset].describe(engine), file=sys.stderr)
    return given


def option_value(name: str, engine: str, text: Any) -> Any:
    """The value of engine option ``name`` for ``engine`` read from ``text``.

    ``name`` may be written as on the command line (``--support-gap``) or as a keyword
    (``support_gap``).  :class:`engine_api.InputError` for an unknown option, one that
    ``engine`` does not take, a number that is not one, or a name outside the engine's
    choices.  (A number outside the engine's range is refused by the engine.)
    """
    key = str(name).strip().lstrip("-").replace("-", "_")
    option = _BY_NAME.get(key)
    if option is None:
        raise InputError(f"unknown engine option {name!r}; the options are "
                         f"{', '.join(sorted(_BY_NAME))}")
    if engine not in option.engines:
        raise InputError(f"{option.flag} applies to {', '.join(option.engines)}, "
                         f"not to {engine}")
    if option.type is float:
        try:
            number = float(text)
        except (TypeError, ValueError):
            raise InputError(f"{option.flag} takes a number, got {text!r}") from None
        if not math.isfinite(number):
            raise InputError(f"{option.flag} must be finite, got {text!r}")
        return number
    value = option.type(text)
    for module, table, engines in option.choices or ():
        if engine in engines:
            allowed = list(getattr(importlib.import_module(module), table))
            if value not in allowed:
                raise InputError(f"{option.flag} {value} is not one of {', '.join(allowed)} "
                                 f"(engine {engine})")
    return value


def options_for_engines(given: Mapping[str, Any], engines: Sequence[str]) -> dict[str, dict]:
    """The options of ``given`` that each of ``engines`` takes, by engine name.

    An option is refused (:class:`engine_api.InputError`) only when none of ``engines``
    takes it, so that one command line can set, say, ``--delta`` for the
    pseudo-dynamics and ``--stiffness`` for LAMMPS in one comparison.
    """
    names = list(dict.fromkeys(engines))
    for key in given:
        option = _BY_NAME[key]
        if not any(engine in option.engines for engine in names):
            raise InputError(f"{option.flag} applies to {', '.join(option.engines)}; none of "
                             f"the engines given ({', '.join(names)}) takes it")
    return {engine: {key: value for key, value in given.items()
                     if engine in _BY_NAME[key].engines} for engine in names}
