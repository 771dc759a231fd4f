"""Which generated docs are stale: their inputs changed in git since the stamped revision.

For every entry of :data:`~skin_fenicsx.evidence.docs_registry.DOCS`, :func:`check` compares
the inputs at the stamped revision with the working tree (``git diff -M``, so committed and
uncommitted changes both count).  A file that only moved (a rename at 100 % similarity),
a Python file whose text differs in its import lines and ``skin_fenicsx.*`` module paths
alone (moved or not), a YAML file whose parsed content is the same (comments), and a new
package's ``__init__.py`` are not changes.  A doc without
a stamp is checked from the newest revision its text names.
The run inputs are checked from the oldest of the stamp's revision and the revisions the
text names (the revisions of the runs, which a redrawn report keeps).

What fails: docs/config.md whose text differs from what would be written; a doc that is
redrawn from stored data (cost ``redraw``) with no stamp, an unclean stamp, or a change in
its report code or data.  Everything else is listed as a warning with its command.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .docs_registry import DOCS, Entry, git, read_stamps, strip_stamps
from .report import ROOT

__all__ = ["Finding", "check", "changed", "text_revisions", "format_findings"]


@dataclass
class Finding:
    """The state of one entry: fresh, or the reasons it is stale."""

    entry: Entry
    reasons: list = field(default_factory=list)
    fail: bool = False

    @property
    def stale(self) -> bool:
        return bool(self.reasons)


_IMPORT = re.compile(r"^\s*(from\s+\S+\s+import\b|import\s+\S)")
_MODPATH = re.compile(r"skin_fenicsx(\.\w+)+")


def _normalised(text: str) -> list:
    """The lines of a Python file without its imports, module paths replaced by a token."""
    out, in_import = [], False
    for line in text.splitlines():
        if in_import:
            in_import = ")" not in line
            continue
        if _IMPORT.match(line):
            in_import = "(" in line and ")" not in line
            continue
        out.append(_MODPATH.sub("skin_fenicsx.*", line))
    return out


def _same_content(path: str, before: str, now: str) -> bool:
    """Whether two versions of a file differ only where no run can see it: the imports and
    module paths of Python code, the comments and layout of YAML."""
    if path.endswith(".py"):
        return _normalised(before) == _normalised(now)
    import yaml

    try:
        return yaml.safe_load(before) == yaml.safe_load(now)
    except yaml.YAMLError:
        return False


def _matches(path: str, inputs) -> bool:
    return any(path == p or (p.endswith("/") and path.startswith(p)) for p in inputs)


def _diff(rev: str, root: Path, cache: dict) -> list:
    """(status, old path, new path) of every file that differs between ``rev`` and the
    working tree, renames detected."""
    if rev not in cache:
        rows = []
        for line in git("diff", "-M", "--name-status", rev, root=root).splitlines():
            parts = line.split("\t")
            if len(parts) >= 2:
                rows.append((parts[0], parts[1], parts[-1]))
        cache[rev] = rows
    return cache[rev]


def changed(rev: str, inputs, root: Path = ROOT, cache: dict | None = None) -> list:
    """The inputs changed between ``rev`` and the working tree, as 'path (how)' strings."""
    out = []
    for status, old, new in _diff(rev, root, {} if cache is None else cache):
        if not (_matches(new, inputs) or _matches(old, inputs)):
            continue
        if status == "R100" or (status == "A" and new.endswith("__init__.py")):
            continue  # a pure move; a new package's marker
        if status[0] in "RM" and new.endswith((".py", ".yaml")):
            before = git("show", f"{rev}:{old}", root=root)
            now = (root / new).read_text() if (root / new).is_file() else ""
            if _same_content(new, before, now):
                continue  # only imports and module paths, or YAML comments, differ
        how = {"M": "modified", "A": "added", "D": "deleted"}.get(status[0], "edited")
        out.append(f"{new} ({how})" if status[0] != "R" else f"{new} (moved from {old}, {how})")
    return out


_HEX = re.compile(r"(?<![0-9a-zA-Z_./-])[0-9a-f]{7,40}(?![0-9a-zA-Z_/-])")


def text_revisions(text: str, root: Path = ROOT) -> list:
    """The commits a doc's text names (short hashes that git knows), oldest first."""
    tokens = sorted(set(_HEX.findall(text)))
    commits = []
    for t in tokens:
        full = git("rev-parse", "--verify", "--quiet", f"{t}^{{commit}}", root=root).strip()
        if full:
            commits.append((t, full))
    if not commits:
        return []
    times = git("log", "--no-walk=unsorted", "--format=%ct %H", *[c for _, c in commits],
                root=root).split()
    when = dict(zip(times[1::2], map(int, times[0::2])))
    return [t for t, c in sorted(commits, key=lambda tc: when.get(tc[1], 0))]


