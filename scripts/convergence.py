#!/usr/bin/env python
"""Convergence in space and time, the extrapolated reference and the error of every
configuration, for the scenes ``full`` and ``rigid_conductor``: docs/accuracy.md, its PNG
and the reference curves under docs/reference/.

Runs every case not stored under OUT/<scene>/ (each its own ``mpirun -n RANKS
skin-fenicsx run``), then writes the report.  Cases, reference and errors:
:mod:`skin_fenicsx.evidence.convergence`.

``--quick``: a 2-second study on a tiny mesh, written to a temporary folder.

Usage:
    scripts/convergence.py [--quick] [--scene full rigid_conductor] [--out DIR]
                           [--ranks 2] [--report-only] [--force] [--doc FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import accuracy_report, bench, convergence  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2-second smoke study (temp dir)")
    ap.add_argument("--scene", nargs="+", default=["full", "rigid_conductor"],
                    choices=["full", "rigid_conductor"])
    ap.add_argument("--out", type=Path, help="stored runs (default conv_out/)")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--report-only", action="store_true", help="no runs, report the stored ones")
    ap.add_argument("--force", action="store_true", help="rerun cases already stored")
    ap.add_argument("--doc", type=Path, help="report (default docs/accuracy.md; with --quick "
                    "OUT/accuracy.md)")
    a = ap.parse_args(argv)
    names = ["smoke"] if a.quick else a.scene
    out = a.out or (Path(tempfile.mkdtemp(prefix="convergence-quick-")) if a.quick
                    else ROOT / "conv_out")
    doc = a.doc or (out / "accuracy.md" if a.quick else ROOT / "docs" / "accuracy.md")
    bench.log_to_stdout()
    studies = [convergence.STUDIES[n] for n in names]
    if not a.report_only:
        for st in studies:
            convergence.run_study(st, out, a.ranks, a.force)
    analyses = [accuracy_report.analyse(st, out) for st in studies]
    command = "scripts/convergence.py" + (" --quick" if a.quick else "")
    accuracy_report.write_report(analyses, doc, command, a.ranks)
    print(f"report: {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
