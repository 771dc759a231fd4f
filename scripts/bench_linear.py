#!/usr/bin/env python
"""Linear solvers on one Jacobian of the paper-resolution scene (run under mpirun).

Assembles the coupled Jacobian of configs/full.yaml (92,500 dofs) at the first step's
predictor (t = 0.5 s) and reports, for the coupled MUMPS LU and for the block factors of
the default stack (ϑ LU, u LDLᵀ, block Gauss-Seidel under GMRES): factor entries,
factorisation time, time per preconditioner application and GMRES iterations to
relative 1e-6.  Writes docs/performance_linear.md.  Usage:

    mpirun -n 2 .venv/bin/python scripts/bench_linear.py [--config configs/full.yaml]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

ROOT = Path(__file__).resolve().parents[1]


def _ksp(comm, A, opts, prefix, splits=None):
    db = PETSc.Options()
    for k, v in opts.items():
        db[prefix + k] = v
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    if splits:
        ksp.getPC().setType("fieldsplit")
        ksp.getPC().setFieldSplitIS(*splits)
    ksp.setFromOptions()
    return ksp, db, opts


def measure(comm, A, b, opts, splits=None, reps=3):
    ksp, db, keys = _ksp(comm, A, opts, "lin_", splits)
    x = b.duplicate()
    t0 = time.perf_counter()
    ksp.setUp()
    ksp.solve(b, x)  # the factorisation happens here for the fieldsplit blocks
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(reps):
        x.set(0.0)
        ksp.solve(b, x)
    per_solve = (time.perf_counter() - t0) / reps
    its = max(1, ksp.getIterationNumber())
    r = b.duplicate()
    A.mult(x, r)
    r.axpy(-1.0, b)
    rel = r.norm() / b.norm()
    pc = ksp.getPC()
    subs = pc.getFieldSplitSubKSP() if splits else [ksp]
    entries = sum(s.getPC().getFactorMatrix().getMumpsInfog(29) for s in subs)
    for k in keys:
        db.delValue("lin_" + k)
    ksp.destroy()
    return dict(entries=entries, factor=first - per_solve, its=its,
                per_apply=per_solve / (its + 1), rel=rel)  # right preconditioning: its + 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "full.yaml")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "performance_linear.md")
    a = ap.parse_args(argv)

    import dolfinx.fem.petsc as fem_petsc
    from dolfinx import fem

    from skin_fenicsx import compat
    from skin_fenicsx.config import load_config
    from skin_fenicsx.linsolve import field_index_sets
    from skin_fenicsx.scene import build_problem

    comm = MPI.COMM_WORLD
    cfg = load_config(a.config)
    pb = build_problem(cfg, comm)
    pb.set_time(cfg.time.dt_max, cfg.time.dt_max)
    pb.predict(cfg.time.dt_max, None)
    F, J = fem.form(pb.residual), fem.form(pb.jacobian)
    A = fem_petsc.create_matrix(J)
    t0 = time.perf_counter()
    fem_petsc.assemble_matrix(A, J, bcs=pb.bcs)
    A.assemble()
    t_J = time.perf_counter() - t0
    b = fem_petsc.create_vector(F)
    w = compat.petsc_vec(pb.w)
    t0 = time.perf_counter()
    fem_petsc.assemble_vector(b, F)
    compat.apply_lifting(b, [J], [pb.bcs], [w], -1.0)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    compat.set_bc(b, pb.bcs, w, -1.0)
    t_F = time.perf_counter() - t0

    gm = {"ksp_type": "gmres", "ksp_pc_side": "right", "ksp_norm_type": "unpreconditioned",
          "ksp_rtol": 1e-6, "ksp_max_it": 200}
    mumps = {"pc_factor_mat_solver_type": "mumps", "mat_mumps_icntl_14": 80}
    rows = [("coupled LU (MUMPS)", measure(comm, A, b, {**gm, "pc_type": "lu", **mumps}))]
    sets = field_index_sets(pb.W, pb.field_blocks())
    fs = {**gm, "pc_fieldsplit_type": "multiplicative"}
    for f, kind in (("T", "lu"), ("u", "cholesky")):
        fs.update({f"fieldsplit_{f}_ksp_type": "preonly", f"fieldsplit_{f}_pc_type": kind,
                   **{f"fieldsplit_{f}_{k}": v for k, v in mumps.items()}})
    rows.append(("ϑ LU + u LDLᵀ, block Gauss-Seidel (default)",
                 measure(comm, A, b, fs, splits=[("T", sets["T"]), ("u", sets["u"])])))
    if comm.rank == 0:
        lines = ["# Linear solvers on one Jacobian at the paper's resolution", "",
                 f"Written by `scripts/bench_linear.py` on {comm.size} rank(s): "
                 f"{pb.num_dofs()} dofs, the first step's Jacobian (t = "
                 f"{cfg.time.dt_max:g} s).  Assembly: Jacobian {t_J:.2f} s, residual "
                 f"{t_F:.2f} s.  Factors fresh; GMRES to relative 1e-6 (true residual).", "",
                 "| preconditioner | factor entries | factorisation s | s per application | "
                 "GMRES iterations | final relative residual |", "|---|---|---|---|---|---|"]
        for name, m in rows:
            lines.append(f"| {name} | {m['entries']:.3g} | {m['factor']:.1f} | "
                         f"{m['per_apply']:.3f} | {m['its']} | {m['rel']:.1e} |")
        a.doc.parent.mkdir(parents=True, exist_ok=True)
        a.doc.write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
