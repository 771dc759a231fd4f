"""Verification helpers: manufactured solutions, error norms, rates, Taylor test, energy.

Manufactured solutions (MMS) for the fully coupled problem are written once, in UFL, as
functions of the reference coordinates X and a time constant.  The body force, the heat
supply, the traction and the surface flux data are derived from those same expressions
with the constitutive functions of :mod:`skin_fenicsx.model.constitutive` (UFL ``diff``,
``grad``, ``div``) and the material law of the problem (any registered law,
:mod:`skin_fenicsx.model.materials`), so the solver and the data share one definition of
the model.

Two families of exact solutions are used:

* :func:`smooth_solution` — smooth in X (sines and cosines), affine in t: the spatial
  study.  Its sources use the backward-Euler difference of the exact solution, which for
  an affine time dependence is the exact rate, so one step has no time error.
* :func:`affine_solution` — affine in X, non-polynomial in t: the time study.  Its sources
  use the exact time derivative, and the spatial error is (nearly) zero because P1/Q1
  reproduce affine fields.

Boundary data of :class:`ManufacturedProblem`: on the top face Z = 1 the exact traction
P N and the exact outward heat flux Q·N, the latter split into Newton cooling with the
Nanson area ratio (computed from the discrete u) plus the remaining flux data; on the
other five faces u and ϑ are the exact solution (Dirichlet).

Units: mm, s, N, K.  Every reduction is over the mesh communicator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import ufl
from dolfinx import fem, mesh as dmesh
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from .. import compat
from ..model import constitutive as cm
from ..model.materials import DEFAULT_MATERIAL, MaterialLaw, get_law
from ..config import SolverSpec
from ..output.observers import Observer
from ..solve.newton import NewtonSolver
from ..model.weakform import (BDF2Rate, Material, MixedFields, Switches, bdf_coefficients,
                              coupled_residual)

__all__ = ["MMSParameters", "MMS_PARAMETERS", "MMS_SOLVER", "mms_law", "mms_material",
           "smooth_solution",
           "affine_solution", "manufactured_data", "ManufacturedProblem", "unit_cube",
           "observed_rates", "spatial_level", "spatial_study", "temporal_study", "step_times",
           "taylor_test",
           "newton_orders", "quadratic_tail", "deformed_heated_state", "random_direction",
           "tangent_check",
           "energy_balance", "EnergyLedger", "block_indices", "global_sum", "dirichlet_reaction"]

TOP = 1  # facet tag of the top face Z = 1 of the unit cube


@dataclass(frozen=True)
class MMSParameters:
    """Material and surface values of the manufactured solutions (dermis-like).

    E, ν, ρ, c, k0 are the dermis values of Table 1 (McBride et al. 2016).  Four values
    are scaled up so that each term is a fair part of the balance on a 1 mm cube:
    α (×10), ω_b (×100), q_met (×1000), h (×50).
    """
    E: float = 10.2  # N/mm²
    nu: float = 0.48
    rho: float = 1116e-9  # kg/mm³
    c: float = 3300e3  # N mm/(kg K)
    k0: float = 0.445  # N/(s K)
    omega_b: float = 0.125  # 1/s
    q_met: float = 0.368  # N/(mm² s)
    alpha: float = 1e-3  # 1/K
    rho_b: float = 1060e-9
    c_b: float = 3770e3
    T_art: float = 310.15  # K
    T0: float = 310.15  # K, reference temperature ϑ0
    h: float = 0.4  # N/(mm s K)
    T_ext: float = 298.15  # K


MMS_PARAMETERS = MMSParameters()
#: Newton settings of the MMS solves: tight, so that the algebraic error is far below
#: the discretisation error on the finest mesh.
MMS_SOLVER = SolverSpec(rtol=1e-11, atol_u=1e-12, atol_T=1e-13, max_it=20)
ALL_TERMS = Switches()  # every term of the model on, Nanson area ratio


# ---------------------------------------------------------------- exact solutions
def smooth_solution(X, t, T0, amplitude: float = 1.0):
    """(u, ϑ) smooth in X, affine in t; ‖Grad u‖ ≈ 0.2, ϑ spans about 20 K at t = 1 s.

    ``amplitude`` scales u and ϑ − ϑ0 (1 for the published study).
    """
    pi = ufl.pi
    x, y, z = X[0], X[1], X[2]
    g = amplitude * (1.0 + 0.5 * t)
    u = g * ufl.as_vector((
        0.03 * ufl.sin(pi * y) * (1.0 + z) + 0.02 * x * x,
        0.04 * ufl.sin(pi * z) * ufl.cos(0.5 * pi * x),
        -0.035 * (1.0 + x) * ufl.sin(0.5 * pi * y) + 0.025 * z * z))
    theta = T0 + g * (4.0 * ufl.sin(0.5 * pi * x) * (1.0 + y)
                      - 3.0 * ufl.cos(pi * z) * (1 - 0.3 * y))
    return u, theta


_G = ((0.10, 0.06, -0.04), (-0.05, 0.12, 0.03), (0.04, -0.03, -0.14))
_A = (6.0, -4.0, 7.0)


def affine_solution(X, t, T0):
    """(u, ϑ) affine in X (a homogeneous deformation, a linear temperature), smooth in t."""
    G = ufl.as_matrix(_G)
    a = ufl.as_vector(_A)
    u = (1.0 + 0.8 * ufl.sin(2.0 * t)) * (G * X)
    theta = T0 + (1.0 - 0.5 * ufl.cos(3.0 * t)) * ufl.dot(a, X) + 2.0 * ufl.exp(-t)
    return u, theta


def mms_law(law: str | MaterialLaw = DEFAULT_MATERIAL) -> MaterialLaw:
    """A registered law by name (or the law itself)."""
    return law if isinstance(law, MaterialLaw) else get_law(law)


def mms_material(mesh, p: MMSParameters = MMS_PARAMETERS,
                 law: str | MaterialLaw = DEFAULT_MATERIAL) -> Material:
    """Constants of the manufactured solutions for ``law``: each parameter it reads from
    ``p`` (a field of that name) or from the law's :meth:`MaterialLaw.example_values`."""
    law = mms_law(law)
    c = lambda v: fem.Constant(mesh, PETSc.ScalarType(v))  # noqa: E731
    example = law.example_values()
    values = {n: c(getattr(p, n) if hasattr(p, n) else example[n]) for n in law.parameters}
    return Material.single(law, values, omega_b=c(p.omega_b), q_met=c(p.q_met),
                           rho_b=c(p.rho_b), c_b=c(p.c_b), theta_art=c(p.T_art),
                           theta0=c(p.T0))