def _oldest(revs, root: Path) -> str:
    revs = [r for r in revs if r]
    times = git("log", "--no-walk=unsorted", "--format=%ct", *revs, root=root).split()
    return min(zip(map(int, times), revs))[1] if len(times) == len(revs) else revs[0]


def _config_drift(root: Path) -> bool:
    from ..app.config_doc import reference_markdown

    doc = root / "docs" / "config.md"
    return not doc.is_file() or strip_stamps(doc.read_text()) != reference_markdown()


def _few(items, n: int = 5) -> str:
    return ", ".join(items[:n]) + (f" and {len(items) - n} more" if len(items) > n else "")


def _commits(rev: str, items, root: Path) -> str:
    """' (N commits)': the commits since ``rev`` that touched the changed paths."""
    paths = sorted({p for item in items for p in re.findall(r"[\w./-]+\.\w+", item)})
    n = git("rev-list", "--count", f"{rev}..HEAD", "--", *paths, root=root).strip()
    if not n or n == "0":
        return " (uncommitted)"
    return f" ({n} commit{'s' if n != '1' else ''})"


def _check_entry(e: Entry, root: Path, cache: dict) -> Finding:
    f = Finding(e)
    doc = root / e.doc
    if not doc.is_file():
        f.reasons.append("missing")
        f.fail = e.cost != "runs"
        return f
    text = doc.read_text()
    s = read_stamps(text).get(e.key)
    named = text_revisions(text, root)
    if s is None:
        base = named[-1] if named else None
        f.reasons.append("no stamp" + (f"; checked from the newest revision its text names, "
                                       f"{base}" if base else "; its text names no revision"))
        if "uncommitted" in text:
            f.reasons.append("its text says it was made from uncommitted changes")
    else:
        base = s["rev"]
        if not s["clean"]:
            f.reasons.append(f"generated from an unclean tree ({s['tree']})")
    if e.cost == "check" and _config_drift(root):
        f.reasons.append("text differs from what scripts/config_reference.py writes")
        f.fail = True
    if base is None:
        f.fail = f.fail or e.cost == "redraw"
        return f
    report = changed(base, e.report, root, cache)
    if s is not None:
        data = [d for d in e.data if git("hash-object", d, root=root).strip()[:12]
                != s["data"].get(d)]
    else:
        data = changed(base, e.data, root, cache)
    run_base = _oldest([base] + named, root)
    runs = changed(run_base, e.runs, root, cache)
    if report:
        f.reasons.append(f"report code changed since {base}{_commits(base, report, root)}: "
                         + _few(report))
    if data:
        f.reasons.append("stored data changed since the stamp: " + _few(data))
    if runs:
        f.reasons.append(f"run code or configs changed since {run_base}"
                         f"{_commits(run_base, runs, root)}: " + _few(runs))
    if e.cost == "redraw" and (s is None or not s["clean"] or report or data):
        f.fail = True
    return f


def check(root: Path = ROOT, entries=DOCS) -> list:
    """One :class:`Finding` per entry."""
    cache: dict = {}
    return [_check_entry(e, Path(root), cache) for e in entries]


def format_findings(findings) -> str:
    """The report of :func:`check`: stale docs first, failing ones marked."""
    lines = []
    for f in findings:
        e = f.entry
        if not f.stale:
            lines.append(f"ok      {e.doc} [{e.key}]")
            continue
        what = {"check": "regenerate", "redraw": "redraw from stored data (seconds)",
                "runs": "needs new runs"}[e.cost]
        lines.append(f"{'FAIL' if f.fail else 'stale':7} {e.doc} [{e.key}]: {what}: "
                     f"`{e.command}`")
        lines += [f"            {r}" for r in f.reasons]
    n_fail = sum(f.fail for f in findings)
    n_stale = sum(f.stale for f in findings)
    lines.append(f"{len(findings)} generated docs: {n_stale} stale, {n_fail} failing")
    return "\n".join(lines)
