"""Forward (direct) sensitivities of a run, computed alongside the solve.

For a parameter p the discrete solution of each step, R_n(w_n; w_{n−1}, w_{n−2}, p) = 0,
has the sensitivity s_n = dw_n/dp given by the linear system

    J_n s_n = −∂R_n/∂p − (∂R_n/∂w_{n−1}) s_{n−1} − (∂R_n/∂w_{n−2}) s_{n−2},

with J_n = ∂R_n/∂w_n at the converged state (the last term with BDF2 only), and on the
Dirichlet dofs s_n = ∂g/∂p of the boundary data g (the indenter's ϑ and u_z).  Every
derivative is ``ufl.derivative`` of the problem's own residual: with respect to the
cellwise material fields in the direction p·χ_layer (so the result is p ∂R/∂p), to
the previous states, and to the scalar constants through a cellwise copy of them.  J_n
is assembled once per converged solve and factored once (MUMPS LU); every parameter
then costs three vector assemblies and one forward-backward solve.

The column of a parameter is p ∂(ϑ − ϑ_core)/∂p at each probe: the change of the probe
temperature for a 100 % change of p, to first order.  A temperature parameter
(surface.T_ext, blood.T_art, indenter.T_press) gets ∂ϑ/∂p instead (K per K): a 100 %
change of an absolute temperature means nothing, and of its difference from ϑ_core
nothing either when it is zero (blood.T_art = ϑ_core).  The punch force gets the same
column: the derivative of the reaction at the indenter's u_z dofs.

Steps are matched to their sensitivities by the state itself: after each converged
solve the observer computes the candidate s for the new state from the s of the states
the problem holds as its history, and keeps the last few (state, s) pairs; a rejected
or discarded attempt simply leaves an unused pair.  So error control, cutbacks and the
step-doubling start need nothing from the stepper, and the primary solution is not
touched (a run with sensitivities gives bitwise the same solution as one without).
"""

from __future__ import annotations

import time as _time

import dolfinx.fem.petsc as fem_petsc
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from ..config import Config
from ..output.observers import Observer, probe_labels, probe_points
from ..output.writers import write_csv
from ..output.points import PointEvaluator
from .sensitivity_damage import DAMAGE_PARAMETERS, OmegaSensitivity

__all__ = ["SensitivityOutput", "parameter_kind"]

_TEMPERATURES = ("surface.T_ext", "blood.T_art", "indenter.T_press")
_KEEP = 6  # (state, s) pairs kept: the history of BDF2 and a step-doubling start


def parameter_kind(name: str) -> str:
    """``layer`` (``<layer>.<key>``), ``constant``, or ``boundary`` (indenter data)."""
    if name in ("indenter.T_press", "indenter.depth"):
        return "boundary"
    if name in ("surface.h", "surface.T_ext", "blood.T_art"):
        return "constant"
    return "layer"


