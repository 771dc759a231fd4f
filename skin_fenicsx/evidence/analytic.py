"""Closed-form solutions of the model and checks of scene runs against them.

Each ``check_*`` function takes a :class:`~skin_fenicsx.config.Config` (read from
``configs/verification/*.yaml``), runs it through the real path (config -> geometry ->
problem -> solver -> outputs, :func:`skin_fenicsx.app.scene.run_scene`) unless told that the
run directory already holds the results, reads the run's outputs through
:class:`~skin_fenicsx.output.rundir.RunDirectory` and returns measured and closed-form values
side by side.  Nothing is asserted here: the pass criteria are in
:mod:`skin_fenicsx.evidence.verify`.

The closed forms use NumPy/SciPy only, never UFL, so they are independent of the code
under test.  Units: mm, s, N, K.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.optimize import brentq

from ..output.rundir import RunDirectory

__all__ = ["lame", "piola_diagonal", "free_expansion_stretch", "uniaxial_lateral_stretch",
           "pennes_steady", "PennesProfile", "erfc_profile", "refined",
           "check_free_expansion", "check_compression", "check_pennes", "check_erfc"]


# ----------------------------------------------------------------- closed forms
def lame(E, nu):
    lmbda = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    return lmbda, mu


def piola_diagonal(stretches, dT, E, nu, alpha):
    """Diagonal of P (eq. 8 of McBride et al. 2016) for F = diag(stretches), ϑ − ϑ0 = dT.

    P = (λ ln J − μ) F⁻ᵀ + μ F − 3ακ J⁻¹ (ϑ − ϑ0)(1 − ln J) F⁻ᵀ.
    """
    s = np.asarray(stretches, dtype=float)
    lmbda, mu = lame(E, nu)
    kappa = lmbda + 2 * mu / 3
    J = float(np.prod(s))
    lnJ = math.log(J)
    return (lmbda * lnJ - mu) / s + mu * s - 3 * alpha * kappa * dT * (1 - lnJ) / (J * s)


def free_expansion_stretch(E, nu, alpha, dT):
    """Uniform stretch s with P(sI, ϑ0 + dT) = 0."""
    return brentq(lambda s: piola_diagonal([s, s, s], dT, E, nu, alpha)[0], 0.5, 2.0,
                  xtol=1e-15, rtol=1e-15)


def uniaxial_lateral_stretch(stretch, E, nu, alpha, dT):
    """Lateral stretch a of F = diag(a, a, stretch) with traction-free sides (P_xx = 0)."""
    return brentq(lambda a: piola_diagonal([a, a, stretch], dT, E, nu, alpha)[0], 0.3, 3.0,
                  xtol=1e-15, rtol=1e-15)


def _layer_basis(layer, blood, perfusion: bool, metabolism: bool) -> dict:
    """The basis of one layer's solution in ζ (depth within the layer).

    ϑ(ζ) = c(ζ) + A a(ζ) + B b(ζ); with ``d`` the derivatives in ζ.  A perfused layer
    (w = ρ_b c_b ω_b > 0) has exponentials around ϑ_art + q/w, an unperfused one the
    parabola −q ζ²/(2k) plus an affine part.
    """
    w = blood.rho * blood.c * layer.omega_b if perfusion else 0.0
    q = layer.q_met if metabolism else 0.0
    d, k = layer.thickness, layer.k0
    if w > 0:
        m = math.sqrt(w / k)
        base = blood.T_art + q / w
        return dict(c=lambda z: base + 0 * z, dc=lambda z: 0 * z,
                    a=lambda z: np.exp(-m * z), da=lambda z: -m * np.exp(-m * z),
                    b=lambda z: np.exp(-m * (d - z)), db=lambda z: m * np.exp(-m * (d - z)))
    return dict(c=lambda z: -q * z * z / (2 * k), dc=lambda z: -q * z / k,
                a=lambda z: z, da=lambda z: 1.0 + 0 * z,
                b=lambda z: 1.0 + 0 * z, db=lambda z: 0 * z)


def _stack_coefficients(layers, basis, T_top, T_bottom) -> np.ndarray:
    """(A_k, B_k) of every layer: the two boundary values, and the continuity of ϑ and of
    k ϑ' at each interface (2n linear equations)."""
    n = len(layers)
    M, rhs = np.zeros((2 * n, 2 * n)), np.zeros(2 * n)
    p = basis[0]
    M[0, 0:2] = p["a"](0.0), p["b"](0.0)
    rhs[0] = T_top - p["c"](0.0)
    for i in range(n - 1):
        row, d = 1 + 2 * i, layers[i].thickness
        pi, pj = basis[i], basis[i + 1]
        ki, kj = layers[i].k0, layers[i + 1].k0
        M[row, 2 * i:2 * i + 2] = pi["a"](d), pi["b"](d)
        M[row, 2 * i + 2:2 * i + 4] = -pj["a"](0.0), -pj["b"](0.0)
        rhs[row] = pj["c"](0.0) - pi["c"](d)
        M[row + 1, 2 * i:2 * i + 2] = ki * pi["da"](d), ki * pi["db"](d)
        M[row + 1, 2 * i + 2:2 * i + 4] = -kj * pj["da"](0.0), -kj * pj["db"](0.0)
        rhs[row + 1] = kj * pj["dc"](0.0) - ki * pi["dc"](d)
    p, d = basis[-1], layers[-1].thickness
    M[-1, 2 * n - 2:] = p["a"](d), p["b"](d)
    rhs[-1] = T_bottom - p["c"](d)
    return np.linalg.solve(M, rhs)


