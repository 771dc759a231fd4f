"""The generated docs: which command writes each, from which inputs, and its stamp.

Every generated doc under ``docs/`` (all but ``docs/model.md``) has one entry per generator
in :data:`DOCS`.  Its inputs come in three kinds:

* ``report``: the code that renders the text (the script and its report module); a change
  there makes the doc stale;
* ``data``: stored results the report is drawn from (``docs/*.json``); a change there, too;
* ``runs``: the code and configs whose change changes the numbers (the model, the
  solvers, the scene configs); a change there asks for the runs to be made again.

``cost`` says what regenerating takes: ``check`` (docs/config.md: its text is compared with
what would be written), ``redraw`` (the report is redrawn from stored data in seconds) or
``runs`` (new runs, minutes to hours on this machine).

A generator calls :func:`stamp` after writing its doc; the stamp is one HTML comment per
entry at the end of the file, with the revision, whether the inputs were clean, the
command and the inputs.  ``scripts/docs_check.py`` reads the stamps back.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .report import ROOT

__all__ = ["Entry", "DOCS", "entry", "entry_of_script", "command_of", "stamp", "stamp_text",
           "read_stamps", "strip_stamps", "git"]

# the code every run goes through
_RUN_CORE = ("skin_fenicsx/config.py", "skin_fenicsx/model/", "skin_fenicsx/solve/",
             "skin_fenicsx/app/scene.py")


@dataclass(frozen=True)
class Entry:
    """One generator of one doc."""

    key: str              # unique name, also the stamp's
    doc: str              # path under the repository root
    command: str          # the command that regenerates it (without new runs if cost=redraw)
    report: tuple         # report code
    runs: tuple = ()      # code and configs of the runs
    data: tuple = ()      # stored results the report reads
    cost: str = "runs"    # check | redraw | runs

    def inputs(self) -> tuple:
        return self.report + self.data + self.runs


def _ev(*names) -> tuple:
    return tuple(f"skin_fenicsx/evidence/{n}.py" for n in names)


def _run(*configs) -> tuple:
    return _RUN_CORE + tuple(f"configs/{c}" for c in configs)


DOCS = (
    Entry("config", "docs/config.md", "scripts/config_reference.py",
          ("scripts/config_reference.py", "skin_fenicsx/app/config_doc.py",
           "skin_fenicsx/config.py"), cost="check"),
    Entry("accuracy", "docs/accuracy.md", "scripts/convergence.py --report-only",
          ("scripts/convergence.py",) + _ev("accuracy_report", "convergence", "study_cli"),
          _run("full.yaml", "rigid_conductor.yaml", "accurate/")),
    Entry("bench", "docs/performance.md", "scripts/bench.py --stage report",
          ("scripts/bench.py",) + _ev("bench"), _run("full.yaml", "demo.yaml")),
    Entry("work_precision", "docs/performance.md", "scripts/work_precision.py --report-only",
          ("scripts/work_precision.py",) + _ev("work_precision", "convergence", "study_cli"),
          _run("full.yaml", "rigid_conductor.yaml", "accurate/")),
    Entry("performance_linear", "docs/performance_linear.md",
          "mpirun -n 2 .venv/bin/python scripts/bench_linear.py",
          ("scripts/bench_linear.py",), _run("full.yaml")),
    Entry("damage", "docs/damage.md", "scripts/burn_thresholds.py --jobs 2",
          ("scripts/burn_thresholds.py",) + _ev("burns", "burns_report"),
          _run("contact_burn.yaml") + ("skin_fenicsx/output/injury.py",)),
    Entry("direct_cost", "docs/direct_cost.md", "scripts/direct_cost.py --report-only",
          ("scripts/direct_cost.py",) + _ev("direct_cost"), _run("full.yaml", "demo.yaml"),
          ("docs/direct_cost.json",), cost="redraw"),
    Entry("heat_stacks", "docs/heat_stacks.md", "scripts/heat_stacks.py --report-only",
          ("scripts/heat_stacks.py",) + _ev("heat_stacks", "study_cli"),
          _run("rigid_conductor.yaml")),
    Entry("limiter_cost", "docs/limiter_cost.md", "scripts/limiter_cost.py --report-only",
          ("scripts/limiter_cost.py",) + _ev("limiter_cost"),
          _run("full.yaml", "rigid_conductor.yaml"), ("docs/limiter_cost.json",),
          cost="redraw"),
    Entry("scaling", "docs/scaling.md", "scripts/scaling.py --report-only",
          ("scripts/scaling.py",) + _ev("scaling"), _run("full.yaml")),
    Entry("scenes", "docs/scenes.md", "scripts/compare_scenes.py",
          ("scripts/compare_scenes.py",) + _ev("scenes"),
          _run("full.yaml", "demo.yaml", "thermal_driven.yaml", "mechanical_driven.yaml",
               "rigid_conductor.yaml")),
    Entry("sensitivity", "docs/sensitivity.md", "mpirun -n 2 .venv/bin/python "
          "scripts/sensitivity.py", ("scripts/sensitivity.py",) + _ev("sensitivity_report"),
          _run("full.yaml", "studies/")),
    Entry("stability", "docs/stability.md", "scripts/stress_cases.py --report-only",
          ("scripts/stress_cases.py",) + _ev("stability", "stability_report"),
          _run("full.yaml", "demo.yaml", "rigid_conductor.yaml", "accurate/"),
          ("docs/stability.json",), cost="redraw"),
    Entry("time_integration", "docs/time_integration.md", "scripts/ts_compare.py",
          ("scripts/ts_compare.py",) + _ev("ts_compare"), _run("rigid_conductor.yaml")),
    Entry("ublock_candidates", "docs/ublock_candidates.md",
          "mpirun -n 2 .venv/bin/python scripts/ublock_candidates.py",
          ("scripts/ublock_candidates.py",) + _ev("ublock"), _run("full.yaml")),
    Entry("verification", "docs/verification.md", "scripts/verify.py",
          ("scripts/verify.py",) + _ev("verify", "verification", "analytic"),
          _run("verification/")),
    Entry("volume_anatomy", "docs/volume_anatomy.md", "scripts/volume_anatomy.py --report-only",
          ("scripts/volume_anatomy.py",) + _ev("volume_anatomy"), _run("full.yaml"),
          ("docs/volume_anatomy.json", "docs/stability.json"), cost="redraw"),
)


def entry(key: str) -> Entry:
    """The registry entry named ``key``."""
    for e in DOCS:
        if e.key == key:
            return e
    raise KeyError(f"no generated doc named {key!r}; known: {', '.join(e.key for e in DOCS)}")


def entry_of_script(script: str) -> Entry:
    """The entry whose report code starts with ``script`` (e.g. ``scripts/convergence.py``)."""
    for e in DOCS:
        if e.report[0] == script:
            return e
    raise KeyError(f"no generated doc is written by {script!r}")


def command_of(script: str, argv=None) -> str:
    """``script`` with the arguments it was called with, for a stamp."""
    import shlex
    import sys

    args = sys.argv[1:] if argv is None else argv
    return " ".join([script, *(shlex.quote(str(x)) for x in args)])


def git(*args, root: Path = ROOT) -> str:
    """The output of one git command in ``root`` ('' if git fails)."""
    try:
        proc = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                              timeout=60)
    except (OSError, subprocess.SubprocessError):
        return ""
    return proc.stdout if proc.returncode == 0 else ""


#: HEAD when this module was first imported (a generator's start)
_START_REV = git("rev-parse", "--short=12", "HEAD").strip()

_STAMP = re.compile(r"^<!-- generated (?P<key>[\w.-]+): revision (?P<rev>\S+), "
                    r"(?P<tree>clean|unclean: [^;]*); command `(?P<command>[^`]*)`; "
                    r"data (?P<data>[^;]*); inputs (?P<inputs>.*) -->$", re.M)


def stamp_text(e: Entry, command: str | None = None, root: Path = ROOT) -> str:
    """The stamp line of ``e``: the revision when this process imported the registry (its
    start, for the generators that import it first) and whether the inputs differ from it
    now (uncommitted changes, or commits made while the generator ran)."""
    rev = (_START_REV if Path(root) == ROOT else "") or \
        git("rev-parse", "--short=12", "HEAD", root=root).strip() or "none"
    code = e.report + e.runs
    dirty = [ln for ln in git("diff", "--name-only", rev, "--", *code, root=root).splitlines()
             if ln.strip()] if rev != "none" else []
    tree = "clean" if not dirty else "unclean: " + " ".join(dirty)
    data = " ".join(f"{d}@{git('hash-object', d, root=root).strip()[:12] or 'absent'}"
                    for d in e.data) or "none"
    return (f"<!-- generated {e.key}: revision {rev}, {tree}; command `{command or e.command}`;"
            f" data {data}; inputs {' '.join(e.report + e.runs)} -->")


def read_stamps(text: str) -> dict:
    """The stamps of a doc's text, by key: revision, tree, command, data."""
    out = {}
    for m in _STAMP.finditer(text):
        data = {}
        for item in m["data"].split():
            if "@" in item:
                path, blob = item.rsplit("@", 1)
                data[path] = blob
        out[m["key"]] = dict(rev=m["rev"], clean=m["tree"] == "clean", tree=m["tree"],
                             command=m["command"], data=data, inputs=m["inputs"].split())
    return out


def strip_stamps(text: str) -> str:
    """``text`` without its stamp lines (and the blank line before them)."""
    kept = _STAMP.sub("", text).rstrip("\n")
    return kept + "\n" if kept else ""


def stamp(doc, key: str, command: str | None = None, root: Path = ROOT) -> None:
    """Write (or replace) the stamp of entry ``key`` at the end of ``doc``.

    ``doc`` is stamped only when it is the registered file (a report written elsewhere,
    e.g. by ``--quick`` into a temporary folder, is left as it is)."""
    from mpi4py import MPI

    e = entry(key)
    doc = Path(doc)
    if MPI.COMM_WORLD.rank != 0 or doc.resolve() != (root / e.doc).resolve() or not doc.is_file():
        return
    text = doc.read_text()
    stamps = {k: v for k, v in read_stamps(text).items() if k != key}
    lines = [m.group(0) for m in _STAMP.finditer(text) if m["key"] in stamps]
    lines.append(stamp_text(e, command, root))
    doc.write_text(strip_stamps(text) + "\n" + "\n".join(sorted(lines)) + "\n")
