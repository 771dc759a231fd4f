"""The command line shared by the study scripts that run stored cases and then report
(``scripts/convergence.py``, ``scripts/work_precision.py``): ``--quick`` (a smoke study
into a temporary folder), ``--scene``, ``--out``, ``--ranks``, ``--report-only``,
``--force`` and ``--doc``."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Callable

from . import bench
from .docs_registry import command_of, entry_of_script, stamp
from .report import ROOT

__all__ = ["study_main"]


def study_main(argv, description: str, script: str, scenes: list[str], out_name: str,
               doc_name: str, run: Callable, report: Callable) -> int:
    """Parse the arguments, run the cases not stored, write the report.

    Parameters
    ----------
    argv
        The arguments (None: ``sys.argv``).
    description
        The script's one-line description.
    script
        Its path from the repository root, named in the report.
    scenes
        The scenes it knows; all by default, ``smoke`` with ``--quick``.
    out_name
        The folder of the stored runs under the repository root (default of ``--out``).
    doc_name
        The report's file name under ``docs/`` (with ``--quick``: in the output folder).
    run
        ``run(scene, out, ranks, force)``: runs the cases of one scene.
    report
        ``report(scenes, out, doc, command, ranks)``: writes the report.
    """
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--quick", action="store_true", help="2-second smoke study (temp dir)")
    ap.add_argument("--scene", nargs="+", default=list(scenes), choices=list(scenes))
    ap.add_argument("--out", type=Path, help=f"stored runs (default {out_name}/)")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--report-only", action="store_true", help="no runs, report the stored ones")
    ap.add_argument("--force", action="store_true", help="rerun cases already stored")
    ap.add_argument("--doc", type=Path, help=f"report (default docs/{doc_name}; with --quick "
                    f"OUT/{doc_name})")
    a = ap.parse_args(argv)
    names = ["smoke"] if a.quick else a.scene
    out = a.out or (Path(tempfile.mkdtemp(prefix=f"{Path(script).stem}-quick-")) if a.quick
                    else ROOT / out_name)
    doc = a.doc or (out if a.quick else ROOT / "docs") / doc_name
    bench.log_to_stdout()
    if not a.report_only:
        for scene in names:
            run(scene, out, a.ranks, a.force)
    report(names, out, doc, script + (" --quick" if a.quick else ""), a.ranks)
    stamp(doc, entry_of_script(script).key, command_of(script, argv))
    print(f"report: {doc}")
    return 0
