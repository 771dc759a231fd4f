"""The observer protocol of the time loop, the checkpointed observer state, the run
directory reader, the point evaluator and the rank-0 logging."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from conftest import CONFIGS, coarse, shortened
from skin_fenicsx import compat, logs
from skin_fenicsx.output.checkpoint import Checkpointer
from skin_fenicsx.config import TimeSpec, load_config
from skin_fenicsx.output.observers import Observer, ProgressLine, StepRecorder
from skin_fenicsx.output.points import PointEvaluator
from skin_fenicsx.output.rundir import RunDirectory, read_probe_file
from skin_fenicsx.app.scene import build_problem, build_solvers, run_scene
from skin_fenicsx.solve.newton import NewtonResult
from skin_fenicsx.solve.stepping import ConvergenceFailure, TimeStepper
from test_stability import FakeNewton, FakeProblem

COMM = MPI.COMM_WORLD


class Calls(Observer):
    """Logs every hook call, and keeps a running sum of Δt as its checkpointed state."""

    key = "calls"

    def __init__(self):
        self.calls, self.total = [], 0.0

    def start(self, t, step):
        self.calls.append(("start", t, step))

    def after_solve(self, result):
        self.calls.append(("solve", result.converged))

    def on_reject(self, t, dt, reason):
        self.calls.append(("reject", t, dt))

    def on_step(self, rec):
        self.total += rec.dt
        self.calls.append(("step", rec.t))

    def state(self):
        return {"total": self.total}

    def load_state(self, state):
        self.total = state["total"]


def _fake_stepper(ok, **time):
    spec = replace(TimeSpec(), **{"t_end": 2.0, "dt_max": 1.0, "dt_initial": 1.0, "dt_min": 1e-4,
                                  "growth": 2.0, "easy_newton": 4, **time})
    p = FakeProblem()
    return TimeStepper(p, FakeNewton(p, ok), spec, check_J=False)


def test_hooks_run_in_order_with_rejections():
    # the first attempt of each step fails: every step is one reject, then half the step
    seen = set()

    def ok(t, dt):
        first = t not in seen
        seen.add(t)
        return not first or dt < 0.75

    obs = Calls()
    _fake_stepper(ok).run(0.0, 1.0, observers=[obs])
    kinds = [c[0] for c in obs.calls]
    assert kinds[0] == "start" and obs.calls[0] == ("start", 0.0, 0)
    assert kinds[1:4] == ["solve", "reject", "solve"] and kinds[4] == "step"
    # every accepted step follows a converged solve; every reject a failed one
    for prev, cur in zip(obs.calls, obs.calls[1:]):
        if cur[0] == "step":
            assert prev == ("solve", True)
        if cur[0] == "reject":
            assert prev == ("solve", False)
    assert obs.total == pytest.approx(2.0)


def test_failure_reports_rejections_and_keeps_accepted_steps():
    rec = StepRecorder()
    with pytest.raises(ConvergenceFailure):
        _fake_stepper(lambda t, dt: t <= 1.0 + 1e-12, max_cutbacks=2).run(
            0.0, 1.0, observers=[rec])
    assert [r.t for r in rec.records] == [1.0]
    assert len(rec.rejects) == 3 and all(r[0] == 1.0 for r in rec.rejects)
    assert [r.converged for r in rec.results].count(False) == 3


def test_dt_next_is_known_to_observers_of_the_step():
    """A checkpoint written in on_step must hold the step size the run tries next."""
    st = _fake_stepper(lambda t, dt: True, t_end=4.0, dt_max=2.0, dt_initial=0.5)
    seen = []

    class Peek(Observer):
        def on_step(self, rec):
            seen.append((rec.dt, st.state()["dt_next"]))

    st.run(0.0, 0.5, observers=[Peek()])
    assert seen[0] == (0.5, 1.0) and seen[1] == (1.0, 2.0)


def test_checkpointer_refuses_two_observers_with_one_key(shared_tmp):
    cfg = shortened(coarse(load_config("configs/demo.yaml")), 0.5)
    problem = build_problem(cfg)
    ck = Checkpointer(shared_tmp / "ck", problem, "x", 1, _fake_stepper(lambda t, dt: True))
    with pytest.raises(ValueError, match="calls"):
        ck.track([Calls(), Calls()])


def test_observer_state_survives_checkpoint_and_resume(shared_tmp):
    """A keyed observer's state is saved with the checkpoint and restored on resume."""
    cfg = coarse(load_config("configs/demo.yaml"), t_end=2.0)
    cfg = replace(cfg, output=replace(cfg.output, checkpoint_every=1))
    full, part = Calls(), Calls()
    run_scene(cfg, shared_tmp / "full", quiet=True, observers=[full])
    stop_at = replace(cfg, time=replace(cfg.time, t_end=1.0))  # same fingerprint
    run_scene(stop_at, shared_tmp / "part", quiet=True, observers=[part])
    resumed = Calls()
    run_scene(cfg, shared_tmp / "part", quiet=True, resume=True, observers=[resumed])
    assert resumed.calls[0] == ("start", 1.0, 2)
    assert resumed.total == pytest.approx(full.total) == pytest.approx(2.0)
    a, b = RunDirectory(shared_tmp / "part").probes(), RunDirectory(shared_tmp / "full").probes()
    assert np.array_equal(a.t, b.t) and np.abs(a.values - b.values).max() < 1e-6


