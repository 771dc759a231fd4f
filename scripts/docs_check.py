#!/usr/bin/env python3
"""List the generated docs whose inputs changed in git since the revision stamped in them.

Usage: docs_check.py [--strict]
Exit 1 if docs/config.md differs from what scripts/config_reference.py writes, or a doc
redrawn from stored data (seconds, no runs) is stale; docs that need new runs are listed as
warnings with their command (--strict fails on them too).  The registry of the docs and
their inputs: skin_fenicsx/evidence/docs_registry.py.
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.evidence.docs_check import check, format_findings  # noqa: E402
from skin_fenicsx.evidence.docs_registry import git  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--strict", action="store_true", help="fail on every stale doc")
    args = p.parse_args(argv)
    if not git("rev-parse", "HEAD", root=ROOT).strip():
        print("not a git checkout: the inputs cannot be compared; only docs/config.md's text "
              "is checked")
    findings = check(ROOT)
    print(format_findings(findings))
    return int(any(f.fail or (args.strict and f.stale) for f in findings))


if __name__ == "__main__":
    sys.exit(main())
