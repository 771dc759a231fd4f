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
from ..config import Config
from .boundaries import (Boundary, BoundaryContext, boundaries_from_config, indenter_depth,
                         patch_temperature)
from .damage import model_from_config, perfusion_factor, ufl_rate
from .damage_state import DamageState
from .geometry import Geometry
from .materials import LawPart, Parameters, layer_laws
from .weakform import (BDF2Rate, FBarFields, Material, MixedFields, bdf_coefficients,
                       coupled_residual, vertex_measure)

__all__ = ["indenter_depth", "patch_temperature", "SkinProblem"]

#: Per-layer fields of the tissue that no material law reads (perfusion, metabolism).
_TISSUE_KEYS = ("omega_b", "q_met")


@dataclass
class _Fields:
    u_space: object | None  # (sub)space of u in W, None without mechanics
    T_space: object | None
    #: sub-space index of each field after u (and ϑ): {"Jbar"} (F-bar), {"Theta", "p"}
    #: (mixed), {} otherwise
    extra: dict = field(default_factory=dict)


class SkinProblem:
    """Spaces, state, boundary conditions and forms of one scene.

    ``boundaries``: the scene's boundary conditions (:mod:`skin_fenicsx.model.boundaries`;
    None: :func:`~skin_fenicsx.model.boundaries.boundaries_from_config` of ``cfg``).
    """

    def __init__(self, geometry: Geometry, cfg: Config, boundaries: list | None = None):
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

        self.material = self._material()
        q = cfg.solver.quadrature_degree
        self.dx, self.ds = geometry.dx(q), geometry.ds(q)
        self.u, self.theta, self.u_n, self.theta_n, v, s = self._split()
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
            sw=self.switches, fbar=self._jbar,
            layer_tags={n: geometry.layer_tag(n) for n in geometry.layer_names})
        self.residual = self._attach_boundaries(boundaries, v, s)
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
        """The layers' laws (each over its layers' cells when they differ) and one
        piecewise-constant field per parameter the laws read, and per tissue field."""
        mesh, cfg = self.mesh, self.cfg
        V0 = compat.function_space(
            mesh, compat.lagrange_element(compat.cell_name(mesh), 0, family="DG"))
        self.V0 = V0
        laws = layer_laws(cfg)  # [(law, {parameter: value})] per layer, top first
        names = list(dict.fromkeys(n for law, _ in laws for n in law.parameters))
        self.material_fields = fields = {}
        for key in names + [k for k in _TISSUE_KEYS if k not in names]:
            # a layer whose law does not read the parameter: the first value of another
            fallback = next((vals[key] for _, vals in laws if key in vals), 0.0)
            values = [vals.get(key, getattr(layer, key, fallback))
                      for layer, (_, vals) in zip(cfg.layers, laws)]
            fields[key] = self._layer_field(key, values)
        const = lambda v: fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
        theta0 = const(cfg.T_core)
        parts = self._law_parts(laws, fields, theta0)
        return Material(parts, omega_b=fields["omega_b"], q_met=fields["q_met"],
                        rho_b=const(cfg.blood.rho), c_b=const(cfg.blood.c),
                        theta_art=const(cfg.blood.T_art), theta0=theta0,
                        fields={n: fields[n] for n in names})

    def _layer_field(self, name, values):
        """A DG0 field with ``values[i]`` on the cells of layer i (top first)."""
        f = fem.Function(self.V0, name=name)
        for i, value in enumerate(values, start=1):
            f.x.array[self.geometry.cell_tags.find(i)] = value
        f.x.scatter_forward()
        return f

    def _law_parts(self, laws, fields, theta0) -> tuple:
        """One :class:`LawPart` per law of the scene: over every cell if there is one law,
        else over its layers' cells (tags) with an indicator field for the outputs."""
        by_name = {}
        for i, (law, _) in enumerate(laws, start=1):
            by_name.setdefault(law.name, (law, []))[1].append(i)
        parts = []
        for law, tags in by_name.values():
            params = Parameters(dict({n: fields[n] for n in law.parameters}, theta0=theta0))
            if len(by_name) == 1:
                parts.append(LawPart(law, params))
                continue
            indicator = self._layer_field(f"is_{law.name}",
                                          [float(i in tags) for i in range(1, len(laws) + 1)])
            parts.append(LawPart(law, params, tuple(tags), indicator))
        return tuple(parts)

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

    # -------------------------------------------------------------- boundaries
    def _attach_boundaries(self, boundaries, v, s):
        """Compose the boundaries (their Dirichlet data built once), and return the
        residual with their terms added."""
        if boundaries is None:
            boundaries = boundaries_from_config(self.cfg, self.mesh)
        if not all(isinstance(b, Boundary) for b in boundaries):
            raise TypeError(f"boundaries: not all are Boundary objects: {boundaries!r}")
        self.boundaries = list(boundaries)
        geo = self.geometry
        self._boundary_ctx = BoundaryContext(
            cfg=self.cfg, geometry=geo, u_space=self.fields.u_space,
            T_space=self.fields.T_space, u=self.u, theta=self.theta, v=v, s=s, dx=self.dx,
            ds=self.ds, layer_tags={n: geo.layer_tag(n) for n in geo.layer_names},
            boundaries=tuple(self.boundaries))
        residual = self.residual
        for b in self.boundaries:
            term = b.attach(self._boundary_ctx)
            if term is not None:
                residual = residual + term
        return residual

    def boundary(self, name: str) -> Boundary | None:
        """The first boundary of that name (``contact``, ``cooling``, ...), or None."""
        return next((b for b in self.boundaries if b.name == name), None)

    def _boundary_conditions(self) -> list:
        """The Dirichlet conditions in force at the problem's time, boundary by boundary."""
        return [bc for b in self.boundaries for bc in b.in_force(self.t)]

    def cooling_measure(self):
        """The measure of the Newton cooling boundary's facets (None: no cooling)."""
        cooling = self.boundary("cooling")
        return None if cooling is None else cooling.measure(self._boundary_ctx)

    def _dofs(self, space, component, facet_name):
        return self._boundary_ctx.dofs(space, component, facet_name)

    def data_derivatives(self, name: str) -> list:
        """[(DirichletBC, ∂g/∂p)] of every boundary's data in force (in ``bcs``) that
        depends on the config parameter ``name``, at the problem's time."""
        return [(bc, dg) for b in self.boundaries for bc, dg in b.data_derivative(name, self.t)
                if any(bc is c for c in self.bcs)]

    def parameter_constant(self, name: str):
        """The fem.Constant of a boundary term's config parameter (``surface.h``, ...), or
        None when no boundary term has it."""
        for b in self.boundaries:
            if name in b.constants():
                return b.constants()[name]
        return None

    @property
    def h(self):
        """Newton cooling's film coefficient (a Constant; None without cooling)."""
        return self.parameter_constant("surface.h")

    @property
    def T_ext(self):
        """Newton cooling's ambient temperature (a Constant; None without cooling)."""
        return self.parameter_constant("surface.T_ext")

    @property
    def T_patch(self):
        """The indenter's patch temperature (a Constant of the contact boundary)."""
        return self.boundary("contact").T_patch

    @property
    def depth(self):
        """The indenter's depth (mm, a Constant of the contact boundary)."""
        return self.boundary("contact").depth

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

        V = self._out["Jbar"].function_space
        T0 = self.cfg.T_initial if self.fields.T_space is not None else self.cfg.T_core
        r = ufl.TestFunction(V)
        dT = fem.Constant(self.mesh, PETSc.ScalarType(T0))
        inv = sum(1.0 / p.law.thermal_volume_change(dT, p.params) * r * p.measure(self.dx)
                  for p in self.material.laws)
        vecs = []
        for form in (inv, r * self._jbar.dx):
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
        for b in self.boundaries:
            b.set_time(t)
        # the conditions in force (a lifted contact's leave): the list the solver holds
        self.bcs[:] = self._boundary_conditions()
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

        The reaction at the dofs the boundaries name (:meth:`Boundary.force_dofs`: the
        contact's prescribed u_z dofs on the indenter's facets): minus the sum of
        their rows of the residual, assembled at the current state without boundary
        conditions.  Collective; None when the scene solves no mechanics or prescribes
        nothing on the top.  The whole punch carries four times this (quarter symmetry).
        """
        owned = [d for d in (b.force_dofs() for b in self.boundaries) if d is not None]
        if not owned:
            return None
        if getattr(self, "_force", None) is None:
            import dolfinx.fem.petsc as fem_petsc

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