def manufactured_data(u, theta, u_rate, theta_rate, mat: Material, sw: Switches, N, h,
                      theta_ext):
    """Sources and boundary data that make (u, ϑ) solve the model (strong form).

    ``u_rate``/``theta_rate`` are the rates used in the energy balance (exact or the
    backward-Euler difference).  Returns a dict: body_force B = −Div P, heat supply
    r = c_F ϑ̇ + Div Q − J q + H_e (per reference volume), traction P N, and the flux data
    Q·N − h a (ϑ − ϑ_ext) that completes Newton cooling on the top face.
    """
    F = ufl.variable(ufl.Identity(3) + ufl.grad(u))
    J, C = ufl.det(F), F.T * F
    th = ufl.variable(theta)
    (part,) = mat.laws  # one law on the whole cube
    P = cm.piola_stress(part.law, F, th, part.params)
    Q = cm.heat_flux(part.law, F, C, ufl.grad(theta), part.params, pullback=sw.duhamel_pullback)
    zero = 0 * theta
    q_per = (cm.pennes_supply(th, mat.rho_b, mat.c_b, mat.omega_b, mat.theta_art)
             if sw.perfusion else zero)
    q_met = cm.metabolic_supply(mat.q_met) if sw.metabolism else zero
    H_e = cm.thermoelastic_heating(P, th, ufl.grad(u_rate)) if sw.thermoelastic_heating \
        else zero
    r = mat.c_F * theta_rate + ufl.div(Q) - cm.reference_supply(J, q_per + q_met) + H_e
    a = cm.area_ratio(J, C, N, sw.area_ratio)
    cooling = cm.newton_cooling_flux(th, h, theta_ext, a)
    terms = dict(storage=mat.c_F * theta_rate, conduction=ufl.div(Q),
                 perfusion=cm.reference_supply(J, q_per),
                 metabolism=cm.reference_supply(J, q_met), thermoelastic=H_e)
    return dict(body_force=-ufl.div(P), supply=r, traction=P * N,
                flux=ufl.dot(Q, N) - cooling, terms=terms, cooling=cooling,
                normal_flux=ufl.dot(Q, N))


# ------------------------------------------------------------------ MPI helpers
def global_sum(form, comm) -> float:
    """Assembled scalar form, summed over ranks."""
    return comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


def block_indices(W, names=("u", "T")) -> dict:
    """{field: owned local dof indices in the mixed space W}, for blockwise norms."""
    n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
    out = {}
    for i, name in enumerate(names):
        _, dofs = compat.collapse(W, i)
        dofs = np.asarray(dofs, dtype=np.int32)
        out[name] = dofs[dofs < n_owned]
    return out


def dirichlet_reaction(residual_form, bcs, comm) -> float:
    """Sum over the Dirichlet dofs of the residual assembled without boundary conditions.

    For the heat equation this is the heat per unit time that enters through the
    Dirichlet boundary in the discrete balance (sum of rows = test function 1).
    """
    b = fem_petsc.assemble_vector(fem.form(residual_form))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    owned = [bc.dof_indices()[0][:bc.dof_indices()[1]] for bc in bcs]
    dofs = np.unique(np.concatenate(owned)) if owned else np.zeros(0, dtype=np.int32)
    local = float(np.sum(b.array_r[dofs])) if dofs.size else 0.0
    b.destroy()
    return comm.allreduce(local, op=MPI.SUM)


