"""Stability in hard cases (issue 6): cutbacks, clean stops, F-bar, lumped capacity.

* The time stepper: grows Δt after easy steps, cuts back (restoring the state) after a
  failed Newton solve, a NaN residual or an inverted element, bounds the cutbacks and
  then stops with a message naming time, step and reason; a stopped run keeps its
  results up to the last good step on disk.
* ``physics.volumetric: fbar`` (and ``mixed`` where the test says so): exact for
  homogeneous deformations, exact tangent, checkpoints across rank counts, and no
  volumetric locking at ν = 0.4999.
* ``physics.lumped_capacity``: a diagonal capacity matrix on hexahedra and tetrahedra,
  and the discrete maximum principle of a 1D thermal shock that the consistent matrix
  violates; ``physics.heat_quadrature: vertex``: an M-matrix and the maximum principle
  of the 3D shock on the demo mesh's flat cells, hexahedra and Kuhn tetrahedra.
* The fast hard cases and the criteria of :mod:`skin_fenicsx.evidence.stability`, and
  a smoke run of ``scripts/stress_cases.py --quick``.

No expected number comes from a run: every check is an identity, a closed form or a
property the method must have.
"""

import json
import os
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import ufl
import yaml
from dolfinx import fem
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI

from conftest import CONFIGS, ROOT
from skin_fenicsx.evidence import analytic as A
from skin_fenicsx import compat
from skin_fenicsx.solve import stepping as stepping_mod
from skin_fenicsx.output.checkpoint import StateKeys, load_checkpoint, save_checkpoint
from skin_fenicsx.config import ConfigError, TimeSpec, config_from_dict, load_config
from skin_fenicsx.evidence import stability as ST
from skin_fenicsx.evidence.stability_report import render
from skin_fenicsx.app.scene import SceneFailed, build_problem, run_scene
from skin_fenicsx.output.observers import StepRecorder
from skin_fenicsx.solve.newton import NewtonResult, NewtonSolver
from skin_fenicsx.solve.stepping import ConvergenceFailure, TimeStepper, min_jacobian
from skin_fenicsx.evidence.verification import deformed_heated_state, random_direction, taylor_test
from skin_fenicsx.model.weakform import vertex_measure

COMM = MPI.COMM_WORLD


def small_scene(**sections) -> dict:
    """The demo scene on a coarse mesh (350 hexahedra), as a dict, with changes; a
    shorter ``time.t_end`` drops the snapshots after it (t_end is one)."""
    data = yaml.safe_load((CONFIGS / "demo.yaml").read_text())
    data["mesh"]["outer_cells"] = 3
    data = ST.with_sections(data, **sections)
    t_end = data["time"]["t_end"]
    if "fields_at" not in sections.get("output", {}):
        data["output"]["fields_at"] = [t for t in data["output"]["fields_at"] if t < t_end] \
            + [t_end]
    return data


# ======================================================== the time stepper (fakes)
class FakeProblem:
    """A scalar 'state' with the problem interface the stepper uses."""

    def __init__(self):
        self.w, self.w_n = 0.0, 0.0
        self.t = 0.0
        self.calls = []

    def set_time(self, t, dt):
        self.t, self.dt = t, dt

    def predict(self, dt, dt_prev):
        self.calls.append(("predict", self.w == self.w_n))
        self.w = self.w_n

    def restore(self):
        self.calls.append(("restore",))
        self.w = self.w_n

    def commit(self):
        self.w_n = self.w

    def displacement(self):
        return "u"


class FakeNewton:
    """Converges (3 iterations) iff ``ok(t_new, dt)``; a failure leaves garbage in w."""

    def __init__(self, problem, ok, its=3):
        self.p, self.ok, self.its = problem, ok, its
        self.attempts = []

    def solve(self):
        p = self.p
        good = self.ok(p.t, p.dt)
        self.attempts.append((p.t, p.dt, good))
        p.w = p.t if good else float("nan")
        return NewtonResult(converged=good, iterations=self.its if good else 15,
                            linear_iterations=0,
                            reason="CONVERGED_FNORM_RELATIVE" if good else "DIVERGED_MAX_IT")


def _stepper(ok, monkeypatch, minJ=lambda p: 0.9, **time):
    spec = replace(TimeSpec(), **{"t_end": 4.0, "dt_max": 1.0, "dt_initial": 1.0, "dt_min": 1e-4,
                                  "growth": 2.0, "easy_newton": 4, **time})
    p = FakeProblem()
    n = FakeNewton(p, ok)
    monkeypatch.setattr(stepping_mod, "min_jacobian", lambda u, q: minJ(p))
    return p, n, TimeStepper(p, n, spec, breakpoints=[2.0], check_J=True)


def test_stepper_cuts_back_restores_and_grows_again(monkeypatch):
    """Newton fails for Δt > 0.3: halve until it converges, grow after easy steps."""
    p, n, st = _stepper(lambda t, dt: dt <= 0.3, monkeypatch)
    recorder = StepRecorder()
    recs = recorder.records
    t = st.run(0.0, 1.0, observers=[recorder])
    assert t == pytest.approx(4.0)
    for (t_a, dt_a, good), nxt in zip(n.attempts, n.attempts[1:]):
        if not good:  # a failure is retried from the same start with half the step
            assert nxt[0] - nxt[1] == pytest.approx(t_a - dt_a)
            assert nxt[1] == pytest.approx(dt_a / 2)
    # every failed attempt was followed by a restore; every attempt started from w_n
    assert sum(1 for c in p.calls if c[0] == "restore") == sum(1 for a in n.attempts if not a[2])
    assert all(c[1] for c in p.calls if c[0] == "predict")
    assert all(r.dt <= 0.3 + 1e-12 for r in recs)
    assert any(r.cutbacks > 0 for r in recs)
    # after an easy step without cutback the next attempt is growth * dt (up to dt_max,
    # or trimmed to land on the breakpoint 2.0 / the end 4.0)
    for r, nxt in zip(recs, recs[1:]):
        if r.cutbacks == 0 and r.newton <= 4:
            attempt = next(a for a in n.attempts if a[0] - a[1] == pytest.approx(r.t))
            want = min(2.0 * r.dt, 1.0)
            stop = 2.0 if r.t < 2.0 - 1e-12 else 4.0
            assert attempt[1] == pytest.approx(min(want, stop - r.t))
    times = [r.t for r in recs]
    assert any(abs(x - 2.0) < 1e-12 for x in times)  # lands on the breakpoint
    assert st.total_cutbacks == sum(r.cutbacks for r in recs)


