#!/usr/bin/env python
"""Convergence in space and time, the extrapolated reference and the error of every
configuration, for the scenes ``full`` and ``rigid_conductor``: docs/accuracy.md, a PNG per scene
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

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import accuracy_report, convergence  # noqa: E402
from skin_fenicsx.evidence.study_cli import study_main  # noqa: E402


def _run(scene, out, ranks, force):
    convergence.run_study(convergence.STUDIES[scene], out, ranks, force)


def _report(scenes, out, doc, command, ranks):
    analyses = [accuracy_report.analyse(convergence.STUDIES[n], out) for n in scenes]
    accuracy_report.write_report(analyses, doc, command, ranks)


def main(argv=None) -> int:
    return study_main(argv, __doc__.split("\n")[0], "scripts/convergence.py",
                      ["full", "rigid_conductor"], "conv_out", "accuracy.md", _run, _report)


if __name__ == "__main__":
    sys.exit(main())
