#!/usr/bin/env python3
"""What each simplification of the skin model costs and saves: writes docs/scenes.md.

Runs the full model, each reduced model and the paper's other two scenes on one mesh
(one process), and rewrites the generated block of docs/scenes.md, the figures under
docs/figures/ and results/compare/comparison.json.  Models, errors and the report:
:mod:`skin_fenicsx.evidence.scenes`.

``--quick``: every run to t = 3 s, runs and report in a temporary folder (about a minute).

Usage (about 5-10 minutes on one free core with the demo mesh):
    .venv/bin/python scripts/compare_scenes.py [--quick] [--mesh-from configs/demo.yaml]
        [--out results/compare] [--docs docs] [--t-end SECONDS]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx import logs  # noqa: E402
from skin_fenicsx.evidence import scenes  # noqa: E402
from skin_fenicsx.evidence.docs_registry import stamp  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 s runs, in a temporary folder")
    ap.add_argument("--mesh-from", type=Path, default=ROOT / "configs" / "demo.yaml",
                    help="config whose mesh and layer cell counts every run uses")
    ap.add_argument("--out", type=Path, help="run directories (default results/compare)")
    ap.add_argument("--docs", type=Path, help="folder of scenes.md and figures/ (default docs)")
    ap.add_argument("--t-end", type=float, default=None,
                    help="shorten every run (the report in docs/ needs the whole 50 s)")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="compare-quick-")) if a.quick else None
    out = a.out or (tmp / "runs" if a.quick else ROOT / "results" / "compare")
    docs = a.docs or (tmp if a.quick else ROOT / "docs")
    t_end = a.t_end if a.t_end is not None else (3.0 if a.quick else None)
    command = " ".join([".venv/bin/python scripts/compare_scenes.py",
                        *(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))])
    logs.configure()
    out.mkdir(parents=True, exist_ok=True)
    docs.mkdir(parents=True, exist_ok=True)
    scenes.compare(a.mesh_from, out, docs, t_end, command)
    stamp(docs / "scenes.md", "scenes", command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