@pytest.mark.parametrize("limit", ["max_cutbacks", "dt_min"])
def test_stepper_bounds_cutbacks_and_names_time_step_reason(monkeypatch, limit):
    """Newton fails after t = 1.5: the run stops there with the reason and the limit."""
    time = dict(max_cutbacks=3) if limit == "max_cutbacks" else dict(dt_min=0.2)
    p, n, st = _stepper(lambda t, dt: t <= 1.5 + 1e-12, monkeypatch, dt_initial=0.5,
                        dt_max=0.5, growth=1.0, **time)
    recorder = StepRecorder()
    recs = recorder.records
    with pytest.raises(ConvergenceFailure) as info:
        st.run(0.0, 0.5, observers=[recorder])
    exc = info.value
    assert exc.t == pytest.approx(1.5) and exc.step == 4
    assert recs[-1].t == pytest.approx(1.5) and recs[-1].step == 3
    assert p.w_n == pytest.approx(1.5) and p.w == pytest.approx(1.5)  # last good state
    msg = str(exc)
    assert "step 4" in msg and "t = 1.5 s" in msg and "DIVERGED_MAX_IT" in msg
    failed = [a for a in n.attempts if not a[2]]
    if limit == "max_cutbacks":
        assert len(failed) == 3 + 1 and "max_cutbacks = 3" in msg and "3 cutbacks" in msg
    else:  # 0.5 -> 0.25 -> (0.125 < dt_min): two attempts
        assert len(failed) == 2 and "dt_min" in msg
        assert min(a[1] for a in n.attempts) >= 0.2


def test_stepper_rejects_an_inverted_element(monkeypatch):
    """A converged step with min J <= 0 is cut back like a failed one."""
    p, n, st = _stepper(lambda t, dt: True, monkeypatch,
                        minJ=lambda p: -0.1 if p.dt > 0.3 else 0.5)
    recorder = StepRecorder()
    recs = recorder.records
    st.run(0.0, 1.0, observers=[recorder])
    assert recs and all(r.dt <= 0.3 for r in recs) and recs[0].cutbacks == 2
    assert all(r.min_J == 0.5 for r in recs)
    p, n, st = _stepper(lambda t, dt: True, monkeypatch, minJ=lambda p: 0.0, max_cutbacks=1)
    with pytest.raises(ConvergenceFailure, match=r"inverted element \(min J = 0\)"):
        st.run(0.0, 1.0)


# ============================================================ the real solver
def _solver(data):
    cfg = config_from_dict(data)
    problem = build_problem(cfg, COMM)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver, COMM)
    return cfg, problem, newton


def test_domain_guard_halves_a_step_that_would_invert_cells():
    """The line-search pre-check shortens a Newton step whose full length inverts every
    cell (u = -2 X: F = -I) to the longest halving that keeps J above the fraction of
    the current smallest J, and leaves a harmless step alone."""
    cfg = config_from_dict(small_scene())
    problem = build_problem(cfg, COMM)
    from skin_fenicsx.solve.newton import DomainGuard

    guard = DomainGuard(problem.w, problem.det_F(), cfg.solver.quadrature_degree, 0.1)
    u_dofs = problem._maps["u"]
    X = problem.displacement().function_space.tabulate_dof_coordinates().repeat(3, axis=0)
    X = X.reshape(-1, 3, 3).diagonal(axis1=1, axis2=2).ravel()
    x = compat.petsc_vec(problem.w).copy()
    step = problem.w.copy()
    step.x.array[:] = 0.0
    step.x.array[u_dofs] = 2.0 * X
    y = compat.petsc_vec(step).copy()
    y0 = y.copy()
    assert guard.min_J(x) == pytest.approx(1.0)
    assert guard.precheck(x, y) is True
    lam = y.norm() / y0.norm()
    # x - λ y0 = (1 - 2λ) X: J = (1 - 2λ)³ > 0.1 needs λ < 0.27; halvings give 1/4
    assert lam == pytest.approx(0.25)
    x2 = x.copy()
    x2.axpy(-1.0, y)
    assert guard.min_J(x2) == pytest.approx(0.125)
    small = y0.copy()
    small.scale(0.01)
    assert guard.precheck(x, small) is False and small.norm() == pytest.approx(0.01 * y0.norm())
    guard.destroy()


def test_nan_residual_is_a_cutback_not_a_crash():
    """An initial guess with inverted cells (ln J of J < 0: NaN) fails the attempt
    cleanly; the stepper restores the state, halves Δt and goes on."""
    cfg, problem, newton = _solver(small_scene(time={"t_end": 1.0, "dt_max": 0.5}))
    stepper = TimeStepper(problem, newton, cfg.time, check_J=True)
    u_dofs = problem._maps["u"]
    X = problem.displacement().function_space.tabulate_dof_coordinates().repeat(3, axis=0)
    X = X.reshape(-1, 3, 3)[:, :, :].diagonal(axis1=1, axis2=2).ravel()  # x, y, z per dof
    real_predict, poisoned = problem.predict, []

    def predict(dt, dt_prev):
        real_predict(dt, dt_prev)
        if not poisoned:  # first attempt only: u = -2 X, i.e. F = -I, J = -1 everywhere
            problem.w.x.array[u_dofs] = -2.0 * X
            problem.w.x.scatter_forward()
            poisoned.append(True)

    problem.predict = predict
    results, real_solve = [], newton.solve
    newton.solve = lambda: results.append(real_solve()) or results[-1]
    recorder = StepRecorder()
    recs = recorder.records
    stepper.run(0.0, 0.5, observers=[recorder])
    newton.destroy()
    first = results[0]
    assert not first.converged
    assert first.reason in ("DIVERGED_FNORM_NAN", "DIVERGED_FUNCTION_DOMAIN",
                            "DIVERGED_LINE_SEARCH"), first.reason
    assert recs[0].cutbacks == 1 and recs[0].dt == pytest.approx(0.25)
    assert recs[-1].t == pytest.approx(1.0)
    assert np.all(np.isfinite(problem.w.x.array))
    assert min_jacobian(problem.displacement(), 2) > 0


