#!/usr/bin/env python3
"""Compare two run directories: probe curves and snapshot figures (e.g. two releases).

Usage: compare_runs.py RUN_A RUN_B [--tol-K 1e-6] [--rel 1e-6]
Exits 1 if they differ by more than the tolerances (checks:
:func:`skin_fenicsx.evidence.runs.compare_runs`).
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence.runs import compare_runs  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a", type=Path)
    p.add_argument("b", type=Path)
    p.add_argument("--tol-K", type=float, default=1e-6,
                   help="max |Δ(ϑ − ϑ_core)| over all probes and times, K")
    p.add_argument("--rel", type=float, default=1e-6, help="relative tolerance of snapshot figures")
    args = p.parse_args(argv)
    ok, lines = compare_runs(args.a, args.b, args.tol_K, args.rel)
    print("\n".join(lines))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