def _vector(form):
    """An assembled linear form (ghosts summed), or None for an empty form."""
    if form is None:
        return None
    b = fem_petsc.assemble_vector(form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


def _form(expr):
    """``fem.form`` of a linear form, None if it has no integrals (p is absent)."""
    expr = ufl.algorithms.expand_derivatives(expr)
    if expr.empty():
        return None
    return fem.form(expr)


class SensitivityOutput(Observer):
    """``sensitivity.csv`` and the ``sensitivity`` record of the summary."""

    key = "sensitivity"

    def __init__(self, cfg: Config, problem, path):
        self.cfg, self.problem, self.path = cfg, problem, path
        self.comm = problem.mesh.comm
        # the parameters of the residual; the damage model's own act on Ω only
        self.names = [n for n in cfg.sensitivity.parameters if n not in DAMAGE_PARAMETERS]
        self.omega = OmegaSensitivity(problem, cfg, list(cfg.sensitivity.parameters)) \
            if problem.omega is not None else None
        W = problem.W
        self._dir = {k: fem.Function(W) for k in ("wn", "wnm1", "s")}
        res = problem.residual
        self._f_wn = _form(ufl.derivative(res, problem.w_n, self._dir["wn"]))
        self._f_wnm1 = _form(ufl.derivative(res, problem.w_nm1, self._dir["wnm1"])) \
            if problem.bdf2 else None
        self._f_Js = fem.form(ufl.action(problem.jacobian, self._dir["s"]))
        self._f_p = {n: self._parameter_form(n) for n in self.names}
        self._f_J = fem.form(problem.jacobian)
        self._J = fem_petsc.create_matrix(self._f_J)
        self._ksp = None  # made per step (see after_solve)
        self.labels = probe_labels(cfg)
        self.evaluate = PointEvaluator(problem.mesh, probe_points(cfg), "probe points") \
            if problem.fields.T_space is not None else None
        self.force = problem.punch_force() is not None
        self.known: list = []  # [(state array, {name: s array})], newest last
        self.rows: list = []
        self.cost = dict(factor=0.0, per_parameter=0.0, solves=0)

    # --------------------------------------------------------------- set-up
    def _parameter_form(self, name):
        """p ∂R/∂p as a compiled linear form (None when R does not depend on p)."""
        p, res = self.problem, self.problem.residual
        kind = parameter_kind(name)
        if kind == "boundary":
            return None
        if kind == "layer":
            layer, key = name.split(".")
            field = p.material_fields[key]
            i = [la.name for la in self.cfg.layers].index(layer) + 1
            d = fem.Function(field.function_space)
            cells = p.geometry.cell_tags.find(i)
            d.x.array[cells] = field.x.array[cells]
            d.x.scatter_forward()
            return _form(ufl.derivative(res, field, d))
        const = p.material.theta_art if name == "blood.T_art" else p.parameter_constant(name)
        if const is None:  # no boundary term has it (surface.h without cooling)
            return None
        copy = fem.Function(p.V0)
        copy.x.array[:] = float(const.value)
        scale = fem.Function(p.V0)
        scale.x.array[:] = self._scale(name)
        return _form(ufl.derivative(ufl.replace(res, {const: copy}), copy, scale))

    def _scale(self, name) -> float:
        """The p of p ∂/∂p: the value; 1 K for a temperature (∂/∂p per kelvin)."""
        c = self.cfg
        value = {"surface.h": c.surface.h, "surface.T_ext": c.surface.T_ext,
                 "blood.T_art": c.blood.T_art, "indenter.T_press": c.indenter.T_press,
                 "indenter.depth": c.indenter.depth}[name]
        return 1.0 if name in _TEMPERATURES else value

    def _lu(self):
        """One exact solve per right-hand side with the step's MUMPS factors."""
        prefix = "skin_sensitivity_"
        opts = PETSc.Options()
        for key, value in (("ksp_type", "preonly"), ("pc_type", "lu"),
                           ("pc_factor_mat_solver_type", "mumps")):
            opts[prefix + key] = value
        ksp = PETSc.KSP().create(self.comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setFromOptions()
        return ksp

    # -------------------------------------------------------------- the solve
    def _dirichlet_dofs(self) -> np.ndarray:
        """The local dofs of the current Dirichlet conditions (the list may shrink when a
        contact is lifted, so it is read once per solve)."""
        bcs = self.problem.bcs
        return np.concatenate([bc.dof_indices()[0] for bc in bcs]) if bcs else \
            np.zeros(0, dtype=np.int32)

    def _boundary_values(self, name, idx) -> np.ndarray:
        """p ∂g/∂p on the Dirichlet dofs ``idx``: the boundaries' data that depend on the
        parameter (:meth:`SkinProblem.data_derivatives`; the indenter's ϑ and u_z), zero
        on the others."""
        vals = np.zeros(len(idx))
        scale = self._scale(name) if parameter_kind(name) == "boundary" else 0.0
        for bc, dg in self.problem.data_derivatives(name):
            vals[np.isin(idx, bc.dof_indices()[0])] = scale * dg
        return vals

    def _find(self, array) -> dict | None:
        for state, s in reversed(self.known):
            if np.array_equal(state, array):
                return s
        return None

    def _history(self) -> tuple[dict, dict | None]:
        """The s of w_n (zero at the start) and of w_{n−1} (BDF2)."""
        p = self.problem
        s_n = self._find(p.w_n.x.array)
        ok = self.comm.allreduce(int(s_n is not None), op=MPI.MIN)
        if not ok:
            if self.known:
                raise RuntimeError("sensitivity: the previous state is not one of the "
                                   "states whose sensitivity is known")
            s_n = {n: np.zeros_like(p.w.x.array) for n in self.names}  # w_0 is fixed
            self.known.append((p.w_n.x.array.copy(), s_n))
        s_nm1 = None
        if p.bdf2:
            s_nm1 = self._find(p.w_nm1.x.array)
            found = self.comm.allreduce(int(s_nm1 is not None), op=MPI.MIN)
            if not found:
                s_nm1 = {n: np.zeros_like(p.w.x.array) for n in self.names}
        return s_n, s_nm1

    def _history_rhs(self, b, form, direction, values) -> None:
        """b −= (∂R/∂w_k) s_k."""
        if form is None or values is None:
            return
        direction.x.array[:] = values
        direction.x.scatter_forward()
        v = _vector(form)
        b.axpy(-1.0, v)
        v.destroy()

    def _solve_one(self, name, s_n, s_nm1, idx):
        p = self.problem
        b = fem_petsc.create_vector(self._f_Js)
        with b.localForm() as loc:
            loc.set(0.0)
        dp = _vector(self._f_p[name])
        if dp is not None:
            b.axpy(-1.0, dp)
            dp.destroy()
        self._history_rhs(b, self._f_wn, self._dir["wn"], s_n[name])
        self._history_rhs(b, self._f_wnm1, self._dir["wnm1"], s_nm1[name] if s_nm1 else None)
        g = self._boundary_values(name, idx)
        # the data's columns: b −= J g, then the data rows hold g
        d = self._dir["s"]
        d.x.array[:] = 0.0
        d.x.array[idx] = g
        d.x.scatter_forward()
        Jg = _vector(self._f_Js)
        b.axpy(-1.0, Jg)
        Jg.destroy()
        n_owned = p.W.dofmap.index_map.size_local * p.W.dofmap.index_map_bs
        arr = b.getArray()
        own = idx < n_owned
        arr[idx[own]] = g[own]
        x = b.duplicate()
        self._ksp.solve(b, x)
        out = self._dir["s"]  # its values (g) are no longer needed: reuse it
        out.x.array[:n_owned] = x.getArray(readonly=True)[:n_owned]
        out.x.scatter_forward()
        b.destroy()
        x.destroy()
        return out.x.array.copy()

    def after_solve(self, result):
        if not getattr(result, "converged", True):
            return
        p = self.problem
        s_n, s_nm1 = self._history()
        t0 = _time.perf_counter()
        self._J.zeroEntries()
        fem_petsc.assemble_matrix(self._J, self._f_J, bcs=p.bcs)
        self._J.assemble()
        # The factors live for this step's solves only, so that between steps the memory
        # of a second factorisation of the whole Jacobian is not held beside the Newton
        # solver's.
        self._ksp = self._lu()
        self._ksp.setOperators(self._J)
        self._ksp.setUp()
        t1 = _time.perf_counter()
        idx = self._dirichlet_dofs()
        s_new = {n: self._solve_one(n, s_n, s_nm1, idx) for n in self.names}
        self._ksp.destroy()
        self._ksp = None
        t2 = _time.perf_counter()
        self.cost["factor"] += t1 - t0
        self.cost["per_parameter"] += (t2 - t1) / max(len(self.names), 1)
        self.cost["solves"] += 1
        self.known.append((p.w.x.array.copy(), s_new))
        self._trim()

    def _trim(self) -> None:
        """Keep the states of the problem's history and the newest candidates (rejected
        attempts at one time add candidates that are never used)."""
        p = self.problem
        history = [f.x.array for f in p.history()[1:]]
        keep = [k for k, (state, _) in enumerate(self.known)
                if k >= len(self.known) - _KEEP // 2
                or any(np.array_equal(state, h) for h in history)]
        self.known = [self.known[k] for k in keep]

    # ---------------------------------------------------------------- outputs
    def _values(self, s: dict) -> list[float]:
        """The row of a state: per probe and parameter (K), then the punch force (N)."""
        p = self.problem
        row = []
        if self.evaluate is not None:
            vals = np.column_stack([self.evaluate(p.temperature(s[n]))[:, 0]
                                    for n in self.names]) if self.names else np.zeros((0, 0))
            row += [float(v) for v in vals.ravel()]  # probe-major
        if self.force:
            row += [self._force_derivative(n, s[n]) for n in self.names]
        if self.omega is not None:
            om = self.omega
            vals = np.column_stack([om.at(self.evaluate, n) for n in om.names])
            row += [float(v) for v in vals.ravel()]  # probe-major
            depths = np.array([om.depth_derivatives(n, s.get(n)) for n in om.names])
            row += [float(v) for v in depths.T.ravel()]  # level-major
        return row

    def _force_derivative(self, name, s_new) -> float:
        """p d(punch force)/dp: minus the total derivative (J s + p ∂R/∂p) of the reaction
        rows.  Those are momentum rows, which read no earlier state (quasi-static), so
        the history terms vanish there and the committed state may sit in w_n."""
        p = self.problem
        d = self._dir["s"]
        d.x.array[:] = s_new
        d.x.scatter_forward()
        b = _vector(self._f_Js)
        dp = _vector(self._f_p[name])
        if dp is not None:
            b.axpy(1.0, dp)
            dp.destroy()
        dofs = p._force[1]
        local = float(np.sum(b.array_r[dofs])) if dofs.size else 0.0
        b.destroy()
        return -self.comm.allreduce(local, op=MPI.SUM)

    def columns(self) -> list[str]:
        cols = ["t_s"]
        if self.evaluate is not None:
            cols += [f"{lab}:{n}" for lab in self.labels for n in self.names]
        if self.force:
            cols += [f"punch_force:{n}" for n in self.names]
        if self.omega is not None:
            cols += [f"omega_{lab}:{n}" for lab in self.labels for n in self.omega.names]
            cols += [f"burn_depth_omega{lv:g}:{n}" for lv in self.omega.levels
                     for n in self.omega.names]
        return cols

    def start(self, t, step):
        if self.omega is not None:
            self.omega.start()
        if not self.rows:
            self.rows.append([t] + [0.0] * (len(self.columns()) - 1))

    def on_step(self, rec):
        s = self._find(self.problem.w.x.array)
        ok = self.comm.allreduce(int(s is not None), op=MPI.MIN)
        if not ok:
            raise RuntimeError(f"sensitivity: no sensitivity for the state at t = {rec.t:g} s")
        if self.omega is not None:
            p = self.problem
            self.omega.step(rec.dt, {n: p.temperature(s[n]).x.array.copy()
                                     for n in self.names})
        self.rows.append([rec.t, *self._values(s)])
        if len(self.rows) % 10 == 1:
            self._write()

    def finish(self, status, t, step):
        self._write()
        if self._ksp is not None:
            self._ksp.destroy()
        self._J.destroy()

    def _write(self) -> None:
        write_csv(self.path, self.columns(), self.rows, self.comm)

    def ranking(self, t: float, top: int = 10) -> dict:
        """{probe or punch_force: [[parameter, value], ...] by |value|} at the row nearest t."""
        if not self.rows:
            return {}
        row = min(self.rows, key=lambda r: abs(r[0] - t))
        cols = self.columns()
        out: dict = {}
        for c, v in zip(cols[1:], row[1:]):
            what, name = c.split(":", 1)
            out.setdefault(what, []).append([name, v])
        return {k: sorted(v, key=lambda x: -abs(x[1]))[:top] for k, v in out.items()} | \
            {"t_s": row[0]}

    def summary(self) -> dict:
        """The ``sensitivity`` record of ``summary.json``."""
        ind = self.cfg.indenter
        n = max(self.cost["solves"], 1)
        return dict(parameters=list(self.cfg.sensitivity.parameters),
                    unit="K per 100 % change of p (temperature parameters: K per K); punch "
                         "force: N (N per K)",
                    ranking_at_t_press=self.ranking(ind.t_press),
                    ranking_at_end=self.ranking(self.rows[-1][0] if self.rows else 0.0),
                    factor_time_per_solve_s=self.cost["factor"] / n,
                    time_per_parameter_per_solve_s=self.cost["per_parameter"] / n,
                    solves=self.cost["solves"])

    def state(self):
        return dict(rows=self.rows)

    def load_state(self, state):
        self.rows = [list(r) for r in state.get("rows", [])]

    # ----------------------------------------------------- checkpoint fields
    def checkpoint_fields(self) -> dict:
        """s of w_n and of w_{n−1} per parameter, saved with the state."""
        if getattr(self, "_ckpt", None) is None:
            W = self.problem.W
            self._ckpt = {f"sensitivity_{lvl}_{n}": fem.Function(W)
                          for n in self.names for lvl in ("n", "nm1")}
        return {**self._ckpt, **(self.omega.fields() if self.omega is not None else {})}

    def before_save(self) -> None:
        p = self.problem
        zero = np.zeros_like(p.w.x.array)
        for lvl, state in (("n", p.w_n), ("nm1", p.w_nm1)):
            s = self._find(state.x.array)
            for n in self.names:
                self.checkpoint_fields()[f"sensitivity_{lvl}_{n}"].x.array[:] = \
                    s[n] if s is not None else zero
        if self.omega is not None:
            self.omega.before_save()

    def after_load(self) -> None:
        p, f = self.problem, self.checkpoint_fields()
        self.known = [(st.x.array.copy(), {n: f[f"sensitivity_{lvl}_{n}"].x.array.copy()
                                           for n in self.names})
                      for lvl, st in (("nm1", p.w_nm1), ("n", p.w_n))]
        if self.omega is not None:
            self.omega.after_load()