def _xdmf_times(path):
    return sorted({float(v) for v in re.findall(r'Time Value="([^"]+)"', path.read_text())})


def test_failed_run_stops_clearly_and_keeps_results(shared_tmp):
    """An absurd scene (5.9 mm into a 6 mm block in 4 s) must stop; what was good stays
    on disk."""
    data = small_scene(indenter={"depth": 5.9, "t_press": 4.0, "t_release": 8.0},
                       time={"t_end": 8.0, "dt_max": 0.5, "max_cutbacks": 2},
                       output={"fields_at": [8.0], "xdmf_every": 1, "checkpoint_every": 3})
    cfg = config_from_dict(data)
    out = shared_tmp / "failed"
    with pytest.raises(SceneFailed) as info:
        run_scene(cfg, out, comm=COMM, quiet=True)
    COMM.barrier()
    msg = str(info.value)
    summary = json.loads((out / "summary.json").read_text())
    t_last, n_good = summary["t_final"], summary["steps"]["steps"]
    assert summary["status"] == "failed" and summary["message"] in msg
    assert 0 < t_last < 8.0 and n_good > 0
    assert f"step {n_good + 1} " in msg and f"t = {t_last:.6g} s" in msg
    assert "cutbacks" in msg and ("Newton did not converge" in msg or "inverted" in msg)
    assert f"results up to t = {t_last:g} s" in msg
    rows = np.loadtxt(out / "probes.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(rows) == n_good + 1 and rows[0, 0] == 0.0
    assert rows[-1, 0] == pytest.approx(t_last, abs=1e-9)
    assert np.all(np.isfinite(rows))
    times = _xdmf_times(out / "fields.xdmf")
    assert times[-1] == pytest.approx(t_last) and len(times) == n_good + 1
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    assert meta["t"] == pytest.approx(t_last) and meta["step"] == n_good
    # the checkpoint holds the last good state: finite, not inverted
    problem = build_problem(cfg, COMM)
    load_checkpoint(out / "checkpoint", StateKeys(problem.W),
                    {"w": problem.w, "w_n": problem.w_n, "w_nm1": problem.w_nm1})
    assert np.all(np.isfinite(problem.w.x.array))
    assert min_jacobian(problem.displacement(), 2) > 0
    problem.set_time(t_last, 0.5)
    T = problem.temperature()
    n = T.function_space.dofmap.index_map.size_local
    patch_T = COMM.allreduce(float(T.x.array[:n].max()) if n else -1.0, op=MPI.MAX)
    assert patch_T == pytest.approx(cfg.indenter.T_press)


@pytest.mark.serial
def test_cli_failure_exits_3_with_the_message(tmp_path):
    data = small_scene(solver={"max_it": 1}, time={"t_end": 1.0, "dt_max": 0.5,
                                                   "max_cutbacks": 0})
    path = tmp_path / "absurd.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "skin_fenicsx", "run", str(path), "-o", str(out),
                           "--quiet"], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=300)
    assert proc.returncode == 3, proc.stderr
    err = proc.stderr
    assert "Traceback" not in err
    assert "step 1 from t = 0 s" in err and "DIVERGED_MAX_IT" in err
    assert "time.max_cutbacks = 0" in err and f"results up to t = 0 s are in {out}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["t_final"] == 0.0
    rows = np.loadtxt(out / "probes.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(rows) == 1 and rows[0, 0] == 0.0


def test_dt_grows_after_easy_steps():
    cfg, problem, newton = _solver(small_scene(
        indenter={"depth": 0.0}, time={"t_end": 2.0, "dt_max": 0.8, "dt_initial": 0.05,
                                       "growth": 2.0, "easy_newton": 10}))
    recorder = StepRecorder()
    recs = recorder.records
    TimeStepper(problem, newton, cfg.time).run(0.0, 0.05, observers=[recorder])
    newton.destroy()
    dts = [r.dt for r in recs]
    assert dts[:4] == pytest.approx([0.05, 0.1, 0.2, 0.4])
    assert max(dts) == pytest.approx(0.8) and recs[-1].t == pytest.approx(2.0)


# ================================================================== F-bar
def _nearly_incompressible(verification_case: str, cell_type: str, volumetric: str):
    """A verification config at ν = 0.4999 with F-bar or the mixed option (and the coupled
    LU they need; quadrature degree 4 for the mixed option's P2/Q2 displacement)."""
    cfg = load_config(CONFIGS / "verification" / f"{verification_case}.yaml")
    q = 4 if volumetric == "mixed" else cfg.solver.quadrature_degree
    return replace(cfg, layers=tuple(replace(l, nu=0.4999) for l in cfg.layers),
                   physics=replace(cfg.physics, volumetric=volumetric),
                   solver=replace(cfg.solver, linear="mumps", quadrature_degree=q),
                   mesh=replace(cfg.mesh, cell_type=cell_type))


#: relative tolerance of the exact homogeneous cases (the mixed option's Θ and p rows
#: carry λ ≈ 1.7e4 N/mm² at ν = 0.4999, against μ = 3.4 N/mm²)
_EXACT = {"fbar": 1e-9, "mixed": 1e-8}


@pytest.mark.parametrize("cell_type, volumetric", [
    pytest.param("hexahedron", "fbar", marks=pytest.mark.slow),
    pytest.param("hexahedron", "mixed", marks=pytest.mark.slow),
    pytest.param("tetrahedron", "fbar", marks=pytest.mark.slow), ("tetrahedron", "mixed")])
def test_exact_for_homogeneous_compression(cell_type, volumetric, shared_tmp):
    """Confined compression to 70 % at 57 °C, ν = 0.4999: F-bar and the mixed option
    reproduce eq. 8 (J̄ = J; Θ = J and p = ∂Ψ_λ/∂Θ are constants of their spaces)."""
    cfg = _nearly_incompressible("confined_compression", cell_type, volumetric)
    res = A.check_compression(cfg, shared_tmp / f"{cell_type}-{volumetric}")
    scale, tol = max(abs(p) for p in res["P_closed"]), _EXACT[volumetric]
    assert res["status"] == "completed"
    assert res["P_max_abs_error"] < tol * scale
    assert abs(res["top_force"][0] / res["top_force"][1] - 1) < tol
    assert abs(res["J"][0] / res["J"][1] - 1) < 1e-9


@pytest.mark.parametrize("volumetric", ["fbar", "mixed"])
@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_exact_for_free_thermal_expansion(cell_type, volumetric, shared_tmp):
    """A free block heated by 30 K (T_initial ≠ ϑ_core, so J̄ starts at the average of
    1/J_ϑ), ν = 0.4999: F-bar and the mixed option give the closed-form stretch and no
    stress."""
    cfg = _nearly_incompressible("free_expansion", cell_type, volumetric)
    res = A.check_free_expansion(cfg, shared_tmp / f"{cell_type}-{volumetric}")
    tol = _EXACT[volumetric]
    assert res["status"] == "completed"
    assert abs(res["J"][0] / res["J"][1] - 1) < 1e-9
    assert abs(res["green_strain_norm"][0] / res["green_strain_norm"][1] - 1) < tol
    assert res["cauchy_stress_norm"][0] < tol * res["stress_scale"]


#: the volume fields of each option: (value set apart from J in the state, at scale s;
#: size of the random direction)
_VOLUME_FIELDS = {"fbar": {"Jbar": (lambda s: 1.0 - s * 0.05, 1e-3)},
                  "mixed": {"Theta": (lambda s: 1.0 - s * 0.05, 1e-3),
                            "p": (lambda s: 0.3 * s, 1e-2)}}


@pytest.mark.parametrize("volumetric", ["fbar", "mixed"])
def test_tangent_is_the_derivative_of_the_residual(volumetric):
    """Taylor test in random directions of u, ϑ and the volume fields (J̄; Θ and p) at a
    deformed, heated state."""
    cfg = config_from_dict(small_scene(physics={"volumetric": volumetric}))
    problem = build_problem(cfg, COMM)
    rng = np.random.default_rng(7 + COMM.rank)
    fields = _VOLUME_FIELDS[volumetric]
    for f, s in ((problem.w, 1.0), (problem.w_n, 0.8)):
        deformed_heated_state(problem, f, s)  # u and ϑ; the volume fields apart from J:
        for name, (value, _) in fields.items():
            f.x.array[problem._maps[name]] = value(s)
        f.x.scatter_forward()
    problem.set_time(0.5, 0.5)
    dw = random_direction(problem, dict(u=1e-3, T=0.1, **{k: v[1] for k, v in fields.items()}),
                          rng)
    eps = [2.0 ** -k for k in range(6)]
    res = taylor_test(problem.residual, problem.jacobian, problem.w, dw, eps,
                      problem.field_blocks(), COMM)
    for block in ("u", "T"):
        assert min(res[block]["order1"]) >= 1.9, (block, res[block])
        assert np.all(np.abs(np.array(res[block]["order0"]) - 1) < 0.1), (block, res[block])


@pytest.mark.parametrize("variant", ["fbar", "mixed", "degree2"])
def test_state_checkpoint_is_independent_of_rank_count(variant, shared_tmp):
    """J̄ (DG0 on hexahedra, P1 on tetrahedra) is keyed by cell / node input index; the
    P2/Q2 fields (the mixed option's displacement; u and ϑ of mesh.degree: 2) by node at
    the vertices and by node pair at their edge, face and cell dofs: every owned dof has
    a unique key, and a state saved on this partition loads on one rank."""
    for cell in ("hexahedron", "tetrahedron"):
        sections = dict(mesh={"cell_type": cell, "degree": 2}) if variant == "degree2" \
            else dict(physics={"volumetric": variant}, mesh={"cell_type": cell})
        data = small_scene(**sections)
        cfg = config_from_dict(data)
        problem = build_problem(cfg, COMM)
        keys = StateKeys(problem.W)
        # fill each component with a function of its dof coordinate
        x = _dof_points(problem)
        for f in (problem.w, problem.w_n, problem.w_nm1):
            f.x.array[:] = x[:, 0] + 2 * x[:, 1] + 3 * x[:, 2] + 10 * x[:, 3]
        d = shared_tmp / f"ck-{cell}-{variant}"
        save_checkpoint(d, keys, {"w": problem.w}, {"t": 1.0}, COMM)
        all_keys = np.concatenate(COMM.allgather(keys.keys[keys.owned]))
        assert len(np.unique(all_keys)) == len(all_keys) == problem.num_dofs()
        if COMM.rank == 0:  # restore on one rank, into another partition
            self_p = build_problem(cfg, MPI.COMM_SELF)
            load_checkpoint(d, StateKeys(self_p.W), {"w": self_p.w})
            y = _dof_points(self_p)
            want = y[:, 0] + 2 * y[:, 1] + 3 * y[:, 2] + 10 * y[:, 3]
            assert np.allclose(self_p.w.x.array, want, atol=1e-12)
        COMM.barrier()


def _dof_points(problem):
    """(x, y, z, field index) of every local dof of problem.W (cell midpoints for DG0)."""
    n = len(problem.w.x.array)
    out = np.zeros((n, 4))
    for k, (name, idx) in enumerate(problem._maps.items()):
        V = problem._out[name].function_space
        xs = V.tabulate_dof_coordinates()
        bs = V.dofmap.index_map_bs
        xs = np.repeat(xs, bs, axis=0)
        out[idx, :3] = xs[: len(idx)]
        out[idx, 3] = k + (np.arange(len(idx)) % bs) / 10
    return out


def test_fbar_removes_volumetric_locking():
    """Punch test (:func:`skin_fenicsx.evidence.stability.punch_scene`), hexahedra, k = 1, 2.

    Locking-free means the mesh error does not blow up as ν -> 1/2: from k = 1 to
    k = 2 the F-bar force changes at ν = 0.4999 by no more than twice its change at
    ν = 0.3, and it stays within a factor 2 of the ν = 0.49 force (incompressibility
    makes the response at most mildly stiffer).  The standard formulation locks: its
    force at ν = 0.4999 is more than 5 times the F-bar one and halves with refinement.
    """
    F = {(nu, vol, k): ST.punch_force(ST.punch_scene(nu, vol, k), COMM)["force"]
         for nu in (0.3, 0.49, 0.4999) for vol in ("standard", "fbar") for k in (1, 2)}
    change = {nu: abs(ST.punch_force_error(F[nu, "fbar", 1], F[nu, "fbar", 2]))
              for nu in (0.3, 0.4999)}
    assert change[0.4999] <= 2 * change[0.3], (change, F)
    assert F[0.4999, "fbar", 2] < 2 * F[0.49, "fbar", 2]
    assert F[0.4999, "standard", 2] > 5 * F[0.4999, "fbar", 2]
    assert F[0.4999, "standard", 1] > 2 * F[0.4999, "standard", 2]
    # at ν = 0.3 both formulations approximate the same force
    assert abs(ST.punch_force_error(F[0.3, "standard", 2], F[0.3, "fbar", 2])) < \
        change[0.3] + 0.05


@pytest.mark.slow
def test_fbar_tetrahedra_remove_locking():
    """As above on tetrahedra (nodal-average J̄), levels 2 and 3."""
    F = {(nu, vol, k): ST.punch_force(ST.punch_scene(nu, vol, k, "tetrahedron"), COMM)["force"]
         for nu in (0.3, 0.4999) for vol in ("standard", "fbar") for k in (2, 3)}
    change = {nu: abs(ST.punch_force_error(F[nu, "fbar", 2], F[nu, "fbar", 3]))
              for nu in (0.3, 0.4999)}
    assert change[0.4999] <= 2 * change[0.3], (change, F)
    assert F[0.4999, "standard", 3] > 5 * F[0.4999, "fbar", 3]


# ========================================================== lumped capacity
@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_vertex_rule_capacity_matrix_is_the_row_sum(cell_type):
    """The vertex rule gives a diagonal matrix with the consistent matrix's row sums."""
    from dolfinx import mesh as dmesh

    m = dmesh.create_box(COMM, [np.zeros(3), np.array([2.0, 1.0, 0.1])], [3, 2, 2],
                         getattr(dmesh.CellType, cell_type))
    V = compat.function_space(m, compat.lagrange_element(cell_type, 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    dx = ufl.Measure("dx", domain=m, metadata={"quadrature_degree": 2})
    mats = []
    for meas in (vertex_measure(dx), dx):
        M = fem_petsc.assemble_matrix(fem.form(3.0 * u * v * meas))
        M.assemble()
        mats.append(M)
    lumped, consistent = mats
    d = lumped.getDiagonal()
    off = lumped.copy()
    off.setDiagonal(d * 0.0)
    off.assemble()
    assert off.norm() < 1e-14 * d.norm()
    ones = consistent.createVecRight()
    ones.set(1.0)
    rows = consistent.createVecLeft()
    consistent.mult(ones, rows)
    rows.axpy(-1.0, d)
    assert rows.norm() < 1e-12 * d.norm()
    assert d.sum() == pytest.approx(3.0 * 2.0 * 1.0 * 0.1, rel=1e-12)


def _shock_1d(lumped, cell="hexahedron"):
    """Heat only, the whole top face stepped to 90 °C, no sources, Δt = 0.05 s:
    the data are 37 and 90 °C and nothing can produce anything outside [37, 90]."""
    data = small_scene(physics={"mechanics": False, "perfusion": False, "metabolism": False,
                                "lumped_capacity": lumped},
                       boundary={"top": "whole"}, mesh={"cell_type": cell},
                       time={"t_end": 0.2, "dt_max": 0.05, "dt_initial": 0.05},
                       output={"fields_at": [0.2]})
    return ST.run_case(data, COMM)


def test_lumped_capacity_keeps_the_maximum_principle_of_a_1d_shock():
    """Backward Euler with a consistent capacity matrix undershoots ahead of the front
    when Δt << h²/diffusivity (here 0.05 s against 0.7 s in the dermis cells); with the
    lumped one the 1D system is an M-matrix and ϑ stays in [37, 90] °C."""
    cons, lump = _shock_1d(False), _shock_1d(True)
    assert cons["allow_cold_K"] == 0.0 and lump["allow_cold_K"] == 0.0  # no sources
    assert cons["status"] == lump["status"] == "converged"
    assert cons["T_min_C"] < 37.0 - 1e-3  # the consistent matrix does violate it
    assert lump["T_min_C"] >= 37.0 - 1e-9 and lump["T_max_C"] <= 90.0 + 1e-9
    assert cons["violation_cold_K"] > 1e-3 and lump["violation_cold_K"] < 1e-9


@pytest.mark.parametrize("cell", ["hexahedron", "Kuhn tetrahedron"])
@pytest.mark.parametrize("dt", ST.SHOCK_DT)
def test_vertex_heat_terms_keep_the_maximum_principle_of_the_shock(cell, dt):
    """The 90 °C shock cooled towards 37 °C on the demo mesh (its 0.02 mm × 0.5 mm
    stratum corneum cells): with every heat term by the vertex rule no node falls below
    37 °C by more than round-off, where the Gauss rule undershoots by kelvins."""
    t_end = min(5.0, 10 * dt)
    r = ST.run_case(ST.shock_scene("vertex", dt, cell, t_end=t_end), COMM)
    assert r["status"] == "converged"
    assert r["violation_cold_K"] < 1e-6 and r["violation_hot_K"] < 1e-6, r
    if dt == ST.SHOCK_DT[0]:
        cons = ST.run_case(ST.shock_scene("consistent", dt, cell, t_end=t_end), COMM)
        assert cons["violation_cold_K"] > 0.1, cons


@pytest.mark.slow
def test_the_accurate_rigid_conductor_mesh_keeps_the_shock_within_a_tenth_of_a_kelvin():
    """The mesh of configs/accurate/rigid_conductor.yaml (A4 level 1, 0.01 mm × 0.0625 mm
    stratum corneum cells) with its lumped capacity: the 90 °C shock at Δt = 0.05 s stays
    within 0.1 K of 37 °C, where the consistent capacity on the same mesh undershoots by
    more (the coldest node is at the first step)."""
    cell = "hexahedron, accurate rigid-conductor mesh"
    own = yaml.safe_load(ST.SHOCK_CONFIG_MESHES[cell][0].read_text())
    data = ST.shock_scene("lumped", 0.05, cell, t_end=0.1)
    cfg = config_from_dict(data)
    assert cfg.mesh.refine == own["mesh"]["refine"] and not cfg.physics.mechanics
    assert [la.cells for la in cfg.layers] == [la["cells"] for la in own["layers"]]
    lump = ST.run_case(data, COMM)
    assert lump["status"] == "converged" and lump["violation_cold_K"] < 0.1, lump
    cons = ST.run_case(ST.shock_scene("consistent", 0.05, cell, t_end=0.1), COMM)
    assert cons["violation_cold_K"] > 0.1, cons


def test_the_vertex_rule_named_in_every_layer_is_the_vertex_heat_quadrature():
    """`physics.vertex_layers` naming all four layers (with the lumped capacity) gives the
    same heat equation as `physics.heat_quadrature: vertex`: the same shock to round-off;
    naming only the top layers gives another one."""
    every = ST.shock_scene("top-vertex", 0.5, coarse=True, t_end=1.0)
    every["physics"]["vertex_layers"] = [la["name"] for la in every["layers"]]
    a = ST.run_case(every, COMM)
    b = ST.run_case(ST.shock_scene("vertex", 0.5, coarse=True, t_end=1.0), COMM)
    top = ST.run_case(ST.shock_scene("top-vertex", 0.5, coarse=True, t_end=1.0), COMM)
    for key in ("T_min_C", "T_max_C"):
        assert a[key] == pytest.approx(b[key], abs=1e-9), (a, b)
    assert abs(top["T_min_C"] - b["T_min_C"]) > 1e-3, (top, b)


def test_the_top_layer_vertex_rule_keeps_the_demo_shock_within_a_tenth_of_a_kelvin():
    """The demo mesh (0.02 mm × 0.5 mm stratum corneum cells) with the lumped capacity and
    the vertex rule in the stratum corneum and viable epidermis only
    (`physics.vertex_layers`): the 90 °C shock at Δt = 0.05 s stays within 0.1 K of 37 °C,
    where the lumped capacity alone undershoots by kelvins."""
    top = ST.run_case(ST.shock_scene("top-vertex", 0.05, t_end=0.5), COMM)
    assert top["status"] == "converged" and top["violation_cold_K"] < 0.1, top
    lumped = ST.run_case(ST.shock_scene("lumped", 0.05, t_end=0.5), COMM)
    assert lumped["violation_cold_K"] > 1.0, lumped


@pytest.mark.slow
def test_the_accurate_full_config_keeps_the_shock_within_a_tenth_of_a_kelvin():
    """configs/accurate/full.yaml as shipped (lumped capacity; 0.02 mm × 0.125 mm stratum
    corneum cells under the patch, outer cells from 0.063 mm at its edge), 90 °C shock at
    Δt = 0.05 s: as hexahedra and as extruded tetrahedra it stays within 0.1 K of 37 °C.
    With a first outer cell as wide as a patch cell (0.127 mm) the hexahedra undershoot
    by kelvins, and the vertex rule in the two top layers is what keeps them in bounds."""
    hexa, tets = "hexahedron, accurate full mesh", "tetrahedron, accurate full mesh"
    wide = "hexahedron, accurate full mesh, wide first outer cell"
    own = yaml.safe_load(ST.SHOCK_CONFIG_MESHES[hexa][0].read_text())
    assert own["physics"]["lumped_capacity"] is True
    cfg = config_from_dict(ST.shock_scene("lumped", 0.05, tets)).mesh
    assert cfg.cell_type == "tetrahedron"
    assert (cfg.patch_cells, cfg.outer_cells) == (own["mesh"]["patch_cells"],
                                                  own["mesh"]["outer_cells"])
    for cell, t_end in ((hexa, 0.1), (tets, 0.5)):
        r = ST.run_case(ST.shock_scene("lumped", 0.05, cell, t_end=t_end), COMM)
        assert r["status"] == "converged" and r["violation_cold_K"] < 0.1, (cell, r)
    assert config_from_dict(ST.shock_scene("lumped", 0.05, wide)).mesh.outer_cells == 14
    lumped = ST.run_case(ST.shock_scene("lumped", 0.05, wide, t_end=0.1), COMM)
    assert lumped["violation_cold_K"] > 1.0, lumped
    top = ST.run_case(ST.shock_scene("top-vertex", 0.05, wide, t_end=0.5), COMM)
    assert top["status"] == "converged" and top["violation_cold_K"] < 0.1, top


@pytest.mark.parametrize("cell", ["hexahedron", "Kuhn tetrahedron"])
def test_vertex_heat_terms_give_an_m_matrix(cell):
    """The heat-only Newton matrix (capacity, conduction, perfusion, cooling) has no
    positive off-diagonal entry with the vertex rule; the lumped capacity alone leaves
    them on the hexahedra's flat cells."""
    vertex = ST.mmatrix_check(ST.shock_scene("vertex", 0.5, cell, coarse=True), COMM)
    assert vertex["rows"] == 0 and vertex["max_ratio"] < 1e-12, vertex
    if cell == "hexahedron":
        lumped = ST.mmatrix_check(ST.shock_scene("lumped", 0.5, cell, coarse=True), COMM)
        assert lumped["max_ratio"] > 0.1, lumped


# ===================================================== the hard-case suite (fast)
@pytest.mark.parametrize("key", [c.key for c in ST.CASES if c.fast])
def test_fast_stress_case(key):
    """The fast hard cases on the coarse mesh: they must reach t_end through cutbacks if
    need be, land on both stage ends, keep J > 0 and give finite temperatures.  (Their
    maximum-principle numbers are reported, not asserted: the consistent capacity matrix
    is allowed to undershoot.)"""
    data = ST.case_scene(key, coarse=True)
    r = ST.run_case(data, COMM)
    assert r["status"] == "converged", r["message"]
    times = [row[0] for row in r["rows"]]
    assert any(abs(t - data["indenter"]["t_press"]) < 1e-9 for t in times)
    assert times[-1] == pytest.approx(data["time"]["t_end"])
    assert r["min_J"] > 0
    rows, K = np.array(r["rows"]), 273.15
    assert np.all(np.isfinite(rows))
    # the monitor against the demo's data (configs/demo.yaml): ϑ starts uniform at 37 °C
    # with nothing accumulated; the patch holds 90 °C in stage I, so the hottest node is
    # at 90 °C at every step of it; ambient air at 25 °C cools the skin off the patch
    # below 37 °C; the data span [25, 90] °C, and nothing leaves it widened by the
    # heating allowances
    assert rows[0, :6].tolist() == [0.0, 0.0, 37.0 + K, 37.0 + K, 0.0, 0.0]
    stage_one = (rows[:, 0] > 0) & (rows[:, 0] <= data["indenter"]["t_press"] + 1e-9)
    assert stage_one.any()
    assert np.allclose(rows[stage_one, 3], 90.0 + K, rtol=0.0, atol=1e-9), rows[:, 3]
    assert r["T_max_C"] == pytest.approx(90.0, abs=1e-9) and r["T_min_C"] < 37.0
    assert np.all(np.diff(rows[:, 4]) >= 0.0) and np.all(np.diff(rows[:, 5]) >= 0.0)
    assert (r["cold_K"], r["hot_K"]) == (25.0 + K, 90.0 + K)
    assert (r["violation_cold_K"], r["violation_hot_K"]) == (0.0, 0.0)


def test_temperature_bounds_follow_the_data():
    cfg = config_from_dict(small_scene())
    cold, hot = ST.temperature_bounds(cfg)
    assert cold == pytest.approx(25.0 + 273.15) and hot == pytest.approx(90.0 + 273.15)
    cfg = config_from_dict(small_scene(surface={"T_ext": 37.0}))
    assert ST.temperature_bounds(cfg)[0] == pytest.approx(37.0 + 273.15)


def _rows(tmin, tmax, allow_cold, allow_hot, probes=()):
    """Monitor rows (t = 0, 1, ...; dt = 1) from columns."""
    n = len(tmin)
    return np.column_stack([np.arange(n, dtype=float), np.ones(n), tmin, tmax, allow_cold,
                            allow_hot, *probes])


def test_violation_is_the_excess_beyond_the_widened_data():
    """Bounds [300, 360] K; the allowance widens them step by step."""
    rows = _rows([300.0, 298.0, 297.0], [360.0, 361.0, 365.0], [0.0, 1.0, 4.0],
                 [0.0, 2.0, 3.0])
    cold, hot = ST.violation(rows[:, 2], rows[:, 3], 300.0, 360.0, rows[:, 4], rows[:, 5])
    assert cold == pytest.approx(1.0)  # 298 < 300 - 1 at t = 1; 297 > 300 - 4 at t = 2
    assert hot == pytest.approx(2.0)  # 365 > 360 + 3 at t = 2
    s = ST.temperature_summary(rows, 300.0, 360.0, t_press=0.5)
    assert s["below_data_K"] == pytest.approx(3.0) and s["above_data_K"] == pytest.approx(5.0)
    assert (s["violation_cold_K"], s["violation_hot_K"]) == (cold, hot)
    assert s["allow_cold_K"] == 4.0 and s["t_T_min"] == 2.0
    assert s["T_min_II_C"] == pytest.approx(297.0 - 273.15) and s["t_T_min_II"] == 2.0
    assert ST.violation([300.0], [360.0], 300.0, 360.0, [0.0], [0.0]) == (0.0, 0.0)


def test_probe_distance_interpolates_the_reference():
    """A case sampled at t = 0, 1, 2 against a reference at t = 0, 0.5, ..., 2 whose
    curve is linear: the distance is the case's own deviation, found where it is."""
    case = dict(rows=_rows([0] * 3, [0] * 3, [0] * 3, [0] * 3, probes=([0.0, 1.5, 2.0],))
                .tolist(), probe_labels=["p"])
    t = np.linspace(0.0, 2.0, 5)
    ref = dict(rows=np.column_stack([t, np.zeros((5, 5)), t]).tolist())
    d = ST.probe_distance(case, ref)
    assert d["max_K"] == pytest.approx(0.5) and d["probe"] == "p" and d["at_t"] == 1.0
    assert d["ref_peak_K"] == 2.0 and d["t_compared"] == 2.0
    assert ST.probe_distance(dict(rows=[[0.0, 0.0]]), ref) is None
    assert ST.punch_force_error(1.5, 1.0) == pytest.approx(0.5)


def test_the_locking_reference_error_is_the_distance_of_the_finest_check_run():
    """reference_spread: per ν, the relative distance of the finest check run from the
    reference force; runs that are not checks do not count, and no checks give none."""
    def row(nu, vol, k, force):
        return dict(cell="hexahedron", nu=nu, volumetric=vol, k=k, force=force)

    lock = dict(reference=dict(cell="hexahedron", volumetric="mixed", k=6,
                               force={"0.3": 1.0, "0.4999": 2.0},
                               checks=[["hexahedron", "fbar", 8], ["hexahedron", "fbar", 10]]),
                rows=[row(0.3, "fbar", 8, 1.2), row(0.3, "fbar", 10, 1.1),
                      row(0.3, "mixed", 12, 5.0),  # finer, but not a check run
                      row(0.4999, "fbar", 8, 2.5), row(0.4999, "fbar", 10, 1.9)])
    spread = ST.reference_spread(lock)
    assert set(spread) == {"0.3", "0.4999"}
    assert spread["0.3"][0] == pytest.approx(0.1) and spread["0.3"][1] == ("hexahedron", "fbar", 10)
    assert spread["0.4999"][0] == pytest.approx(-0.05)
    lock["reference"]["checks"] = []
    assert ST.reference_spread(lock) == {}
    del lock["reference"]["checks"]  # results written before the check runs existed
    assert ST.reference_spread(lock) == {}


def test_the_report_renders_every_row_of_its_results():
    """docs/stability.json through the renderer: one table row per case, locking
    (cell, ν, formulation) and its extrapolated limit, shock run and M-matrix check."""
    results = json.loads((ROOT / "docs" / "stability.json").read_text())
    page = render(results)
    for r in results["cases"].values():
        assert f"| {r['title']} | " in page
    rows = [ln for ln in page.splitlines() if ln.startswith("| ")]
    lock = {(r["cell"], r["nu"], r["volumetric"]) for r in results["locking"]["rows"]}
    shock = results["shock"]
    n_stage2 = sum(1 for r in results["cases"].values() if r.get("T_min_II_C") is not None)
    from skin_fenicsx.evidence.stability_report import _force_levels

    limits = len(_force_levels(results["locking"]))  # the extrapolated limits' rows
    want = len(results["cases"]) + n_stage2 + len(lock) + limits + len(shock["rows"]) + \
        len(shock["mmatrix"]) + 6  # and 6 header rows
    assert len(rows) == want
    assert not re.search(r"\bnan\b", page)


@pytest.mark.serial
@pytest.mark.slow
def test_quick_cli_writes_the_report(tmp_path):
    """``scripts/stress_cases.py --quick`` (the plumbing of every section) exits 0 and
    writes both files next to ``--output``, with the tables of every section."""
    doc = tmp_path / "stability.md"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "stress_cases.py"), "--quick",
                           "--quiet", "--output", str(doc)], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads(doc.with_suffix(".json").read_text())
    assert set(results["cases"]) == set(ST.QUICK.cases)
    assert results["runs"][-1]["command"].endswith(f"--quick --output {doc}")
    page = doc.read_text()
    for heading in ("## Findings", "## Hard cases", "## Volumetric locking",
                    "## Thermal shock", "| case | result | steps |", "| cell | ν | reference F |",
                    "| model | cell | Δt s |", "| cell | heat terms | rows with"):
        assert heading in page
    n_lock = sum(len(ks) for ks in ST.QUICK.lock_levels.values())
    assert len(results["locking"]["rows"]) == n_lock * len(ST.LOCK_NU) * \
        len(ST.QUICK.lock_volumetric)
    n_mesh, n_scheme = len(ST.SHOCK_MESHES), len(ST.SHOCK_SCHEMES)
    assert len(results["shock"]["rows"]) == \
        n_mesh * (n_scheme * len(ST.QUICK.shock_dt) + len(ST.SHOCK_COUPLED))
    # no M-matrix check of the flux limiter (its low-order matrix is one by construction)
    limited = sum("heat_limiter" in keys for keys in ST.SHOCK_SCHEMES.values())
    assert len(results["shock"]["mmatrix"]) == n_mesh * (n_scheme - limited)
    assert not re.search(r"\bnan\b", page)
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "stress_cases.py"),
                          "--sections", "nonsense", "--output", str(tmp_path / "x.md")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and "unknown section(s) nonsense" in bad.stderr


