"""``avalanches export``: snapshots as extended XYZ, read back by ASE (an outside reader)."""

from __future__ import annotations

import ase.io
import numpy as np
import pytest

from comparison.cli import main
from comparison.runs.io import write_snapshot
from engine_api import Snapshot


def _snapshot(boundary: str) -> Snapshot:
    # Hand-placed: two floor discs and one resting on both (supports 0 and 1); x values
    # with many digits, so that a writer that rounds is caught.
    radius = 1 / np.sqrt(2) + 1e-6
    x = np.array([1.0, 1.0 + 2 * radius, 1.0 + radius])
    y = np.array([radius, radius, radius + np.sqrt(3) * radius])
    return Snapshot(x=x, y=y, radius=radius, width=9.5, boundary=boundary,
                    support_left=[-1, -1, 0], support_right=[-1, -1, 1], source="pseudo")


@pytest.mark.parametrize(("boundary", "pbc"), [("periodic", [True, False, False]),
                                               ("walls", [False, False, False])])
def test_ase_reads_back_positions_radius_supports_and_boundary(tmp_path, boundary, pbc):
    snapshot = _snapshot(boundary)
    write_snapshot(tmp_path / "s.npz", snapshot)
    assert main(["export", str(tmp_path / "s.npz")]) == 0
    atoms = ase.io.read(tmp_path / "s.xyz", format="extxyz")
    np.testing.assert_array_equal(atoms.positions, np.c_[snapshot.x, snapshot.y, np.zeros(3)])
    np.testing.assert_array_equal(atoms.arrays["radius"], np.full(3, snapshot.radius))
    np.testing.assert_array_equal(atoms.arrays["support_left"], [-1, -1, 0])
    np.testing.assert_array_equal(atoms.arrays["support_right"], [-1, -1, 1])
    assert list(atoms.get_pbc()) == pbc
    assert atoms.cell[0, 0] == 9.5
    # The cell holds every disc whole: its height reaches the top of the highest one.
    assert atoms.cell[1, 1] >= snapshot.y.max() + snapshot.radius
    assert atoms.info["source"] == "pseudo"
    assert atoms.info["boundary"] == boundary


def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    assert main(["export", str(tmp_path / "missing.npz")]) == 2
    assert "is not a file" in capsys.readouterr().err
    (tmp_path / "notes.npz").write_text("not an archive")
    assert main(["export", str(tmp_path / "notes.npz")]) == 2
    assert "is not a snapshot" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.npz"]
    write_snapshot(tmp_path / "s.npz", _snapshot("periodic"))
    (tmp_path / "s.xyz").write_text("mine")
    assert main(["export", str(tmp_path / "s.npz")]) == 2
    assert "already exists" in capsys.readouterr().err
    assert (tmp_path / "s.xyz").read_text() == "mine"


def test_version_is_the_package_version(capsys):
    from comparison import __version__

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"avalanches {__version__}"
