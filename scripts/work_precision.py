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

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import work_precision as wp  # noqa: E402
from skin_fenicsx.evidence.study_cli import study_main  # noqa: E402


def _report(scenes, out, doc, command, ranks):
    wp.write_report([wp.analyse(scene, out) for scene in scenes], doc, command, ranks)


def main(argv=None) -> int:
    return study_main(argv, __doc__.split("\n")[0], "scripts/work_precision.py",
                      ["rigid_conductor", "full"], "wp_out", "performance.md", wp.run,
                      _report)


if __name__ == "__main__":
    sys.exit(main())
