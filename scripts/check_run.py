#!/usr/bin/env python3
"""Check that a finished run directory holds complete, finite results (used by CI).

Usage: check_run.py RUN_DIR; exits 1 and names the problems if there are any (checks:
:func:`skin_fenicsx.evidence.runs.check_run`).
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence.runs import check_run  # noqa: E402
from skin_fenicsx.output.rundir import RunDirectory  # noqa: E402


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: check_run.py RUN_DIR", file=sys.stderr)
        return 2
    run = Path(args[0])
    problems = check_run(run)
    for p in problems:
        print(f"{run}: {p}", file=sys.stderr)
    if problems:
        return 1
    print(f"{run}: complete ({RunDirectory(run).probes().t.size} probe rows, "
          f"{sorted(p.name for p in run.iterdir())})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
