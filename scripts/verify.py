#!/usr/bin/env python3
"""Run the verification ladder and write verification.md and verification.png.

    .venv/bin/python scripts/verify.py            # or: make verify (docs/)
    .venv/bin/python scripts/verify.py --quick    # coarse sizes, results/verify-quick/

The rungs, criteria and report are skin_fenicsx.evidence.verify.  Serial only; exit
status 1 if a criterion fails.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import verify as ev  # noqa: E402
from skin_fenicsx.evidence.docs_registry import stamp  # noqa: E402
from skin_fenicsx.logs import configure  # noqa: E402


def _command(argv) -> str:
    exe = Path(sys.executable)
    if exe.is_relative_to(ROOT):
        py = os.path.relpath(exe, ROOT)
    else:  # a virtual environment elsewhere is the project's one, as the README makes it
        py = ".venv/bin/python" if sys.prefix != sys.base_prefix else exe.name
    return shlex.join([py, "scripts/verify.py", *argv])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse sizes (under a minute)")
    ap.add_argument("--docs", type=Path, default=None,
                    help="output folder (default docs/, with --quick results/verify-quick/)")
    ap.add_argument("--workdir", type=Path, default=None, help="run folder (default: temporary)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    from mpi4py import MPI

    if MPI.COMM_WORLD.size != 1:
        print("scripts/verify.py runs serially", file=sys.stderr)
        return 2
    configure(args.quiet)
    plan = ev.QUICK if args.quick else ev.FULL
    docs = args.docs or ROOT / ("results/verify-quick" if args.quick else "docs")
    ok = ev.write_report(plan, docs, _command(argv), work=args.workdir)
    stamp(docs / "verification.md", "verification", _command(argv))
    print(f"[verify] wrote {docs / 'verification.md'} and verification.png: "
          f"{'all criteria pass' if ok else 'FAILURES'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
