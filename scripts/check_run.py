#!/usr/bin/env python3
"""Check that a finished run directory holds complete, finite results (used by CI)."""

import json
import math
import sys
from pathlib import Path


def check(run: Path) -> list[str]:
    problems = []
    for name in ("summary.json", "probes.csv", "fields.xdmf", "fields.h5"):
        if not (run / name).is_file():
            problems.append(f"missing {name}")
    if problems:
        return problems
    summary = json.loads((run / "summary.json").read_text())
    if summary.get("status") != "completed":
        problems.append(f"status {summary.get('status')!r}: {summary.get('message')}")
    rows = (run / "probes.csv").read_text().splitlines()[1:]
    values = [float(v) for row in rows for v in row.split(",")]
    if not values or not all(math.isfinite(v) for v in values):
        problems.append("probes.csv is empty or not finite")
    t_last = float(rows[-1].split(",")[0]) if rows else -1
    t_end = summary["resolved_config"]["time"]["t_end"]
    if abs(t_last - t_end) > 1e-9:
        problems.append(f"probes end at t = {t_last}, not t_end = {t_end}")
    return problems


if __name__ == "__main__":
    run = Path(sys.argv[1])
    problems = check(run)
    for p in problems:
        print(f"{run}: {p}", file=sys.stderr)
    if not problems:
        print(f"{run}: complete ({len((run / 'probes.csv').read_text().splitlines()) - 1} "
              f"probe rows, {sorted(p.name for p in run.iterdir())})")
    sys.exit(1 if problems else 0)
