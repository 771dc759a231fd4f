#!/usr/bin/env python3
"""What the coupled direct solver costs: MUMPS's estimates and measured factorisations of
the standard and mixed formulations on the demo and paper meshes, and the first steps of
the mixed paper-mesh scene with its factors out of core.

Runs the cases of ``skin_fenicsx/evidence/direct_cost.py`` (or those of ``--cases``, which
replace their earlier results in the .json; the others are kept) and writes
docs/direct_cost.md (and its .json).

    mpirun -n 2 .venv/bin/python scripts/direct_cost.py                  # about 30 min
    mpirun -n 2 .venv/bin/python scripts/direct_cost.py --cases demo,demo-mixed --steps 0
    .venv/bin/python scripts/direct_cost.py --report-only
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import direct_cost as D  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402
from skin_fenicsx.evidence.report import revision, stack_line  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", default=",".join(c.key for c in D.CASES),
                   help="comma-separated case keys")
    p.add_argument("--steps", type=float, default=1.0,
                   help="run the mixed paper-mesh scene out of core to this time, s "
                        "(0: not at all)")
    p.add_argument("--out", type=Path, default=ROOT / "direct_cost_out",
                   help="run directory of the scene (replaced by each run)")
    p.add_argument("--output", type=Path, default=ROOT / "docs" / "direct_cost.md")
    p.add_argument("--report-only", action="store_true", help="redraw from the .json")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    data = args.output.with_suffix(".json")
    results = json.loads(data.read_text()) if data.is_file() else {}
    known = {c.key: c for c in D.CASES}
    if not args.report_only:
        load0 = os.getloadavg()[0]
        command = " ".join(["scripts/direct_cost.py", *(argv or sys.argv[1:])])
        log = print if comm.rank == 0 else (lambda *a, **k: None)
        for key in [k for k in args.cases.split(",") if k]:
            if key not in known:
                p.error(f"--cases: unknown case {key!r}; known: {', '.join(known)}")
            results[key] = D.measure(known[key], comm, log=log)
            results[key]["command"] = command
            if comm.rank == 0:  # each case kept as soon as it is measured
                data.write_text(json.dumps(results, indent=1) + "\n")
        if args.steps > 0:
            results["scene"] = D.first_steps(known["paper-mixed"], args.steps, args.out,
                                             comm)
        results["_meta"] = dict(command=command, ranks=comm.size, revision=revision(),
                                stack=stack_line(), memory_mb=D.machine_memory_mb(),
                                load=f"{load0:.1f} / {os.getloadavg()[0]:.1f}")
    if comm.rank == 0:
        data.write_text(json.dumps(results, indent=1) + "\n")
        args.output.write_text(D.render(results))
        stamp(args.output, "direct_cost", command_of("scripts/direct_cost.py", argv))
        print(f"wrote {args.output}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