def test_probe_file_reader_finds_the_known_difference(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("t_s,dT_top_K,dT_z1mm_K\n0,0,0\n1,2.5,1\n2,3,1.5\n")
    b.write_text("t_s,dT_top_K,dT_z1mm_K\n0,0,0\n2,3.2,1.5\n")  # interpolated at t = 1
    pa, pb = read_probe_file(a), read_probe_file(b)
    assert pa.labels == ("top", "z1mm") and pa.values.shape == (3, 2)
    assert np.allclose(pa["z1mm"], [0, 1, 1.5]) and np.allclose(pa.at(1.0), [2.5, 1])
    assert pa.max_difference(pb) == pytest.approx(0.9)  # |2.5 - 1.6| at t = 1
    with pytest.raises(KeyError):
        pa.at(0.5)


def test_point_evaluator_is_exact_for_linear_fields_on_every_rank():
    cfg = coarse(load_config("configs/demo.yaml"))
    mesh = build_problem(cfg).mesh
    V = compat.function_space(mesh, compat.lagrange_element(compat.cell_name(mesh), 1))
    f = fem.Function(V)
    f.interpolate(lambda x: 1.0 + 2.0 * x[0] - 0.5 * x[1] + 3.0 * x[2])
    f.x.scatter_forward()
    # vertices, partition boundaries included, and points inside cells
    pts = np.array([[0.0, 0.0, cfg.thickness], [1.0, 1.0, 3.0], [0.3, 0.7, 5.9],
                    [6.0, 6.0, 0.0], [11.9, 0.1, 2.2]])
    vals = PointEvaluator(mesh, pts)(f)[:, 0]
    expected = 1.0 + 2.0 * pts[:, 0] - 0.5 * pts[:, 1] + 3.0 * pts[:, 2]
    assert np.allclose(vals, expected, rtol=0, atol=1e-10)
    assert np.array_equal(vals, COMM.bcast(vals, root=0))  # the same on every rank
    with pytest.raises(ValueError, match="outside the mesh"):
        PointEvaluator(mesh, np.array([[100.0, 0.0, 0.0]]))


def test_rank_filter_passes_rank_zero_and_marked_records():
    rec = logging.LogRecord("skin_fenicsx", logging.INFO, __file__, 1, "m", None, None)
    assert logs.RankFilter(0).filter(rec) and not logs.RankFilter(1).filter(rec)
    rec.all_ranks = True
    assert logs.RankFilter(1).filter(rec)


def test_quiet_keeps_warnings_and_drops_progress(capsys):
    logs.configure(quiet=True)
    logs.get_logger("run").info("progress line")
    logs.get_logger("run").warning("a warning")
    out = capsys.readouterr().out
    assert ("a warning" in out) == (COMM.rank == 0) and "progress line" not in out
    logs.configure(quiet=False)
    logs.get_logger("run").info("progress line")
    assert ("progress line" in capsys.readouterr().out) == (COMM.rank == 0)


def test_eta_is_wall_per_simulated_second_times_what_is_left(monkeypatch):
    clock = iter([0.0, 100.0, 110.0])  # __init__, start, eta
    monkeypatch.setattr("skin_fenicsx.output.observers._time.perf_counter", lambda: next(clock))
    p = ProgressLine(t_end=50.0)
    p.start(10.0, 20)  # resumed at t = 10 s; wall clock 100 s
    assert p.eta(15.0) == pytest.approx(10.0 / 5.0 * 35.0)  # 10 s of wall for 5 s


def test_newton_result_flows_to_after_solve():
    got = []

    class Grab(Observer):
        def after_solve(self, result):
            got.append(result)

    _fake_stepper(lambda t, dt: True).run(0.0, 1.0, observers=[Grab()])
    assert got and all(isinstance(r, NewtonResult) and r.converged for r in got)


@pytest.mark.serial  # two builds of the mesh may be partitioned differently
def test_observers_do_not_change_the_solution():
    """Observers only read: the same scene with and without extra observers gives the
    same state bit for bit (serial; fresh LU so no timing-dependent refresh)."""
    cfg = shortened(coarse(load_config("configs/demo.yaml")), 1.0)
    cfg = replace(cfg, solver=replace(cfg.solver, linear="mumps", reuse=False))
    states = []
    for observers in ([], [Calls(), StepRecorder()]):
        problem = build_problem(cfg)
        newton, stepper = build_solvers(problem, cfg)
        stepper.run(0.0, cfg.time.dt_initial, observers=observers)
        states.append(problem.w.x.array.copy())
        newton.destroy()
    assert np.array_equal(states[0], states[1])


def test_accumulated_time_error_estimate_bounds_the_time_error_at_the_probes(shared_tmp):
    """Rigid conductor, 3 s from the 90 °C jump, BDF2 at tol_T = 0.05 K against the same
    mesh at 1e-3 K: the summed local estimates at each probe (summary.json) are at least
    the time error there, and within a factor 10 of it (the bound is not vacuous)."""
    from skin_fenicsx.evidence.convergence import interp_curves

    cfg = coarse(load_config(CONFIGS / "rigid_conductor.yaml"), t_end=3.0)

    def run(tol, name):
        c = replace(cfg, time=replace(cfg.time, scheme="bdf2", tol_T=tol, dt_initial=0.01,
                                      dt_min=1e-9))
        summary = run_scene(c, shared_tmp / name, overwrite=True, quiet=True)
        return summary, RunDirectory(shared_tmp / name).probes()

    _, ref = run(1e-3, "ref")
    summary, p = run(0.05, "tol")
    err = np.max(np.abs(interp_curves(ref, p.t) - p.values), axis=0)
    est = np.array([summary["time_error_at_probes_K"][k] for k in p.labels])
    assert np.all(est >= err) and np.all(est <= 10 * err), (est, err)


class _OmegaReader(Observer):
    """Ω of the problem at every accepted step, as an observer sees it."""

    def __init__(self, problem):
        self.problem, self.rows = problem, []

    def on_step(self, rec):
        self.rows.append(self.problem.omega.x.array.copy())


def _run_in_order(cfg, outdir, reverse: bool):
    """The scene's own observers and an Ω reader, in the scene's order with the reader last
    (``reverse`` False) or in the reverse order with the reader first."""
    from skin_fenicsx.app.scene import scene_observers

    outdir.mkdir(parents=True, exist_ok=True)
    problem = build_problem(cfg)
    newton, stepper = build_solvers(problem, cfg)
    reader = _OmegaReader(problem)
    scene = scene_observers(cfg, problem, outdir)
    observers = [reader, *reversed(scene)] if reverse else [*scene, reader]
    t = stepper.run(0.0, cfg.time.dt_initial, observers=observers)
    for obs in observers:
        obs.finish("completed", t, len(reader.rows))
    newton.destroy()
    return problem, reader


@pytest.mark.serial  # two builds of the mesh may be partitioned differently
def test_the_order_of_the_observers_cannot_change_a_result(shared_tmp):
    """A burn with perfusion feedback from Ω (the residual reads Ω), error control and
    step-doubling starts: the scene's observers and an Ω reader in two orders give the same
    state, the same Ω at every step and the same probes.csv and damage.csv, bit for bit
    (fresh LU: no preconditioner refresh that depends on timings)."""
    from test_damage import _short_burn
    from skin_fenicsx.config import config_from_dict

    data = _short_burn(physics={"damage_perfusion": "stasis"})
    data["indenter"]["T_press"] = 80.0
    data["solver"] = dict(linear="mumps", reuse=False)  # no timing-dependent refresh
    cfg = config_from_dict(data)
    runs = [_run_in_order(cfg, shared_tmp / name, reverse)
            for name, reverse in (("scene_order", False), ("reversed", True))]
    (pa, ra), (pb, rb) = runs
    assert len(ra.rows) == len(rb.rows) > 5
    assert max(float(r.max()) for r in ra.rows) > 1.0  # stasis acts: Ω passes 1
    assert all(np.array_equal(a, b) for a, b in zip(ra.rows, rb.rows))
    assert np.array_equal(pa.w.x.array, pb.w.x.array)
    for name in ("probes.csv", "damage.csv"):
        a, b = ((shared_tmp / d / name).read_text() for d in ("scene_order", "reversed"))
        assert a == b and len(a.splitlines()) > 5, name
