#!/usr/bin/env python
"""Work against precision for the scenes ``rigid_conductor`` and ``full``: wall time
against the error of backward Euler and BDF2, fixed and error-controlled steps, nested
mesh levels and element degrees 1 and 2, against the stored extrapolated references
(docs/reference/, from scripts/convergence.py).  Writes the "work precision" block of
docs/performance.md and docs/work_precision.png.

Runs every case not stored under OUT/<scene>/ (each its own ``mpirun -n RANKS
skin-fenicsx run``), then the report.  Cases: :mod:`skin_fenicsx.evidence.work_precision`.

``--quick``: three 2-second runs on a tiny mesh, report into a temporary folder.

Usage:
    scripts/work_precision.py [--quick] [--scene rigid_conductor full] [--out DIR]
                              [--ranks 2] [--report-only] [--force] [--doc FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import bench, work_precision as wp  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2-second smoke runs (temp dir)")
    ap.add_argument("--scene", nargs="+", default=["rigid_conductor", "full"],
                    choices=["rigid_conductor", "full"])
    ap.add_argument("--out", type=Path, help="stored runs (default wp_out/)")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--report-only", action="store_true", help="no runs, report the stored ones")
    ap.add_argument("--force", action="store_true", help="rerun cases already stored")
    ap.add_argument("--doc", type=Path, help="report (default docs/performance.md; with "
                    "--quick OUT/work_precision.md)")
    a = ap.parse_args(argv)
    scenes = ["smoke"] if a.quick else a.scene
    out = a.out or (Path(tempfile.mkdtemp(prefix="work-precision-quick-")) if a.quick
                    else ROOT / "wp_out")
    doc = a.doc or (out / "work_precision.md" if a.quick else ROOT / "docs" / "performance.md")
    bench.log_to_stdout()
    if not a.report_only:
        for scene in scenes:
            wp.run(scene, out, a.ranks, a.force)
    analyses = [wp.analyse(scene, out) for scene in scenes]
    wp.write_report(analyses, doc, "scripts/work_precision.py" + (" --quick" if a.quick else ""),
                    a.ranks)
    print(f"report: {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
