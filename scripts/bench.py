#!/usr/bin/env python
"""Work-precision benchmark of the indenter scene: meshes x time steps x solver stacks.

Runs the stages of a plan (``reference``, ``matrix``, ``paper``, ``report``; all by
default), each case as its own ``mpirun -n RANKS`` job, stored under OUT/<plan>/ and
reused unless ``--force``; ``report`` writes the generated block of docs/performance.md
and docs/performance.png.  Cases, stages and errors: :mod:`skin_fenicsx.evidence.bench`.

``--quick``: every stage on the demo mesh over 3 s against a reference at half the time
step, computed on the spot, written to a temporary folder (about a minute on 2 ranks).

Usage:
    scripts/bench.py [--quick | --plan full|quick] [--stage reference matrix paper report]
                     [--out DIR] [--ranks 2] [--window 2.0] [--force] [--doc FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import bench  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402

STAGES = ["reference", "matrix", "paper", "report"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run of every stage (temp dir)")
    ap.add_argument("--plan", choices=["full", "quick"], default="full")
    ap.add_argument("--stage", nargs="+", default=STAGES, choices=STAGES)
    ap.add_argument("--out", type=Path, help="stored runs (default bench_out/)")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--window", type=float, help="seconds of the paper stage's short runs "
                    "(default: the plan's, 2 s for full)")
    ap.add_argument("--force", action="store_true", help="rerun cases already stored")
    ap.add_argument("--doc", type=Path, help="report (default docs/performance.md; "
                    "with --quick OUT/performance.md)")
    a = ap.parse_args(argv)
    plan = bench.PLANS["smoke" if a.quick else a.plan]
    out = a.out or (Path(tempfile.mkdtemp(prefix="bench-quick-")) if a.quick
                    else ROOT / "bench_out")
    doc = a.doc or (out / "performance.md" if a.quick else ROOT / "docs" / "performance.md")
    bench.log_to_stdout()
    bench.run_stages(plan, out, a.ranks, a.stage, a.window, a.force)
    if "report" in a.stage:
        plans = [plan] if a.quick else [bench.PLANS["full"], bench.PLANS["quick"]]
        bench.render_report(out, plans, a.ranks, a.window, doc, doc.with_suffix(".png"))
        stamp(doc, "bench", command_of("scripts/bench.py", argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