class PennesProfile:
    """The steady temperature of a layer stack as a function of depth below the top.

    ``profile(depth)`` is ϑ (K), ``profile.flux(depth)`` is k ϑ' (d/d depth, N/mm²)
    just inside the layer holding ``depth``; ``profile.interfaces`` are the depths of
    the interfaces (mm).
    """

    def __init__(self, layers, basis, coef):
        self.layers, self.basis, self.coef = layers, basis, coef
        self.tops = np.concatenate([[0.0], np.cumsum([l.thickness for l in layers])])
        self.interfaces = self.tops[1:-1]

    def _evaluate(self, depth, c: str, a: str, b: str, with_k: bool) -> np.ndarray:
        depth = np.atleast_1d(np.asarray(depth, dtype=float))
        out = np.empty_like(depth)
        n = len(self.layers)
        for j, D in enumerate(depth):
            i = min(int(np.searchsorted(self.tops, D, side="right")) - 1, n - 1)
            z, p = D - self.tops[i], self.basis[i]
            k = self.layers[i].k0 if with_k else 1.0
            out[j] = k * (p[c](z) + self.coef[2 * i] * p[a](z) + self.coef[2 * i + 1] * p[b](z))
        return out

    def __call__(self, depth) -> np.ndarray:
        return self._evaluate(depth, "c", "a", "b", False)

    def flux(self, depth) -> np.ndarray:
        """k ϑ' (d/d depth) just inside the layer containing each depth."""
        return self._evaluate(depth, "dc", "da", "db", True)


def pennes_steady(layers, blood, T_top, T_bottom, perfusion=True, metabolism=True):
    """Steady 1D Pennes conduction through a layer stack (rigid, J = 1).

    In each layer k ϑ'' + ρ_b c_b ω_b (ϑ_art − ϑ) + q_met = 0; ϑ continuous and k ϑ'
    continuous at the interfaces; ϑ = T_top on the top, T_bottom on the bottom.

    Parameters
    ----------
    layers
        The layer specs, top first (thickness, k0, omega_b, q_met).
    blood
        The blood spec (rho, c, T_art).
    T_top, T_bottom
        Temperatures (K) of the top and bottom faces.
    perfusion, metabolism
        Whether the Pennes and metabolic sources are on.

    Returns
    -------
    PennesProfile
        ϑ(depth below the top), with ``flux`` and ``interfaces``.
    """
    basis = [_layer_basis(l, blood, perfusion, metabolism) for l in layers]
    return PennesProfile(layers, basis, _stack_coefficients(layers, basis, T_top, T_bottom))


