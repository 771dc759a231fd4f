"""Second-order time integration of the thermal problem: PETSc TS against our stepper.

The scene is the rigid conductor (``configs/rigid_conductor.yaml``: heat conduction,
perfusion, metabolism and Newton cooling, no mechanics) on the coarse mesh of
``configs/demo.yaml``, over 0..50 s, with the patch temperature jumping from T_press to
T_release at t_press = 25 s.

PETSc TS gets the problem as the implicit DAE F(t, U, U̇) = 0, built from the problem's
own residual (:func:`skin_fenicsx.model.weakform.coupled_residual` with the BDF2 rate
ẏ ≈ a0 (y − y_n) − a2 (y_n − y_{n−1})).  With a2 = 0, a0 = 1 and the "previous state"
set to w_n = U − U̇, that rate is exactly U̇, and nothing else of the thermal-only residual
reads w_n (the thermoelastic term, the only other user of the history, needs mechanics).
The Jacobian assembled with a0 = σ (TS's shift) is ∂F/∂U + σ ∂F/∂U̇.  Dirichlet dofs
are algebraic rows U_b − g = 0 with an identity Jacobian row; their absolute tolerance is
1e30, so they never enter the error norm.  The error norm is the maximum over the dofs
(``-ts_adapt_wnormtype infinity``) with atol = tol_T (K) and rtol = 0: the same measure as
our stepper's (:class:`skin_fenicsx.solve.timescheme.ErrorEstimator`).  TS is restarted at the
breakpoint (a new TS from the state at t_press with the new boundary value), so no
multistep history spans the jump.  The state just after a jump is the limit of a backward
Euler step of vanishing size (:meth:`ThermalTS.initial_state`): with the consistent
capacity matrix the free dofs next to the patch jump too, as they do within our stepper's
step across the jump, so both engines integrate the same semi-discrete problem.

Measured per method and tolerance: accepted steps, rejected steps, Newton and linear
iterations, wall time of the time loop (forms compiled before), and the largest error of
the four probe curves (line A-B, layer centres) against a reference on the same mesh, so
that only the time error counts: our BDF2 at tol_T = 1e-3 K from a first step of 1e-4 s
with steps of at most 0.01 s (a fixed step of 0.01 s is not enough right after the jumps;
the report shows by how much), checked against TS BDF2 at the same tolerance.  Errors are
taken at each method's own step times, against the reference interpolated linearly in
time, from the reference's first step after each jump on.
``scripts/ts_compare.py`` is the command line.
"""

from __future__ import annotations

import copy
import os
import time as _time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .. import compat
from ..config import config_from_dict, load_yaml
from ..output.observers import Observer, RunStatistics, probe_labels, probe_points
from ..output.points import PointEvaluator
from . import report
from .report import ROOT, fmt, table

__all__ = ["scene_config", "RunResult", "ProbeRecorder", "run_stepper", "ThermalTS",
           "run_ts", "probe_error", "Plan", "compare", "verdict", "decision", "report_text",
           "TS_METHODS"]

#: TS methods: label -> (TS type, options).  Every one has an embedded error estimate.
TS_METHODS = {
    "TS bdf2": ("bdf", {"ts_bdf_order": 2}),
    "TS arkimex l2": ("arkimex", {"ts_arkimex_type": "l2"}),
    "TS theta 0.5": ("theta", {"ts_theta_theta": 0.5, "ts_theta_endpoint": True}),
}

#: The coarse mesh of configs/demo.yaml; ``quick``: a smaller one over a shorter run.
MESHES = {"demo": ((1, 2, 5, 6), 7, 1.3), "tiny": ((1, 1, 2, 2), 3, 1.5)}

_FREE = 1e30  # absolute tolerance of the rows kept out of the error norm


def scene_config(mesh: str = "demo", t_press: float = 25.0, t_end: float = 50.0, **time):
    """The rigid conductor on the mesh ``mesh`` of :data:`MESHES`, BDF2, with ``time``
    changes (``tol_T``, ``dt_max``, ...); the patch temperature jumps at ``t_press``."""
    tree = copy.deepcopy(load_yaml(ROOT / "configs" / "rigid_conductor.yaml"))
    cells, outer, progression = MESHES[mesh]
    for layer, n in zip(tree["layers"], cells):
        layer["cells"] = n
    tree["mesh"].update(outer_cells=outer, outer_progression=progression)
    tree["indenter"].update(t_press=t_press, t_release=t_end)
    tree["time"].update(t_end=t_end, scheme="bdf2", **time)
    tree["output"] = {"fields_at": [t_press, t_end]}
    return config_from_dict(tree, source=f"rigid_conductor.yaml on the {mesh} mesh")


@dataclass
class RunResult:
    """One run: its counts and its probe samples (t, values K − ϑ_core) per stage."""
    method: str
    tol: float | None
    steps: int = 0
    rejected: int = 0
    newton: int = 0
    linear: int = 0
    wall: float = 0.0
    failures: int = 0  # nonlinear solve failures (cutbacks)
    stage1: list = field(default_factory=list)  # [(t, values)], t <= t_press
    stage2: list = field(default_factory=list)  # [(t, values)], t >= t_press
    error: float | None = None  # max probe error against the reference, K
    error_probe: str = ""
    error_t: float | None = None  # when the largest error occurs, s

    def measure(self, ref: "RunResult", labels) -> "RunResult":
        """Set the probe error against ``ref``; returns self."""
        self.error, self.error_probe, self.error_t = probe_error(self, ref, labels)
        return self

    def row(self):
        when = f"{self.error_t:.4f}" if self.error_t is not None else None
        return [self.method, self.tol if self.tol is not None else "fixed", self.steps,
                self.rejected, self.newton, self.linear, self.wall, self.error,
                self.error_probe, when]


class _Probes:
    """ϑ − ϑ_core at the probes of the current state."""

    def __init__(self, problem, cfg):
        self.problem, self.cfg = problem, cfg
        self.evaluate = PointEvaluator(problem.mesh, probe_points(cfg), "probe points")

    def __call__(self) -> np.ndarray:
        return self.evaluate(self.problem.temperature())[:, 0] - self.cfg.T_core


class ProbeRecorder(Observer):
    """Our stepper's probe samples after every step, split at t_press."""

    def __init__(self, problem, cfg, result: RunResult):
        self.probes, self.result = _Probes(problem, cfg), result
        self.t_press = cfg.indenter.t_press

    def on_step(self, rec):
        stage = self.result.stage1 if rec.t <= self.t_press + 1e-9 else self.result.stage2
        stage.append((rec.t, self.probes()))


def run_stepper(cfg, method: str, comm=MPI.COMM_WORLD, restart: bool = False) -> RunResult:
    """Our :class:`~skin_fenicsx.solve.stepping.TimeStepper` on ``cfg`` (no files written).

    ``restart``: two runs, to t_press and from there with a new stepper, whose BDF2
    history starts afresh at the jump (as TS's does here)."""
    from dataclasses import replace

    from ..app.scene import build_problem, build_solvers
    from ..solve.stepping import TimeStepper

    problem = build_problem(cfg, comm)
    newton, stepper = build_solvers(problem, cfg, comm)
    out = RunResult(method, cfg.time.tol_T)
    stats = RunStatistics()
    observers = [stats, ProbeRecorder(problem, cfg, out)]
    t_press = cfg.indenter.t_press
    wall0 = _time.perf_counter()
    try:
        if restart:
            first = TimeStepper(problem, newton, replace(cfg.time, t_end=t_press),
                                check_J=False)
            first.run(0.0, cfg.time.dt_initial, observers=observers)
            stepper.run(t_press, cfg.time.dt_initial, step0=stats.step, observers=observers)
        else:
            stepper.run(0.0, cfg.time.dt_initial, observers=observers)
    finally:
        newton.destroy()
    out.wall = comm.allreduce(_time.perf_counter() - wall0, op=MPI.MAX)
    s = stats.stats
    out.steps, out.rejected = s["steps"], s["error_rejects"]
    out.newton, out.linear, out.failures = s["newton"], s["linear"], s["cutbacks"]
    return out


