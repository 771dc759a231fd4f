#!/usr/bin/env python3
"""Write docs/config.md, the config key reference, from skin_fenicsx/config.py.

Usage: config_reference.py [--check]
With --check nothing is written; exits 1 if docs/config.md is not what would be written
(its stamp line, revision and inputs, aside).
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx.app.config_doc import reference_markdown  # noqa: E402
from skin_fenicsx.evidence.docs_registry import stamp, strip_stamps  # noqa: E402

TARGET = ROOT / "docs" / "config.md"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true",
                   help="exit 1 if docs/config.md is stale, write nothing")
    args = p.parse_args(argv)
    text = reference_markdown()
    if args.check:
        current = strip_stamps(TARGET.read_text()) if TARGET.is_file() else None
        if current != text:
            print(f"{TARGET.relative_to(ROOT)} is stale: run scripts/config_reference.py")
            return 1
        print(f"{TARGET.relative_to(ROOT)} is up to date")
        return 0
    TARGET.write_text(text)
    stamp(TARGET, "config", "scripts/config_reference.py")
    print(f"wrote {TARGET.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