# -------------------------------------------------------------- the MMS problem
class ManufacturedProblem:
    """The coupled problem on the unit cube with manufactured data (see module docs).

    ``mode="spatial"``: one backward-Euler step t0 -> t0 + dt, previous state the exact
    solution, sources from the backward-Euler difference (no time error).
    ``mode="temporal"``: steps from the interpolated initial state, sources from the
    exact time derivative at the new time level.
    """

    def __init__(self, mesh, exact=smooth_solution, mode="spatial", dt=1.0, t0=0.0,
                 quadrature_degree=2, params: MMSParameters = MMS_PARAMETERS,
                 sw: Switches = ALL_TERMS, solver: SolverSpec = MMS_SOLVER,
                 scheme: str = "be", volumetric: str = "standard", degree: int = 1,
                 law: str | MaterialLaw = DEFAULT_MATERIAL):
        if volumetric not in ("standard", "mixed"):
            raise ValueError(f"volumetric {volumetric!r} is not 'standard' or 'mixed'")
        if degree not in (1, 2) or (degree == 2 and volumetric != "standard"):
            raise ValueError(f"degree {degree!r}: 1, or 2 with volumetric 'standard'")
        self.mixed, self.degree = volumetric == "mixed", degree
        sw = replace(sw, volumetric=volumetric)
        if mode not in ("spatial", "temporal"):
            raise ValueError(f"mode {mode!r} is not 'spatial' or 'temporal'")
        if scheme not in ("be", "bdf2") or (scheme == "bdf2" and mode != "temporal"):
            raise ValueError(f"scheme {scheme!r}: 'be', or 'bdf2' in temporal mode")
        self.mesh, self.exact, self.mode, self.params = mesh, exact, mode, params
        self.p_scale = params.E / (2 * (1 + params.nu))  # the mixed option's pressure scale
        self.scheme, self._dt_prev = scheme, None
        self.t_old, self.t_new, self.dt = self._const(t0), self._const(t0 + dt), self._const(dt)
        self._spaces()
        self.X = ufl.SpatialCoordinate(mesh)
        self.material = mms_material(mesh, params, law)
        previous, rates = self._exact_and_rates()
        top, dirichlet = self._top_and_dirichlet_facets()
        self._forms(previous, rates, top, quadrature_degree, sw)
        self._boundary_conditions(dirichlet)
        blocks = block_indices(self.W)
        if self.mixed:  # Θ and p rows are tested with the displacement rows (as in scenes)
            n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
            extra = [m[m < n_owned] for m in (self.map_Theta, self.map_p)]
            blocks["u"] = np.sort(np.concatenate([blocks["u"], *extra]))
        self.newton = NewtonSolver(self.residual, self.jacobian, self.w, self.bcs,
                                   blocks, solver, mesh.comm,
                                   det_F=self.diagnostics["J"], degree=quadrature_degree)
        # initial state and guess: the exact solution at t0
        self._set_exact(self.w_n, t0)
        self.w.x.array[:] = self.w_n.x.array
        self.histories = []

    def _const(self, value):
        return fem.Constant(self.mesh, PETSc.ScalarType(value))

    def _spaces(self):
        """The mixed space (u, ϑ) of the degree (mixed option: P2/Q2 u, P1/Q1 ϑ, Θ, p), its
        functions and collapsed sub-spaces."""
        cell = compat.cell_name(self.mesh)
        el_u = compat.lagrange_element(cell, 2 if self.mixed else self.degree, shape=(3,))
        el_T = compat.lagrange_element(cell, self.degree)
        els = [el_u, el_T] + ([el_T, el_T] if self.mixed else [])
        self.W = W = compat.function_space(self.mesh, compat.mixed_element(els))
        self.w, self.w_n, self.w_nm1 = fem.Function(W), fem.Function(W), fem.Function(W)
        self.V_u, self.map_u = compat.collapse(W, 0)
        self.V_T, self.map_T = compat.collapse(W, 1)
        if self.mixed:
            _, self.map_Theta = compat.collapse(W, 2)
            _, self.map_p = compat.collapse(W, 3)

    def _exact_and_rates(self):
        """The exact (u, ϑ) at the new time; the previous state and the rates of the sources.

        ``spatial``: previous state exact, rates the backward-Euler difference;
        ``temporal``: previous state the discrete w_n, rates the exact time derivatives.
        """
        T0 = self.params.T0
        tv = ufl.variable(self.t_new)
        self.u_exact, self.theta_exact = self.exact(self.X, tv, T0)
        if self.mode == "spatial":
            u_prev, th_prev = self.exact(self.X, self.t_old, T0)
            rates = ((self.u_exact - u_prev) / self.dt, (self.theta_exact - th_prev) / self.dt)
        else:
            u_prev, th_prev = ufl.split(self.w_n)
            rates = (ufl.diff(self.u_exact, tv), ufl.diff(self.theta_exact, tv))
        return (u_prev, th_prev), rates

    def _top_and_dirichlet_facets(self):
        """Facet tags of the top face Z = 1 and the indices of the other boundary facets."""
        mesh = self.mesh
        fdim = mesh.topology.dim - 1
        mesh.topology.create_connectivity(fdim, mesh.topology.dim)
        top = dmesh.locate_entities_boundary(mesh, fdim, lambda x: np.isclose(x[2], 1.0))
        ext = dmesh.exterior_facet_indices(mesh.topology)
        tags = dmesh.meshtags(mesh, fdim, np.sort(top).astype(np.int32),
                              np.full(len(top), TOP, dtype=np.int32))
        return tags, np.setdiff1d(ext, top)

    def _forms(self, previous, rates, tags, q: int, sw: Switches):
        """Manufactured data, residual (with the top traction) and Jacobian."""
        mesh, mat = self.mesh, self.material
        dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": q})
        ds = ufl.Measure("ds", domain=mesh, subdomain_data=tags,
                         metadata={"quadrature_degree": q})
        h, T_ext = self._const(self.params.h), self._const(self.params.T_ext)
        data = manufactured_data(self.u_exact, self.theta_exact, *rates, mat, sw,
                                 ufl.FacetNormal(mesh), h, T_ext)
        self.data = data
        parts, tests = ufl.split(self.w), ufl.TestFunctions(self.W)
        u, theta = parts[:2]
        v, s = tests[:2]
        self.rate = self.dt
        if self.scheme == "bdf2":
            self.rate = BDF2Rate(self._const(1.0), self._const(0.0),
                                 *ufl.split(self.w_nm1)[:2])
        form, self.diagnostics = coupled_residual(
            u=u, theta=theta, u_n=previous[0], theta_n=previous[1], v=v, s=s, mat=mat,
            dt=self.rate, dx=dx, ds_cool=ds(TOP), h=h, theta_ext=T_ext, sw=sw,
            body_force=data["body_force"], extra_supply=data["supply"],
            flux_data=data["flux"], ds_flux=ds(TOP), fbar=self._mixed_fields(previous))
        self.residual = form - ufl.inner(data["traction"], v) * ds(TOP)
        self._ds_top = ufl.Measure("ds", domain=mesh, subdomain_data=tags,
                                   metadata={"quadrature_degree": 6})(TOP)
        self.jacobian = ufl.derivative(self.residual, self.w, ufl.TrialFunction(self.W))

    def _mixed_fields(self, previous):
        """Θ and p of the mixed option (None otherwise); in spatial mode the previous Θ
        is J of the exact previous displacement."""
        if not self.mixed:
            return None
        parts, tests = ufl.split(self.w), ufl.TestFunctions(self.W)
        Theta_n = ufl.split(self.w_n)[2] if self.mode == "temporal" else \
            ufl.det(ufl.Identity(3) + ufl.grad(previous[0]))
        return MixedFields(parts[2], Theta_n, parts[3], tests[2], tests[3], self.p_scale,
                           ufl.split(self.w_nm1)[2])

    def _exact_volume(self):
        """(Θ, p̃) of the exact state: J of the exact u and ∂Ψ_λ/∂Θ there, over the scale."""
        (part,) = self.material.laws
        J = ufl.variable(ufl.det(ufl.Identity(3) + ufl.grad(self.u_exact)))
        psi = part.law.volumetric_energy(J, self.theta_exact, part.params)
        return J, ufl.diff(psi, J) / self.p_scale

    def _boundary_conditions(self, facets):
        """u and ϑ equal to the (interpolated) exact solution on ``facets``."""
        fdim = self.mesh.topology.dim - 1
        W = self.W
        self.g_u, self.g_T = fem.Function(self.V_u), fem.Function(self.V_T)
        self._ip_u = fem.Expression(self.u_exact, compat.interpolation_points(self.V_u))
        self._ip_T = fem.Expression(self.theta_exact, compat.interpolation_points(self.V_T))
        dofs_u = fem.locate_dofs_topological((W.sub(0), self.V_u), fdim, facets)
        dofs_T = fem.locate_dofs_topological((W.sub(1), self.V_T), fdim, facets)
        self.bcs = [fem.dirichletbc(self.g_u, dofs_u, W.sub(0)),
                    fem.dirichletbc(self.g_T, dofs_T, W.sub(1))]

    def _interpolate_exact(self, t):
        """g_u, g_T <- exact solution at time t (new time level constant set to t)."""
        self.t_new.value = t
        self.g_u.interpolate(self._ip_u)
        self.g_T.interpolate(self._ip_T)
        self.g_u.x.scatter_forward()
        self.g_T.x.scatter_forward()

    def _set_exact(self, f, t):
        keep = float(self.t_new.value)
        self._interpolate_exact(t)
        f.x.array[self.map_u] = self.g_u.x.array
        f.x.array[self.map_T] = self.g_T.x.array
        if self.mixed:  # Θ and p̃ of the exact state, at the ϑ nodes
            g = fem.Function(self.V_T)
            for expr, m in zip(self._exact_volume(), (self.map_Theta, self.map_p)):
                g.interpolate(fem.Expression(expr, compat.interpolation_points(self.V_T)))
                f.x.array[m] = g.x.array
        f.x.scatter_forward()
        self._interpolate_exact(keep)

    def step(self, t_new: float, guess: str = "previous"):
        """One step to ``t_new`` from the state in ``w_n`` (BDF2: and ``w_nm1``; its first
        step is backward Euler).  ``guess``: Newton starts from ``w_n`` (``previous``) or
        from the interpolated exact solution at ``t_new`` (``exact``)."""
        dt = t_new - float(self.t_old.value)
        self.dt.value = dt
        if self.scheme == "bdf2":
            self.rate.a0.value, self.rate.a2.value, _ = bdf_coefficients(dt, self._dt_prev)
        if guess == "exact":
            self._set_exact(self.w, t_new)
        self._interpolate_exact(t_new)
        if guess != "exact":
            self.w.x.array[:] = self.w_n.x.array
        self.w.x.scatter_forward()
        res = self.newton.solve()
        if not res.converged:
            raise RuntimeError(f"MMS Newton did not converge at t = {t_new}: {res.reason}")
        self.histories.append(res.history)
        self.w_nm1.x.array[:] = self.w_n.x.array
        self.w_n.x.array[:] = self.w.x.array
        self.t_old.value = t_new
        self._dt_prev = dt
        return res

    def set_exact_state(self, t: float) -> None:
        """The iterate ``w`` <- the interpolated exact solution at time ``t``."""
        self._set_exact(self.w, t)

    def solve_again(self, t_new: float):
        """Newton from the current iterate for the data at ``t_new`` (after a change of
        the exact solution's constants: continuation in the data); the state is kept."""
        self._interpolate_exact(t_new)
        return self.newton.solve()

    def errors(self, degree: int = 6) -> dict:
        """L2 norms and H1 seminorms of the errors in u and ϑ at the current time."""
        dxe = ufl.Measure("dx", domain=self.mesh, metadata={"quadrature_degree": degree})
        u, theta = ufl.split(self.w)[:2]
        eu, eT = u - self.u_exact, theta - self.theta_exact
        comm = self.mesh.comm
        out = {}
        for name, e in (("u", eu), ("T", eT)):
            out[f"{name}_L2"] = math.sqrt(global_sum(ufl.inner(e, e) * dxe, comm))
            out[f"{name}_H1"] = math.sqrt(global_sum(ufl.inner(ufl.grad(e), ufl.grad(e)) * dxe,
                                                     comm))
        return out

    def exact_scales(self, degree: int = 6) -> dict:
        """Size of the exact solution: max-like RMS of ‖Grad u‖, range of ϑ (diagnostic)."""
        dxe = ufl.Measure("dx", domain=self.mesh, metadata={"quadrature_degree": degree})
        G = ufl.grad(self.u_exact)
        comm = self.mesh.comm
        rms = math.sqrt(global_sum(ufl.inner(G, G) * dxe, comm))
        vol = global_sum(fem.Constant(self.mesh, PETSc.ScalarType(1.0)) * dxe, comm)
        T = self.g_T.x.array
        n = self.V_T.dofmap.index_map.size_local
        tmin = comm.allreduce(float(T[:n].min()) if n else math.inf, op=MPI.MIN)
        tmax = comm.allreduce(float(T[:n].max()) if n else -math.inf, op=MPI.MAX)
        return dict(grad_u_rms=rms / math.sqrt(vol), theta_range=tmax - tmin)

    def term_sizes(self, degree: int = 6) -> dict:
        """RMS over the cube (or the top face) of each term of the exact balance."""
        comm = self.mesh.comm
        dxe = ufl.Measure("dx", domain=self.mesh, metadata={"quadrature_degree": degree})
        rms = lambda e, m: math.sqrt(global_sum(ufl.inner(e, e) * m, comm))  # noqa: E731
        out = {f"heat.{k}": rms(v, dxe) for k, v in self.data["terms"].items()}
        out["momentum.body_force"] = rms(self.data["body_force"], dxe)
        out["top.cooling"] = rms(self.data["cooling"], self._ds_top)
        out["top.normal_flux"] = rms(self.data["normal_flux"], self._ds_top)
        out["top.traction"] = rms(self.data["traction"], self._ds_top)
        return out

    def displacement_spectrum(self, k: int = 3, shift: float = 1000.0) -> dict:
        """The ``k`` smallest eigenvalues of K_uu x = λ M x at the current state ``w``.

        K_uu is the displacement block of the Jacobian on the free (non-Dirichlet) dofs,
        the Hessian of the potential energy in u at fixed ϑ (the MMS loads are dead);
        M is the L2 mass matrix of u on the same dofs, so λ (N/mm⁴) does not depend on
        the mesh size through the basis.  On nested meshes the conforming spaces grow,
        and the smallest λ of the finer one is at most that of the coarser (Rayleigh-Ritz,
        up to quadrature): a negative λ on some mesh means that the energy's second
        variation at the state is indefinite, that is, the equilibrium is unstable and
        Newton's Jacobian passes through singular points on the way to it.  Serial only:
        SciPy shift-invert at σ = −``shift``, which returns the smallest eigenvalues when
        all are above σ (σ is lowered fourfold until the smallest found is).

        Returns
        -------
        dict
            ``values``: the eigenvalues, ascending; ``top_share``: the share of the lowest
            mode's squared nodal values on the top face Z = 1 and the node plane below it.
        """
        import scipy.sparse as sp
        import scipy.sparse.linalg as sla
        if self.mesh.comm.size > 1:
            raise RuntimeError("displacement_spectrum runs on one rank")
        w, dw = ufl.TestFunction(self.W), ufl.TrialFunction(self.W)
        mass = fem.form(ufl.inner(ufl.split(dw)[0], ufl.split(w)[0])
                        * ufl.dx(domain=self.mesh))
        self._interpolate_exact(float(self.t_new.value))

        def csr(form):
            A = fem_petsc.assemble_matrix(form)
            A.assemble()
            ai, aj, av = A.getValuesCSR()
            out = sp.csr_matrix((av, aj, ai), shape=A.getSize())
            A.destroy()
            return out

        fixed = np.concatenate([bc.dof_indices()[0] for bc in self.bcs])
        keep = ~np.isin(self.map_u, fixed)
        free = np.asarray(self.map_u)[keep]
        bs = self.V_u.dofmap.index_map_bs  # map_u runs over the collapsed dofs, node-major
        z = np.repeat(self.V_u.tabulate_dof_coordinates()[:, 2], bs)[keep]
        K = csr(self.newton.J_form)[free][:, free]
        K = (0.5 * (K + K.T)).tocsc()
        M = csr(mass)[free][:, free].tocsc()
        while True:
            vals, vecs = sla.eigsh(K, k=k, M=M, sigma=-shift, which="LM")
            order = np.argsort(vals)
            if vals[order[0]] > -0.5 * shift:
                break
            shift *= 4.0
        planes = np.unique(np.round(z, 12))
        mode = vecs[:, order[0]] ** 2
        return dict(values=vals[order],
                    top_share=float(mode[z >= planes[-2] - 1e-9].sum() / mode.sum()))

    def destroy(self):
        self.newton.destroy()


