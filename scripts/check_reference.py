#!/usr/bin/env python
"""Check a stored reference (docs/reference/<scene>_probes.csv) against its second
estimate from the study's alternative ladder alone, and every stored case of the study
against both.  Prints markdown tables; writes nothing.

The second estimate (:func:`skin_fenicsx.evidence.convergence.cross_check`) is the last
level of ``alt_space`` plus its Richardson correction at ``--orders`` (the space orders
of the reference; the stored reference does not keep them, default the formal 2) plus
its base level's time error from the time ladder.  Needs the runs of the time ladder and
of ``alt_space`` under OUT/<scene>/.

Usage:
    scripts/check_reference.py [--scene full] [--out conv_out] [--orders P P P P]
                               [--runs RUN_DIR ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import convergence as cv  # noqa: E402
from skin_fenicsx.evidence.accuracy_report import probe_errors  # noqa: E402
from skin_fenicsx.evidence.report import table  # noqa: E402
from skin_fenicsx.output.rundir import RunDirectory  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="full", choices=["full", "rigid_conductor"])
    ap.add_argument("--out", type=Path, default=ROOT / "conv_out")
    ap.add_argument("--orders", type=float, nargs="+", help="space order per probe")
    ap.add_argument("--runs", type=Path, nargs="*", default=[],
                    help="further run directories to compare (e.g. work-precision cases)")
    a = ap.parse_args(argv)
    st, base = cv.STUDIES[a.scene], a.out / a.scene
    ref = cv.load_reference(a.scene)
    lad = [cv.ladder([base / c.name for c in cases], st.stress_times, ref.t, ratio)
           for cases, ratio in ((st.time, st.time_ratio), (st.alt_space, 2.0))]
    tim, alt = lad
    orders = a.orders if a.orders else [st.formal_space] * len(ref.labels)
    # the space ladder of the stored reference may not be stored: the time ladder's
    # coarsest rung stands for its time setting in the finer-setting test
    check = cv.cross_check(st, tim, tim, alt, ref, np.broadcast_to(orders, len(ref.labels)))
    if check is None:
        print(f"{a.scene}: the alternative ladder is not the finer time setting; no check")
        return 1
    print(table(["probe", "stored reference error K", "check spread K",
                 "|reference − check| K"],
                [[k, e, s, d] for k, e, s, d in
                 zip(ref.labels, ref.error, check.spread, check.difference)]))
    rows = []
    for path in [base / c.name for c in st.cases] + list(a.runs):
        run = RunDirectory(path)
        if not run.is_run() or run.summary().get("status") != "completed":
            continue
        vals = cv.interp_curves(run.probes(), ref.t)
        rows.append([path.name, probe_errors(vals, ref.curves),
                     probe_errors(vals, check.curves)])
    print()
    print(table(["case", "against the reference K", "against the check K"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
