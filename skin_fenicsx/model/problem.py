"""The indenter scene as a discrete problem: spaces, materials, boundary data, forms.

The unknowns are displacement u (P1/Q1 vector) and absolute temperature ϑ (P1/Q1), in
one mixed space when both are solved.  A scene that switches mechanics off gets a
scalar heat problem on the reference mesh (F = I, no vector field is allocated); one
that switches temperature off gets isothermal hyperelasticity at ϑ = ϑ0.  With
``physics.volumetric: fbar`` the mixed space has one more field after u (and ϑ), the
averaged volume change J̄ (DG0 on hexahedra, P1 on tetrahedra; see weakform.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from .. import compat
from ..config import Config, Indenter
from .damage import model_from_config, perfusion_factor, ufl_rate
from .damage_state import DamageState
from .geometry import FACETS, Geometry
from .weakform import (BDF2Rate, FBarFields, Material, MixedFields, bdf_coefficients,
                       coupled_residual, vertex_measure)

__all__ = ["indenter_depth", "patch_temperature", "SkinProblem"]

_MAT_KEYS = ("E", "nu", "rho", "c", "k0", "omega_b", "q_met", "alpha")


def indenter_depth(ind: Indenter, t: float) -> float:
    """Downward displacement of the patch at time t (mm, positive into the skin)."""
    if t <= ind.t_press:
        return ind.depth * t / ind.t_press
    if t <= ind.t_release:
        return ind.depth * (ind.t_release - t) / (ind.t_release - ind.t_press)
    return 0.0


def patch_temperature(ind: Indenter, t: float) -> float:
    """Patch temperature (K): T_press in stage I (t <= t_press), T_release after."""
    return ind.T_press if t <= ind.t_press + 1e-12 else ind.T_release


@dataclass
class _Fields:
    u_space: object | None  # (sub)space of u in W, None without mechanics
    T_space: object | None
    #: sub-space index of each field after u (and ϑ): {"Jbar"} (F-bar), {"Theta", "p"}
    #: (mixed), {} otherwise
    extra: dict = field(default_factory=dict)


class SkinProblem:
    """Spaces, state, boundary conditions and forms of one scene."""

    def __init__(self, geometry: Geometry, cfg: Config):
        self.geometry, self.cfg = geometry, cfg
        mesh = geometry.mesh
        self.mesh = mesh
        ph = cfg.physics
        self.switches = ph
        self._spaces(ph, compat.cell_name(mesh))
        self.w = fem.Function(self.W, name="state")
        self.w_n = fem.Function(self.W, name="state_n")
        self.w_nm1 = fem.Function(self.W, name="state_nm1")  # predictor, BDF2
        self.bdf2 = cfg.time.scheme == "bdf2"
        # the state three levels back: the quadratic prediction of BDF2's error estimate
        self.w_nm2 = fem.Function(self.W, name="state_nm2") if self.bdf2 else None
        self.t = 0.0
        self.dt = fem.Constant(mesh, PETSc.ScalarType(cfg.time.dt_initial))
        self.depth = fem.Constant(mesh, PETSc.ScalarType(0.0))
        self.T_patch = fem.Constant(mesh, PETSc.ScalarType(patch_temperature(cfg.indenter, 0.0)))

        self.material = self._material()
        q = cfg.solver.quadrature_degree
        self.dx, self.ds = geometry.dx(q), geometry.ds(q)
        self.u, self.theta, self.u_n, self.theta_n, v, s = self._split()

        self.h = fem.Constant(mesh, PETSc.ScalarType(cfg.surface.h))
        self.T_ext = fem.Constant(mesh, PETSc.ScalarType(cfg.surface.T_ext))
        self.rate = self._time_rate()
        self._collapse()
        # Arrhenius damage Ω at the ϑ nodes (damage.model): model state, advanced by commit();
        # None: no damage, no extra field
        self.damage = DamageState(self._out["T"].function_space, geometry.cell_tags,
                                  self.damage_models()) if cfg.damage.on else None
        self.omega = self.damage.omega if self.damage is not None else None
        self.residual, self.diagnostics = coupled_residual(
            u=self.u, theta=self.theta, u_n=self.u_n, theta_n=self.theta_n, v=v, s=s,
            mat=self._damage_feedback(), dt=self.rate, dx=self.dx,
            ds_cool=self.cooling_measure(),
            h=self.h, theta_ext=self.T_ext, sw=self.switches, fbar=self._jbar,
            layer_tags={n: geometry.layer_tag(n) for n in geometry.layer_names})
        self.jacobian = ufl.derivative(self.residual, self.w, ufl.TrialFunction(self.W))
        self.bcs = self._boundary_conditions()
        self.initialise()

    # ------------------------------------------------------------------ set-up
    def _spaces(self, ph, cell: str):
        """The state space W and its fields: u (of ``mesh.degree``; P2/Q2 with the mixed
        option), ϑ (of ``mesh.degree``), then J̄ of F-bar or the dilatation Θ and pressure p
        (P1/Q1) of the mixed option."""
        self._fbar = ph.mechanics and ph.volumetric == "fbar"
        self._mixed = ph.mechanics and ph.volumetric == "mixed"
        degree = self.cfg.mesh.degree
        el_u = compat.lagrange_element(cell, 2 if self._mixed else degree, shape=(3,))
        el_T = compat.lagrange_element(cell, degree)
        extra = []  # (name, element) of the fields after u (and ϑ)
        if self._fbar:  # J̄: cell means on hexahedra, nodal on tetrahedra
            self._J_cellwise = cell == "hexahedron"
            extra = [("Jbar", compat.lagrange_element(cell, 0, family="DG")
                      if self._J_cellwise else el_T)]
        elif self._mixed:
            extra = [("Theta", el_T), ("p", el_T)]
        els = ([el_u] if ph.mechanics else []) + ([el_T] if ph.temperature else [])
        els += [el for _, el in extra]
        self.W = compat.function_space(self.mesh, els[0] if len(els) == 1
                                       else compat.mixed_element(els))
        if len(els) == 1:
            self.fields = _Fields(self.W if ph.mechanics else None,
                                  None if ph.mechanics else self.W)
            return
        n_main = len(els) - len(extra)
        self.fields = _Fields(self.W.sub(0), self.W.sub(1) if n_main == 2 else None,
                              {name: n_main + i for i, (name, _) in enumerate(extra)})

    def _material(self) -> Material:
        mesh, cfg = self.mesh, self.cfg
        V0 = compat.function_space(
            mesh, compat.lagrange_element(compat.cell_name(mesh), 0, family="DG"))
        self.V0 = V0
        fields = {}
        for key in _MAT_KEYS:
            f = fem.Function(V0, name=key)
            for i, layer in enumerate(cfg.layers, start=1):
                cells = self.geometry.cell_tags.find(i)
                f.x.array[cells] = getattr(layer, key)
            f.x.scatter_forward()
            fields[key] = f
        self.material_fields = fields
        const = lambda v: fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        return Material(**fields, rho_b=const(cfg.blood.rho), c_b=const(cfg.blood.c),
                        theta_art=const(cfg.blood.T_art), theta0=const(cfg.T_core))

    def damage_models(self) -> list:
        """The damage model of each layer (:mod:`skin_fenicsx.model.damage`), top first."""
        d = self.cfg.damage
        return [model_from_config(d.model, d.threshold, layer.damage_A, layer.damage_Ea)
                for layer in self.cfg.layers]

    def _damage_feedback(self) -> Material:
        """The material with ω_b(Ω) of ``physics.damage_perfusion``: Ω at the new time
        level as Ω_n + Δt (k(ϑ_n) + k(ϑ))/2 (trapezoidal, k the damage rate), so that
        the feedback is implicit and its derivative enters the tangent."""
        rule = self.cfg.physics.damage_perfusion
        if self.omega is None or rule == "none":
            return self.material
        models = self.damage_models()
        if all(m == models[0] for m in models):
            k = lambda th: ufl_rate(models[0], th)  # noqa: E731
        else:  # custom: one range per layer, its ln A and E_a/R as cell fields
            ln_A, a = fem.Function(self.V0), fem.Function(self.V0)
            for i, m in enumerate(models, start=1):
                cells = self.geometry.cell_tags.find(i)
                ln_A.x.array[cells], a.x.array[cells] = m.ranges[0].ln_A, m.ranges[0].a
            threshold = self.cfg.damage.threshold
            k = lambda th: ufl.conditional(ufl.ge(th, threshold),  # noqa: E731
                                           ufl.exp(ln_A - a / th), 0.0)
        omega_next = self.omega + 0.5 * self.dt * (k(self.theta_n) + k(self.theta))
        factor = perfusion_factor(rule, omega_next)
        return replace(self.material, omega_b=self.material.omega_b * factor)

    def _split(self):
        ph = self.cfg.physics
        # u = 0 as a mesh constant (3 numbers, not a field): Grad u needs a domain; F = I.
        zero_u = fem.Constant(self.mesh, PETSc.ScalarType((0.0, 0.0, 0.0)))
        theta0 = self.material.theta0
        self._jbar = None
        if self._fbar or self._mixed:
            parts, parts_n, tests = (ufl.split(self.w), ufl.split(self.w_n),
                                     ufl.TestFunctions(self.W))
            scale = max(layer.E / (2 * (1 + layer.nu)) for layer in self.cfg.layers)
            if self._fbar:
                self._jbar = FBarFields(parts[-1], parts_n[-1], tests[-1],
                                        self.dx if self._J_cellwise else vertex_measure(self.dx),
                                        fem.Constant(self.mesh, PETSc.ScalarType(scale)))
            else:  # a number, not a Constant: dolfinx 0.5.2's fem.Expression packs the
                # Constants of an expression as found before its derivatives are expanded,
                # so when ∂Π/∂F drops ϑ0 (of the thermal energy) a Constant scale here
                # took ϑ0's value in the stress outputs (the assembled forms were right)
                i = self.fields.extra["Theta"]
                self._jbar = MixedFields(parts[i], parts_n[i], parts[i + 1], tests[i],
                                         tests[i + 1], float(scale), ufl.split(self.w_nm1)[i])
            if ph.temperature:
                return parts[0], parts[1], parts_n[0], parts_n[1], tests[0], tests[1]
            return parts[0], theta0, parts_n[0], theta0, tests[0], None
        if ph.mechanics and ph.temperature:
            u, T = ufl.split(self.w)
            un, Tn = ufl.split(self.w_n)
            v, s = ufl.TestFunctions(self.W)
            return u, T, un, Tn, v, s
        if ph.mechanics:
            return self.w, theta0, self.w_n, theta0, ufl.TestFunction(self.W), None
        return zero_u, self.w, zero_u, self.w_n, None, ufl.TestFunction(self.W)

    def _time_rate(self):
        """Δt (backward Euler), or the BDF2 coefficients with the state two levels back."""
        if not self.bdf2:
            return self.dt
        ph = self.cfg.physics
        zero_u = fem.Constant(self.mesh, PETSc.ScalarType((0.0, 0.0, 0.0)))
        if ph.mechanics and ph.temperature:
            u_nm1, T_nm1 = ufl.split(self.w_nm1)[:2]
        elif self._mixed:
            u_nm1, T_nm1 = ufl.split(self.w_nm1)[0], self.material.theta0
        elif ph.mechanics:
            u_nm1, T_nm1 = self.w_nm1, self.material.theta0
        else:
            u_nm1, T_nm1 = zero_u, self.w_nm1
        one = PETSc.ScalarType(1.0 / self.cfg.time.dt_initial)
        return BDF2Rate(fem.Constant(self.mesh, one), fem.Constant(self.mesh, 0.0 * one),
                        u_nm1, T_nm1)

    def cooling_measure(self):
        """Newton cooling acts on the top face outside the indenter data, if enabled."""
        b = self.cfg.boundary
        if not (self.cfg.physics.temperature and b.cooling):
            return None
        lift = self.cfg.indenter.release == "lift"  # the patch cools once the contact ends
        if b.top == "whole" and not lift:
            return None
        if b.top == "none" or lift:  # on the patch's data rows in stage I: no effect
            return self.ds((FACETS["patch"], FACETS["top_free"]))
        return self.ds(FACETS["top_free"])

    def _dofs(self, space, component, facet_name):
        fdim = self.mesh.topology.dim - 1
        facets = self.geometry.facets(facet_name)
        sub = space if component is None else space.sub(component)
        return fem.locate_dofs_topological(sub, fdim, facets), sub

    def _top_facets(self):
        """Facets where the indenter's data act, by ``boundary.top``."""
        top = self.cfg.boundary.top
        if top == "patch":
            return ["patch"]
        return ["patch", "top_free"] if top == "whole" else []

    def _boundary_conditions(self):
        bcs = []
        Vu, VT = self.fields.u_space, self.fields.T_space
        bnd = self.cfg.boundary
        zero = PETSc.ScalarType(0.0)
        top = self._top_facets()
        if Vu is not None:
            fixed = [("bottom", (0, 1, 2) if bnd.bottom == "fixed" else (2,)),
                     ("symmetry_x", (0,)), ("symmetry_y", (1,))]
            if bnd.lateral == "confined":
                fixed += [("lateral_x", (0, 1)), ("lateral_y", (0, 1))]
            for facet_name, comps in fixed:
                for c in comps:
                    dofs, sub = self._dofs(Vu, c, facet_name)
                    bcs.append(fem.dirichletbc(zero, dofs, sub))
            self._uz = fem.Constant(self.mesh, zero)
            self._uz_bcs = []  # the indenter's u_z data (sensitivity to its depth)
            for facet_name in top:
                dofs, sub = self._dofs(Vu, 2, facet_name)
                self._uz_bcs.append(fem.dirichletbc(self._uz, dofs, sub))
            bcs += self._uz_bcs
        if VT is not None:
            if bnd.bottom_temperature == "core":
                self._T_bottom = fem.Constant(self.mesh, PETSc.ScalarType(self.cfg.T_core))
                dofs, _ = self._dofs(VT, None, "bottom")
                bcs.append(fem.dirichletbc(self._T_bottom, dofs, VT))
            self._contact_bcs = []
            for facet_name in top:
                dofs, _ = self._dofs(VT, None, facet_name)
                self._contact_bcs.append(fem.dirichletbc(self.T_patch, dofs, VT))
            bcs += self._contact_bcs
        return bcs

    # ------------------------------------------------------------------- state
    def initialise(self):
        """u = 0, ϑ = T_initial (default ϑ_core) everywhere (and J̄ consistent with both;
        Θ = 1, p = 0 with the mixed option)."""
        J_bar0 = self._initial_J_bar() if "Jbar" in self.fields.extra else None
        for f in self.history():
            f.x.array[:] = 0.0
            if self.fields.T_space is not None:
                self._T_dofs_set(f, self.cfg.T_initial)
            if J_bar0 is not None:
                f.x.array[self._maps["Jbar"]] = J_bar0
            if "Theta" in self._maps:  # Θ = J = 1 of u = 0 (p = 0)
                f.x.array[self._maps["Theta"]] = 1.0
            f.x.scatter_forward()

    def history(self) -> list:
        """The state and its history, newest first: w, w_n, w_{n−1} (, w_{n−2})."""
        out = [self.w, self.w_n, self.w_nm1]
        return out + [self.w_nm2] if self.w_nm2 is not None else out

    def state_blocks(self, free_only: bool = False) -> dict:
        """{"u", "T": local owned dof indices in W} of the fields solved (no J̄).

        ``free_only``: without the dofs of Dirichlet conditions (data, not solution).
        """
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        out = {k: m[m < n_owned] for k, m in self._maps.items() if k in ("u", "T")}
        if free_only:
            fixed = [bc.dof_indices()[0][:bc.dof_indices()[1]] for bc in self.bcs]
            fixed = np.concatenate(fixed) if fixed else np.zeros(0, dtype=np.int32)
            out = {k: np.setdiff1d(m, fixed) for k, m in out.items()}
        return out

    def _initial_J_bar(self):
        """J̄ of u = 0 at ϑ = T_initial: the average of 1/J_ϑ (1 if T_initial = ϑ_core)."""
        import dolfinx.fem.petsc as fem_petsc

        from .constitutive import thermal_volume_change

        V = self._out["Jbar"].function_space
        T0 = self.cfg.T_initial if self.fields.T_space is not None else self.cfg.T_core
        r = ufl.TestFunction(V)
        dT = fem.Constant(self.mesh, PETSc.ScalarType(T0))
        inv = 1.0 / thermal_volume_change(dT, self.material.alpha, self.material.theta0)
        vecs = []
        for form in (inv * r * self.dx, r * self._jbar.dx):
            b = fem_petsc.assemble_vector(fem.form(form))
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            b.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            with b.localForm() as loc:
                vecs.append(loc.array.copy())
            b.destroy()
        return vecs[0] / vecs[1]

    def _T_dofs_set(self, f, value):
        f.x.array[self._maps["T"]] = value

    def set_time(self, t: float, dt: float, dt_prev: float | None = None) -> int:
        """Boundary data and Δt for the step that ends at time ``t``.

        With BDF2, ``dt_prev`` (the step before; None: no history) sets its coefficients.
        Returns the order of the step's formula (1: backward Euler, 2: BDF2).
        """
        self.t = t
        self.dt.value = dt
        order = 1
        if self.bdf2:
            a0, a2, order = bdf_coefficients(dt, dt_prev)
            self.rate.a0.value, self.rate.a2.value = a0, a2
        self.depth.value = indenter_depth(self.cfg.indenter, t)
        if self.fields.u_space is not None:
            self._uz.value = -indenter_depth(self.cfg.indenter, t)
        self.T_patch.value = patch_temperature(self.cfg.indenter, t)
        if self.cfg.indenter.release == "lift" and t > self.cfg.indenter.t_press + 1e-12:
            # the contact has ended: its ϑ data leave the list the solver holds (in place)
            self.bcs[:] = [bc for bc in self.bcs
                           if all(bc is not c for c in self._contact_bcs)]
        return order

    def predict(self, dt: float, dt_prev: float | None):
        """Initial guess of a step: linear extrapolation w_n + dt/dt_prev (w_n − w_{n−1})."""
        self.w.x.array[:] = self.w_n.x.array
        if dt_prev:
            self.w.x.array[:] += (dt / dt_prev) * (self.w_n.x.array - self.w_nm1.x.array)
        self.w.x.scatter_forward()

    def commit(self, accepted: bool = True):
        """Accept the step: Ω advances over it (with damage), then
        (w_{n-2} <-) w_{n-1} <- w_n <- w.

        ``accepted=False``: the midpoint of a step taken as two halves; the history shifts,
        Ω advances over the whole step when its second half is committed
        (:class:`~skin_fenicsx.model.damage_state.DamageState`).
        """
        if self.damage is not None:
            self.damage.advance(self.temperature(self.w_n.x.array).x.array.copy(),
                                self.temperature().x.array.copy(), float(self.dt.value),
                                accepted)
        if self.w_nm2 is not None:
            self.w_nm2.x.array[:] = self.w_nm1.x.array
        self.w_nm1.x.array[:] = self.w_n.x.array
        self.w_n.x.array[:] = self.w.x.array

    def restore(self):
        """Discard a failed step: w <- w_n (Ω changes only on commit)."""
        self.w.x.array[:] = self.w_n.x.array
        self.w.x.scatter_forward()

    def saved_history(self) -> list:
        """Copies of the committed levels w_n, w_{n−1} (, w_{n−2}), for :meth:`rewind`."""
        return [f.x.array.copy() for f in self.history()[1:]]

    def rewind(self, saved: list):
        """Back to the committed levels of :meth:`saved_history`, taken before a split step
        whose first half was committed with ``accepted=False``; Ω was not advanced."""
        for f, a in zip(self.history()[1:], saved):
            f.x.array[:] = a
        if self.damage is not None:
            self.damage.discard()

    # --------------------------------------------------------------- accessors
    def _collapse(self):
        """Collapsed spaces of u, ϑ (and J̄, or Θ and p) with their dof maps into W (built
        once)."""
        self._maps, self._out = {}, {}
        names = {"u": "displacement", "T": "temperature_K", "Jbar": "J_bar",
                 "Theta": "dilatation", "p": "pressure_scaled"}
        for name, sub_index, space in (("u", 0, self.fields.u_space),
                                       ("T", 1, self.fields.T_space),
                                       *((k, i, i) for k, i in self.fields.extra.items())):
            if space is None:
                continue
            if space is self.W:
                V, dofs = self.W, np.arange(len(self.w.x.array), dtype=np.int32)
            else:
                V, dofs = compat.collapse(self.W, sub_index)
            self._maps[name] = np.asarray(dofs, dtype=np.int32)
            self._out[name] = fem.Function(V, name=names[name])

    def _extract(self, name, values=None):
        if name not in self._out:
            return None
        f = self._out[name]
        f.x.array[:] = (self.w.x.array if values is None else values)[self._maps[name]]
        f.x.scatter_forward()
        return f

    def temperature(self, values=None):
        """ϑ (K) of the current state on its own space (a persistent copy), or None.

        ``values``: a local array of the state space to take ϑ from instead (for example a
        local error estimate).
        """
        return self._extract("T", values)

    def displacement(self):
        """u (mm) of the current state on its own space (a persistent copy), or None."""
        return self._extract("u")

    def det_F(self):
        """J = det(I + Grad u) as a UFL expression of the state (None without mechanics)."""
        if not self.cfg.physics.mechanics:
            return None
        return ufl.det(ufl.Identity(3) + ufl.grad(self.u))

    def field_blocks(self):
        """{field name: local owned dof indices in W}, for blockwise residual norms.

        The J̄ rows of the F-bar option (a kinematic constraint scaled to stiffness), and the
        Θ and p rows of the mixed option, are tested together with the displacement rows,
        in block ``u``.
        """
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        out = {k: m[m < n_owned] for k, m in self._maps.items() if k in ("u", "T")}
        extra = [self._maps[k] for k in self.fields.extra]
        if extra:
            out["u"] = np.sort(np.concatenate([out["u"]] + [m[m < n_owned] for m in extra]))
        return out

    def limiter_dofs(self):
        """What :class:`skin_fenicsx.solve.limiter.HeatLimiter` needs (owned ϑ dofs, the first
        global row of W, every Dirichlet dof, the mode), or None unless
        ``physics.heat_limiter``."""
        if self.cfg.physics.heat_limiter == "none":
            return None
        bs = self.W.dofmap.index_map_bs
        row_start = self.W.dofmap.index_map.local_range[0] * bs
        dirichlet = np.concatenate([np.asarray(bc.dof_indices()[0], dtype=np.int64)
                                    for bc in self.bcs] or [np.zeros(0, dtype=np.int64)])
        return self.field_blocks()["T"], row_start, dirichlet, self.cfg.physics.heat_limiter

    def punch_force(self) -> float | None:
        """Force (N) the indenter exerts on the quarter block, positive when it presses.

        The reaction at the prescribed u_z dofs of the indenter's facets: minus the sum of
        their rows of the residual, assembled at the current state without boundary
        conditions.  Collective; None when the scene solves no mechanics or prescribes
        nothing on the top.  The whole punch carries four times this (quarter symmetry).
        """
        Vu, names = self.fields.u_space, self._top_facets()
        if Vu is None or not names:
            return None
        if getattr(self, "_force", None) is None:
            import dolfinx.fem.petsc as fem_petsc

            owned = []
            for name in names:
                dofs, sub = self._dofs(Vu, 2, name)
                idx, n_owned = fem.dirichletbc(PETSc.ScalarType(0.0), dofs, sub).dof_indices()
                owned.append(idx[:n_owned])
            form = fem.form(self.residual)
            self._force = (form, np.unique(np.concatenate(owned)),
                           fem_petsc.create_vector(form), fem_petsc.assemble_vector)
        form, dofs, b, assemble = self._force
        with b.localForm() as loc:
            loc.set(0.0)
        assemble(b, form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        local = float(np.sum(b.array_r[dofs])) if dofs.size else 0.0
        return -self.mesh.comm.allreduce(local, op=MPI.SUM)

    def num_dofs(self) -> int:
        im = self.W.dofmap.index_map
        return im.size_global * self.W.dofmap.index_map_bs