# ------------------------------------------------------------------------ rates
def observed_rates(h, e) -> np.ndarray:
    """Observed orders log(e_i-1 / e_i) / log(h_i-1 / h_i) between successive levels."""
    h, e = np.asarray(h, dtype=float), np.asarray(e, dtype=float)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


def unit_cube(n: int, cell_type: str, comm=MPI.COMM_WORLD):
    ct = getattr(dmesh.CellType, cell_type)
    return dmesh.create_unit_cube(comm, n, n, n, cell_type=ct)


def spatial_level(n: int, cell_type: str, quadrature_degree: int = 2, comm=MPI.COMM_WORLD,
                  dt: float = 1.0, exact=smooth_solution, params: MMSParameters = MMS_PARAMETERS,
                  solver: SolverSpec = MMS_SOLVER, volumetric: str = "standard",
                  guess: str = "previous", degree: int = 1,
                  law: str | MaterialLaw = DEFAULT_MATERIAL) -> dict:
    """One MMS step on the unit cube of n³ (hex) or 6n³ (tet) cells: errors and sizes
    (``volumetric``, ``guess``, ``degree``: see :class:`ManufacturedProblem` and its
    ``step``; ``law`` a registered material law)."""
    prob = ManufacturedProblem(unit_cube(n, cell_type, comm), exact, mode="spatial", dt=dt,
                               quadrature_degree=quadrature_degree, params=params,
                               solver=solver, volumetric=volumetric, degree=degree, law=law)
    try:
        res = prob.step(dt, guess)
        row = dict(n=n, h=1.0 / n, dofs=prob.W.dofmap.index_map.size_global
                   * prob.W.dofmap.index_map_bs, newton=res.iterations,
                   history=res.history, **prob.errors())
        row.update(prob.exact_scales())
    finally:
        prob.destroy()
    return row


