#!/usr/bin/env python
"""Linear solvers on one Jacobian of the paper-resolution scene (run under mpirun).

Assembles the coupled Jacobian of configs/full.yaml (92,500 dofs) at the first step's
predictor (t = 0.5 s) and reports, for the coupled MUMPS LU and for the block factors of
the default stack (ϑ LU, u LDLᵀ, block Gauss-Seidel under GMRES): factor entries,
factorisation time, time per preconditioner application and GMRES iterations to
relative 1e-6.  Both stacks are the project's own (``NewtonSolver`` with
``skin_fenicsx.solve.linsolve``), so the figures are those of the solver the runs use.
Writes docs/performance_linear.md.  Usage:

    mpirun -n 2 .venv/bin/python scripts/bench_linear.py [--config configs/full.yaml]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]


def measure(problem, spec, reps=3):
    """Assembly, factorisation and solve figures of stack ``spec`` on the first system."""
    from skin_fenicsx.solve.newton import NewtonSolver

    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), spec)
    newton._set_options(True)  # the stack's options, as during a Newton solve
    try:
        x = newton.wvec.copy()
        t0 = time.perf_counter()
        newton._jacobian(newton.snes, x, newton.A, newton.P or newton.A)
        t_J = time.perf_counter() - t0
        t0 = time.perf_counter()
        newton._residual(newton.snes, x, newton.b)
        t_F = time.perf_counter() - t0
        ksp = newton.snes.getKSP()
        ksp.setOperators(newton.A, newton.P or newton.A)
        ksp.setFromOptions()
        y = newton.b.duplicate()
        t0 = time.perf_counter()
        ksp.solve(newton.b, y)  # set-up (factorisation) + first solve
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(reps):
            ksp.solve(newton.b, y)
        per_solve = (time.perf_counter() - t0) / reps
        its = max(1, ksp.getIterationNumber())
        r = newton.b.duplicate()
        newton.A.mult(y, r)
        r.axpy(-1.0, newton.b)
        rel = r.norm() / newton.b.norm()
        pc = ksp.getPC()
        subs = pc.getFieldSplitSubKSP() if pc.getType() == "fieldsplit" else [ksp]
        entries = sum(s.getPC().getFactorMatrix().getMumpsInfog(29) for s in subs)
    finally:
        newton._set_options(False)
    out = dict(entries=entries, factor=first - per_solve, its=its, rel=rel, t_J=t_J, t_F=t_F,
               per_apply=per_solve / (its + 1))  # right preconditioning: its + 1
    newton.destroy()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "full.yaml")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "performance_linear.md")
    a = ap.parse_args(argv)

    from skin_fenicsx.config import load_config
    from skin_fenicsx.app.scene import build_problem
    from skin_fenicsx.evidence.docs_registry import command_of, stamp  # the start revision

    comm = MPI.COMM_WORLD
    cfg = load_config(a.config)
    problem = build_problem(cfg, comm)
    problem.set_time(cfg.time.dt_max, cfg.time.dt_max)
    problem.predict(cfg.time.dt_max, None)
    rows = [("coupled LU (MUMPS)", measure(problem, replace(cfg.solver, linear="mumps"))),
            (f"default: {cfg.solver.linear}, blocks {cfg.solver.blocks} "
             "(ϑ LU + u LDLᵀ, block Gauss-Seidel)", measure(problem, cfg.solver))]
    if comm.rank == 0:
        m0 = rows[0][1]
        lines = ["# Linear solvers on one Jacobian at the paper's resolution", "",
                 f"Written by `scripts/bench_linear.py` on {comm.size} rank(s): "
                 f"{problem.num_dofs()} dofs, the first step's Jacobian (t = "
                 f"{cfg.time.dt_max:g} s).  Assembly: Jacobian {m0['t_J']:.2f} s, residual "
                 f"{m0['t_F']:.2f} s.  Factors fresh; GMRES to relative "
                 f"{cfg.solver.ksp_rtol:g} (true residual).", "",
                 "| preconditioner | factor entries | factorisation s | s per application | "
                 "GMRES iterations | final relative residual |", "|---|---|---|---|---|---|"]
        for name, m in rows:
            lines.append(f"| {name} | {m['entries']:.3g} | {m['factor']:.1f} | "
                         f"{m['per_apply']:.3f} | {m['its']} | {m['rel']:.1e} |")
        a.doc.parent.mkdir(parents=True, exist_ok=True)
        a.doc.write_text("\n".join(lines) + "\n")
        stamp(a.doc, "performance_linear", f"mpirun -n {comm.size} .venv/bin/python "
              + command_of("scripts/bench_linear.py", argv))
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