def erfc_profile(depth, t, T_initial, T_surface, diffusivity):
    """Semi-infinite solid, surface temperature stepped at t = 0: ϑ(depth, t)."""
    depth = np.asarray(depth, dtype=float)
    arg = depth / (2.0 * math.sqrt(diffusivity * t))
    return T_initial + (T_surface - T_initial) * np.vectorize(math.erfc)(arg)


# ------------------------------------------------------------------ run helpers
def refined(cfg, factor: int):
    """``cfg`` with ``factor`` times the cells through every layer."""
    return replace(cfg, layers=tuple(replace(l, cells=l.cells * factor) for l in cfg.layers))


def _run(cfg, outdir: Path, run: bool, comm) -> RunDirectory:
    """Run ``cfg`` into ``outdir`` (unless ``run`` is false) and return its reader."""
    from ..app.scene import run_scene

    if run:
        run_scene(cfg, outdir, overwrite=True, comm=comm, quiet=True)
    comm.barrier()
    rd = RunDirectory(outdir)
    if not rd.summary():
        raise FileNotFoundError(f"{outdir}: no summary.json")
    return rd


def _one_layer(cfg):
    if len(cfg.layers) != 1:
        raise ValueError(f"{cfg.source}: this check needs exactly one layer")
    return cfg.layers[0]


def check_free_expansion(cfg, outdir: Path, run: bool = True, comm=MPI.COMM_WORLD) -> dict:
    """Unconstrained block at a uniform ϑ = T_initial: stretch s of P(sI, ϑ) = 0, σ = 0.

    Parameters
    ----------
    cfg
        A one-layer config with ``T_initial`` ≠ ϑ_core and free faces.
    outdir
        Its run directory.
    run
        Run the config first (else ``outdir`` already holds the run).
    comm
        The communicator of the run.

    Returns
    -------
    dict
        ``stretch``, ``status``, the pairs (run, closed form) ``J``,
        ``green_strain_norm``, ``cauchy_stress_norm``, ``temperature_C`` ((min, max), value)
        and ``stress_scale`` 3ακ|Δϑ| (N/mm²).
    """
    summary = _run(cfg, outdir, run, comm).summary()
    layer = _one_layer(cfg)
    dT = cfg.T_initial - cfg.T_core
    s = free_expansion_stretch(layer.E, layer.nu, layer.alpha, dT)
    snap = summary["snapshots"][f"{cfg.time.t_end:g}"]
    lmbda, mu = lame(layer.E, layer.nu)
    return dict(
        stretch=s, status=summary["status"],
        J=(snap["min_J"], s ** 3),
        green_strain_norm=(snap["max_green_strain_norm"], math.sqrt(3) * (s * s - 1) / 2),
        cauchy_stress_norm=(snap["max_cauchy_stress_norm"], 0.0),
        # stress scale: the thermal stress a confined block would carry
        stress_scale=3 * layer.alpha * (lmbda + 2 * mu / 3) * abs(dT),
        temperature_C=((snap["min_temperature_C"], snap["max_temperature_C"]),
                       cfg.T_initial - 273.15))