def spatial_study(cell_type: str, sizes=(2, 4, 8, 16), **kw) -> list[dict]:
    """:func:`spatial_level` on each mesh size (keywords are passed on)."""
    return [spatial_level(n, cell_type, **kw) for n in sizes]


def step_times(m: int, t_end: float, pattern: str = "uniform") -> np.ndarray:
    """The m step end times of a step pattern on (0, t_end].

    ``uniform``: equal steps; ``alternating``: steps in the ratio 1 : 2 : 1 : 2 ... (the
    size changes by a factor of 2 at every step; m even).
    """
    if pattern == "uniform":
        widths = np.ones(m)
    elif pattern == "alternating":
        widths = np.tile([1.0, 2.0], m // 2 + 1)[:m]
    else:
        raise ValueError(f"step pattern {pattern!r} is not 'uniform' or 'alternating'")
    return t_end * np.cumsum(widths) / widths.sum()


def temporal_study(n: int = 8, steps=(4, 8, 16, 32), t_end: float = 1.0,
                   cell_type: str = "hexahedron", comm=MPI.COMM_WORLD, scheme: str = "be",
                   pattern: str = "uniform",
                   law: str | MaterialLaw = DEFAULT_MATERIAL) -> list[dict]:
    """Time steps on a fixed mesh with the affine-in-space solution (no space error):
    errors at t_end; ``dt`` is the largest step of each run."""
    rows = []
    mesh = unit_cube(n, cell_type, comm)
    for m in steps:
        times = step_times(m, t_end, pattern)
        dt_max = float(np.max(np.diff(np.concatenate([[0.0], times]))))
        prob = ManufacturedProblem(mesh, affine_solution, mode="temporal", dt=times[0],
                                   scheme=scheme, law=law)
        for t in times:
            prob.step(float(t))
        rows.append(dict(steps=m, dt=dt_max, **prob.errors()))
        prob.destroy()
    return rows


# ------------------------------------------------------------- tangent checks
def taylor_test(residual, jacobian, w, dw, eps, blocks: dict, comm) -> dict:
    """Taylor remainders of the assembled residual R and Jacobian J at state ``w``.

    r0(ε) = ‖R(w + ε dw) − R(w)‖ (first order), r1(ε) = ‖R(w + ε dw) − R(w) − ε J dw‖
    (second order if J is the derivative of R), both per field block.  No boundary
    conditions are applied: the whole form is checked.  ``w`` is restored.
    """
    F_form, J_form = fem.form(residual), fem.form(jacobian)
    wvec = compat.petsc_vec(w)
    w0 = wvec.copy()
    dvec = compat.petsc_vec(dw)

    def assemble_R():
        w.x.scatter_forward()
        b = fem_petsc.assemble_vector(F_form)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b

    def norms(vec):
        arr = vec.getArray(readonly=True)
        return {k: math.sqrt(comm.allreduce(float(np.dot(arr[i], arr[i])), op=MPI.SUM))
                for k, i in blocks.items()}

    R0 = assemble_R()
    A = fem_petsc.assemble_matrix(J_form)
    A.assemble()
    Jd = R0.duplicate()
    A.mult(dvec, Jd)
    r0 = {k: [] for k in blocks}
    r1 = {k: [] for k in blocks}
    for e in eps:
        w0.copy(wvec)
        wvec.axpy(e, dvec)
        R = assemble_R()
        R.axpy(-1.0, R0)
        for k, v in norms(R).items():
            r0[k].append(v)
        R.axpy(-e, Jd)
        for k, v in norms(R).items():
            r1[k].append(v)
        R.destroy()
    w0.copy(wvec)
    w.x.scatter_forward()
    for obj in (R0, A, Jd, w0):
        obj.destroy()
    eps = np.asarray(eps, dtype=float)
    out = dict(eps=eps.tolist())
    for k in blocks:
        out[k] = dict(r0=r0[k], r1=r1[k], order0=observed_rates(eps, r0[k]).tolist(),
                      order1=observed_rates(eps, r1[k]).tolist())
    return out


def newton_orders(norms) -> np.ndarray:
    """Convergence orders q_k = log(r_k+1 / r_k) / log(r_k / r_k-1) of a residual history."""
    r = np.asarray(norms, dtype=float)
    return np.log(r[2:] / r[1:-1]) / np.log(r[1:-1] / r[:-2])


# ------------------------------------------ tangent and Newton on a scene's problem
def random_direction(problem, scales: dict, rng):
    """A direction on ``problem.W`` for a Taylor test: uniform in (−1, 1) times
    ``scales[field]`` on each named field block (``u``, ``T``, ``Jbar``, ``Theta``,
    ``p``), ghosts updated."""
    dw = fem.Function(problem.W)
    for name, scale in scales.items():
        idx = problem._maps[name]
        dw.x.array[idx] = scale * rng.uniform(-1, 1, len(idx))
    compat.petsc_vec(dw).ghostUpdate(addv=PETSc.InsertMode.INSERT,
                                     mode=PETSc.ScatterMode.FORWARD)
    return dw


def deformed_heated_state(problem, f, scale: float = 1.0):
    """Put a smooth deformed, heated state into ``f`` (a function on ``problem.W``).

    ‖Grad u‖ up to about 0.2 · scale and ϑ − ϑ_core up to 20 K · scale over the block.
    """
    cfg = problem.cfg
    X = ufl.SpatialCoordinate(problem.mesh)
    H, L = cfg.thickness, cfg.mesh.length
    u = scale * ufl.as_vector((0.15 * X[0] * ufl.cos(X[2] / H),
                               0.10 * X[1] * ufl.sin(X[0] / L),
                               -0.2 * X[2] * (1 + 0.3 * ufl.sin(X[1] / L))))
    theta = cfg.T_core + scale * 20.0 * (X[2] / H) ** 2 * (1 + 0.2 * X[0] / L)
    for i, expr in ((0, u), (1, theta)):
        Vs, dofs = compat.collapse(problem.W, i)
        g = fem.Function(Vs)
        g.interpolate(fem.Expression(expr, compat.interpolation_points(Vs)))
        f.x.array[np.asarray(dofs)] = g.x.array
    f.x.scatter_forward()


def tangent_check(cfg, comm=MPI.COMM_WORLD, eps=tuple(2.0 ** -k for k in range(7)),
                  seed: int = 3) -> dict:
    """Taylor test of a scene's assembled Jacobian, then one Newton solve from that state.

    State: :func:`deformed_heated_state` (w) with w_n at 0.8 of it, Δt = 0.5 s, so the
    storage and thermoelastic heating terms are active.  Directions: random dof values
    (1e-3 mm, 0.1 K) in u only, in ϑ only, and in both.
    Newton: the step from w_n to the scene's boundary data at t = 0.5 s.
    """
    from ..app.scene import build_problem  # the scene path: config -> geometry -> problem

    problem = build_problem(cfg, comm)
    deformed_heated_state(problem, problem.w, 1.0)
    deformed_heated_state(problem, problem.w_n, 0.8)
    problem.set_time(0.5, 0.5)
    blocks = problem.field_blocks()
    _, dofs_u = compat.collapse(problem.W, 0)
    _, dofs_T = compat.collapse(problem.W, 1)
    rng = np.random.default_rng(seed + comm.rank)
    out = dict(taylor={}, dofs=problem.num_dofs())
    for name, parts in (("u", (1e-3, 0.0)), ("T", (0.0, 0.1)), ("u+T", (1e-3, 0.1))):
        dw = fem.Function(problem.W)
        dw.x.array[np.asarray(dofs_u)] = parts[0] * rng.uniform(-1, 1, len(dofs_u))
        dw.x.array[np.asarray(dofs_T)] = parts[1] * rng.uniform(-1, 1, len(dofs_T))
        # make ghost values agree with their owners
        compat.petsc_vec(dw).ghostUpdate(addv=PETSc.InsertMode.INSERT,
                                         mode=PETSc.ScatterMode.FORWARD)
        out["taylor"][name] = taylor_test(problem.residual, problem.jacobian, problem.w, dw,
                                          eps, blocks, comm)
    problem.w.x.array[:] = problem.w_n.x.array
    problem.w.x.scatter_forward()
    tight = SolverSpec(rtol=1e-14, atol_u=1e-20, atol_T=1e-20, max_it=30)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs, blocks,
                          tight, comm)
    res = newton.solve()
    newton.destroy()
    out["newton"] = dict(history=res.history, iterations=res.iterations, reason=res.reason)
    return out


