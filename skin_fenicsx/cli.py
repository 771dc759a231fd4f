"""Command line: ``skin-fenicsx run | validate | mesh | plot``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skin-fenicsx", description=(
        "Coupled thermo-hyperelastic simulation of layered skin under a hot indenter."))
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene from a YAML config")
    r.add_argument("config", type=Path)
    r.add_argument("--output", "-o", type=Path, default=None,
                   help="run directory (default: results/<scene name>)")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the results of an earlier run in the output directory")
    r.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                   help="continue the interrupted run in RUN_DIR from its checkpoint")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    v = sub.add_parser("validate", help="check a config without running it")
    v.add_argument("config", type=Path)
    m = sub.add_parser("mesh", help="build a scene's mesh and write it as .msh")
    m.add_argument("config", type=Path)
    m.add_argument("--output", "-o", type=Path, default=None,
                   help="mesh file (default: meshes/<scene name>.msh)")
    g = sub.add_parser("plot", help="redraw the PNG figures of a run directory")
    g.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    return p


def _fail(msg: str, code: int = 2) -> int:
    from mpi4py import MPI

    if MPI.COMM_WORLD.rank == 0:
        print(f"skin-fenicsx: error: {msg}", file=sys.stderr, flush=True)
    return code


def _plot(run_dir: Path) -> int:
    """Figures of a finished (or stopped) run, from its files only; no MPI."""
    if not (run_dir / "summary.json").is_file() and not (run_dir / "probes.csv").is_file():
        print(f"skin-fenicsx: error: {run_dir} is not a run directory (no summary.json "
              f"or probes.csv)", file=sys.stderr)
        return 2
    from .plots import plot_run

    files = plot_run(run_dir)
    for f in files:
        print(f"wrote {f}")
    if not files:
        print(f"{run_dir}: nothing to plot (no probes.csv, no section_t*.npz)")
    return 0


def _validate(args, cfg) -> int:
    print(f"{args.config}: valid scene '{cfg.name}' ({len(cfg.layers)} layers, "
          f"{cfg.mesh.cell_type} mesh, t_end = {cfg.time.t_end:g} s)")
    return 0


def _mesh(args, cfg) -> int:
    from mpi4py import MPI

    from .geometry import block_spec_from_config, create_geometry

    out = args.output or Path("meshes") / f"{cfg.name}.msh"
    geo = create_geometry(block_spec_from_config(cfg), MPI.COMM_WORLD, write_to=out)
    if MPI.COMM_WORLD.rank == 0:
        print(f"wrote {out}: {geo.num_cells()} cells {geo.cells_per_layer()}")
    return 0


def _run(args, cfg) -> int:
    from .checkpoint import CheckpointError
    from .output import OutputExists
    from .scene import SceneFailed, SceneInterrupted, run_scene

    if args.resume is not None and args.output is not None and args.output != args.resume:
        return _fail("--resume continues in its own run directory; drop --output")
    outdir = args.resume or args.output or Path("results") / cfg.name
    try:
        run_scene(cfg, outdir, overwrite=args.overwrite, quiet=args.quiet,
                  resume=args.resume is not None)
    except (OutputExists, CheckpointError) as exc:
        return _fail(str(exc))
    except SceneFailed as exc:
        return _fail(str(exc), code=3)
    except SceneInterrupted as exc:
        return _fail(str(exc), code=130)
    return 0


_COMMANDS = {"validate": _validate, "mesh": _mesh, "run": _run}


def main(argv=None) -> int:
    """The ``skin-fenicsx`` command; returns its exit status.

    Parameters
    ----------
    argv
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 for bad input, 3 for a run that failed, 130 when interrupted.
    """
    args = _parser().parse_args(argv)
    if args.command == "plot":
        return _plot(args.run_dir)
    from .config import ConfigError, load_config

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        return _fail(str(exc))
    return _COMMANDS[args.command](args, cfg)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
