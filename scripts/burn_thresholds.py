#!/usr/bin/env python3
"""Contact time to first, second and third degree burns against the contact temperature:
writes the generated part of docs/damage.md, docs/damage_thresholds.png and
docs/burn_thresholds.json.

Sweeps configs/contact_burn.yaml over T = 45..90 °C and contact times 0.1 s..1 h (a
geometric grid), each run continued 600 s after the lift, with the damage integral of
every published model at the basal layer and the dermis-fat interface
(:mod:`skin_fenicsx.evidence.burns`), then repeats two temperatures on a finer mesh and
a tighter tolerance to state the sweep's own error, and measures the convergence of the
burn depth on nested meshes and tolerances, and the cost and effect of the damage
integral and of the perfusion feedback on configs/demo.yaml (not with --quick).

``--quick``: two temperatures, four contact times, the report in a temporary folder.

Usage (about 5 minutes with --jobs 2 on two free cores):
    .venv/bin/python scripts/burn_thresholds.py [--jobs 2] [--quick] [--out docs/damage.md]
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import burns, burns_report  # noqa: E402
from skin_fenicsx.evidence.docs_registry import stamp  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="two temperatures, four contact times; report in a temporary folder")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (one core each)")
    ap.add_argument("--out", type=Path, help="the report (default docs/damage.md)")
    a = ap.parse_args(argv)
    if a.jobs < 1:
        ap.error(f"--jobs {a.jobs}: must be at least 1")
    if a.out is not None:
        out = a.out
    elif a.quick:
        out = Path(tempfile.mkdtemp(prefix="burn-thresholds-quick-")) / "damage.md"
    else:
        out = ROOT / "docs" / "damage.md"
    args = argv if argv is not None else sys.argv[1:]
    command = " ".join([".venv/bin/python scripts/burn_thresholds.py",
                        *(shlex.quote(str(x)) for x in args)])
    plan = burns.Plan.quick() if a.quick else burns.Plan()
    results = burns.sweep(plan, a.jobs)
    fine_plan = replace(plan, temperatures=plan.temperatures[-2:] if a.quick else (50.0, 70.0),
                        refine=1, tol_T=plan.tol_T / 10)
    fine = burns.sweep(fine_plan, a.jobs)
    with tempfile.TemporaryDirectory(prefix="burn-depth-") as work:
        ladder = burns.depth_ladder(work)
        erfc = burns.erfc_burn_check(work)
    costs = None if a.quick else burns.damage_costs(a.jobs)
    burns_report.write_report(results, plan, command, out, fine, fine_plan, ladder, costs,
                              erfc)
    stamp(out, "damage", command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