def check_compression(cfg, outdir: Path, run: bool = True, comm=MPI.COMM_WORLD) -> dict:
    """Homogeneous compression of one layer at a uniform temperature.

    ``boundary.lateral: confined`` -> F = diag(1, 1, λ); ``free`` (with a sliding
    bottom) -> uniaxial stress, F = diag(a, a, λ) with P_xx = 0.  λ = 1 − depth/H.
    Compares the run's outputs (min J, max ‖E‖, max ‖σ‖) and, from a solve of the same
    config, every component of P in every cell and the reaction force on the top face.

    Parameters
    ----------
    cfg
        A one-layer config pressed by ``indenter.depth`` at ``indenter.T_press``.
    outdir
        Its run directory.
    run
        Run the config first (else ``outdir`` already holds the run).
    comm
        The communicator of the run.

    Returns
    -------
    dict
        ``stretches``, ``P_closed`` (diagonal of P, N/mm²), ``status``, the pairs (run,
        closed form) ``J``, ``green_strain_norm``, ``cauchy_stress_norm`` and
        ``top_force`` (N), and ``P_max_abs_error`` over all cells and components.
    """
    summary = _run(cfg, outdir, run, comm).summary()
    layer = _one_layer(cfg)
    dT = cfg.indenter.T_press - cfg.T_core
    lam = 1.0 - cfg.indenter.depth / layer.thickness
    if cfg.boundary.lateral == "confined":
        a = 1.0
    else:
        a = uniaxial_lateral_stretch(lam, layer.E, layer.nu, layer.alpha, dT)
    s = np.array([a, a, lam])
    P = piola_diagonal(s, dT, layer.E, layer.nu, layer.alpha)
    sigma = P * s / np.prod(s)
    E = (s * s - 1) / 2
    snap = summary["snapshots"][f"{cfg.time.t_end:g}"]
    out = dict(stretches=s.tolist(), P_closed=P.tolist(), status=summary["status"],
               J=(snap["min_J"], float(np.prod(s))),
               green_strain_norm=(snap["max_green_strain_norm"], float(np.linalg.norm(E))),
               cauchy_stress_norm=(snap["max_cauchy_stress_norm"],
                                   float(np.linalg.norm(sigma))))
    out.update(_solve_and_read_P(cfg, np.diag(P), comm))
    return out


def _solve_and_read_P(cfg, P_exact, comm) -> dict:
    """Build the config's problem, step it to t_end, compare P per cell and the reaction."""
    from dolfinx import fem
    from petsc4py import PETSc

    from .. import compat
    from ..app.scene import build_problem
    from ..solve.newton import NewtonSolver
    from ..solve.stepping import TimeStepper
    from .verification import dirichlet_reaction

    problem = build_problem(cfg, comm)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver, comm)
    TimeStepper(problem, newton, cfg.time, breakpoints=[cfg.indenter.t_press]).run(
        0.0, cfg.time.dt_initial)
    newton.destroy()
    V0 = problem.V0
    pts = compat.interpolation_points(V0)
    n = problem.mesh.topology.index_map(3).size_local
    P, comp = problem.diagnostics["P"], fem.Function(V0)
    local = 0.0
    for i in range(3):
        for j in range(3):
            comp.interpolate(fem.Expression(P[i, j], pts))
            if n:
                local = max(local, float(np.abs(comp.x.array[:n] - P_exact[i, j]).max()))
    err = comm.allreduce(local, op=MPI.MAX)
    # reaction: residual rows of u_z on the top face (no boundary conditions applied)
    fdim = problem.mesh.topology.dim - 1
    facets = np.concatenate([problem.geometry.facets("patch"),
                             problem.geometry.facets("top_free")])
    Wz = problem.fields.u_space.sub(2)
    dofs = fem.locate_dofs_topological(Wz, fdim, facets)
    bc = fem.dirichletbc(PETSc.ScalarType(0.0), dofs, Wz)
    Fz = dirichlet_reaction(problem.residual, [bc], comm)
    area = cfg.mesh.length * cfg.mesh.width
    return dict(P_max_abs_error=err, top_force=(Fz, float(P_exact[2, 2]) * area))