def quadratic_tail(history, floor: float = 1e-14, pairs: int = 3):
    """Scaled residuals of a Newton history and its observed order of convergence.

    r_k = max over fields of ‖R_f^k‖ / ‖R_f^0‖.  The order is the least-squares slope of
    log r_k+1 against log r_k over the last ``pairs`` steps whose r_k+1 is above
    ``floor`` (round-off): 2 for Newton's quadratic convergence, 1 for a linear one.
    Returns (r, order); order is nan if fewer than ``pairs`` steps are available.
    """
    r = np.array([max(h[k] / history[0][k] for k in h) for h in history])
    above = np.nonzero(r[1:] > floor)[0] + 1  # indices k+1 of usable pairs (r_k, r_k+1)
    if above.size < pairs:
        return r, float("nan")
    nxt = above[-pairs:]
    x, y = np.log(r[nxt - 1]), np.log(r[nxt])
    return r, float(np.polyfit(x, y, 1)[0])


# --------------------------------------------------------------- energy balance
class EnergyLedger(Observer):
    """Observer of a rigid-conductor run that books the heat of every accepted step.

    After each converged solve (the problem holds the new state in ``w`` and the
    previous one in ``w_n``) it evaluates, with Δt of the step: the source heat
    Δt ∫ (q_per + q_met) dV, the Newton cooling −Δt ∫ h (ϑ − ϑ_ext) dA and the heat
    through the Dirichlet faces, Δt times the sum of the residual (assembled without
    boundary conditions) over the Dirichlet dofs.  A rejected attempt is dropped; an
    accepted step adds the change of the stored heat E = ∫ c_F (ϑ − ϑ0) dV.
    """

    def __init__(self, problem, comm):
        self.problem, self.comm = problem, comm
        mat, ph, th = problem.material, problem.cfg.physics, problem.w
        self._stored = fem.form(mat.c_F * (th - mat.theta0) * problem.dx)
        q = 0 * th
        if ph.perfusion:
            q += cm.pennes_supply(th, mat.rho_b, mat.c_b, mat.omega_b, mat.theta_art)
        if ph.metabolism:
            q += cm.metabolic_supply(mat.q_met)
        self._source = fem.form(q * problem.dx) if ph.perfusion or ph.metabolism else None
        ds_cool = problem.cooling_measure()
        self._cooling = None if ds_cool is None else fem.form(
            cm.newton_cooling_flux(th, problem.h, problem.T_ext) * ds_cool)
        self.E0 = self.E = self._value(self._stored)
        self.steps: list[dict] = []
        self._pending = None

    def _value(self, form) -> float:
        if form is None:
            return 0.0
        return self.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)

    def after_solve(self, result):
        self._pending = None
        if not result.converged:
            return
        p, dt = self.problem, float(self.problem.dt.value)
        self._pending = dict(source=dt * self._value(self._source),
                             cooling=-dt * self._value(self._cooling),
                             dirichlet=dt * dirichlet_reaction(p.residual, p.bcs, self.comm))

    def on_reject(self, t, dt, reason):
        self._pending = None

    def on_step(self, rec):
        E = self._value(self._stored)
        self.steps.append(dict(t=rec.t, **self._pending, stored_change=E - self.E, E=E))
        self.E, self._pending = E, None

    def totals(self) -> dict:
        """The balance over the steps so far (see :func:`energy_balance`)."""
        totals = {k: sum(s[k] for s in self.steps) for k in ("source", "cooling", "dirichlet")}
        change = self.E - self.E0
        supplied = sum(totals.values())
        scale = max(abs(change), *(abs(v) for v in totals.values()))
        return dict(E0=self.E0, E_end=self.E, stored_change=change, supplied=supplied,
                    relative_error=abs(change - supplied) / scale, steps=self.steps, **totals)


