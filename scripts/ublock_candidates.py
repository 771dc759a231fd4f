#!/usr/bin/env python
"""Preconditioners for the displacement block on one Jacobian (run under mpirun).

For each level of ``--levels`` (``mesh.refine`` of the demo mesh in the paper's scene),
extracts the displacement block of the first Newton system and solves it by CG with each
candidate of :data:`skin_fenicsx.evidence.ublock.CANDIDATES`.  Writes
docs/ublock_candidates.md.  Usage:

    mpirun -n 2 .venv/bin/python scripts/ublock_candidates.py [--levels 1 2] [--doc FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--candidates", nargs="+", default=None)
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "ublock_candidates.md")
    a = ap.parse_args(argv)

    from mpi4py import MPI

    from skin_fenicsx.evidence.docs_registry import command_of, stamp  # the start revision

    from skin_fenicsx.evidence import bench, ublock
    from skin_fenicsx.evidence.bench import Case
    from skin_fenicsx.config import config_from_dict

    comm = MPI.COMM_WORLD
    names = a.candidates or list(ublock.CANDIDATES)
    sections = []
    for level in a.levels:
        tree = bench.case_tree(Case(f"G1L{level}", 0.5, "fs-direct", comm.size, 1.0))
        cfg = config_from_dict(tree, source=f"G1 level {level}")
        A, b, data = ublock.u_block(cfg, comm)
        rows = []
        for name in names:
            rows.append((name, ublock.run_candidate(name, A, b, data, comm)))
            if comm.rank == 0:
                print(f"level {level} {name}: {rows[-1]}", flush=True)
        sections.append((f"Level {level}: {data['u_dofs']:,} displacement dofs "
                         f"({data['dofs']:,} in all)", rows))
        A.destroy()
        b.destroy()
    if comm.rank == 0:
        a.doc.write_text(ublock.render(sections, comm.size))
        stamp(a.doc, "ublock_candidates", f"mpirun -n {comm.size} .venv/bin/python "
              + command_of("scripts/ublock_candidates.py", argv))
        print(f"wrote {a.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
