#!/usr/bin/env python3
"""Second-order time integration, PETSc TS against our BDF2 stepper: writes
docs/time_integration.md.

Runs the rigid-conductor scene (thermal only) on the coarse mesh of configs/demo.yaml
over 0..50 s with PETSc TS (BDF2, ARKIMEX L2, θ = 0.5, each with TSAdapt basic) and our
BDF2 stepper at tol_T = 1, 0.3, 0.1 K, against a tight reference, on one process.  Runs,
error measure and report: :mod:`skin_fenicsx.evidence.ts_compare`.

``--quick``: a tiny mesh over 2 s, one tolerance, TS BDF2 only, the report in a temporary
folder (a few seconds after the forms are compiled).

Usage (a few minutes on one free core):
    .venv/bin/python scripts/ts_compare.py [--quick] [--out docs/time_integration.md]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mpi4py import MPI  # noqa: E402

from skin_fenicsx.evidence import ts_compare  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="tiny mesh, 2 s, one tolerance; report in a temporary folder")
    ap.add_argument("--out", type=Path, help="the report (default docs/time_integration.md)")
    a = ap.parse_args(argv)
    if a.out is not None:
        out = a.out
    elif a.quick:
        out = Path(tempfile.mkdtemp(prefix="ts-compare-quick-")) / "time_integration.md"
    else:
        out = ROOT / "docs" / "time_integration.md"
    args = argv if argv is not None else sys.argv[1:]
    command = " ".join([".venv/bin/python scripts/ts_compare.py",
                        *(shlex.quote(str(x)) for x in args)])
    plan = ts_compare.Plan.quick() if a.quick else ts_compare.Plan()
    comm = MPI.COMM_WORLD
    log = print if comm.rank == 0 else (lambda *a: None)
    out = comm.bcast(out, root=0)
    res = ts_compare.compare(plan, comm, log=log)
    text = ts_compare.report_text(res, command)
    if comm.rank == 0:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
        stamp(out, "time_integration", command_of("scripts/ts_compare.py", argv))
        print(f"[ts_compare] wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