def energy_balance(cfg, comm=MPI.COMM_WORLD) -> dict:
    """Heat balance of a rigid-conductor scene over its run, step by step.

    The scene's own time loop (:func:`skin_fenicsx.app.scene.build_solvers`) runs the config
    with an :class:`EnergyLedger`.  Backward Euler makes E_end − E_0 equal to the sum of
    the boundary and source heat up to the Newton tolerance.

    Parameters
    ----------
    cfg
        A config with ``physics.mechanics: false``.
    comm
        The communicator of the run.

    Returns
    -------
    dict
        ``E0``, ``E_end``, ``stored_change``, ``supplied`` and its parts ``dirichlet``,
        ``cooling``, ``source`` (mJ), ``relative_error`` (|change − supplied| over the
        largest of them) and ``steps`` (per step: t, the parts, stored_change, E).
    """
    from ..app.scene import build_problem, build_solvers

    if cfg.physics.mechanics:
        raise ValueError("energy_balance needs a rigid conductor (physics.mechanics: false)")
    problem = build_problem(cfg, comm)
    newton, stepper = build_solvers(problem, cfg, comm)
    ledger = EnergyLedger(problem, comm)
    try:
        stepper.run(0.0, cfg.time.dt_initial, observers=[ledger])
    finally:
        newton.destroy()
    return ledger.totals()
