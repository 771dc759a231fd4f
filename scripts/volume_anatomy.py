#!/usr/bin/env python3
"""Volume change inside the cells: F-bar, standard and mixed formulations at ν = 0.4999,
and the mixed formulation at 5 mm indentation.

Runs the cases of ``skin_fenicsx/evidence/volume_anatomy.py`` (or those of ``--cases``,
which replace their earlier results in the .json; the other cases are kept) and writes
docs/volume_anatomy.md (and its .json).

    .venv/bin/python scripts/volume_anatomy.py            # about 15 min on 1 core
    .venv/bin/python scripts/volume_anatomy.py --quick    # coarse mesh, short stages
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import stability as S  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402
from skin_fenicsx.evidence import volume_anatomy as V  # noqa: E402
from skin_fenicsx.evidence.report import revision  # noqa: E402
from skin_fenicsx.logs import configure  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="coarse mesh, stages of 2.5 s")
    p.add_argument("--cases", default=",".join(V.CASES), help="comma-separated case keys")
    p.add_argument("--output", type=Path, default=None, help="markdown report")
    p.add_argument("--report-only", action="store_true", help="redraw from the .json")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    configure(quiet=False, comm=comm)
    doc = args.output or (Path("/tmp/volume_anatomy-quick.md") if args.quick
                          else ROOT / "docs" / "volume_anatomy.md")
    data = doc.with_suffix(".json")
    if args.report_only:
        results = json.loads(data.read_text())
    else:  # the cases run now replace their earlier results; the others are kept
        results = json.loads(data.read_text()) if data.is_file() and not args.quick else {}
        command = " ".join(["scripts/volume_anatomy.py", *(argv or sys.argv[1:])])
        for key in [k for k in args.cases.split(",") if k]:
            scene = S.case_scene(key, coarse=args.quick, time_scale=0.1 if args.quick else 1.0)
            results[key] = V.run_anatomy(scene, comm)
            results[key].update(title=next(c.title for c in S.CASES if c.key == key),
                                command=command, ranks=comm.size, revision=revision())
        results["_meta"] = dict(command=command, ranks=comm.size)
    if comm.rank == 0:
        data.write_text(json.dumps(results, indent=1) + "\n")
        stab = ROOT / "docs" / "stability.json"
        doc.write_text(V.render(results, json.loads(stab.read_text()) if stab.is_file()
                                else None))
        stamp(doc, "volume_anatomy", command_of("scripts/volume_anatomy.py", argv))
        print(f"wrote {doc}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
