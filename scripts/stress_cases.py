#!/usr/bin/env python3
"""Hard cases of the skin model: does the solver stay stable, and where does it stop?

Runs the scene of ``configs/demo.yaml`` (the paper's indenter scene on the project's
coarse graded hexahedral mesh) pushed to extremes, and two focused studies, and writes
``docs/stability.md`` (results also in ``docs/stability.json``):

* ``cases``: Poisson's ratio 0.48 ... 0.4999 (standard and F-bar), indentation 3/4/5 mm,
  one 25 s step per stage, the 90 °C shock with 2.5 s steps (consistent and lumped
  capacity), stiffness contrast 1e6, the patch temperature dropping to 37 °C at 25 s.
  Per case: converged or where it stopped, cutbacks, min J over all quadrature points
  of the accepted steps, min/max ϑ against the bounds the data imply (see
  :func:`temperature_bounds` and :class:`Monitor`), and the largest distance of the four
  probe curves from a reference run of the same case with Δt/4.
* ``locking``: a punch pressed into one block of one material (mechanics only) at
  ν = 0.3, 0.49, 0.4999, standard and F-bar, hexahedra and tetrahedra, on refined
  meshes; the punch force against a fine-mesh F-bar reference.
* ``shock``: the 90 °C shock without indentation, cooled towards 37 °C so that the data
  bound ϑ to [37, 90] °C; the undershoot below 37 °C with consistent and with lumped
  capacity, for several Δt, on hexahedra and tetrahedra.

Usage (one FEniCSx process; the full run takes about an hour on one core):
    .venv/bin/python scripts/stress_cases.py                  # all sections
    .venv/bin/python scripts/stress_cases.py --sections shock  # one section, others kept
    .venv/bin/python scripts/stress_cases.py --quick          # tiny meshes, plumbing only
Sections not run keep their results from docs/stability.json; the report is re-rendered
from that file each time.  ``--quick`` writes to /tmp unless --output is given.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx import compat  # noqa: E402
from skin_fenicsx.config import KELVIN, config_from_dict  # noqa: E402
from skin_fenicsx.observers import Observer  # noqa: E402
from skin_fenicsx.points import PointEvaluator  # noqa: E402

DEMO = ROOT / "configs" / "demo.yaml"
DOC = ROOT / "docs" / "stability.md"
DATA = ROOT / "docs" / "stability.json"


# ------------------------------------------------------------------ the scenes
def base_scene(quick: bool = False) -> dict:
    """The demo scene as a plain dict (°C), a smaller mesh with ``quick``."""
    data = yaml.safe_load(DEMO.read_text())
    data["output"] = {"fields_at": [25.0, 50.0]}
    if quick:
        data["mesh"]["outer_cells"] = 3
    return data


def _set(data, **sections):
    out = copy.deepcopy(data)
    for sec, changes in sections.items():
        if isinstance(changes, dict):
            out.setdefault(sec, {})
            out[sec] = {**(out[sec] or {}), **changes}
        else:
            out[sec] = changes
    return out


def _all_layers(data, **changes):
    out = copy.deepcopy(data)
    out["layers"] = [{**layer, **changes} for layer in out["layers"]]
    return out


def _layer(data, name, **changes):
    out = copy.deepcopy(data)
    out["layers"] = [{**layer, **changes} if layer["name"] == name else layer
                     for layer in out["layers"]]
    return out


#: (key, title, function of the base scene dict, fast enough for the tests)
CASES = [
    ("nu0.48", "ν = 0.48 (the paper's value)", lambda d: d, False),
    ("nu0.49", "ν = 0.49", lambda d: _all_layers(d, nu=0.49), False),
    ("nu0.499", "ν = 0.499", lambda d: _all_layers(d, nu=0.499), False),
    ("nu0.4999", "ν = 0.4999", lambda d: _all_layers(d, nu=0.4999), False),
    ("nu0.4999-fbar", "ν = 0.4999, F-bar",
     lambda d: _set(_all_layers(d, nu=0.4999), physics={"volumetric": "fbar"}), False),
    ("nu0.48-fbar", "ν = 0.48, F-bar", lambda d: _set(d, physics={"volumetric": "fbar"}),
     False),
    ("depth4", "indentation 4 mm", lambda d: _set(d, indenter={"depth": 4.0}), False),
    ("depth5", "indentation 5 mm", lambda d: _set(d, indenter={"depth": 5.0}), False),
    ("depth5-fbar", "indentation 5 mm, F-bar",
     lambda d: _set(d, indenter={"depth": 5.0}, physics={"volumetric": "fbar"}), False),
    ("dt25", "one 25 s step per stage",
     lambda d: _set(d, time={"dt_max": 25.0, "dt_initial": 25.0}), True),
    ("shock-dt2.5", "90 °C shock on the 0.02 mm SC, Δt = 2.5 s",
     lambda d: _set(d, time={"dt_max": 2.5, "dt_initial": 2.5}), True),
    ("shock-dt2.5-lumped", "90 °C shock, Δt = 2.5 s, lumped capacity",
     lambda d: _set(d, time={"dt_max": 2.5, "dt_initial": 2.5},
                    physics={"lumped_capacity": True}), True),
    ("contrast1e6", "stiffness contrast 1e6 (fat E = SC E / 1e6)",
     lambda d: _layer(d, "subcutaneous_fat", E=1998.0 / 1e6), False),
    ("drop37", "patch drops 90 -> 37 °C at 25 s, no indentation, ϑ_ext = 37 °C",
     lambda d: _set(d, indenter={"depth": 0.0}, surface={"T_ext": 37.0}), False),
    ("drop37-lumped", "as drop37, lumped capacity",
     lambda d: _set(d, indenter={"depth": 0.0}, surface={"T_ext": 37.0},
                    physics={"lumped_capacity": True}), False),
]


def case_scene(key: str, quick: bool = False) -> dict:
    for k, _, make, _ in CASES:
        if k == key:
            return make(base_scene(quick))
    raise KeyError(key)


def reference_scene(data: dict, factor: int = 4) -> dict:
    """The same scene with ``factor`` times smaller time steps (and no larger than 0.5 s)."""
    t = dict(data.get("time") or {})
    dt = min(float(t.get("dt_max", 0.5)), 0.5) / factor
    return _set(data, time={"dt_max": dt, "dt_initial": dt})


# ------------------------------------------------------------- the monitor
def temperature_bounds(cfg) -> tuple[float, float]:
    """(coldest, hottest) value of the temperature data of ``cfg`` (K).

    Initial value, Dirichlet values (bottom ϑ_core, the patch temperatures of the stages
    that occur), the arterial temperature of perfusion and the ambient temperature of
    Newton cooling.  Conduction, perfusion and cooling only average between these; only
    the heating terms (:class:`Monitor`) can carry ϑ outside the range.
    """
    vals = [cfg.T_initial]
    b, ph, ind = cfg.boundary, cfg.physics, cfg.indenter
    if b.bottom_temperature == "core":
        vals.append(cfg.T_core)
    if b.top != "none":
        vals.append(ind.T_press)
        if cfg.time.t_end > ind.t_press:
            vals.append(ind.T_release)
    if ph.perfusion:
        vals.append(cfg.blood.T_art)
    if b.cooling and b.top != "whole":
        vals.append(cfg.surface.T_ext)
    return min(vals), max(vals)


class Monitor(Observer):
    """Per accepted step: ϑ extremes, probes, and what the heating terms allow.

    The energy balance c_F ϑ̇ = −Div Q + Q_src − H_e has, besides conduction, perfusion
    and cooling (which only pull ϑ towards data values), the source
    s = J q_met − H_e (per reference volume).  By the comparison principle
    ϑ ≤ ϑ_hot + ∫ max_x (s⁺/c_F) dt and ϑ ≥ ϑ_cold − ∫ max_x (s⁻/c_F) dt, with the maxima
    over the quadrature points of the mesh: these are the bounds the data imply.  The
    source is evaluated after each converged Newton solve, before the step is committed
    (Ḟ needs the previous state).
    """

    def __init__(self, problem, cfg):
        from dolfinx import fem


        self.problem, self.cfg = problem, cfg
        self.comm = problem.mesh.comm
        mesh = problem.mesh
        self.n_cells = mesh.topology.index_map(mesh.topology.dim).size_local
        self.cold, self.hot = temperature_bounds(cfg)
        terms = problem.diagnostics.get("heating", {})
        self.expr = None
        if terms and cfg.physics.temperature:
            pts = compat.quadrature_points(compat.cell_name(mesh),
                                           cfg.solver.quadrature_degree)
            self.expr = fem.Expression(sum(terms.values()) / problem.material.c_F, pts)
        self.pending = (0.0, 0.0)
        self.allow_hot = self.allow_cold = 0.0
        pts = np.array([[0.0, 0.0, cfg.thickness - d] for d in cfg.probe_depths])
        self.probes = PointEvaluator(mesh, pts, "probe points") \
            if cfg.physics.temperature else None
        self.rows = []  # t, dt, Tmin, Tmax, allow_cold, allow_hot, probes...
        self.coldest = (math.inf, None)  # (ϑ, reference point (x, y, depth)) over the run
        self._x = None
        self.record(0.0, 0.0)  # the initial state

    def rates(self):
        """max over the mesh of s⁺/c_F and s⁻/c_F (K/s) at the current iterate."""
        if self.expr is None:
            return 0.0, 0.0
        vals = compat.expression_eval(self.expr, self.problem.mesh,
                                      np.arange(self.n_cells, dtype=np.int32))
        hi = float(np.max(vals)) if vals.size else 0.0
        lo = float(np.min(vals)) if vals.size else 0.0
        hi = self.comm.allreduce(max(hi, 0.0), op=MPI.MAX)
        lo = self.comm.allreduce(max(-lo, 0.0), op=MPI.MAX)
        return hi, lo

    def after_solve(self, res):
        if res.converged:
            self.pending = self.rates()

    def on_step(self, rec):
        hi, lo = self.pending
        self.allow_hot += rec.dt * hi
        self.allow_cold += rec.dt * lo
        self.record(rec.t, rec.dt)

    def record(self, t, dt):
        T = self.problem.temperature()
        if T is None:
            self.rows.append([t, dt])
            return
        n = T.function_space.dofmap.index_map.size_local
        arr = T.x.array[:n]
        tmin = self.comm.allreduce(float(arr.min()) if n else math.inf, op=MPI.MIN)
        if tmin < self.coldest[0]:
            if self._x is None:
                self._x = T.function_space.tabulate_dof_coordinates()[:n]
            i = int(np.argmin(arr)) if n else -1
            mine = (float(arr[i]), self._x[i].tolist()) if n else (math.inf, None)
            val, x = min(self.comm.allgather(mine), key=lambda v: v[0])
            self.coldest = (val, [x[0], x[1], self.cfg.thickness - x[2]])
        tmax = self.comm.allreduce(float(arr.max()) if n else -math.inf, op=MPI.MAX)
        probes = self.probes(T)[:, 0] - self.cfg.T_core
        self.rows.append([t, dt, tmin, tmax, self.allow_cold, self.allow_hot,
                          *map(float, probes)])


class _Hook(Observer):
    def __init__(self, fn):
        self.on_step = fn


def run_case(data: dict, comm=MPI.COMM_WORLD, log=None) -> dict:
    """Run one scene dict through the real solver path; never raises on non-convergence."""
    from skin_fenicsx.scene import build_problem, build_solvers
    from skin_fenicsx.stepping import ConvergenceFailure

    cfg = config_from_dict(data)
    wall0 = time.perf_counter()
    problem = build_problem(cfg, comm)
    newton, stepper = build_solvers(problem, cfg, comm)
    mon = Monitor(problem, cfg)
    stats = dict(steps=0, newton=0, cutbacks=0, min_J=math.inf, t=0.0)

    def on_step(rec):
        stats["steps"] += 1
        stats["newton"] += rec.newton
        stats["cutbacks"] += rec.cutbacks
        stats["t"] = rec.t
        if rec.min_J is not None:
            stats["min_J"] = min(stats["min_J"], rec.min_J)
        if log:
            log(f"    t={rec.t:7.3f} dt={rec.dt:.4g} newton={rec.newton} cut={rec.cutbacks}")

    status, message = "converged", ""
    try:
        stepper.run(0.0, cfg.time.dt_initial, observers=[mon, _Hook(on_step)])
    except ConvergenceFailure as exc:
        status, message = "failed", str(exc)
        stats["cutbacks"] += exc.cutbacks or 0  # cutbacks made in the failed step
    finally:
        newton.destroy()
    rows = np.array(mon.rows) if mon.rows else np.zeros((0, 2))
    out = dict(status=status, message=message, t_final=stats["t"], steps=stats["steps"],
               newton=stats["newton"], cutbacks=stats["cutbacks"],
               min_J=None if not math.isfinite(stats["min_J"]) else stats["min_J"],
               dofs=problem.num_dofs(), cells=problem.geometry.num_cells(),
               wall=time.perf_counter() - wall0, cold_K=mon.cold, hot_K=mon.hot,
               probe_labels=[layer.name for layer in cfg.layers]
               if cfg.output.probe_depths is None else [f"{d:g}" for d in cfg.probe_depths],
               rows=rows.tolist())
    if rows.shape[1] > 2:
        t, tmin, tmax, a_cold, a_hot = rows[:, 0], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5]
        i_min, i_max = int(np.argmin(tmin)), int(np.argmax(tmax))
        below = (mon.cold - a_cold) - tmin  # > 0: colder than the data allow
        above = tmax - (mon.hot + a_hot)
        late = t > cfg.indenter.t_press + 1e-9  # stage II: after the patch temperature drop
        if late.any():
            out.update(T_min_II_C=float(tmin[late].min() - KELVIN),
                       t_T_min_II=float(t[late][int(np.argmin(tmin[late]))]),
                       T_max_II_C=float(tmax[late].max() - KELVIN))
        out.update(T_min_C=float(tmin[i_min] - KELVIN), t_T_min=float(t[i_min]),
                   T_max_C=float(tmax[i_max] - KELVIN), t_T_max=float(t[i_max]),
                   allow_cold_K=float(a_cold[-1]), allow_hot_K=float(a_hot[-1]),
                   below_data_K=float(max(0.0, mon.cold - tmin.min())),
                   above_data_K=float(max(0.0, tmax.max() - mon.hot)),
                   violation_cold_K=float(max(0.0, below.max())),
                   violation_hot_K=float(max(0.0, above.max())),
                   T_min_at=mon.coldest[1])
    return out


def probe_distance(case: dict, ref: dict) -> dict | None:
    """Largest |Δ(ϑ − ϑ_core)| of the probe curves against the reference, K.

    At each output time of the case the reference curve is taken at the same time
    (linear interpolation between its steps; the times coincide where the case did not
    cut back).  Only the time window both reached is compared.
    """
    a, b = np.array(case["rows"]), np.array(ref["rows"])
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] <= 6 or len(a) == 0 or len(b) == 0:
        return None
    t_end = min(a[-1, 0], b[-1, 0])
    sel = a[:, 0] <= t_end + 1e-9
    worst, where = 0.0, (None, None)
    for j in range(a.shape[1] - 6):
        d = np.abs(a[sel, 6 + j] - np.interp(a[sel, 0], b[:, 0], b[:, 6 + j]))
        if d.size and d.max() > worst:
            worst, where = float(d.max()), (j, float(a[sel, 0][int(np.argmax(d))]))
    peak = float(np.max(np.abs(b[:, 6:]))) if b.size else 0.0
    return dict(max_K=worst, probe=None if where[0] is None else case["probe_labels"][where[0]],
                at_t=where[1], t_compared=float(t_end), ref_peak_K=peak)


# ------------------------------------------------------------ locking study
def punch_scene(nu: float, volumetric: str, k: int, cell: str = "hexahedron") -> dict:
    """One 1 mm layer (E = 1 N/mm²), 2 × 2 mm quarter block, a 1 × 1 mm punch pressed
    0.15 mm in two steps; confined sides, fixed bottom, mechanics only.  ``k`` scales the
    mesh: 2k cells through the layer and across the punch, 3k outside it."""
    layer = dict(name="tissue", thickness=1.0, cells=2 * k, E=1.0, nu=nu, rho=1e-6, k0=0.2,
                 c=3e6, omega_b=0.0, q_met=0.0, alpha=0.0)
    return dict(name="punch", layers=[layer],
                mesh=dict(cell_type=cell, length=2.0, width=2.0, patch_cells=2 * k,
                          outer_cells=3 * k),
                indenter=dict(half_width=0.5, depth=0.15, t_press=1.0, t_release=2.0),
                boundary=dict(top="patch", lateral="confined", bottom="fixed"),
                physics=dict(temperature=False, volumetric=volumetric),
                time=dict(t_end=1.0, dt_max=0.5), output=dict(fields_at=[1.0]))


def punch_force(data: dict, comm=MPI.COMM_WORLD) -> dict:
    """Solve a :func:`punch_scene`; the force on the punch (N, positive = compressive)."""
    from dolfinx import fem
    from petsc4py import PETSc

    from skin_fenicsx.scene import build_problem
    from skin_fenicsx.solver import NewtonSolver
    from skin_fenicsx.stepping import TimeStepper
    from skin_fenicsx.verification import dirichlet_reaction

    cfg = config_from_dict(data)
    t0 = time.perf_counter()
    problem = build_problem(cfg, comm)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver, comm)
    TimeStepper(problem, newton, cfg.time, breakpoints=[cfg.time.t_end],
                quadrature_degree=cfg.solver.quadrature_degree).run(0.0, cfg.time.dt_initial)
    newton.destroy()
    dofs, sub = problem._dofs(problem.fields.u_space, 2, "patch")
    bc = fem.dirichletbc(PETSc.ScalarType(0.0), dofs, sub)
    force = -dirichlet_reaction(problem.residual, [bc], comm)
    return dict(force=force, dofs=problem.num_dofs(), wall=time.perf_counter() - t0)


LOCK_NU = (0.3, 0.49, 0.4999)
LOCK_LEVELS = {"hexahedron": (1, 2, 4), "tetrahedron": (1, 2, 3)}
LOCK_REFERENCE = ("hexahedron", "fbar", 6)


def run_locking(quick=False, log=print) -> dict:
    levels = {c: l[:2] for c, l in LOCK_LEVELS.items()} if quick else LOCK_LEVELS
    ref_cell, ref_vol, ref_k = ("hexahedron", "fbar", 3) if quick else LOCK_REFERENCE
    out = dict(reference=dict(cell=ref_cell, volumetric=ref_vol, k=ref_k), rows=[])
    refs = {}
    for nu in LOCK_NU:
        r = punch_force(punch_scene(nu, ref_vol, ref_k, ref_cell))
        refs[nu] = r
        log(f"  reference nu={nu}: F = {r['force']:.6g} N ({r['dofs']} dofs, {r['wall']:.0f} s)")
    out["reference"]["force"] = {str(nu): refs[nu]["force"] for nu in LOCK_NU}
    out["reference"]["dofs"] = refs[LOCK_NU[0]]["dofs"]
    for cell, ks in levels.items():
        for nu in LOCK_NU:
            for vol in ("standard", "fbar"):
                for k in ks:
                    r = punch_force(punch_scene(nu, vol, k, cell))
                    err = r["force"] / refs[nu]["force"] - 1.0
                    out["rows"].append(dict(cell=cell, nu=nu, volumetric=vol, k=k,
                                            dofs=r["dofs"], force=r["force"], rel_error=err))
                    log(f"  {cell} nu={nu} {vol} k={k}: F = {r['force']:.6g} N, "
                        f"error {100 * err:+.1f} %")
    return out


# ------------------------------------------------------ maximum principle study
def shock_scene(lumped: bool, dt: float, cell: str = "hexahedron", quick: bool = False,
                t_end: float = 5.0, mechanics: bool = False) -> dict:
    """The 90 °C patch on the unindented demo block, cooled towards 37 °C (ϑ_ext = 37),
    so that every temperature datum is 37 or 90 °C; ``t_end`` within stage I.  Heat
    conduction only (rigid conductor) unless ``mechanics``: then the full coupled model,
    whose thermoelastic cooling of the expanding heated layers widens the bounds."""
    data = base_scene(quick)
    data = _set(data, indenter={"depth": 0.0}, surface={"T_ext": 37.0},
                physics={"lumped_capacity": lumped, "mechanics": mechanics},
                mesh={"cell_type": cell},
                time={"t_end": t_end, "dt_max": dt, "dt_initial": dt, "growth": 1.0},
                output={"fields_at": [t_end]})
    return data


SHOCK_DT = (0.05, 0.5, 2.5)


def mmatrix_check(data: dict, comm=MPI.COMM_WORLD) -> dict:
    """Sign structure of the Newton matrix of a heat-only scene (at its Δt).

    Backward Euler keeps the discrete maximum principle if this matrix is an M-matrix:
    positive diagonal, no positive off-diagonal entry (and diagonal dominance).  Returns
    the largest positive off-diagonal entry relative to its row's diagonal, where it is
    (the row's node: x, y, depth in mm), and how many rows have one above 1e-12 of it.
    Assembled without boundary conditions: a positive entry in the column of a Dirichlet
    node (the patch) is exactly what pulls its neighbour away from the data.
    """
    from dolfinx import fem
    import dolfinx.fem.petsc as fem_petsc

    from skin_fenicsx.scene import build_problem

    cfg = config_from_dict(data)
    problem = build_problem(cfg, comm)
    problem.set_time(cfg.time.dt_initial, cfg.time.dt_initial)
    A = fem_petsc.assemble_matrix(fem.form(problem.jacobian))
    A.assemble()
    indptr, cols, vals = A.getValuesCSR()
    r0 = A.getOwnershipRange()[0]
    x = problem.W.tabulate_dof_coordinates()
    worst, where, count = 0.0, None, 0
    for i in range(len(indptr) - 1):
        c, v = cols[indptr[i]:indptr[i + 1]], vals[indptr[i]:indptr[i + 1]]
        d = v[c == r0 + i]
        off = v[c != r0 + i]
        if not d.size or not off.size:
            continue
        ratio = float(off.max() / d[0])
        if ratio > 1e-12:
            count += 1
        if ratio > worst:
            worst, where = ratio, [float(x[i, 0]), float(x[i, 1]), cfg.thickness - float(x[i, 2])]
    A.destroy()
    best = max(comm.allgather((worst, where)), key=lambda t: t[0])
    return dict(max_ratio=best[0], at=best[1], rows=comm.allreduce(count, op=MPI.SUM),
                n=problem.num_dofs())


def run_shock(quick=False, log=print, t_end: float = 5.0) -> dict:
    rows = []
    runs = [(cell, dt, lumped, False) for cell in ("hexahedron", "tetrahedron")
            for dt in SHOCK_DT for lumped in (False, True)]
    runs += [(cell, 0.5, lumped, True) for cell in ("hexahedron", "tetrahedron")
             for lumped in (False, True)]
    for cell, dt, lumped, mech in runs:
        r = run_case(shock_scene(lumped, dt, cell, quick, t_end, mech))
        rows.append(dict(cell=cell, dt=dt, lumped=lumped, mechanics=mech,
                         status=r["status"], T_min_at=r.get("T_min_at"),
                         dofs=r["dofs"], T_min_C=r.get("T_min_C"),
                         t_T_min=r.get("t_T_min"), T_max_C=r.get("T_max_C"),
                         allow_cold_K=r.get("allow_cold_K"),
                         allow_hot_K=r.get("allow_hot_K"),
                         violation_cold_K=r.get("violation_cold_K"),
                         violation_hot_K=r.get("violation_hot_K")))
        log(f"  {cell} dt={dt} lumped={lumped} mechanics={mech}: min "
            f"{r.get('T_min_C'):.3f} °C at t = {r.get('t_T_min')}, "
            f"{r.get('T_min_at')}, violation {r.get('violation_cold_K'):.3g} K")
    mm = []
    for cell in ("hexahedron", "tetrahedron"):
        for lumped in (False, True):
            r = mmatrix_check(shock_scene(lumped, 0.5, cell, quick, t_end))
            mm.append(dict(cell=cell, lumped=lumped, **r))
            log(f"  M-matrix check {cell} lumped={lumped}: {r}")
    return dict(rows=rows, t_end=t_end, mmatrix=mm)


# ------------------------------------------------------------------- cases
def run_cases(keys, quick=False, log=print, save=None) -> dict:
    out = {}
    for key, title, make, _ in CASES:
        if keys and key not in keys:
            continue
        data = make(base_scene(quick))
        log(f"  case {key}: {title}")
        r = run_case(data)
        ref = run_case(reference_scene(data))
        r["title"] = title
        r["reference"] = dict(status=ref["status"], steps=ref["steps"],
                              t_final=ref["t_final"], message=ref["message"])
        r["probe_error"] = probe_distance(r, ref)
        r.pop("rows")
        out[key] = r
        if save is not None:
            save(key, r)
        log(f"    {r['status']} {r['message']} steps={r['steps']} cut={r['cutbacks']} "
            f"minJ={r['min_J']} T=[{r.get('T_min_C')}, {r.get('T_max_C')}] "
            f"probe err={r['probe_error']} ({r['wall']:.0f} s)")
    return out


# ------------------------------------------------------------------ report
def _xyz(p):
    return "({:.2f}, {:.2f}, {:.2f})".format(*(round(v, 6) + 0.0 for v in p))


def _f(x, fmt="{:.3g}", none="—"):
    return none if x is None else fmt.format(x)


def render(results: dict, command: str) -> str:
    meta = results.get("meta", {})
    L = ["# Stability of the solver in hard cases", "",
         "Made by `scripts/stress_cases.py` (the numbers below are its output in "
         "`docs/stability.json`; each command re-renders the whole page, and a later "
         "command replaces the rows of the sections and cases it names). Commands, in "
         "the order they were run:", "", "```", command, "```", "",
         "Stack: " + ", ".join(f"{k} {v}" for k, v in meta.get("versions", {}).items())
         + f"; {meta.get('ranks', 1)} rank(s); one core shared with other jobs (wall times "
         f"are indicative only); written {meta.get('date', '?')}.", ""]
    L += findings(results)
    L += ["## What the solver does when a step is hard", "",
          "`solver.TimeStepper` runs backward Euler with steps of at most `time.dt_max` that "
          "land on the stage breakpoints. A step is rejected, the state restored to the last "
          "accepted one and Δt halved when Newton fails (any negative SNES reason: maximum "
          "iterations, line-search failure, a NaN or Inf residual — e.g. ln J of an inverted "
          "quadrature point gives `DIVERGED_FNORM_NAN` — or a PETSc error inside the solve, "
          "which `NewtonSolver` turns into `DIVERGED_FUNCTION_DOMAIN`), or when the converged "
          "state has J ≤ 0 at a quadrature point. After an easy step (at most "
          "`time.easy_newton` Newton iterations, no cutback) Δt grows by `time.growth`, up to "
          "`dt_max`. A step may be cut back `time.max_cutbacks` times and Δt may not fall "
          "below `time.dt_min`; then the run stops with `ConvergenceFailure`, whose message "
          "names the step, the time it started from, Δt, the number of cutbacks, which limit "
          "was reached and the last reason. `skin-fenicsx run` writes `summary.json` with "
          "status `failed` and that message, keeps `probes.csv`, the XDMF fields and a "
          "checkpoint of the last accepted step, and exits with status 3. "
          "`tests/test_stability.py` checks each of these.", ""]
    cases = results.get("cases")
    if cases:
        m = next(iter(cases.values()))
        L += ["## Hard cases", "",
              f"Scene: `configs/demo.yaml` (the paper's indenter scene: stage I presses 3 mm "
              f"in 25 s with the patch at 90 °C, stage II releases it with the patch at 37 °C; "
              f"{m['cells']} Q1 hexahedra; Δt ≤ 0.5 s unless stated), changed as the first "
              "column says. *Cutbacks*: rejected attempts over the run. *min J*: over the "
              "quadrature points of all accepted steps. *ϑ min / max*: over all nodes and "
              "accepted steps. *Data*: the coldest and hottest temperature datum (initial "
              "value, patch, bottom, arterial, ambient). *Beyond data*: how far ϑ went below "
              "the coldest / above the hottest datum. *Allowance*: how far the heating terms "
              "could carry it beyond, ∫ max_x(s⁻/c_F) dt and ∫ max_x(s⁺/c_F) dt with "
              "s = J q_met − H_e, the only source that conduction, perfusion and cooling "
              "cannot produce (a rigorous but loose bound: the maximum is over the whole "
              "mesh; see `Monitor` in the script). *Violation*: the largest excess, over the "
              "steps, beyond the data widened by the allowance accumulated up to that step, "
              "i.e. what no term of the model explains. *Probe error*: the largest "
              "difference of the four probe curves ϑ − ϑ_core (layer centres on the line "
              "A–B) from the same case run with Δt/4 (≤ 0.125 s), over the time both runs "
              "reached.", "",
              "| case | result | steps | cutbacks | min J | ϑ min °C (t s) | ϑ max °C | "
              "data °C | beyond data K (below / above) | allowance K (cold / hot) | "
              "violation K | probe error K (probe, t s) | wall s |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        order = [k for k, *_ in CASES if k in cases] + [k for k in cases if
                                                          k not in {c[0] for c in CASES}]
        for key in order:
            r = cases[key]
            res = "converged" if r["status"] == "converged" else \
                f"**stopped at t = {r['t_final']:.4g} s**"
            bounds = beyond = allow = "—"
            if r.get("T_min_C") is not None:
                bounds = f"[{r['cold_K'] - KELVIN:.0f}, {r['hot_K'] - KELVIN:.0f}]"
                beyond = f"{r['below_data_K']:.3g} / {r['above_data_K']:.3g}"
                allow = f"{r['allow_cold_K']:.2g} / {r['allow_hot_K']:.2g}"
            viol = "—" if r.get("violation_cold_K") is None else \
                f"{max(r['violation_cold_K'], r['violation_hot_K']):.3g}"
            pe = r.get("probe_error")
            pes = "—" if pe is None or pe["probe"] is None else \
                f"{pe['max_K']:.3g} ({pe['probe']}, {pe['at_t']:.3g})"
            if r["reference"]["status"] != "converged":
                pes += f"; reference stopped at {r['reference']['t_final']:.4g} s"
            L.append(f"| {r['title']} | {res} | {r['steps']} | {r['cutbacks']} | "
                     f"{_f(r['min_J'], '{:.4g}')} | {_f(r.get('T_min_C'), '{:.2f}')} "
                     f"({_f(r.get('t_T_min'), '{:.3g}')}) | {_f(r.get('T_max_C'), '{:.2f}')} | "
                     f"{bounds} | {beyond} | {allow} | {viol} | {pes} | {r['wall']:.0f} |")
        stopped = [(k, r) for k, r in cases.items() if r["status"] != "converged"]
        if stopped:
            L += ["", "Runs that stopped, with the solver's message:", ""]
            for k, r in stopped:
                L.append(f"- {r['title']}: `{r['message']}`")
        late = [k for k in order if cases[k].get("T_min_II_C") is not None]
        if late:
            L += ["", "Stage II alone (t > 25 s, after the patch temperature drops to 37 °C):",
                  "", "| case | ϑ min °C (t s) | ϑ max °C | data °C |", "|---|---|---|---|"]
            for k in late:
                r = cases[k]
                L.append(f"| {r['title']} | {r['T_min_II_C']:.3f} ({r['t_T_min_II']:.3g}) | "
                         f"{r['T_max_II_C']:.2f} | [{r['cold_K'] - KELVIN:.0f}, "
                         f"{r['hot_K'] - KELVIN:.0f}] |")
        L += [""]
    lock = results.get("locking")
    if lock:
        ref = lock["reference"]
        L += ["## Volumetric locking: standard against F-bar", "",
              "One layer (E = 1 N/mm²) of 1 mm, a 2 × 2 mm quarter block, a rigid "
              "1 × 1 mm punch (quarter) pressed 0.15 mm, sides confined, bottom fixed, "
              "mechanics only (`punch_scene` in the script). Mesh level k: 2k cells "
              "through the layer and across the punch, 3k beside it. Reference: "
              f"`volumetric: fbar` on {ref['cell']} level k = {ref['k']} "
              f"({ref['dofs']} dofs); punch force F in N, error relative to the reference.",
              "", "| cell | ν | reference F | formulation | " +
              " | ".join(f"k = {k}" for k in (1, 2, 3, 4)) + " |",
              "|---|---|---|---|---|---|---|---|"]
        for cell in ("hexahedron", "tetrahedron"):
            for nu in LOCK_NU:
                for vol in ("standard", "fbar"):
                    rows = {r["k"]: r for r in lock["rows"] if r["cell"] == cell and
                            r["nu"] == nu and r["volumetric"] == vol}
                    if not rows:
                        continue
                    cells = [f"{rows[k]['force']:.4g} ({100 * rows[k]['rel_error']:+.0f} %)"
                             if k in rows else "" for k in (1, 2, 3, 4)]
                    L.append(f"| {cell} | {nu} | {ref['force'][str(nu)]:.4g} | {vol} | " +
                             " | ".join(cells) + " |")
        L += [""]
    shock = results.get("shock")
    if shock:
        L += ["## Thermal shock: consistent against lumped capacity", "",
              "The 90 °C patch on the unindented demo block, heat conduction only (rigid "
              "conductor, `physics.mechanics: false`) or the full coupled model, "
              f"0 ≤ t ≤ {shock['t_end']:g} s with constant Δt, Newton cooling towards "
              "ϑ_ext = 37 °C instead of 25 °C so that every temperature datum is 37 or 90 °C: "
              "any ϑ below 37 °C minus the heating allowance is a violation of the maximum "
              "principle (heat only: the allowance is zero but for q_met, 1e-4 K/s). "
              "Hexahedra: the demo mesh; tetrahedra: the same block and layers (gmsh, "
              "prisms split into tetrahedra).", "",
              "| model | cell | Δt s | capacity | ϑ min °C (t s) | where (x, y, depth) mm | "
              "ϑ max °C | cold allowance K | violation below K | violation above K |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for r in shock["rows"]:
            at = r.get("T_min_at")
            where = "—" if at is None else _xyz(at)
            L.append(f"| {'coupled' if r.get('mechanics') else 'heat only'} | {r['cell']} | "
                     f"{r['dt']:g} | {'lumped' if r['lumped'] else 'consistent'}"
                     f" | {_f(r['T_min_C'], '{:.3f}')} ({_f(r['t_T_min'], '{:.3g}')}) | {where} | "
                     f"{_f(r['T_max_C'], '{:.3f}')} | {_f(r['allow_cold_K'], '{:.2g}')} | "
                     f"{_f(r['violation_cold_K'], '{:.3g}')} | "
                     f"{_f(r['violation_hot_K'], '{:.3g}')} |")
        L += [""]
        if shock.get("mmatrix"):
            L += ["Why: the Newton matrix of the heat-only scene at Δt = 0.5 s (capacity/Δt + "
                  "conduction + perfusion, `mmatrix_check` in the script). Backward Euler keeps "
                  "the discrete maximum principle when it is an M-matrix, i.e. has no positive "
                  "off-diagonal entry. The consistent capacity matrix has positive off-diagonal "
                  "entries everywhere; lumping removes its share, but the conduction matrix of flat "
                  "Q1 cells (0.02 mm × 0.5 mm and flatter) couples in-plane neighbours with "
                  "positive entries, and so do obtuse tetrahedra, mildly. The coldest hexahedral "
                  "node is the first top node beside the patch edge, in the 0.02 mm stratum "
                  "corneum, whose cells are 25 times wider than thick: the hot patch node "
                  "pulls it down through such an entry. Removing that would need conduction "
                  "matrices without positive couplings (less flat cells, or a vertex rule for "
                  "the conduction term too); neither is offered here.", "",
                  "| cell | capacity | rows with a positive off-diagonal | of dofs | "
                  "largest positive off-diagonal / diagonal | at (x, y, depth) mm |",
                  "|---|---|---|---|---|---|"]
            for r in shock["mmatrix"]:
                at = "—" if r["at"] is None else _xyz(r["at"])
                L.append(f"| {r['cell']} | {'lumped' if r['lumped'] else 'consistent'} | "
                         f"{r['rows']} | {r['n']} | {r['max_ratio']:.3g} | {at} |")
            L += [""]
    return "\n".join(L)


def coupling_number(layer: dict, nu: float, T: float = 90.0 + KELVIN) -> float:
    """ϑ (3ακ)² / (c_F κ): the thermoelastic coupling of a layer (adiabatic ΔT per
    unit of the heating it opposes); ≪ 1 for the paper's data, not as ν -> 1/2."""
    E, a = layer["E"], layer["alpha"]
    kappa = E / (3 * (1 - 2 * nu))
    return T * 9 * a * a * kappa / (layer["rho"] * layer["c"])


def findings(results: dict) -> list[str]:
    """The main numbers in sentences (generated from the results, not typed)."""
    from skin_fenicsx.config import PAPER_LAYERS

    L = ["## Findings", ""]
    cases = results.get("cases", {})
    if cases:
        conv = [r["title"] for r in cases.values() if r["status"] == "converged"]
        stop = [r for r in cases.values() if r["status"] != "converged"]
        cut = sum(r["cutbacks"] for r in cases.values())
        L.append(f"- Hard cases: {len(conv)} of {len(cases)} runs reach t = 50 s "
                 f"({cut} cutbacks over all runs); "
                 + ("none stopped." if not stop else
                    "stopped cleanly, with the message of the solver: " +
                    "; ".join(f"{r['title']} at t = {r['t_final']:.4g} s" for r in stop) + "."))
        fb = [(k, r) for k, r in cases.items() if k.endswith("-fbar") and
              r["status"] != "converged" and cases.get(k[:-5], {}).get("status") == "converged"]
        if fb:
            L.append("- F-bar is less robust than the standard formulation in the most extreme "
                     "scenes: " + "; ".join(
                         f"{r['title']} stopped at t = {r['t_final']:.4g} s after min J fell to "
                         f"{r['min_J']:.2g}, where the standard run reached 50 s with min J "
                         f"{cases[k[:-5]]['min_J']:.2g}" for k, r in fb) +
                     ". Its volume constraint acts on the average of J over a cell, so J may "
                     "vary inside a cell at the cost of shear energy only (the locked standard "
                     "formulation forbids that, which keeps it stiff, robust and wrong).")
        sc = PAPER_LAYERS["stratum_corneum"]
        L.append("- Thermoelastic coupling ϑ(3ακ)²/(c_F κ) of the stratum corneum at 90 °C: "
                 + ", ".join(f"{coupling_number(sc, nu):.2g} at ν = {nu}"
                             for nu in (0.48, 0.49, 0.499, 0.4999))
                 + ". Near ν = 1/2 the heating terms, not conduction, set ϑ where the tissue "
                 "changes volume: the allowance columns grow accordingly.")
    lock = results.get("locking")
    if lock:
        def err(cell, nu, vol, k):
            for r in lock["rows"]:
                if (r["cell"], r["nu"], r["volumetric"], r["k"]) == (cell, nu, vol, k):
                    return 100 * r["rel_error"]
            return float("nan")
        for cell, k in (("hexahedron", 2), ("tetrahedron", 2)):
            L.append(f"- Locking ({cell}, level k = {k}): punch-force error at ν = 0.4999 "
                     f"{err(cell, 0.4999, 'standard', k):+.0f} % standard, "
                     f"{err(cell, 0.4999, 'fbar', k):+.0f} % F-bar (at ν = 0.3: "
                     f"{err(cell, 0.3, 'standard', k):+.0f} % and "
                     f"{err(cell, 0.3, 'fbar', k):+.0f} %).")
    shock = results.get("shock")
    if shock:
        def viol(cell, dt, lumped, mech=False):
            for r in shock["rows"]:
                if (r["cell"], r["dt"], r["lumped"], r.get("mechanics", False)) == \
                        (cell, dt, lumped, mech):
                    return r["violation_cold_K"]
            return float("nan")
        for cell in ("hexahedron", "tetrahedron"):
            L.append(f"- Maximum principle, 90 °C shock, heat only, {cell}: undershoot below "
                     "37 °C " + ", ".join(
                         f"{viol(cell, dt, False):.3g} K consistent / "
                         f"{viol(cell, dt, True):.3g} K lumped at Δt = {dt:g} s"
                         for dt in SHOCK_DT) + ".")
    return L + [""]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sections", default="cases,locking,shock")
    p.add_argument("--cases", default="", help="comma-separated case keys (default: all)")
    p.add_argument("--quick", action="store_true", help="tiny meshes: checks the plumbing")
    p.add_argument("--output", type=Path, default=None, help="markdown report")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    log = (lambda m: None) if args.quiet or comm.rank else (lambda m: print(m, flush=True))
    doc = args.output or (Path("/tmp/stability-quick.md") if args.quick else DOC)
    data_file = doc.with_suffix(".json")
    results = json.loads(data_file.read_text()) if data_file.is_file() else {}
    sections = [s for s in args.sections.split(",") if s]
    keys = [k for k in args.cases.split(",") if k]
    def save_case(key, r):  # after every case: a crash later loses nothing
        results.setdefault("cases", {})[key] = r
        if comm.rank == 0:
            data_file.parent.mkdir(parents=True, exist_ok=True)
            data_file.write_text(json.dumps(results, indent=1, default=float) + "\n")

    for sec in sections:
        log(f"== {sec}")
        if sec == "cases":
            results.setdefault("cases", {}).update(run_cases(keys, args.quick, log, save_case))
        elif sec == "locking":
            results["locking"] = run_locking(args.quick, log)
        elif sec == "shock":
            results["shock"] = run_shock(args.quick, log)
        else:
            raise SystemExit(f"unknown section {sec!r}")
    results["meta"] = dict(versions=compat.versions(), ranks=comm.size,
                           date=time.strftime("%Y-%m-%d"))
    cmd = ".venv/bin/python scripts/stress_cases.py" + \
        ("" if sections == ["cases", "locking", "shock"] else f" --sections {args.sections}")
    if keys:
        cmd += f" --cases {args.cases}"
    if args.quick:
        cmd += " --quick"
    results.setdefault("commands", [])
    if sections and cmd not in results["commands"]:
        results["commands"].append(cmd)
    if comm.rank == 0:
        data_file.parent.mkdir(parents=True, exist_ok=True)
        data_file.write_text(json.dumps(results, indent=1, default=float) + "\n")
        doc.write_text(render(results, "\n".join(results["commands"])) + "\n")
        log(f"wrote {doc} and {data_file}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
