"""Closed-form solutions of the model and checks of scene runs against them.

Each ``check_*`` function takes a :class:`~skin_fenicsx.config.Config` (read from
``configs/verification/*.yaml``), runs it through the real path (config -> geometry ->
problem -> solver -> outputs, :func:`skin_fenicsx.scene.run_scene`) unless told that the
run directory already holds the results, reads the run's outputs (``probes.csv``,
``summary.json``) and returns measured and closed-form values side by side.  Nothing is
asserted here; the tests and ``scripts/verify.py`` decide.

The closed forms use NumPy/SciPy only, never UFL, so they are independent of the code
under test.  Units: mm, s, N, K.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from mpi4py import MPI
from scipy.optimize import brentq

__all__ = ["lame", "piola_diagonal", "free_expansion_stretch", "uniaxial_lateral_stretch",
           "pennes_steady", "erfc_profile", "refined", "read_probes", "read_summary",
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


def pennes_steady(layers, blood, T_top, T_bottom, perfusion=True, metabolism=True):
    """Steady 1D Pennes conduction through a layer stack (rigid, J = 1).

    In each layer k ϑ'' + ρ_b c_b ω_b (ϑ_art − ϑ) + q_met = 0; ϑ continuous and k ϑ'
    continuous at the interfaces; ϑ = T_top on the top, T_bottom on the bottom.  Perfused
    layers have exponentials, unperfused ones a parabola.  Returns ϑ(depth below top).
    """
    n = len(layers)
    tops = np.concatenate([[0.0], np.cumsum([l.thickness for l in layers])])
    pieces = []
    for l in layers:
        w = blood.rho * blood.c * l.omega_b if perfusion else 0.0
        q = l.q_met if metabolism else 0.0
        d = l.thickness
        if w > 0:
            m = math.sqrt(w / l.k0)
            base = blood.T_art + q / w
            # ϑ = base + A e^{−mζ} + B e^{−m(d−ζ)}, ζ depth within the layer
            pieces.append(dict(
                c=lambda z, base=base: base + 0 * z, dc=lambda z: 0 * z,
                a=lambda z, m=m: np.exp(-m * z), da=lambda z, m=m: -m * np.exp(-m * z),
                b=lambda z, m=m, d=d: np.exp(-m * (d - z)),
                db=lambda z, m=m, d=d: m * np.exp(-m * (d - z))))
        else:
            # ϑ = −q ζ²/(2k) + A ζ + B
            pieces.append(dict(
                c=lambda z, q=q, k=l.k0: -q * z * z / (2 * k),
                dc=lambda z, q=q, k=l.k0: -q * z / k,
                a=lambda z: z, da=lambda z: 1.0 + 0 * z,
                b=lambda z: 1.0 + 0 * z, db=lambda z: 0 * z))
    M = np.zeros((2 * n, 2 * n))
    rhs = np.zeros(2 * n)
    p = pieces[0]
    M[0, 0:2] = p["a"](0.0), p["b"](0.0)
    rhs[0] = T_top - p["c"](0.0)
    row = 1
    for i in range(n - 1):
        d = layers[i].thickness
        pi, pj = pieces[i], pieces[i + 1]
        ki, kj = layers[i].k0, layers[i + 1].k0
        # continuity of ϑ
        M[row, 2 * i:2 * i + 2] = pi["a"](d), pi["b"](d)
        M[row, 2 * i + 2:2 * i + 4] = -pj["a"](0.0), -pj["b"](0.0)
        rhs[row] = pj["c"](0.0) - pi["c"](d)
        # continuity of the flux k ϑ'
        M[row + 1, 2 * i:2 * i + 2] = ki * pi["da"](d), ki * pi["db"](d)
        M[row + 1, 2 * i + 2:2 * i + 4] = -kj * pj["da"](0.0), -kj * pj["db"](0.0)
        rhs[row + 1] = kj * pj["dc"](0.0) - ki * pi["dc"](d)
        row += 2
    p, d = pieces[-1], layers[-1].thickness
    M[row, 2 * n - 2:] = p["a"](d), p["b"](d)
    rhs[row] = T_bottom - p["c"](d)
    coef = np.linalg.solve(M, rhs)

    def evaluate(depth, c, a, b, factor):
        """Σ over the layer holding each depth of factor_i (c + C1 a + C2 b)(z)."""
        depth = np.atleast_1d(np.asarray(depth, dtype=float))
        out = np.empty_like(depth)
        for j, D in enumerate(depth):
            i = min(int(np.searchsorted(tops, D, side="right")) - 1, n - 1)
            z, pc = D - tops[i], pieces[i]
            out[j] = factor(i) * (pc[c](z) + coef[2 * i] * pc[a](z)
                                  + coef[2 * i + 1] * pc[b](z))
        return out

    def theta(depth):
        return evaluate(depth, "c", "a", "b", lambda i: 1.0)

    def flux(depth):
        """k ϑ' (d/d depth) just inside the layer containing ``depth``."""
        return evaluate(depth, "dc", "da", "db", lambda i: layers[i].k0)

    theta.flux = flux
    theta.interfaces = tops[1:-1]
    return theta


