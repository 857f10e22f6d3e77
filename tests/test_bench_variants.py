"""``avalanches bench --variant``: a changed kernel module timed against the kernel in use.

The timing itself is not checked (tests never time anything); what is checked is that a
variant's kernel is the one that runs, that its bits are compared with the kernel's, and
that bad input is refused before any pile is built.  The variants are tiny modules: one
that re-exports the kernel (the same bits by construction) and one that calls it and then
changes one number of its result (other bits by construction).
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from conftest import error_line

from comparison.bench.variants import compare_variants, format_variants
from comparison.cli import main

#: (grains, width, warm-up avalanches, events per round): small piles, a few events.
DISC_SIZES = (60, 8, 20, 6)
LATTICE_SIZES = (60, 8, 40, 30)

DISC_SAME = "from pseudo._disc_kernels import relax  # noqa: F401\n"
DISC_OTHER = textwrap.dedent('''
    from numba import njit

    from pseudo._disc_kernels import relax as kernel_relax


    @njit
    def relax(hole_x, hole_y, x, y, cell, radius, width, periodic, delta, order, rng_state,
              mark, token, moved_once, moved_list, support_gap):
        result = kernel_relax(hole_x, hole_y, x, y, cell, radius, width, periodic, delta,
                              order, rng_state, mark, token, moved_once, moved_list,
                              support_gap)
        if result[3] > 0:
            x[moved_list[0]] += 1e-12  # one moved disc shifted: other bits, a valid pile
        return result
''')
LATTICE_SAME = "from pseudo._lattice_kernels import avalanche_batch  # noqa: F401\n"
LATTICE_OTHER = textwrap.dedent('''
    from numba import njit

    from pseudo._lattice_kernels import avalanche_batch as kernel_batch


    @njit
    def avalanche_batch(grid, gx, gy, heights, row_count, model, order, scope, removal,
                        deposition, deposition_model, seeds, work, times, stamps, moved,
                        marks, table, record_surface_and_band, surface_mask, tops):
        done = kernel_batch(grid, gx, gy, heights, row_count, model, order, scope, removal,
                            deposition, deposition_model, seeds, work, times, stamps, moved,
                            marks, table, record_surface_and_band, surface_mask, tops)
        table[0, 3] += 1  # the first event's size: other bits
        return done
''')


def _write(directory, name, text):
    path = directory / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(("engine", "same", "other", "sizes"), [
    ("pseudo", DISC_SAME, DISC_OTHER, DISC_SIZES),
    ("lattice-b", LATTICE_SAME, LATTICE_OTHER, LATTICE_SIZES),
], ids=["discs", "lattice"])
def test_a_variant_runs_in_place_of_the_kernel_and_its_bits_are_compared(
        tmp_path, engine, same, other, sizes):
    same_path = _write(tmp_path, "same.py", same)
    other_path = _write(tmp_path, "other.py", other)
    stages = []
    rows = compare_variants([same_path, other_path], engine, rounds=2, sizes=sizes,
                            progress=stages.append)
    assert stages == [f"steady pile: {engine} N={sizes[0]} L={sizes[1]}, {sizes[2]} avalanches",
                      "compiling kernel", f"compiling {same_path}", f"compiling {other_path}",
                      "round 1 of 2", "round 2 of 2"]
    assert [row["name"] for row in rows] == ["kernel", str(same_path), str(other_path)]
    assert [row["same_bits"] for row in rows] == [True, True, False]
    assert rows[0]["ratio"] == 1.0
    # The re-exported kernel makes the kernel's events, so the same moves.
    assert rows[1]["moves"] == rows[0]["moves"]
    assert all(row["value"] > 0 and row["rounds"] == 2 for row in rows)
    table = format_variants(rows)
    assert table.splitlines()[2].endswith("same bits")
    assert table.splitlines()[3].endswith("OTHER BITS")


@pytest.mark.parametrize(("argv", "message"), [
    (["--variant", "missing.py"], "is not a Python file"),
    (["--variant", "notes.txt"], "is not a Python file"),
    (["--variant", "empty.py"], "defines no relax"),
    (["--variant", "empty.py", "--engine", "lattice-a"], "defines no avalanche_batch"),
    (["--variant", "empty.py", "--engine", "sandpile"], "--engine must be one of"),
    (["--variant", "empty.py", "--rounds", "0"], "--rounds must be at least 1"),
    (["--engine", "pseudo"], "go with --variant"),
    (["--rounds", "2"], "go with --variant"),
])
def test_bad_variant_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv,
                                                   message):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, "empty.py", "VALUE = 1\n")
    _write(tmp_path, "notes.txt", "from pseudo._disc_kernels import relax\n")
    assert main(["bench", *argv]) == 2
    assert message in error_line(capsys.readouterr().err)


def test_an_error_inside_a_variant_is_its_own_and_keeps_its_traceback(tmp_path):
    broken = _write(tmp_path, "broken.py", "raise RuntimeError('a broken variant')\n")
    with pytest.raises(RuntimeError, match="a broken variant"):
        main(["bench", "--variant", str(broken)])


def test_a_variant_cached_on_disk_loads_again_in_another_process(tmp_path):
    # A copy of a kernel module keeps its cache=True: a second process finds the compiled
    # kernel in Numba's disk cache, which must be able to import the variant's module.
    _write(tmp_path, "cached.py", LATTICE_OTHER.replace("@njit\n", "@njit(cache=True)\n"))
    code = ("from comparison.bench.variants import compare_variants; "
            "rows = compare_variants(['cached.py'], 'lattice-b', rounds=1, "
            f"sizes={LATTICE_SIZES!r}); print([row['same_bits'] for row in rows])")
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path,
                              capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == "[True, False]"
