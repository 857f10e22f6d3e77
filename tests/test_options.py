"""Engine options on the command line: groups, choices and defaults from the engines' own
tables, and refusal of an option for an engine it does not apply to."""

from __future__ import annotations

import pytest

from comparison.cli import main
from comparison.runs.engines import ENGINES
from comparison.runs.options import ENGINE_OPTIONS, GROUPS, engine_defaults


def test_every_option_is_shown_in_exactly_one_group_and_applies_to_known_engines():
    shown = [name for _, names in GROUPS for name in names]
    assert sorted(shown) == sorted(option.name for option in ENGINE_OPTIONS)
    assert len(shown) == len(set(shown))
    for option in ENGINE_OPTIONS:
        assert set(option.engines) <= set(ENGINES), option.name


def test_every_engine_takes_the_options_listed_for_it():
    # An option listed for an engine must be a keyword the engine has a default for,
    # so that the help's default is the engine's and the option reaches it.
    for option in ENGINE_OPTIONS:
        for engine in option.engines:
            assert option.name in engine_defaults(engine), (option.name, engine)


def test_defaults_are_the_engines_own():
    from pseudo.discs import DEFAULT_DELTA
    from reference.lammps import LammpsParameters

    assert engine_defaults("pseudo")["delta"] == DEFAULT_DELTA
    assert engine_defaults("lammps")["friction"] == LammpsParameters.__dataclass_fields__[
        "friction"].default
    assert engine_defaults("lattice-b")["model"] == "B"
    assert engine_defaults("pymunk")["boundary"] == "walls"


def test_help_shows_the_groups_the_choices_and_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "options of LAMMPS DEM reference (lammps):" in text
    assert "--contact {hooke,hertz}" in text
    assert "pseudo: random, sweep, queue, synchronous; lattice-a, lattice-b: random, sweep" in text
    # The boundary defaults differ (pymunk has walls only); the help says which is whose.
    assert "defaults: pseudo, lammps, lattice-a, lattice-b periodic; pymunk walls" in text
    assert "fall step delta in cells (the roll is theta = delta / 2R) (default 0.1)" in text


@pytest.mark.parametrize(("flag", "value", "engine"), [
    ("--friction", "0.3", "pseudo"),
    ("--delta", "0.05", "lattice-a"),
    ("--support-gap", "0.01", "lammps"),
    ("--stiffness", "2e4", "pymunk"),
    ("--examine", "all", "pseudo"),
    ("--radius", "0.75", "lattice-b"),
])
def test_an_option_for_another_engine_is_refused_naming_its_engines(tmp_cwd, capsys, flag,
                                                                     value, engine):
    status = main(["run", "--engine", engine, "--width", "20", "--grains", "50", "--events",
                   "2", flag, value, "--out", "r", "--quiet"])
    err = capsys.readouterr().err
    assert status == 2
    option = next(o for o in ENGINE_OPTIONS if o.flag == flag)
    assert err.strip() == (f"avalanches run: error: {flag} applies to "
                           f"{', '.join(option.engines)}, not to {engine}")
    assert list(tmp_cwd.iterdir()) == []
