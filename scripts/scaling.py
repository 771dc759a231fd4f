#!/usr/bin/env python
"""Weak and strong scaling of the direct and the multigrid stacks (docs/scaling.md).

Runs the paper's scene over its first second on the nested levels of the demo mesh
(6,000 to 2.4 million dofs), with the direct block factors and with geometric multigrid
on the displacement block, on 1 and 2 ranks; each case is its own ``mpirun`` job, stored
under OUT/ and reused unless ``--force``.  Cases and report:
:mod:`skin_fenicsx.evidence.scaling`.

``--quick``: levels 0 and 1 on one rank, in a temporary folder (about a minute).

Usage:
    scripts/scaling.py [--quick] [--whole] [--out DIR] [--sizes G1L0 G1L1 ...]
                       [--ranks 1 2] [--force] [--report-only] [--doc FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import bench, scaling  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "scaling_out")
    ap.add_argument("--sizes", nargs="+", default=[*scaling.SIZES, scaling.PAPER])
    ap.add_argument("--ranks", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--stacks", nargs="+", default=list(scaling.STACKS),
                    choices=list(scaling.STACKS))
    ap.add_argument("--force", action="store_true", help="run stored cases again")
    ap.add_argument("--report-only", action="store_true", help="only the stored runs")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "scaling.md")
    ap.add_argument("--quick", action="store_true", help="levels 0-1, 1 rank, temp folder")
    ap.add_argument("--whole", action="store_true",
                    help="also the whole paper scene with both stacks (about 20 min)")
    a = ap.parse_args(argv)
    bench.log_to_stdout()
    if a.quick:
        tmp = Path(tempfile.mkdtemp(prefix="scaling_quick_"))
        a.out, a.doc, a.sizes, a.ranks = tmp / "runs", tmp / "scaling.md", ["G1L0", "G1L1"], [1]
    todo = scaling.cases(a.ranks, a.sizes, a.stacks)
    if a.report_only:
        results = [(c, r) for c in todo if (r := bench._load(a.out, c)) is not None]
    else:
        results = scaling.run_all(a.out, todo, force=a.force)
        if a.whole:
            scaling.run_all(a.out / "whole", scaling.WHOLE, force=a.force)
    doc = scaling.render(a.out, results, a.doc, a.doc.with_suffix(".png"))
    stamp(a.doc, "scaling", command_of("scripts/scaling.py", argv))
    print(f"wrote {doc} and {doc.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
