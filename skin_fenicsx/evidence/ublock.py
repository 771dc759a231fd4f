"""Preconditioners for the displacement block, compared on one Jacobian.

The displacement block of the first Newton system of the paper's scene (the predictor of
the first step) is extracted from the coupled Jacobian and solved by CG to a relative
residual of 1e-8 with each candidate of :data:`CANDIDATES`: algebraic multigrid (GAMG
with the rigid-body modes, hypre BoomerAMG with nodal coarsening), geometric multigrid
over the nested lattice levels with point smoothers, and the same with the column
smoother of :mod:`skin_fenicsx.solve.multigrid`; MUMPS Cholesky is the reference.
``scripts/ublock_candidates.py`` runs it under mpirun and writes
docs/ublock_candidates.md.
"""

from __future__ import annotations

import time
from dataclasses import replace

from petsc4py import PETSc

__all__ = ["CANDIDATES", "u_block", "run_candidate", "render"]

_CHEB = {"mg_levels_ksp_type": "chebyshev", "mg_levels_esteig_ksp_type": "cg",
         "mg_levels_ksp_max_it": 2}

#: name -> (description, options under the candidate's prefix, geometric levels, columns)
CANDIDATES = {
    "cholesky": ("MUMPS Cholesky (the direct block)",
                 {"pc_type": "cholesky", "pc_factor_mat_solver_type": "mumps"}, False, False),
    "gamg": ("GAMG, rigid-body modes, threshold 0.02, Chebyshev/Jacobi",
             {"pc_type": "gamg", "pc_gamg_threshold": 0.02, "pc_gamg_agg_nsmooths": 1,
              "mg_levels_pc_type": "jacobi", **_CHEB}, False, False),
    "gamg-sor": ("GAMG, rigid-body modes, threshold 0.05, Chebyshev/SOR",
                 {"pc_type": "gamg", "pc_gamg_threshold": 0.05, "pc_gamg_agg_nsmooths": 1,
                  "mg_levels_pc_type": "sor", **_CHEB}, False, False),
    "boomeramg": ("BoomerAMG, nodal coarsening, interpolation of the rigid-body modes",
                  {"pc_type": "hypre", "pc_hypre_type": "boomeramg",
                   "pc_hypre_boomeramg_nodal_coarsen": 6,
                   "pc_hypre_boomeramg_vec_interp_variant": 3,
                   "pc_hypre_boomeramg_strong_threshold": 0.7,
                   "pc_hypre_boomeramg_coarsen_type": "HMIS",
                   "pc_hypre_boomeramg_interp_type": "ext+i"}, False, False),
    "gmg-jacobi": ("geometric multigrid, Chebyshev/Jacobi smoother",
                   {"mg_levels_pc_type": "jacobi", **_CHEB}, True, False),
    "gmg-sor": ("geometric multigrid, Chebyshev/SOR smoother",
                {"mg_levels_pc_type": "sor", **_CHEB}, True, False),
    "gmg-columns": ("geometric multigrid, column block-Jacobi smoother (solver.blocks: mg)",
                    {}, True, True),
}


def u_block(cfg, comm):
    """(A_uu, b_u, problem data) of the first Newton system of ``cfg``."""
    from ..solve.linsolve import _u_dof_coordinates, field_index_sets, rigid_body_modes
    from ..app.scene import build_problem
    from ..solve.newton import NewtonSolver

    problem = build_problem(cfg, comm)
    dt = cfg.time.dt_max
    problem.set_time(dt, dt)
    problem.predict(dt, None)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), replace(cfg.solver, linear="mumps"))
    x = newton.wvec.copy()
    newton._jacobian(newton.snes, x, newton.A, newton.A)
    newton._residual(newton.snes, x, newton.b)
    space, blocks = problem.w.function_space, problem.field_blocks()
    sets = field_index_sets(space, blocks)
    A = newton.A.createSubMatrix(sets["u"], sets["u"])
    b = newton.b.getSubVector(sets["u"]).copy()
    ns = rigid_body_modes(space, blocks, comm)
    A.setNearNullSpace(ns)
    _, comp, X = _u_dof_coordinates(space, blocks)
    data = dict(dofs=problem.num_dofs(), u_dofs=A.getSize()[0], X=X, comp=comp, keep=(ns,))
    newton.destroy()
    return A, b, data


