#!/usr/bin/env python3
"""Which parameters decide the answer of the paper's full scene: forward sensitivities of
every parameter (configs/demo.yaml: the full model on the coarse demo mesh), written to
docs/sensitivity.md with a tornado chart and the largest sensitivities over time.

Runs the scene twice, with ``sensitivity.parameters: [all]`` and without (the cost), in
``--runs`` (default results/sensitivity/), then writes the report
(:mod:`skin_fenicsx.evidence.sensitivity_report`).

``--quick``: 2 s of the scene on a smaller mesh, six parameters, the report in a
temporary folder.

Usage (about 5 minutes on two free cores):
    mpirun -n 2 .venv/bin/python scripts/sensitivity.py [--quick] [--out docs/sensitivity.md]
"""

from __future__ import annotations

import argparse
import copy
import shlex
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mpi4py import MPI  # noqa: E402

from skin_fenicsx.config import config_from_dict, load_yaml  # noqa: E402
from skin_fenicsx.evidence import sensitivity_report  # noqa: E402
from skin_fenicsx.evidence.docs_registry import stamp  # noqa: E402
from skin_fenicsx.app.scene import run_scene  # noqa: E402

QUICK_PARAMETERS = ["dermis.E", "dermis.k0", "subcutaneous_fat.alpha", "surface.h",
                    "indenter.T_press", "indenter.depth"]


def scene(quick: bool, with_sensitivity: bool):
    tree = copy.deepcopy(load_yaml(ROOT / "configs" / "demo.yaml"))
    if quick:
        tree["mesh"]["outer_cells"] = 3
        tree["time"].update(t_end=2.0)
        tree["output"] = {"fields_at": [1.0, 2.0]}
        tree["indenter"].update(t_press=1.0, t_release=2.0)
    tree.setdefault("output", {})["checkpoint_every"] = 0
    if with_sensitivity:
        tree["sensitivity"] = {"parameters": QUICK_PARAMETERS if quick else ["all"]}
    tree["name"] = "sensitivity" if with_sensitivity else "no-sensitivity"
    return config_from_dict(tree, source="configs/demo.yaml")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 s, small mesh, six parameters")
    ap.add_argument("--out", type=Path, help="the report (default docs/sensitivity.md)")
    ap.add_argument("--runs", type=Path, help="run directories (default results/sensitivity)")
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    tmp = comm.bcast(tempfile.mkdtemp(prefix="sensitivity-") if comm.rank == 0 else None)
    out = a.out or (Path(tmp) / "sensitivity.md" if a.quick else ROOT / "docs" /
                    "sensitivity.md")
    runs = a.runs or (Path(tmp) if a.quick else ROOT / "results" / "sensitivity")
    args = argv if argv is not None else sys.argv[1:]
    command = " ".join(["mpirun -n 2 .venv/bin/python scripts/sensitivity.py",
                        *(shlex.quote(str(x)) for x in args)])
    plain = run_scene(scene(a.quick, False), runs / "without", overwrite=True, comm=comm,
                      quiet=True)
    run_scene(scene(a.quick, True), runs / "with", overwrite=True, comm=comm, quiet=True)
    if comm.rank == 0:
        sensitivity_report.write_report(runs / "with", plain["wall_time_s"], command, out)
        stamp(out, "sensitivity", command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