def erfc_profile(depth, t, T_initial, T_surface, diffusivity):
    """Semi-infinite solid, surface temperature stepped at t = 0: ϑ(depth, t)."""
    depth = np.asarray(depth, dtype=float)
    arg = depth / (2.0 * math.sqrt(diffusivity * t))
    return T_initial + (T_surface - T_initial) * np.vectorize(math.erfc)(arg)


# ------------------------------------------------------------------ run helpers
def refined(cfg, factor: int):
    """``cfg`` with ``factor`` times the cells through every layer."""
    return replace(cfg, layers=tuple(replace(l, cells=l.cells * factor) for l in cfg.layers))


def read_probes(path: Path):
    """probes.csv -> (times, values[time, probe]) in s and K (ϑ − ϑ_core)."""
    with open(path) as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return data[:, 0], data[:, 1:]


def read_summary(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def _run(cfg, outdir: Path, run: bool, comm):
    from .scene import run_scene

    if run:
        run_scene(cfg, outdir, overwrite=True, comm=comm, quiet=True)
    comm.barrier()
    return read_summary(outdir / "summary.json")


def _one_layer(cfg):
    if len(cfg.layers) != 1:
        raise ValueError(f"{cfg.source}: this check needs exactly one layer")
    return cfg.layers[0]


def check_free_expansion(cfg, outdir: Path, run: bool = True, comm=MPI.COMM_WORLD) -> dict:
    """Unconstrained block at a uniform ϑ = T_initial: stretch s of P(sI, ϑ) = 0, σ = 0."""
    summary = _run(cfg, outdir, run, comm)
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
    """
    summary = _run(cfg, outdir, run, comm)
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

    from . import compat
    from .geometry import FACETS
    from .scene import build_problem
    from .solver import NewtonSolver
    from .stepping import TimeStepper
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
    """Steady 1D Pennes through the stack at ``factors`` times the config's cells."""
    theta = pennes_steady(cfg.layers, cfg.blood, cfg.indenter.T_press, cfg.T_core,
                          cfg.physics.perfusion, cfg.physics.metabolism)
    depths = np.asarray(cfg.probe_depths)
    exact = theta(depths) - cfg.T_core
    levels = []
    for f in factors:
        c = refined(cfg, f)
        d = Path(outdir) / f"x{f}"
        summary = _run(c, d, run, comm)
        t, vals = read_probes(d / "probes.csv")
        err = np.abs(vals[-1] - exact)
        levels.append(dict(factor=f, cells=sum(l.cells for l in c.layers),
                           h_max=max(l.thickness / l.cells for l in c.layers),
                           max_error=float(err.max()), status=summary["status"],
                           t=float(t[-1])))
    return dict(levels=levels, depths=depths.tolist(), exact_dT=exact.tolist(),
                interface_flux=[(float(theta.flux(z - 1e-12)[0]), float(theta.flux(z + 1e-12)[0]))
                                for z in theta.interfaces])


def check_erfc(cfg, outdir: Path, levels=((1, 1), (2, 4)), times=None, run: bool = True,
               comm=MPI.COMM_WORLD) -> dict:
    """Early-time conduction into one layer after a sudden surface temperature change.

    ``levels``: (cell factor, time-step divisor) pairs; the pairs (1, 1), (2, 4) halve h
    and quarter Δt, so backward Euler (order 1) and P1/Q1 (order 2) errors fall alike.
    """
    layer = _one_layer(cfg)
    kappa = layer.k0 / (layer.rho * layer.c)
    times = tuple(times or cfg.output.fields_at)
    depths = np.asarray(cfg.probe_depths)
    out = dict(diffusivity=kappa, times=list(times), depths=depths.tolist(), levels=[])
    for f, div in levels:
        dt = cfg.time.dt_max / div
        c = replace(refined(cfg, f), time=replace(cfg.time, dt_max=dt, dt_initial=dt))
        d = Path(outdir) / f"x{f}_dt{div}"
        summary = _run(c, d, run, comm)
        t, vals = read_probes(d / "probes.csv")
        errs = []
        for tm in times:
            i = int(np.argmin(np.abs(t - tm)))
            if abs(t[i] - tm) > 1e-9:
                raise RuntimeError(f"no probe row at t = {tm} in {d}/probes.csv")
            exact = erfc_profile(depths, tm, cfg.T_initial, cfg.indenter.T_press, kappa)
            errs.append(float(np.abs(vals[i] + cfg.T_core - exact).max()))
        out["levels"].append(dict(factor=f, dt=dt, h=layer.thickness / (layer.cells * f),
                                  max_error=errs, status=summary["status"]))
    out["dT"] = abs(cfg.indenter.T_press - cfg.T_initial)
    return out
