"""PETSc TS on the thermal problem (skin_fenicsx.evidence.ts_compare).

The IFunction/IJacobian built from the problem's own residual, TS BDF2 against our BDF2
stepper on a tiny mesh, and the ``--quick`` run of ``scripts/ts_compare.py``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from petsc4py import PETSc

from conftest import ROOT
from skin_fenicsx.evidence import ts_compare as tc
from skin_fenicsx.output.observers import probe_labels

PLAN = tc.Plan(mesh="tiny", t_press=1.0, t_end=2.0, tols=(), ts_methods=())


@pytest.fixture(scope="module")
def reference():
    """Our BDF2 at tol_T = 1e-3 K from a first step of 1e-4 s, dt <= 0.01 s."""
    cfg = PLAN.config(tol_T=PLAN.ref_tol, dt_initial=PLAN.ref_dt0, dt_min=1e-12,
                      dt_max=PLAN.ref_dt_max)
    return tc.run_stepper(cfg, "reference")


def test_ijacobian_is_the_derivative_of_ifunction():
    """J = ∂F/∂U + σ ∂F/∂U̇: against a difference quotient along U + εv, U̇ + σεv."""
    from skin_fenicsx.app.scene import build_problem

    cfg = PLAN.config(tol_T=0.1)
    model = tc.ThermalTS(build_problem(cfg), cfg.solver)
    U = model.initial_state(cfg.indenter.T_press)
    rng = np.random.default_rng(1)
    Udot, v = U.duplicate(), U.duplicate()
    Udot.array[:] = rng.normal(size=Udot.array.shape)
    v.array[:] = rng.normal(size=v.array.shape)
    free = model.p.state_blocks(free_only=True)["T"]
    mask = np.zeros(v.array.shape, dtype=bool)
    mask[free] = True
    v.array[~mask] = 0.0  # the Dirichlet columns of J are zero
    shift, eps = 37.0, 1e-3
    F0, F1, Jv = U.duplicate(), U.duplicate(), U.duplicate()
    model.ifunction(None, 0.0, U, Udot, F0)
    model.ijacobian(None, 0.0, U, Udot, shift, model.A, model.A)
    model.A.mult(v, Jv)
    U1, Udot1 = U.copy(), Udot.copy()
    U1.axpy(eps, v)
    Udot1.axpy(shift * eps, v)
    model.ifunction(None, 0.0, U1, Udot1, F1)
    diff = (F1.array - F0.array) / eps
    scale = np.abs(Jv.array[free]).max()
    assert scale > 0
    assert np.abs(diff[free] - Jv.array[free]).max() <= 1e-6 * scale
    # Dirichlet rows: U_b − g, an identity row
    assert np.allclose(F0.array[~mask], 0.0)
    assert np.allclose(Jv.array[~mask], 0.0)
    for vec in (Udot, v, F0, F1, Jv, U1, Udot1, U):
        vec.destroy()
    model.destroy()
    assert isinstance(model.A, PETSc.Mat)


def test_ts_bdf2_reaches_t_end_and_agrees_with_our_bdf2(reference):
    """At tol_T = 1e-3 K both engines agree at the probes to 0.02 K (measured 0.006 K);
    at tol_T = 0.3 K TS BDF2's probe error stays below 1 K (measured 0.24 K)."""
    labels = probe_labels(PLAN.config())
    tight = tc.run_ts(PLAN.config(tol_T=1e-3), "TS bdf2", 1e-3)
    assert tight.stage2[-1][0] == pytest.approx(PLAN.t_end, abs=1e-9)
    assert tight.stage1[-1][0] == pytest.approx(PLAN.t_press, abs=1e-9)
    err = tc.probe_error(tight, reference, labels)[0]
    assert err < 0.02
    loose = tc.run_ts(PLAN.config(tol_T=0.3), "TS bdf2", 0.3)
    err_loose = tc.probe_error(loose, reference, labels)[0]
    assert err < err_loose < 1.0
    assert loose.steps < tight.steps


@pytest.mark.serial
def test_quick_script_writes_the_report(tmp_path):
    out = tmp_path / "time_integration.md"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "ts_compare.py"), "--quick",
                        "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    text = out.read_text()
    for needle in ("| method |", "TS bdf2", "our BDF2", "--quick", "load"):
        assert needle in text
