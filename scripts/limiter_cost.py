#!/usr/bin/env python3
"""The maximum-principle options of the heat equation: accuracy on the probe curves,
cost and the shock undershoot side by side (docs/limiter_cost.md and its .json).

Runs every setting and heat discretisation of ``skin_fenicsx/evidence/limiter_cost.py``
through the CLI (completed runs in ``--out`` are reused) and compares the probe curves
with the stored converged references (docs/reference/); the undershoot comes from
docs/stability.json (``scripts/stress_cases.py --sections shock``).

    .venv/bin/python scripts/limiter_cost.py                 # about 15 min on one core
    .venv/bin/python scripts/limiter_cost.py --report-only   # redraw from the .json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence import limiter_cost as C  # noqa: E402
from skin_fenicsx.evidence.docs_registry import command_of, stamp  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "limiter_out", help="stored runs")
    p.add_argument("--ranks", type=int, default=1)
    p.add_argument("--output", type=Path, default=ROOT / "docs" / "limiter_cost.md")
    p.add_argument("--report-only", action="store_true", help="redraw from the .json")
    args = p.parse_args(argv)
    data = args.output.with_suffix(".json")
    command = "scripts/limiter_cost.py" + ("" if args.ranks == 1 else f" --ranks {args.ranks}")
    if args.report_only:
        results = json.loads(data.read_text())
    else:
        def save(res):  # each case kept as soon as it is measured
            data.write_text(json.dumps(dict(res, command=command), indent=1) + "\n")

        results = C.measure(args.out, args.ranks, on_row=save)
        save(results)
    args.output.write_text(C.render(results, results.get("command", command)))
    stamp(args.output, "limiter_cost", command_of("scripts/limiter_cost.py", argv))
    print(f"wrote {args.output} and {data}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
