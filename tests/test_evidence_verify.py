"""The verification report's CLI and the behaviour of its shared pass criteria."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from skin_fenicsx.evidence import verify as ev


def _space_rows(order_u_L2: float):
    """Synthetic spatial-study rows with the theoretical rates, u_L2 falling at ``order``."""
    h = np.array([1 / 4, 1 / 8, 1 / 16])
    rows = []
    for hk in h:
        r = dict(n=int(round(1 / hk)), h=hk, grad_u_rms=0.22, theta_range=19.6)
        r.update({k: hk ** ev.SPACE_ORDER[k] for k in ev.FIELDS})
        r["u_L2"] = hk ** order_u_L2
        rows.append(r)
    return rows


def test_rate_criterion_passes_and_fails():
    """The shared criterion accepts the theoretical rate and rejects one off by more than
    the tolerance."""
    assert not ev.failed(ev.mms_space_checks("hexahedron", _space_rows(2.0)))
    bad = ev.failed(ev.mms_space_checks("hexahedron", _space_rows(2.0 - 2 * ev.RATE_TOL)))
    assert len(bad) == 1 and "u_L2" in bad[0]


def test_check_relations():
    assert ev.Check("r", "x", 1e-12, "<", 1e-9).passed
    assert not ev.Check("r", "x", float("nan"), "<", 1e-9).passed
    assert not ev.Check("r", "x", 0.5, "in", (0.15, 0.3)).passed
    assert not ev.Check("r", "x", False, "is", True).passed
    assert ev.Check("r", "x", 2.0, ">=", 1.9).row()[-1] == "pass"


def test_energy_criterion_sees_an_unbalanced_step():
    step = dict(t=1.0, stored_change=1.0, source=0.0, cooling=-0.1, dirichlet=1.1)
    good = dict(dirichlet=1.1, cooling=-0.1, source=-1e-3, relative_error=1e-14, steps=[step])
    assert not ev.failed(ev.energy_checks(good))
    bad = dict(good, steps=[dict(step, stored_change=1.0 + 1e-3)])
    assert len(ev.failed(ev.energy_checks(bad))) == 1


@pytest.mark.serial
@pytest.mark.slow
def test_verify_script_quick(tmp_path):
    """`scripts/verify.py --quick` runs the whole ladder on coarse sizes and writes the
    report with its pass/fail table and the figure."""
    docs = tmp_path / "docs"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "verify.py"), "--quick",
                           "--docs", str(docs), "--workdir", str(tmp_path / "work")],
                          capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    md = (docs / "verification.md").read_text()
    assert (docs / "verification.png").stat().st_size > 10_000
    assert "| rung | criterion | measured | required | result |" in md
    assert "plan `quick`" in md and "**FAIL**" not in md
    for rung in ("1 MMS space", "1 MMS time", "1 MMS patch", "2 Taylor", "2 Newton",
                 "3a free expansion", "3b compression", "3c Pennes", "3d erfc", "4 energy"):
        assert f"| {rung} |" in md, rung