def run_candidate(name: str, A, b, data, comm, max_it: int = 300) -> dict:
    """CG with candidate ``name`` on A x = b: iterations, set-up and solve time, residual."""
    from ..solve.multigrid import LatticeMG, configure_options

    _, options, geometric, columns = CANDIDATES[name]
    prefix = f"ublock_{name.replace('-', '_')}_"
    opts = PETSc.Options()
    if geometric:
        configure_options(opts, prefix)
    for key, value in options.items():
        opts[prefix + key] = value
    opts[prefix + "ksp_type"] = "cg"
    opts[prefix + "ksp_rtol"] = 1e-8
    opts[prefix + "ksp_max_it"] = max_it
    opts[prefix + "ksp_norm_type"] = "unpreconditioned"
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    mg = None
    t0 = time.perf_counter()
    if geometric:
        mg = LatticeMG(data["X"], data["comp"], comm, None, columns=columns)
        mg.attach(ksp, A, A)
    ksp.setUp()
    setup = time.perf_counter() - t0
    y = b.duplicate()
    t0 = time.perf_counter()
    ksp.solve(b, y)
    solve = time.perf_counter() - t0
    r = b.duplicate()
    A.mult(y, r)
    r.axpy(-1.0, b)
    out = dict(its=ksp.getIterationNumber(), reason=int(ksp.getConvergedReason()),
               setup=comm.allreduce(setup, op=_max()), solve=comm.allreduce(solve, op=_max()),
               rel=r.norm() / b.norm(), levels=mg.num_levels if mg else None)
    for key in list(opts.getAll()):
        if key.startswith(prefix):
            opts.delValue(key)
    ksp.destroy()
    if mg is not None:
        mg.destroy()
    return out


def _max():
    from mpi4py import MPI

    return MPI.MAX


def render(sections, ranks: int) -> str:
    """The markdown of docs/ublock_candidates.md: one table per mesh level."""
    from .report import fmt, stack_line

    lines = ["# Preconditioners for the displacement block", "",
             "Written by `scripts/ublock_candidates.py` (`mpirun -n 2 .venv/bin/python "
             f"scripts/ublock_candidates.py`) on {ranks} rank(s); do not edit by hand.  "
             f"Software: {stack_line()}.  The displacement block of the first Newton system "
             "of the paper's scene (configs/full.yaml on the demo mesh G1 at the given "
             "`mesh.refine` level), CG to relative 1e-8 (true residual), at most 300 "
             "iterations.  Reason > 0: converged; −3: iteration limit; −8: the "
             "preconditioner is not positive definite; −11: the preconditioner failed "
             "(for GAMG with SOR, inside its Chebyshev smoother).  Set-up and solve times "
             "are the slowest rank's.", ""]
    for title, rows in sections:
        lines += [f"## {title}", "", "| preconditioner | levels | CG iterations | reason | "
                  "set-up s | solve s | final relative residual |", "|---|---|---|---|---|---|---|"]
        for name, r in rows:
            lines.append(f"| {CANDIDATES[name][0]} | {r['levels'] or '–'} | {r['its']} | "
                         f"{r['reason']} | {fmt(r['setup'], 3)} | {fmt(r['solve'], 3)} | "
                         f"{r['rel']:.1e} |")
        lines.append("")
    lines += ["Not measured: PCBDDC.  It needs the matrix as unassembled subdomain matrices "
              "(MATIS); dolfinx 0.5.2 assembles AIJ only, and a MATIS converted from the "
              "assembled matrix does not give BDDC the Neumann matrices it is built on.", ""]
    return "\n".join(lines)
