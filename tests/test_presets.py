"""Named readings (``--preset``): their semantics, the command line, and their source."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import error_line

from comparison.cli import main
from comparison.runs import presets
from comparison.runs.io import read_json
from comparison.runs.presets import PRESETS, Preset, apply_preset
from engine_api import InputError

MAP = Path(__file__).resolve().parent.parent / "reports" / "readings" / "map.json"
LATTICE_MAP = MAP.parent / "lattice" / "map.json"


@pytest.fixture
def a_preset(monkeypatch):
    preset = Preset(name="test", options={"pseudo": {"delta": 0.2, "support_gap": 0.01}},
                    source={"pseudo": "a hand-made preset"})
    monkeypatch.setitem(presets.PRESETS, "test", preset)
    return preset


@pytest.mark.usefixtures("a_preset")
def test_options_given_beside_a_preset_win():
    assert apply_preset("test", "pseudo", {}) == {"delta": 0.2, "support_gap": 0.01}
    assert apply_preset("test", "pseudo", {"delta": 0.05}) == {"delta": 0.05,
                                                               "support_gap": 0.01}
    assert apply_preset(None, "pseudo", {"delta": 0.05}) == {"delta": 0.05}


@pytest.mark.usefixtures("a_preset")
def test_an_unknown_preset_or_an_engine_without_one_is_refused():
    with pytest.raises(InputError, match="unknown preset 'nope'"):
        apply_preset("nope", "pseudo", {})
    with pytest.raises(InputError, match="preset 'test' has no reading for lammps"):
        apply_preset("test", "lammps", {})


def test_the_paper_preset_is_the_readings_map_s_closest_reading():
    document = json.loads(MAP.read_text())
    first = document["readings"][0]
    assert first["rank"] == 1 and first["engine"] == "pseudo"
    from comparison.runs.options import engine_defaults

    defaults = engine_defaults("pseudo")
    changed = {k: v for k, v in first["options"].items() if v != defaults.get(k)}
    assert PRESETS["paper"].options["pseudo"] == changed
    distance = first["distance"][document["rank_height"]]["D"]
    assert f"D = {distance:.2f}" in PRESETS["paper"].source["pseudo"]


@pytest.mark.parametrize("engine", ["lattice-a", "lattice-b"])
def test_the_paper_preset_of_a_lattice_is_its_closest_reading_in_the_lattice_map(engine):
    from comparison.runs.options import engine_defaults

    document = json.loads(LATTICE_MAP.read_text())
    first = next(e for e in document["readings"] if e["engine"] == engine and e["rank"] == 1)
    defaults = engine_defaults(engine)
    changed = {k: v for k, v in first["options"].items() if v != defaults.get(k)}
    assert PRESETS["paper"].options[engine] == changed
    distance = first["distance"]["lattice"]["D"]
    assert f"D = {distance:.2f}" in PRESETS["paper"].source[engine]


def test_run_with_the_paper_preset_records_its_options_and_says_so(tmp_path, capsys,
                                                                    monkeypatch):
    monkeypatch.chdir(tmp_path)
    status = main(["run", "--engine", "pseudo", "--width", "20", "--grains", "80",
                   "--events", "3", "--seed", "1", "--preset", "paper", "--delta", "0.05",
                   "--out", "r", "--quiet"])
    assert status == 0
    assert "preset paper for pseudo:" in capsys.readouterr().err
    recorded = read_json(tmp_path / "r" / "run.json")["request"]["options"]
    assert recorded == {**PRESETS["paper"].options["pseudo"], "delta": 0.05}


def test_an_unknown_preset_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys,
                                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    status = main(["run", "--engine", "pseudo", "--width", "20", "--grains", "80",
                   "--events", "3", "--preset", "nope", "--out", "r", "--quiet"])
    assert status == 2
    assert "nope" in error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []
