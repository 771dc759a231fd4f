"""Time schemes and error control: BDF2 order 2 on uniform and varying steps (MMS), the
Milne error constants, the local error estimate against the true local error (erfc
case), rejected steps leave the state untouched, an adaptive run resumes exactly."""

from __future__ import annotations

import os
import signal
from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI

from conftest import CONFIGS, coarse
from skin_fenicsx.evidence import verification as V
from skin_fenicsx.config import load_config
from skin_fenicsx.output.observers import Observer, StepRecorder
from skin_fenicsx.output.rundir import RunDirectory
from skin_fenicsx.app.scene import SceneInterrupted, build_problem, build_solvers, run_scene
from skin_fenicsx.model.weakform import bdf_coefficients
from skin_fenicsx.solve.timescheme import (ErrorEstimator, extrapolation_weights,
                                           milne_factor)

COMM = MPI.COMM_WORLD


def _time(cfg, **kw):
    return replace(cfg, time=replace(cfg.time, **kw))


# ------------------------------------------------------------------- MMS in time
@pytest.mark.parametrize("pattern", ["uniform", "alternating"])
@pytest.mark.parametrize("scheme,order", [("bdf2", 2.0), ("be", 1.0)])
def test_mms_converges_at_the_order_of_the_scheme(scheme, order, pattern):
    """Affine-in-space exact solution (no space error): the error at t = 1 s falls at the
    scheme's order, also when every step is twice or half the one before."""
    rows = V.temporal_study(n=2, steps=(8, 16, 32), scheme=scheme, pattern=pattern)
    dts = [r["dt"] for r in rows]
    for key in ("u_L2", "T_L2"):
        rates = V.observed_rates(dts, [r[key] for r in rows])
        assert abs(rates[-1] - order) < 0.1, (key, rates)


def test_alternating_steps_change_size_by_a_factor_of_two():
    t = V.step_times(8, 1.0, "alternating")
    h = np.diff(np.concatenate([[0.0], t]))
    assert t[-1] == pytest.approx(1.0) and np.allclose(h[1:] / h[:-1], [2, 0.5] * 3 + [2])


# ------------------------------------------------------------- coefficients
def test_bdf2_coefficients_differentiate_quadratics_exactly():
    for h, hp in ((0.1, 0.1), (0.2, 0.1), (0.05, 0.2)):
        a0, a2, order = bdf_coefficients(h, hp)
        for y, dy in ((lambda t: 3 + 2 * t, lambda t: 2.0), (lambda t: t * t, lambda t: 2 * t)):
            approx = a0 * (y(h) - y(0.0)) - a2 * (y(0.0) - y(-hp))
            assert approx == pytest.approx(dy(h), rel=1e-12) and order == 2
    assert bdf_coefficients(0.1, None) == (10.0, 0.0, 1)


def test_milne_factors_on_constant_steps_are_the_textbook_ones():
    assert milne_factor(1, 1.0, [1.0]) == pytest.approx(1 / 3)  # BE, linear prediction
    assert milne_factor(2, 0.3, [0.3, 0.3]) == pytest.approx(2 / 11)  # BDF2, quadratic


@pytest.mark.parametrize("steps", [(0.01, 0.01, 0.01), (0.02, 0.01, 0.005),
                                   (0.005, 0.01, 0.02)])
def test_the_estimate_is_the_local_error_of_a_scalar_ode(steps):
    """y' = y on exact history: the estimate approaches BDF2's true local error."""
    h, hp, hpp = steps
    t = np.array([0.0, -hp, -hp - hpp])
    a0, a2, _ = bdf_coefficients(h, hp)
    y_n, y_nm1 = np.exp(t[0]), np.exp(t[1])
    y_c = (a0 * y_n + a2 * (y_n - y_nm1)) / (a0 - 1.0)  # a0 (y − y_n) − a2 (...) = y
    y_p = np.dot(extrapolation_weights(t, h), np.exp(t))
    estimate = milne_factor(2, h, [hp, hpp]) * (y_c - y_p)
    assert estimate / (y_c - np.exp(h)) == pytest.approx(1.0, abs=0.05)


# ------------------------------------------------- estimate against true local error
@pytest.fixture(scope="module")
def erfc_reference():
    """The erfc case (one layer, surface stepped to 90 °C) by BDF2 with Δt = 5e-4 s: states
    at 0.17, 0.19, 0.20 and 0.22 s (the time error of these is ~1e-7 K)."""
    cfg = _time(load_config(CONFIGS / "verification" / "erfc_transient.yaml"), scheme="bdf2",
                t_end=0.22, dt_max=5e-4, dt_initial=5e-4)
    problem = build_problem(cfg)
    newton, stepper = build_solvers(problem, cfg)
    times = (0.17, 0.19, 0.2, 0.22)
    stepper.breakpoints = sorted(set(stepper.breakpoints) | set(times))
    states = {}

    class Grab(Observer):
        def on_step(self, rec):
            for t in times:
                if abs(rec.t - t) < 1e-9:
                    states[t] = problem.w.x.array.copy()

    stepper.run(0.0, 5e-4, observers=[Grab()])
    return cfg, problem, newton, states


@pytest.mark.parametrize("order", [2, 1])
def test_estimate_tracks_the_true_local_error_within_a_factor_of_3(erfc_reference, order):
    cfg, p, newton, ref = erfc_reference
    p.w_n.x.array[:], p.w_nm1.x.array[:] = ref[0.2], ref[0.19]
    p.w_nm2.x.array[:] = ref[0.17]
    p.w.x.array[:] = ref[0.2]
    p.set_time(0.22, 0.02, 0.01 if order == 2 else None)  # h = 0.02 after 0.01 after 0.02
    assert newton.solve().converged
    free = p.state_blocks(free_only=True)

    class K:  # tolerance 1 K: the weighted error is the error in kelvin
        tol_T, tol_u, tol_rel = 1.0, None, 0.0

    est = ErrorEstimator(free, K, cfg.T_core, COMM)(
        order, 0.02, [0.01, 0.02], p.w.x.array, [ref[0.2], ref[0.19], ref[0.17]])["T"]
    local = np.abs(p.w.x.array - ref[0.22])[free["T"]]
    true = COMM.allreduce(float(local.max()) if local.size else 0.0, op=MPI.MAX)
    assert true > 1e-4  # a step with a real error, far above the reference's
    assert 1 / 3 <= est / true <= 3, (est, true)


# ----------------------------------------------------------- rejected steps
def test_a_rejected_step_leaves_the_state_bitwise_as_before():
    cfg = _time(coarse(load_config(CONFIGS / "demo.yaml"), t_end=2.0), scheme="bdf2",
                dt_initial=0.05, dt_max=1.0, tol_T=0.02, tol_u=1e-3, growth=4.0, dt_min=1e-8)
    problem = build_problem(cfg)
    newton, stepper = build_solvers(problem, cfg)
    saved, checked = {}, []

    class Watch(Observer):
        def start(self, t, step):
            self.on_step(None)

        def on_step(self, rec):
            saved["arrays"] = [f.x.array.copy() for f in problem.history()]

        def on_reject(self, t, dt, reason):
            now = [f.x.array for f in problem.history()]
            checked.append(reason)
            assert np.array_equal(now[0], saved["arrays"][1])  # w restored to w_n
            for a, b in zip(now[1:], saved["arrays"][1:]):
                assert np.array_equal(a, b)

    rec = StepRecorder()
    stepper.run(0.0, cfg.time.dt_initial, observers=[Watch(), rec])
    newton.destroy()
    assert any("local time error" in r for r in checked), "no step was rejected"
    assert all(r.error is None or r.error <= 1.0 for r in rec.records)
    dts = [r.dt for r in rec.records]
    assert max(dts[dts.index(min(dts)):]) > 4 * min(dts)  # steps grew after the smallest


# ------------------------------------------------------------ resume, adaptive
class _StopAfter(Observer):
    """Sends this process SIGTERM after ``n`` steps (the run then checkpoints and stops)."""

    def __init__(self, n):
        self.n = n

    def on_step(self, rec):
        if rec.step == self.n:
            os.kill(os.getpid(), signal.SIGTERM)


