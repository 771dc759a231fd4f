"""The heat-stack study (skin_fenicsx.evidence.heat_stacks): its crossover rule on made-up
rows, and ``scripts/heat_stacks.py --quick`` end to end."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from skin_fenicsx.evidence import heat_stacks

ROOT = Path(__file__).resolve().parents[1]


def _row(scheme, dofs, mumps_s, amg_s):
    return dict(scheme=scheme, level=0, direct=dict(dofs=dofs, wall=mumps_s),
                amg=dict(dofs=dofs, wall=amg_s), time_ratio=amg_s / mumps_s)


def test_crossover_is_interpolated_or_names_the_stack_that_always_wins():
    rows = [_row("be", 1000, 1.0, 2.0), _row("be", 100000, 10.0, 5.0),
            _row("bdf2", 1000, 2.0, 1.0), _row("bdf2", 8000, 4.0, 3.0),
            _row("x", 1000, 1.0, 1.5)]
    got = heat_stacks.crossovers(rows)
    # ratio 2 at 1e3 and 0.5 at 1e5: equal at their geometric mean, 1e4
    assert got["be"] == "10,000 dofs"
    assert got["bdf2"] == "AMG faster at every level"
    assert got["x"] == "MUMPS faster at every level"


@pytest.mark.serial  # the script starts mpirun itself
def test_heat_stacks_quick_runs(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "heat_stacks.py"), "--quick",
                        "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    text = (tmp_path / "heat_stacks.md").read_text()
    row = [line for line in text.splitlines() if line.startswith("| backward Euler")]
    assert len(row) == 1 and "—" not in row[0], text
    # the two stacks solve the same linear heat problem: the probes agree closely
    assert float(row[0].split("|")[-2]) < 1e-6, row