def check_pennes(cfg, outdir: Path, factors=(1, 2, 4, 8), run: bool = True,
                 comm=MPI.COMM_WORLD) -> dict:
    """Steady 1D Pennes through the stack at ``factors`` times the config's cells.

    Parameters
    ----------
    cfg
        A rigid-conductor config with the whole top face at ``indenter.T_press`` and
        steps long enough to reach the steady state.
    outdir
        Parent of the run directories ``x<factor>``.
    factors
        Refinements of the cells through every layer.
    run
        Run the configs first (else the run directories hold them).
    comm
        The communicator of the runs.

    Returns
    -------
    dict
        ``levels`` (per factor: cells, h_max, max nodal error on the probes in K, status,
        last time), ``depths``, ``exact_dT`` and the closed-form ``interface_flux``
        (left, right) at each interface.
    """
    theta = pennes_steady(cfg.layers, cfg.blood, cfg.indenter.T_press, cfg.T_core,
                          cfg.physics.perfusion, cfg.physics.metabolism)
    depths = np.asarray(cfg.probe_depths)
    exact = theta(depths) - cfg.T_core
    levels = []
    for f in factors:
        c = refined(cfg, f)
        rd = _run(c, Path(outdir) / f"x{f}", run, comm)
        probes = rd.probes()
        err = np.abs(probes.values[-1] - exact)
        levels.append(dict(factor=f, cells=sum(l.cells for l in c.layers),
                           h_max=max(l.thickness / l.cells for l in c.layers),
                           max_error=float(err.max()), status=rd.summary()["status"],
                           t=float(probes.t[-1])))
    flux = [(float(theta.flux(z - 1e-12)[0]), float(theta.flux(z + 1e-12)[0]))
            for z in theta.interfaces]
    return dict(levels=levels, depths=depths.tolist(), exact_dT=exact.tolist(),
                interface_flux=flux)


def check_erfc(cfg, outdir: Path, levels=((1, 1), (2, 4)), times=None, run: bool = True,
               comm=MPI.COMM_WORLD) -> dict:
    """Early-time conduction into one layer after a sudden surface temperature change.

    Parameters
    ----------
    cfg
        A one-layer rigid conductor without sources, whole top face stepped to
        ``indenter.T_press`` at t = 0.
    outdir
        Parent of the run directories ``x<factor>_dt<divisor>``.
    levels
        (cell factor, time-step divisor) pairs; (1, 1), (2, 4) halve h and quarter Δt,
        so backward Euler (order 1) and P1/Q1 (order 2) errors fall alike.
    times
        Output times compared (default ``output.fields_at``).
    run
        Run the configs first (else the run directories hold them).
    comm
        The communicator of the runs.

    Returns
    -------
    dict
        ``diffusivity`` (mm²/s), ``times``, ``depths``, ``dT`` (the surface step, K) and
        ``levels`` (per level: factor, dt, h, max error over the probes at each time, status).
    """
    layer = _one_layer(cfg)
    kappa = layer.k0 / (layer.rho * layer.c)
    times = tuple(times or cfg.output.fields_at)
    depths = np.asarray(cfg.probe_depths)
    out = dict(diffusivity=kappa, times=list(times), depths=depths.tolist(), levels=[],
               dT=abs(cfg.indenter.T_press - cfg.T_initial))
    for f, div in levels:
        dt = cfg.time.dt_max / div
        c = replace(refined(cfg, f), time=replace(cfg.time, dt_max=dt, dt_initial=dt))
        rd = _run(c, Path(outdir) / f"x{f}_dt{div}", run, comm)
        probes = rd.probes()
        errs = []
        for tm in times:
            try:
                got = probes.at(tm) + cfg.T_core
            except KeyError as exc:
                raise RuntimeError(f"{rd.path}/probes.csv: {exc.args[0]}") from None
            exact = erfc_profile(depths, tm, cfg.T_initial, cfg.indenter.T_press, kappa)
            errs.append(float(np.abs(got - exact).max()))
        out["levels"].append(dict(factor=f, dt=dt, h=layer.thickness / (layer.cells * f),
                                  max_error=errs, status=rd.summary()["status"]))
    return out
