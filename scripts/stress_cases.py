#!/usr/bin/env python3
"""Hard cases of the skin model: writes docs/stability.md and docs/stability.json.

The cases, runners and criteria are in ``skin_fenicsx/evidence/stability.py``, the page
in ``skin_fenicsx/evidence/stability_report.py``.  Sections not run keep their results
from the JSON file next to the report, which is re-rendered from that file each time.

    .venv/bin/python scripts/stress_cases.py                   # all sections (about an hour)
    .venv/bin/python scripts/stress_cases.py --sections shock  # one section, others kept
    .venv/bin/python scripts/stress_cases.py --sections shock --schemes afc  # its rows only
    .venv/bin/python scripts/stress_cases.py --quick           # tiny plan, /tmp by default
    .venv/bin/python scripts/stress_cases.py --report-only     # redraw from the .json
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from mpi4py import MPI

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import stability as S  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402
from skin_fenicsx.evidence.stability_report import write_report  # noqa: E402
from skin_fenicsx.logs import configure  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sections", default=",".join(S.SECTIONS), help="comma-separated")
    p.add_argument("--cases", default="", help="comma-separated case keys (default: all)")
    p.add_argument("--schemes", default="",
                   help="shock study: comma-separated heat terms (default: all; the stored "
                        "rows of the others are kept)")
    p.add_argument("--shock-meshes", default=None,
                   help="shock study: the other configs' meshes, ';'-separated labels of "
                        "SHOCK_CONFIG_MESHES (default: all; '' for the demo meshes only)")
    p.add_argument("--quick", action="store_true", help="tiny plan: checks the plumbing")
    p.add_argument("--no-reference", action="store_true",
                   help="no run of each case with Δt/4 (no probe error column)")
    p.add_argument("--output", type=Path, default=None,
                   help="markdown report (its .json beside it); default docs/stability.md")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--report-only", action="store_true",
                   help="redraw the report from its .json (runs nothing)")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    configure(quiet=args.quiet, comm=comm)
    doc = args.output or (Path("/tmp/stability-quick.md") if args.quick
                          else ROOT / "docs" / "stability.md")
    data = doc.with_suffix(".json")
    sections = [s for s in args.sections.split(",") if s]
    keys = [k for k in args.cases.split(",") if k]
    results = json.loads(data.read_text()) if data.is_file() else {}
    if args.report_only:
        if comm.rank == 0:
            write_report(results, doc, data)
            stamp(doc, "stability", command_of("scripts/stress_cases.py", argv))
        return 0
    schemes = tuple(k for k in args.schemes.split(",") if k)
    command = S.command_line(sections, keys, args.quick, args.output, not args.no_reference,
                             schemes, args.shock_meshes)
    plan = S.QUICK if args.quick else S.FULL
    if args.no_reference:
        plan = replace(plan, references=False)
    plan = replace(plan, shock_schemes=schemes)
    if args.shock_meshes is not None:
        meshes = tuple(m for m in args.shock_meshes.split(";") if m)
        unknown = [m for m in meshes if m not in S.SHOCK_CONFIG_MESHES]
        if unknown:
            p.error(f"--shock-meshes: unknown {unknown}; known: {list(S.SHOCK_CONFIG_MESHES)}")
        plan = replace(plan, shock_config_meshes=meshes)
    try:
        S.check_request(sections, keys, schemes)
    except ValueError as exc:
        p.error(str(exc))
    save = (lambda res: write_report(res, None, data)) if comm.rank == 0 else None
    S.run_sections(results, sections, keys, plan, command, save, comm)
    if comm.rank == 0:
        write_report(results, doc, data)
        stamp(doc, "stability", command_of("scripts/stress_cases.py", argv))
        if not args.quiet:
            print(f"wrote {doc} and {data}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
