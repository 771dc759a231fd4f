"""Small helpers shared by the evidence reports: number formatting, Markdown tables,
the code revision and the software stack a report was made with."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

__all__ = ["fmt", "table", "revision", "ROOT", "stack_line", "splice"]

ROOT = Path(__file__).resolve().parents[2]


def fmt(x, digits: int = 3) -> str:
    """A number for a table: fixed or scientific by magnitude, '–' for None/NaN."""
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(x)
    if x != 0 and (abs(x) < 1e-2 or abs(x) >= 1e4):
        return f"{x:.{digits}e}"
    return f"{x:.{digits + 1}g}"


def table(header, rows, digits: int = 3) -> str:
    """A Markdown table; cells go through :func:`fmt`."""
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(fmt(c, digits) for c in r) + " |" for r in rows]
    return "\n".join(out)


def revision() -> str:
    """HEAD's short hash, and the code files that differ from it, if any."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout
    try:
        rev = git("rev-parse", "--short", "HEAD").strip() or "?"
        out = git("status", "--porcelain", "--untracked-files=no", "--", "skin_fenicsx",
                  "configs", "scripts").split("\n")
    except (OSError, subprocess.SubprocessError):
        return "?"
    dirty = [line[3:] for line in out if line.strip()]
    return rev + (f" with uncommitted changes in {', '.join(dirty)}" if dirty else "")


def stack_line() -> str:
    """The software versions, for a report's header."""
    from .. import compat

    return ", ".join(f"{k} {v}" for k, v in compat.versions().items())


def splice(doc: Path, block: str, begin: str, end: str, new_file: str) -> None:
    """Replace the generated part of a Markdown file, from ``begin`` to ``end``.

    Parameters
    ----------
    doc
        The file; the hand-written text around the markers is kept.
    block
        The new generated part, markers included.
    begin, end
        The markers.
    new_file
        The whole text to write when ``doc`` has no ``begin`` marker (or does not exist).
    """
    doc = Path(doc)
    doc.parent.mkdir(parents=True, exist_ok=True)
    text = doc.read_text() if doc.is_file() else ""
    if begin in text:
        pre, rest = text.split(begin, 1)
        post = rest.split(end, 1)[1] if end in rest else "\n"
        # the block ends with its marker and a newline, the kept text starts with one
        doc.write_text(pre + block.rstrip("\n") + (post if post.startswith("\n") else
                                                   "\n" + post))
    else:
        doc.write_text(new_file)
