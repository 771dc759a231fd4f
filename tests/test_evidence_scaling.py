"""The scaling study (skin_fenicsx.evidence.scaling): fits, crossover, report.

Unit tests on results written here by hand, and a smoke run of ``scripts/scaling.py
--quick`` (a subprocess, serial only: its workers start mpirun themselves).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from skin_fenicsx.evidence import scaling
from skin_fenicsx.evidence.bench import Case


def _result(dofs, step, linear, mem, ranks=2, status="completed"):
    rec = dict(t=0.5, dt=0.5, newton=3, linear=3 * linear, cutbacks=0, wall=step,
               assemble=0.2 * step, solve=0.7 * step, setup=0.1 * step)
    return dict(status=status, records=[rec, dict(rec, t=1.0)], dofs=dofs, ranks=ranks,
                peak_rss_mb=[mem] * ranks, load_start=1.0, load_end=1.0, revision="abc")


def test_fit_exponent_recovers_a_power_law():
    d = np.array([1e4, 1e5, 1e6])
    assert scaling.fit_exponent(d, 3.0 * d ** 1.1) == pytest.approx(1.1)
    assert scaling.fit_exponent([1e4], [1.0]) is None


def test_crossover_between_the_bracketing_sizes():
    direct = {1e4: 1.0, 1e5: 10.0, 1e6: 300.0}
    mg = {1e4: 2.0, 1e5: 8.0, 1e6: 80.0}
    x = scaling.crossover(direct, mg)
    assert 1e4 < x < 1e5
    # log-log interpolation: the ratio mg/direct goes 2 -> 0.8, equal at s = ln2/ln2.5
    s = np.log(2.0) / (np.log(2.0) - np.log(0.8))
    assert x == pytest.approx(10 ** (4 + s))
    assert scaling.crossover(direct, {k: 2 * v for k, v in direct.items()}) is None


def test_summary_per_step_and_per_newton():
    s = scaling.summarise(_result(1000, 2.0, 10, 100.0, ranks=2))
    assert s["linear"] == 10 and s["newton"] == 3 and s["step"] == 2.0
    assert s["setup"] == pytest.approx(0.2) and s["solve"] == pytest.approx(2 * 0.7 - 0.2)
    assert s["kb_per_dof"] == pytest.approx(1024.0 * 200.0 / 1000)
    assert scaling.summarise(_result(1000, 2.0, 10, 100.0, status="failed: x")) is None


def test_report_states_targets_and_failures(tmp_path):
    results = []
    for k, d in enumerate((4.2e4, 3.1e5, 2.4e6)):
        size = f"G1L{k + 1}"
        results.append((Case(size, 0.5, "fs-mg", 2, 1.0),
                        _result(int(d), 1e-4 * d, 20 + k, 1e-2 * d)))
        if k < 2:
            results.append((Case(size, 0.5, "fs-direct", 2, 1.0),
                            _result(int(d), 2e-5 * d ** 1.2, 5, 2e-2 * d)))
    results.append((Case("G1L0", 0.5, "fs-mg", 2, 1.0),
                    dict(status="failed: diverged", records=[])))
    doc = scaling.render(tmp_path, results, tmp_path / "s.md", tmp_path / "s.png")
    text = doc.read_text()
    assert "time per step grows as dofs^1" in text
    assert "linear iterations per Newton step within a factor of 1.5: measured 1.1, met" \
        in text
    assert "G1L0_dt0.5_fs-mg_n2_to1: failed: diverged" in text
    assert (tmp_path / "s.png").stat().st_size > 0


@pytest.mark.serial
@pytest.mark.slow
def test_quick_scaling_runs_both_stacks():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "scaling.py"), "--quick"],
                         capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    doc = out.stdout.strip().splitlines()[-1].split()[1]
    text = open(doc).read()
    assert "| fs-mg | 1 | G1L1 | 41876 |" in text and "| fs-direct | 1 | G1L1 | 41876 |" in text
    assert "did not complete" not in text
