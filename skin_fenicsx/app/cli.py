"""Command line: ``skin-fenicsx run | validate | mesh | plot | sweep``, ``--version``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["main"]


class _Version(argparse.Action):
    """``--version``: the package and the numerical stack it runs on."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, help="print the versions and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        from .. import __version__, compat

        stack = ", ".join(f"{k} {v}" for k, v in compat.versions().items())
        print(f"skin-fenicsx {__version__} ({stack})")
        parser.exit(0)


def _add_set(p) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   dest="overrides",
                   help="override one config key, e.g. layers.stratum_corneum.E=370 or "
                        "indenter.T_press=60 (repeatable; values are YAML scalars)")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="skin-fenicsx", description=(
        "Coupled thermo-hyperelastic simulation of layered skin under a hot indenter."))
    p.add_argument("--version", action=_Version)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene from a YAML config")
    r.add_argument("config", type=Path)
    _add_set(r)
    r.add_argument("--output", "-o", type=Path, default=None,
                   help="run directory (default: results/<scene name>)")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the results of an earlier run in the output directory")
    r.add_argument("--resume", type=Path, default=None, metavar="RUN_DIR",
                   help="continue the interrupted run in RUN_DIR from its checkpoint")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    v = sub.add_parser("validate", help="check a config without running it")
    v.add_argument("config", type=Path)
    _add_set(v)
    v.add_argument("--ranks", type=int, default=None,
                   help="MPI ranks of the run the estimate is for (default: those of the "
                        "launcher, else 1)")
    m = sub.add_parser("mesh", help="build a scene's mesh and write it as .msh")
    m.add_argument("config", type=Path)
    _add_set(m)
    m.add_argument("--output", "-o", type=Path, default=None,
                   help="mesh file (default: meshes/<scene name>.msh)")
    g = sub.add_parser("plot", help="redraw the PNG figures of a run directory")
    g.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    w = sub.add_parser("sweep", help="run a parameter study (see skin_fenicsx/study.py)")
    w.add_argument("study", type=Path, metavar="STUDY.yaml")
    w.add_argument("--output", "-o", type=Path, default=None,
                   help="study directory (default: results/studies/<study name>)")
    w.add_argument("--jobs", "-j", type=int, default=1, help="points run at once")
    w.add_argument("--ranks", type=int, default=None,
                   help="MPI ranks per point (default: the study's ranks, else 1)")
    return p


def _rank() -> int:
    """This process's MPI rank from the launcher's environment (MPI not initialised)."""
    for var in ("OMPI_COMM_WORLD_RANK", "PMI_RANK", "PMIX_RANK"):
        if var in os.environ:
            return int(os.environ[var])
    return 0


def _ranks() -> int:
    """The number of MPI ranks from the launcher's environment (1 without one)."""
    for var in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"):
        if var in os.environ:
            return int(os.environ[var])
    return 1


def _fail(msg: str, code: int = 2) -> int:
    if _rank() == 0:
        print(f"skin-fenicsx: error: {msg}", file=sys.stderr, flush=True)
    return code


def _plot(run_dir: Path) -> int:
    """Figures of a finished (or stopped) run, from its files only; no MPI."""
    if not (run_dir / "summary.json").is_file() and not (run_dir / "probes.csv").is_file():
        print(f"skin-fenicsx: error: {run_dir} is not a run directory (no summary.json "
              f"or probes.csv)", file=sys.stderr)
        return 2
    from ..output.plots import plot_run

    files = plot_run(run_dir)
    for f in files:
        print(f"wrote {f}")
    if not files:
        print(f"{run_dir}: nothing to plot (no probes.csv, no section_t*.npz)")
    return 0


def _validate(args, cfg) -> int:
    from .. import cost
    from ..config import ConfigError, known_risks
    from .overrides import parse_override, resolved_value

    ranks = args.ranks or _ranks()
    if ranks < 1:
        return _fail(f"--ranks {ranks}: must be positive")
    try:
        cost.check_fits(cfg, ranks)
    except ConfigError as exc:
        return _fail(str(exc))
    if _rank() != 0:
        return 0
    print(f"{args.config}: valid scene '{cfg.name}' ({len(cfg.layers)} layers, "
          f"{cfg.mesh.cell_type} mesh, t_end = {cfg.time.t_end:g} s)")
    for line in cost.describe(cost.estimate(cfg, ranks)):
        print(f"  {line}")
    for text in cfg.overrides:
        o = parse_override(text)
        print(f"  --set {text}: resolved {o.key} = {resolved_value(cfg, o)!r}")
    for risk in known_risks(cfg):
        print(f"  warning: {risk}")
    return 0


def _mesh(args, cfg) -> int:
    from mpi4py import MPI

    from ..model.geometry import block_spec_from_config, create_geometry

    out = args.output or Path("meshes") / f"{cfg.name}.msh"
    geo = create_geometry(block_spec_from_config(cfg), MPI.COMM_WORLD, write_to=out)
    if MPI.COMM_WORLD.rank == 0:
        print(f"wrote {out}: {geo.num_cells()} cells {geo.cells_per_layer()}")
    return 0


def _run(args, cfg) -> int:
    from ..config import ConfigError
    from ..cost import check_fits
    from ..output.checkpoint import CheckpointError
    from ..output.writers import OutputExists
    from .scene import SceneFailed, SceneInterrupted, run_scene

    if args.resume is not None and args.output is not None and args.output != args.resume:
        return _fail("--resume continues in its own run directory; drop --output")
    outdir = args.resume or args.output or Path("results") / cfg.name
    try:
        check_fits(cfg, _ranks())
    except ConfigError as exc:
        return _fail(str(exc))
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


def _sweep(args) -> int:
    from ..config import ConfigError
    from ..logs import configure
    from .study import load_study, run_study

    if any(v in os.environ for v in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE")):
        return _fail("run 'skin-fenicsx sweep' without mpirun: each point is launched on "
                     "--ranks ranks by the sweep itself")
    if args.jobs < 1 or (args.ranks is not None and args.ranks < 1):
        return _fail(f"--jobs {args.jobs} / --ranks {args.ranks}: must be positive")
    try:
        study = load_study(args.study, args.output)
    except ConfigError as exc:
        return _fail(str(exc))

    class _Single:  # the driver is one process: log as rank 0
        rank = 0
    configure(comm=_Single())
    return run_study(study, jobs=args.jobs, ranks=args.ranks)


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
    if args.command == "sweep":
        return _sweep(args)
    from ..config import ConfigError
    from ..model.materials import layer_laws
    from .overrides import load_config_with

    try:
        cfg = load_config_with(args.config, args.overrides)
        layer_laws(cfg)  # every layer's material law is registered and reads its keys
    except ConfigError as exc:
        return _fail(str(exc))
    return _COMMANDS[args.command](args, cfg)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