class ThermalTS:
    """The thermal-only problem as F(t, U, U̇) = 0 for PETSc TS (see the module text).

    Parameters
    ----------
    problem
        A :class:`~skin_fenicsx.model.problem.SkinProblem` of a thermal-only BDF2 scene.
    settings
        The ``solver`` section (Newton tolerances).
    """

    def __init__(self, problem, settings):
        import dolfinx.fem.petsc as fem_petsc
        from dolfinx import fem

        if problem.fields.u_space is not None or not problem.bdf2:
            raise ValueError("ThermalTS needs a thermal-only scene with time.scheme: bdf2")
        self.p, self.settings = problem, settings
        self.F_form, self.J_form = fem.form(problem.residual), fem.form(problem.jacobian)
        self.b = fem_petsc.create_vector(self.F_form)
        self.A = fem_petsc.create_matrix(self.J_form)
        self.w, self.w_n = compat.petsc_vec(problem.w), compat.petsc_vec(problem.w_n)
        self._assemble_vector = fem_petsc.assemble_vector
        self._assemble_matrix = fem_petsc.assemble_matrix
        self.counts = dict(F=0, J=0)

    def _load(self, U, Udot, a0: float):
        fwd = dict(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        U.copy(self.w)
        self.w.ghostUpdate(**fwd)
        self.w_n.waxpy(-1.0 / a0, Udot, U)  # w_n = U − U̇/a0: the rate is U̇
        self.w_n.ghostUpdate(**fwd)
        self.p.rate.a0.value, self.p.rate.a2.value = a0, 0.0

    def ifunction(self, ts, t, U, Udot, F):
        """F(t, U, U̇): the residual, and U_b − g on the Dirichlet rows."""
        self.counts["F"] += 1
        self._load(U, Udot, 1.0)
        with self.b.localForm() as loc:
            loc.set(0.0)
        self._assemble_vector(self.b, self.F_form)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        compat.set_bc(self.b, self.p.bcs, U, -1.0)
        self.b.copy(F)

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        """∂F/∂U + shift ∂F/∂U̇, identity rows (and zero columns) at the Dirichlet dofs."""
        self.counts["J"] += 1
        self._load(U, Udot, shift)
        P.zeroEntries()
        self._assemble_matrix(P, self.J_form, bcs=self.p.bcs)
        P.assemble()
        if J != P:
            J.assemble()

    def initial_state(self, T_patch: float, eps: float = 1e-9):
        """The state just after the patch temperature jumps to ``T_patch``.

        Our stepper takes the jump inside a step: with the consistent capacity matrix M the
        rows next to the patch see M_fb Δg/Δt, and as Δt -> 0 the free dofs jump by
        −M_ff⁻¹ M_fb Δg.  The same limit here: a backward Euler step of ``eps`` s from the
        current state to the new boundary value (two Newton iterations).
        """
        self.p.T_patch.value = T_patch
        old, U = self.w.copy(), self.w.copy()
        compat.set_bc(U, self.p.bcs, None, 1.0)
        Udot, F, dU = U.duplicate(), U.duplicate(), U.duplicate()
        ksp = PETSc.KSP().create(self.p.mesh.comm)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        for _ in range(2):
            Udot.waxpy(-1.0, old, U)
            Udot.scale(1.0 / eps)
            self.ifunction(None, 0.0, U, Udot, F)
            self.ijacobian(None, 0.0, U, Udot, 1.0 / eps, self.A, self.A)
            ksp.setOperators(self.A)
            ksp.solve(F, dU)
            U.axpy(-1.0, dU)
        for obj in (ksp, old, Udot, F, dU):
            obj.destroy()
        return U

    def tolerances(self, tol: float):
        """Absolute tolerance ``tol`` on the free dofs, 1e30 on the Dirichlet dofs."""
        atol = self.w.duplicate()
        atol.set(_FREE)
        free = self.p.state_blocks(free_only=True)["T"]
        atol.array[free] = tol
        return atol

    def destroy(self):
        for obj in (self.b, self.A):
            obj.destroy()


def _options(prefix: str, extra: dict, settings, tspec):
    opts = PETSc.Options()
    keys = dict(extra, ts_adapt_type="basic", ts_adapt_wnormtype="infinity",
                ts_adapt_dt_min=tspec.dt_min, ts_adapt_dt_max=tspec.dt_max,
                snes_type="newtonls", snes_linesearch_type="basic",
                snes_rtol=settings.rtol, snes_atol=settings.atol_T, snes_max_it=settings.max_it,
                ksp_type="preonly", pc_type="lu", pc_factor_mat_solver_type="mumps")
    for k, v in keys.items():
        opts[prefix + k] = v
    return [prefix + k for k in keys]


def _make_ts(model: ThermalTS, ts_type: str, extra: dict, tol: float, t0: float, t1: float,
             dt0: float, tspec, prefix: str):
    comm = model.p.mesh.comm
    ts = PETSc.TS().create(comm)
    ts.setOptionsPrefix(prefix)
    keys = _options(prefix, extra, model.settings, tspec)
    ts.setType(ts_type)
    if ts_type == "arkimex":
        ts.setARKIMEXFullyImplicit(True)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    ts.setIFunction(model.ifunction, model.b.duplicate())
    ts.setIJacobian(model.ijacobian, model.A)
    ts.setTime(t0)
    ts.setMaxTime(t1)
    ts.setTimeStep(dt0)
    ts.setMaxSteps(10 ** 7)
    ts.setMaxSNESFailures(-1)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setTolerances(rtol=0.0, atol=model.tolerances(tol))
    ts.setFromOptions()
    for k in keys:
        PETSc.Options().delValue(k)
    return ts


def _stage(model, ts_type, extra, tol, t0, t1, T_patch, cfg, out, samples, prefix):
    """One TS solve from ``t0`` to ``t1`` with the patch at ``T_patch``; adds its counts
    to ``out`` and its probe samples to ``samples``."""
    probes = _Probes(model.p, cfg)

    def monitor(ts, step, t, U):
        U.copy(model.w)
        model.w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        samples.append((t, probes()))

    U = model.initial_state(T_patch)
    ts = _make_ts(model, ts_type, extra, tol, t0, t1, cfg.time.dt_initial, cfg.time, prefix)
    ts.setMonitor(monitor)
    wall0 = _time.perf_counter()
    ts.solve(U)
    out.wall += _time.perf_counter() - wall0
    if ts.getConvergedReason() < 0 or abs(ts.getTime() - t1) > 1e-9 * max(1.0, t1):
        raise RuntimeError(f"{out.method}: TS stopped at t = {ts.getTime():g} s "
                           f"(reason {ts.getConvergedReason()})")
    out.steps += ts.getStepNumber()
    out.rejected += ts.getStepRejections()
    out.newton += ts.getSNESIterations()
    out.linear += ts.getKSPIterations()
    out.failures += ts.getSNESFailures()
    U.copy(model.w)
    model.w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
    ts.destroy()
    U.destroy()


def run_ts(cfg, method: str, tol: float, comm=MPI.COMM_WORLD) -> RunResult:
    """PETSc TS (:data:`TS_METHODS` ``method``) on ``cfg`` at atol ``tol`` K, rtol 0,
    restarted at t_press."""
    from ..app.scene import build_problem

    ts_type, extra = TS_METHODS[method]
    problem = build_problem(cfg, comm)
    model = ThermalTS(problem, cfg.solver)
    out = RunResult(method, tol)
    ind = cfg.indenter
    prefix = f"tscmp{abs(hash((method, tol))) % 10 ** 6}_"
    try:
        _stage(model, ts_type, extra, tol, 0.0, ind.t_press, ind.T_press, cfg, out,
               out.stage1, prefix)
        _stage(model, ts_type, extra, tol, ind.t_press, cfg.time.t_end, ind.T_release, cfg,
               out, out.stage2, prefix)
    finally:
        model.destroy()
    out.wall = comm.allreduce(out.wall, op=MPI.MAX)
    return out


def _interp(samples, t):
    """The sampled curves at times ``t`` (linear in time), array (len(t), probes)."""
    ts = np.array([s[0] for s in samples])
    vals = np.array([s[1] for s in samples])
    return np.stack([np.interp(t, ts, vals[:, j]) for j in range(vals.shape[1])], axis=1)


def probe_error(run: RunResult, ref: RunResult, labels) -> tuple[float, str, float]:
    """Largest |probe − reference| (K) over ``run``'s samples, its probe and time.

    Per stage, from the reference's first step after the stage's jump on (the reference
    has no sample between the jump and that step to interpolate from)."""
    worst, where, when = 0.0, "", None
    for mine, theirs in ((run.stage1, ref.stage1), (run.stage2, ref.stage2)):
        t = np.array([s[0] for s in mine])
        keep = t >= theirs[0][0] - 1e-12
        if not keep.any():
            continue
        err = np.abs(np.array([s[1] for s in mine])[keep] - _interp(theirs, t[keep]))
        i, j = np.unravel_index(int(np.argmax(err)), err.shape)
        if err[i, j] > worst:
            worst, where, when = float(err[i, j]), labels[j], float(t[keep][i])
    return worst, where, when


@dataclass
class Plan:
    """What :func:`compare` runs: mesh, times, tolerances, methods, and the reference (our
    BDF2 at ``ref_tol`` K from a first step ``ref_dt0``, steps at most ``ref_dt_max``)."""
    mesh: str = "demo"
    t_press: float = 25.0
    t_end: float = 50.0
    tols: tuple = (1.0, 0.3, 0.1)
    ts_methods: tuple = tuple(TS_METHODS)
    ref_tol: float = 1e-3
    ref_dt0: float = 1e-4
    ref_dt_max: float = 0.01

    @classmethod
    def quick(cls):
        return cls(mesh="tiny", t_press=1.0, t_end=2.0, tols=(0.3,), ts_methods=("TS bdf2",))

    def config(self, **time):
        return scene_config(self.mesh, self.t_press, self.t_end, **time)


def _checks(plan: Plan, ref: RunResult, labels, comm) -> list:
    """The reference against TS BDF2 at the reference's tolerance, and a fixed step of
    ``ref_dt_max`` (our BDF2) against the reference."""
    fixed = run_stepper(plan.config(dt_max=plan.ref_dt_max, dt_initial=plan.ref_dt_max),
                        f"our BDF2, fixed dt {plan.ref_dt_max:g} s", comm)
    fixed.tol = None
    tight = run_ts(plan.config(tol_T=plan.ref_tol), "TS bdf2", plan.ref_tol, comm)
    return [tight.measure(ref, labels), fixed.measure(ref, labels)]


#: Our stepper as it is, and restarted at t_press (run twice: fresh history at the jump).
OURS = {"our BDF2": False, "our BDF2, restarted at t_press": True}


def _one(name, tol, plan, ref, labels, comm):
    try:
        if name in OURS:
            r = run_stepper(plan.config(tol_T=tol), name, comm, restart=OURS[name])
        else:
            r = run_ts(plan.config(tol_T=tol), name, tol, comm)
        r.measure(ref, labels)
    except RuntimeError as exc:  # ConvergenceFailure, or TS stopped early
        r = RunResult(name, tol, error_probe=f"failed: {exc}")
    return r


def compare(plan: Plan, comm=MPI.COMM_WORLD, log=print) -> dict:
    """Every run of ``plan``; returns {"runs", "checks", "reference", ...}."""
    cfg = plan.config()
    labels = probe_labels(cfg)
    ref = run_stepper(plan.config(tol_T=plan.ref_tol, dt_initial=plan.ref_dt0,
                                  dt_min=1e-12,
                                  dt_max=plan.ref_dt_max), "reference", comm)
    log(f"[ts_compare] reference: {ref.steps} steps ({ref.rejected} rejected), "
        f"{ref.wall:.1f} s")
    checks = _checks(plan, ref, labels, comm)
    runs = []
    for tol in plan.tols:
        for name in (*OURS, *plan.ts_methods):
            r = _one(name, tol, plan, ref, labels, comm)
            log(f"[ts_compare] {name} tol {tol:g} K: {r.steps} steps, {r.rejected} rejected, "
                f"{r.newton} Newton, {r.wall:.2f} s, error {fmt(r.error)} K {r.error_probe}")
            runs.append(r)
    return dict(runs=runs, checks=checks, reference=ref, config=cfg, plan=plan,
                dofs=ref_dofs(cfg, comm), ranks=comm.size)


def ref_dofs(cfg, comm) -> int:
    from ..app.scene import build_problem

    return build_problem(cfg, comm).num_dofs()


HEADER = ["method", "tol_T K", "steps", "rejected", "Newton its", "linear its", "wall s",
          "probe error K", "worst probe", "at t s"]


def _pairs(runs, a: str, b: str):
    """[(run a, run b)] at the tolerances where both finished."""
    by = {(r.method, r.tol): r for r in runs if r.error is not None}
    return [(by[(a, tol)], by[(b, tol)]) for (m, tol) in by if m == a and (b, tol) in by]


def _ratios(pairs) -> dict:
    """b/a: attempted steps, Newton iterations, wall time (sums), probe error (median)."""
    def total(k, key):
        return sum(key(p[k]) for p in pairs)
    att = lambda r: r.steps + r.rejected  # noqa: E731
    return dict(steps=total(1, att) / max(total(0, att), 1),
                newton=total(1, lambda r: r.newton) / max(total(0, lambda r: r.newton), 1),
                wall=total(1, lambda r: r.wall) / max(total(0, lambda r: r.wall), 1e-12),
                error=float(np.median([b.error / a.error for a, b in pairs if a.error > 0])))


def _worse(runs) -> bool | None:
    """Whether TS BDF2 measures worse than our BDF2 (scene settings): a larger probe error
    at most tolerances, or more than 1.5 times the wall time; None: not comparable."""
    pairs = _pairs(runs, "our BDF2", "TS bdf2")
    if not pairs:
        return None
    larger = sum(b.error > a.error for a, b in pairs)
    return larger > len(pairs) / 2 or _ratios(pairs)["wall"] > 1.5


def verdict(runs) -> str:
    """What the numbers say about TS BDF2 against our BDF2 (both first steps)."""
    lines = []
    for ours in OURS:
        pairs = _pairs(runs, ours, "TS bdf2")
        if not pairs:
            continue
        r = _ratios(pairs)
        within = sum(b.error <= b.tol for _, b in pairs), sum(a.error <= a.tol for a, _ in pairs)
        lines.append(f"* Against {ours}, summed over the tolerances: TS BDF2 attempted "
                     f"{r['steps']:.2f} times the steps, needed {r['newton']:.2f} times the "
                     f"Newton iterations and {r['wall']:.2f} times the wall time; its probe "
                     f"error is a median {fmt(r['error'])} times as large.  Probe error within "
                     f"tol_T: TS BDF2 at {within[0]} of {len(pairs)} tolerances, {ours} at "
                     f"{within[1]}.")
    return "\n".join(lines) or "Not all runs finished: no comparison."


_CONDITIONS = """\
What TS needs for the coupled problem and for this project's runs: (1) a restart at every
breakpoint where the data jump (a new TS, as here), which also keeps multistep history
from spanning a discontinuity; (2) checkpoints: TSBDF keeps its history inside the TS
object, with no call to save or restore it, so `--resume` would restart TS at first order
from the checkpointed state (a few small steps; a resumed run is then not identical to
an uninterrupted one), while our stepper's history (w_n, w_{n−1}, w_{n−2}, Δt_prev,
Δt_prev2) is part of its checkpoint; (3) the error norm in physical units: a vector atol
(tol_T on ϑ dofs, tol_u on u dofs, 1e30 on Dirichlet rows) with
`-ts_adapt_wnormtype infinity`, both in PETSc 3.18 and 3.22 (petsc4py 3.18 has no
`TS.getAdapt`, so TSAdapt is set through the options database); (4) the mechanics rows
have no rate and are algebraic; the substitution w_n = U − U̇ gives the thermoelastic
heating's rate Grad U̇_u as well (F is linear in u), but the F-bar option's J̄ has no rate
form; (5) the Newton stack (per-field convergence test, fieldsplit, factor reuse) has to be
attached to TS's SNES; here TS refactors at every Jacobian."""


def _restart_text(runs) -> str:
    """What restarting our stepper at t_press does to its probe error, against TS BDF2."""
    pairs = _pairs(runs, "our BDF2, restarted at t_press", "TS bdf2")
    if not pairs:
        return ""
    errs = ", ".join(f"{fmt(a.error)} K" for a, _ in pairs)
    ratio = _ratios(pairs)["error"]
    return (f" Our stepper drops its history at t_press (`time.restart_at_jumps`); a second "
            f"stepper started from the state there gives {errs} at the same tolerances, "
            f"and TS BDF2's probe error is a median {fmt(ratio)} times that.")


def decision(runs) -> str:
    """The engine the numbers favour, and what it needs (a paragraph)."""
    worse = _worse(runs)
    ours = [r for r in runs if r.method == "our BDF2" and r.error is not None]
    when = ", ".join(f"{fmt(r.error_t)} s" for r in ours)
    where = (f" Our BDF2's largest probe error occurs at t = {when} (tol_T "
             f"{', '.join(fmt(r.tol) for r in ours)} K).") if ours else ""
    if worse is None:
        head = "Decision: none; the comparison did not finish."
    elif worse:
        head = ("Decision: the project keeps its own BDF2 stepper for the second-order "
                "scheme: TS BDF2 measured worse at matched tolerances (larger probe error at "
                "most tolerances, or more than 1.5 times the wall time).")
    else:
        head = ("Decision: at matched tolerances PETSc TS (TSBDF order 2 with TSAdapt "
                "basic) measured no worse than our BDF2 stepper (probe error no larger at "
                "most tolerances, wall time at most 1.5 times; the ratios are below).  The "
                "project keeps its own stepper for the coupled scenes because of what TS "
                "would need there (below): a run resumed from a checkpoint must continue "
                "the multistep history exactly, the per-field Newton test and the kept "
                "fieldsplit factors must stay, and the F-bar option has no rate form.  "
                "This comparison stays in the test suite (tests/test_ts_compare.py), so TS "
                "remains a checked alternative.")
    return head + where + _restart_text(runs) + "\n\n" + _CONDITIONS


def _reference_text(res) -> list[str]:
    plan, ref = res["plan"], res["reference"]
    tight, fixed = res["checks"]
    return [
        f"Reference: our BDF2 at tol_T = {plan.ref_tol:g} K from a first step of "
        f"{plan.ref_dt0:g} s, steps at most {plan.ref_dt_max:g} s ({ref.steps} steps, "
        f"{ref.rejected} rejected).  TS BDF2 at the same tolerance differs from it by "
        f"{fmt(tight.error)} K at the probes.  A fixed step of {plan.ref_dt_max:g} s (our "
        f"BDF2, no error control) is off by {fmt(fixed.error)} K, at t = "
        f"{fmt(fixed.error_t)} s ({fixed.error_probe}): the steps right after each jump "
        "must be far smaller than 0.01 s.",
        "",
        "Reference checks:",
        "",
        table(HEADER, [tight.row(), fixed.row()]),
    ]


_METHOD_TEXT = """\
How TS gets the problem: the IFunction F(t, U, U̇) is the problem's own residual with
the BDF2 rate at a2 = 0, a0 = 1 and the history w_n = U − U̇ (so the rate is U̇; in the
thermal-only residual nothing else reads w_n), the IJacobian the problem's own Jacobian
at a0 = σ (TS's shift): ∂F/∂U + σ ∂F/∂U̇.  Dirichlet dofs (patch, bottom) are algebraic
rows U_b − g = 0 with identity Jacobian rows and an absolute tolerance of 1e30, so they
stay out of the error norm.  The error norm is the maximum over the free dofs
(`-ts_adapt_wnormtype infinity`, atol = tol_T in K, rtol = 0), the measure of
`time.tol_T`.  TS is restarted at t_press (a new TS from the state there), so no
multistep history spans the jump.  The state just after each jump is the limit of a
backward Euler step of vanishing size from the state before it: with the consistent
capacity matrix the free dofs next to the patch jump by −M_ff⁻¹ M_fb Δg, as they do
inside our stepper's step across the jump.  TSAdapt basic with its defaults (safety 0.9,
step change clipped to [0.1, 10]), dt within [time.dt_min, time.dt_max]; Newton
(newtonls, rtol 1e-8, atol 1e-11) with LU (MUMPS) refactored at every Jacobian.  Our
stepper runs with the scene's `time` and `solver` settings (safety 0.9, growth ≤ 1.5,
MUMPS factors kept across steps and Newton iterations).  It restarts at t_press
(`time.restart_at_jumps: true`, the default; `TimeStepper(restarts=[t_press])` in
skin_fenicsx/solve/stepping.py): there it drops the BDF2 history and the error estimate's
history, so the first step after the jump is a backward Euler step (under error
control checked by step doubling and no longer than `time.dt_initial`), and BDF2 resumes
once the states since the jump allow it; the Newton predictor alone still extrapolates
across the jump (an initial guess).  "Restarted at t_press": two runs of our stepper,
the second a new stepper from the state at t_press (its step-size history dropped as
well), a check on that restart.

Columns: accepted steps; steps rejected by the error estimate; Newton and linear
iterations (all attempts); wall time of the time loop alone (forms compiled before,
slowest rank); probe error: the largest |ϑ − ϑ_ref| over the four probes of line A-B
(layer centres) at the method's own step times from the reference's first step after
each jump on, against the reference interpolated linearly in time.
"""


def report_text(res: dict, command: str) -> str:
    """docs/time_integration.md."""
    plan, cfg = res["plan"], res["config"]
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    C = 273.15
    body = [
        "# Time integration: our BDF2 stepper and PETSc TS",
        "",
        "<!-- generated by scripts/ts_compare.py -->",
        "",
        f"Scene: {cfg.source} (thermal only: conduction, perfusion, metabolism, Newton "
        f"cooling), {res['dofs']} dofs, {res['ranks']} rank(s), t = 0..{plan.t_end:g} s; "
        f"patch at {cfg.indenter.T_press - C:g} °C from t = 0, {cfg.indenter.T_release - C:g}"
        f" °C from t = {plan.t_press:g} s; dt_max = {cfg.time.dt_max:g} s, first step "
        f"{cfg.time.dt_initial:g} s unless the method name says otherwise.",
        "",
        *_reference_text(res),
        "",
        "At matched tolerances:",
        "",
        table(HEADER, [r.row() for r in res["runs"]]),
        "",
        _METHOD_TEXT,
        "## What the numbers say",
        "",
        verdict(res["runs"]),
        "",
        decision(res["runs"]),
        "",
        f"Command: `{command}`  ",
        f"Machine load (1, 5, 15 min averages, at the end of the runs): {load} on "
        f"{os.cpu_count()} cores  ",
        f"Code: {report.revision()}  ",
        f"Stack: {report.stack_line()}",
        "",
    ]
    return "\n".join(body)
