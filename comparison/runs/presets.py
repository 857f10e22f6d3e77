"""Named readings of the paper's unstated rules, for ``--preset``.

A preset is a set of engine options chosen by a measurement, with where it came from.
``paper`` is the reading the readings map (``reports/readings/map.md``,
:mod:`comparison.report.readings`) ranks closest to the paper's numbers; the engine's
own defaults stay what their docstrings justify.  Options given on the command line
beside a preset override its values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from engine_api import InputError

__all__ = ["PRESETS", "Preset", "apply_preset"]


@dataclass(frozen=True)
class Preset:
    """A named reading per engine, and the measurement that chose it.

    Attributes
    ----------
    name : str
    options : dict
        Engine -> its option values.
    source : dict
        Engine -> one line naming the measurement (file, rank, distance).
    """

    name: str
    options: dict[str, dict[str, Any]]
    source: dict[str, str] = field(default_factory=dict)

    def describe(self, engine: str) -> str:
        """One line: the preset, its options for ``engine`` and where they came from."""
        values = ", ".join(f"{key}={value}" for key, value in sorted(self.options[engine].items()))
        return f"preset {self.name} for {engine}: {values or 'the defaults'} ({self.source[engine]})"


#: Every preset by name.  The values of ``paper`` are copied from the readings map;
#: ``tests/test_presets.py`` checks them against ``reports/readings/map.json``.
PRESETS: dict[str, Preset] = {
    "paper": Preset(
        name="paper",
        options={"pseudo": {"roll": "until-contact"},
                 "lattice-a": {"removal": "column", "update_order": "queue"},
                 "lattice-b": {"removal": "column", "update_order": "sweep-down"}},
        source={"pseudo": "rank 1 of reports/readings/map.md at the Fig. 1 height, "
                          "L = 40, N = 453: D = 0.27, the plateau, tau_s and the Fig. 1 "
                          "share within two combined errors, no straight part of D(t)",
                "lattice-a": "rank 1 of reports/readings/lattice/map.md at L = 64, "
                             "N = 3686: D = 1.41, the density, tau_s and tau_t within two "
                             "combined errors (rank 2, the queue order with floor removal, "
                             "D = 1.43, is as close within the errors)",
                "lattice-b": "rank 1 of reports/readings/lattice/map.md at L = 64, "
                             "N = 3686: D = 1.28, the density, tau_s and tau_t within two "
                             "combined errors (rank 2, the downward sweep with floor "
                             "removal, D = 1.44, is as close within the errors)"},
    ),
}


def apply_preset(name: str | None, engine: str, given: dict[str, Any]) -> dict[str, Any]:
    """The options of preset ``name`` for ``engine``, overridden by ``given``.

    Raises
    ------
    InputError
        For an unknown preset, or one without a reading for ``engine``.
    """
    if name is None:
        return dict(given)
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r}; presets: {', '.join(sorted(PRESETS))}")
    preset = PRESETS[name]
    if engine not in preset.options:
        raise InputError(f"preset {name!r} has no reading for {engine}; it has one for "
                         f"{', '.join(sorted(preset.options))}")
    return {**preset.options[engine], **given}
