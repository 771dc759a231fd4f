#!/usr/bin/env python
"""Heat-only scenes, MUMPS against GMRES on AMG over the mesh size: docs/heat_stacks.md.

Runs every case not stored under OUT/heat_stacks/ (each its own ``mpirun -n RANKS
skin-fenicsx run``), then writes the report; it sets the crossover of ``solver.linear:
auto`` for heat-only scenes.  Cases: :mod:`skin_fenicsx.evidence.heat_stacks`.  About 20
minutes on 2 cores.

``--quick``: two runs of 1 s on the coarsest level, written to a temporary folder.

Usage:
    scripts/heat_stacks.py [--quick] [--out DIR] [--ranks 2] [--report-only] [--force]
                           [--doc FILE]
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import heat_stacks  # noqa: E402
from skin_fenicsx.evidence.study_cli import study_main  # noqa: E402


def _report(scenes, out, doc, command, ranks):
    heat_stacks.render(out, doc, command, ranks, scenes[0])


def main(argv=None) -> int:
    return study_main(argv, __doc__.split("\n")[0], "scripts/heat_stacks.py",
                      ["rigid_conductor"], "heat_stacks_out", "heat_stacks.md",
                      heat_stacks.run, _report)


if __name__ == "__main__":
    sys.exit(main())