@pytest.mark.serial
def test_an_interrupted_adaptive_run_resumes_to_the_uninterrupted_result(tmp_path):
    cfg = _time(coarse(load_config(CONFIGS / "demo.yaml"), t_end=3.0), scheme="bdf2",
                dt_initial=0.05, dt_max=1.0, tol_T=0.05, tol_u=1e-3, dt_min=1e-8)
    cfg = replace(cfg, output=replace(cfg.output, checkpoint_every=0))
    run_scene(cfg, tmp_path / "full", quiet=True)
    with pytest.raises(SceneInterrupted):
        run_scene(cfg, tmp_path / "part", quiet=True, observers=[_StopAfter(6)])
    run_scene(cfg, tmp_path / "part", quiet=True, resume=True)
    a, b = RunDirectory(tmp_path / "part").probes(), RunDirectory(tmp_path / "full").probes()
    # the step sizes follow the estimates, which carry the linear solver's tolerance
    # (the factor refresh is timed): the same steps to 1e-6 s, the same curves to 1 % of
    # the tolerance
    assert len(a.t) == len(b.t) > 8 and np.allclose(a.t, b.t, rtol=0, atol=1e-6)
    assert np.abs(a.values - b.values).max() < 1e-2 * cfg.time.tol_T
    # steps.csv: every step once, with its error estimate (the first by step doubling)
    rows = [np.genfromtxt(tmp_path / d / "steps.csv", delimiter=",", names=True)
            for d in ("part", "full")]
    assert np.array_equal(rows[0]["step"], np.arange(1, len(a.t)))
    assert np.allclose(rows[0]["dt_s"], rows[1]["dt_s"], rtol=1e-5)
    err = rows[1]["error"]
    assert np.all(err <= 1.0)  # NaN (no estimate) fails too
    # the error column is the estimate the controller acted on: after a step n of order q
    # the next step, where no attempt of it was rejected or cut and the factor was not
    # clipped to [0.2, growth] or by dt_max, is h_n · safety · err_n^(−1/(q+1)); the step
    # sizes h come from probes.csv's times, written by another observer
    h, q, ts = np.diff(b.t), rows[1]["order"], cfg.time
    redo = (rows[1]["rejected"] + rows[1]["cutbacks"])[1:] > 0
    factor = ts.safety * err[:-1] ** (-1.0 / (q[:-1] + 1))
    free = ~redo & (factor > 0.2) & (factor < ts.growth) & (h[:-1] * factor < ts.dt_max)
    free[-1] = False  # the last step is trimmed to land on t_end
    assert free.sum() > 20
    assert np.allclose(h[1:][free], (h[:-1] * factor)[free], rtol=1e-6, atol=0.0)
    # so the errors the step sizes imply bound the summary's largest error from below
    implied = (ts.safety * h[:-1] / h[1:])[free] ** (q[:-1][free] + 1)
    max_error = RunDirectory(tmp_path / "full").summary()["steps"]["max_error"]
    assert implied.max() * (1 - 1e-5) <= max_error <= 1.0, (implied.max(), max_error)


# ------------------------------------------- erfc case: discontinuous start, global error
ERFC_TIMES = (0.02, 0.05, 0.1, 0.25, 0.5, 1.0)  # common output times (breakpoints), s


def _states_at(cfg, times):
    """Run ``cfg`` landing on ``times``: (the free nodal ϑ there as rows, the StepRecorder)."""
    problem = build_problem(cfg)
    newton, stepper = build_solvers(problem, cfg)
    stepper.breakpoints = sorted(set(stepper.breakpoints) | set(times))
    free = problem.state_blocks(free_only=True)["T"]
    states = {}

    class Grab(Observer):
        def on_step(self, rec):
            for t in times:
                if abs(rec.t - t) < 1e-9:
                    states[t] = problem.w.x.array[free].copy()

    rec = StepRecorder()
    stepper.run(0.0, cfg.time.dt_initial, observers=[Grab(), rec])
    newton.destroy()
    return np.array([states[t] for t in times]), rec


def _erfc_run(**time):
    """The erfc case (surface stepped to 90 °C at t = 0) to t = 1 s with the ``time``
    changes: (the free nodal ϑ at ERFC_TIMES as rows, the StepRecorder)."""
    cfg = _time(load_config(CONFIGS / "verification" / "erfc_transient.yaml"), **time)
    return _states_at(cfg, ERFC_TIMES)


def _max_error(a, b):
    """max over the output times and the nodes (all ranks) of |a − b| (K), per time."""
    local = np.abs(a - b).max(axis=1) if a.shape[1] else np.zeros(len(a))
    out = np.empty_like(local)
    COMM.Allreduce(np.ascontiguousarray(local), out, op=MPI.MAX)
    return out


def test_a_tight_tolerance_survives_the_round_off_floor_of_tiny_steps():
    """BDF2 with tol_T = 1e-3 K from the jump: the controller takes Δt down to ~1.5e-6 s;
    below ~1e-5 s the thermal residual cannot fall under its round-off (~1.5e-16/Δt
    N mm/s: ε times c_F ϑ/Δt), which is above atol_T and rtol ‖R⁰‖.  Newton accepts such
    an iterate when its update is at round-off (CONVERGED_SNORM_RELATIVE) instead of
    failing with DIVERGED_MAX_IT; the run reaches t_end with no cutback (with the
    residual test alone it died of cutbacks, at Δt of a few 1e-9 s)."""
    _, rec = _erfc_run(scheme="bdf2", tol_T=1e-3, dt_min=1e-12, dt_initial=1e-6)
    assert rec.records[-1].t == pytest.approx(1.0)
    assert min(r.dt for r in rec.records) < 1e-5
    assert any(r.reason == "CONVERGED_SNORM_RELATIVE" for r in rec.results)
    assert not any("converge" in why for _, _, why in rec.rejects), rec.rejects
    assert all(r.cutbacks == 0 for r in rec.records)