# ================================================================ config keys
@pytest.mark.parametrize("physics,solver,key", [
    ({"volumetric": "hu-washizu"}, {}, "physics.volumetric"),
    ({"volumetric": "fbar", "mechanics": False}, {}, "physics.volumetric"),
    ({"volumetric": "fbar"}, {"linear": "fieldsplit"}, "solver.linear"),
    ({"lumped_capacity": "yes"}, {}, "physics.lumped_capacity"),
    ({"lumped_capacity": True, "temperature": False}, {}, "physics.lumped_capacity"),
])
def test_new_physics_keys_are_validated(physics, solver, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config_from_dict(small_scene(physics=physics, solver=solver))


def test_the_locking_findings_tell_the_mesh_error_from_locking():
    """The findings give each formulation's change of error from ν = 0.3 to 0.4999, and
    say when the mixed form misses the criterion where nothing locks (ν = 0.3)."""
    from skin_fenicsx.evidence.stability_report import _locking_findings

    def rows(cell, mixed_03):
        errs = {("standard", 0.3): 0.12, ("standard", 0.4999): 9.7,
                ("mixed", 0.3): mixed_03, ("mixed", 0.4999): mixed_03 + 0.012}
        return [dict(cell=cell, nu=nu, volumetric=v, k=4, rel_error=e, force=1.0)
                for (v, nu), e in errs.items()]

    lock = dict(reference=dict(cell="hexahedron", volumetric="mixed", k=6, checks=[],
                               force={"0.3": 1.0, "0.4999": 1.0}),
                rows=rows("hexahedron", 0.014) + rows("tetrahedron", 0.033))
    hexa, tets = _locking_findings(lock)
    assert "+958.0 points standard, +1.2 points mixed" in hexa
    assert "misses" not in hexa
    assert "misses 3 % on tetrahedron already at ν = 0.3 (3.3 %)" in tets