@pytest.fixture(scope="module")
def erfc_tight():
    """The erfc case by BDF2 with tol_T = 5e-4 K: 100 times tighter than the runs it
    judges; its own time error is ~5e-3 K (against tol_T = 5e-7 K)."""
    return _erfc_run(scheme="bdf2", tol_T=5e-4, tol_rel=0.0, dt_min=1e-14, dt_max=0.2,
                     dt_initial=1e-6)[0]


#: Measured max over ERFC_TIMES of the global error / tol_T at tol_T = 0.05 K: 1.56 (BDF2)
#: and 6.1 (BE).  The controller bounds the error per step, so the global error is a
#: multiple of tol_T that grows as tol_T falls (∝ tol_T^(-1/(p+1))).
ERFC_BOUND = {"bdf2": 2.5, "be": 9.0}


@pytest.mark.parametrize("dt0", [1e-6, 1e-2])
@pytest.mark.parametrize("scheme", ["bdf2", "be"])
def test_an_adaptive_run_on_the_erfc_case_meets_its_tolerance(erfc_tight, scheme, dt0):
    """The global time error at common output times (same mesh: no space error) stays
    within a stated multiple of tol_T; as many fixed steps without error control miss it
    by far (they under-resolve the start), so the bound can fail.  A first step of 1e-2 s
    meets it too: the first step is checked by step doubling (unchecked, it left 1.6 K,
    33 tol_T, at t = 0.02 s)."""
    tol = 0.05
    states, rec = _erfc_run(scheme=scheme, tol_T=tol, tol_rel=0.0, dt_min=1e-14, dt_max=0.2,
                            dt_initial=dt0)
    ratio = _max_error(states, erfc_tight) / tol
    assert ratio.max() <= ERFC_BOUND[scheme], ratio
    assert all(r.error is None or r.error <= 1.0 for r in rec.records)
    n = len(rec.records)
    fixed, _ = _erfc_run(scheme=scheme, dt_max=1.0 / n, dt_initial=1.0 / n)
    assert (_max_error(fixed, erfc_tight) / tol).max() > 3 * ERFC_BOUND[scheme]


# ------------------------------------------------- restart at the jump of the patch data
def _jump_run(tol, restart=True):
    """Rigid conductor on the coarse mesh with the patch temperature stepped down at
    t_press = 1 s; BDF2 under error control to 2 s: (free ϑ at JUMP_TIMES, StepRecorder)."""
    cfg = coarse(load_config(CONFIGS / "rigid_conductor.yaml"), t_end=2.0)
    cfg = replace(cfg, indenter=replace(cfg.indenter, t_press=1.0, t_release=2.0))
    cfg = _time(cfg, scheme="bdf2", restart_at_jumps=restart, tol_T=tol, dt_initial=0.01,
                dt_min=1e-12)
    return _states_at(cfg, JUMP_TIMES)


JUMP_TIMES = (1.02, 1.05, 1.1, 1.25, 1.5, 2.0)


@pytest.mark.serial  # compares the nodal states of two runs, laid out alike only serially
def test_the_history_restarts_at_the_jump_of_the_patch_temperature():
    """After t_press the first step is backward Euler (no difference across the jump),
    no longer than dt_initial, checked; the error after the jump stays within 3.5 tol_T
    (measured 2.7) of a run at 1/500 of the tolerance."""
    ref, _ = _jump_run(1e-4)
    states, rec = _jump_run(0.05)
    after = next(r for r in rec.records if r.t > 1.0 + 1e-9)
    before = [r for r in rec.records if r.t <= 1.0 + 1e-9][-1]
    assert after.order == 1 and after.error is not None and after.error <= 1.0
    assert after.dt <= 0.01 and after.dt < before.dt / 10
    assert _max_error(states, ref).max() <= 3.5 * 0.05
    _, kept = _jump_run(0.05, restart=False)  # the switch: BDF2 straight through the jump
    assert next(r for r in kept.records if r.t > 1.0 + 1e-9).order == 2
