"""One run of a scene: config -> geometry -> problem -> solver -> output."""

from __future__ import annotations

import subprocess
import time as _time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import __version__, compat
from .config import KELVIN, Config
from .geometry import block_spec_from_config, create_geometry
from .output import FieldWriter, ProbeSampler, ProbeTable, prepare_run_directory, write_json
from .problem import SkinProblem
from .solver import ConvergenceFailure, NewtonSolver, TimeStepper

__all__ = ["run_scene", "SceneFailed", "build_problem", "git_revision"]


class SceneFailed(RuntimeError):
    """The run stopped before t_end; results up to the last good step are on disk."""


def git_revision() -> str:
    try:
        here = Path(__file__).resolve().parent
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here,
                              capture_output=True, text=True, timeout=5).stdout.strip() or "?"
    except (OSError, subprocess.SubprocessError):
        return "?"


def build_problem(cfg: Config, comm=MPI.COMM_WORLD, mesh_out: Path | None = None):
    """Geometry and discrete problem of a scene (no solver, no output)."""
    geometry = create_geometry(block_spec_from_config(cfg), comm, mesh_file=cfg.mesh.file,
                               write_to=mesh_out)
    return SkinProblem(geometry, cfg)


def _log(comm, msg):
    if comm.rank == 0:
        print(msg, flush=True)


def run_scene(cfg: Config, outdir: Path, overwrite: bool = False, comm=MPI.COMM_WORLD,
              quiet: bool = False) -> dict:
    """Run ``cfg`` and write its results into ``outdir``; returns the summary."""
    wall0 = _time.perf_counter()
    log = (lambda m: None) if quiet else (lambda m: _log(comm, m))
    outdir = prepare_run_directory(Path(outdir), overwrite=overwrite, comm=comm)
    problem = build_problem(cfg, comm)
    geo = problem.geometry
    log(f"[skin-fenicsx] scene '{cfg.name}': {geo.num_cells()} {cfg.mesh.cell_type} cells "
        f"{geo.cells_per_layer()}, {problem.num_dofs()} dofs, {comm.size} rank(s)")

    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver, comm)
    ind = cfg.indenter
    stepper = TimeStepper(problem, newton, cfg.time,
                          breakpoints=[ind.t_press, ind.t_release, *cfg.output.fields_at],
                          check_J=cfg.physics.mechanics,
                          quadrature_degree=cfg.solver.quadrature_degree)
    writer = FieldWriter(outdir / "fields.xdmf", problem, comm)
    names = [layer.name for layer in cfg.layers]
    labels = names if cfg.output.probe_depths is None else \
        [f"z{d:g}mm" for d in cfg.probe_depths]
    pts = np.array([[0.0, 0.0, cfg.thickness - d] for d in cfg.probe_depths])
    probes = ProbeSampler(problem.mesh, pts)
    table = ProbeTable(outdir / "probes.csv", labels, comm)
    fields_at = sorted(cfg.output.fields_at)
    snapshots, stats = {}, dict(steps=0, newton=0, linear=0, cutbacks=0, assemble=0.0,
                                solve=0.0, min_J=np.inf)

    def sample(t):
        T = problem.temperature()
        if T is not None:
            table.append(t, probes(T) - cfg.T_core)

    def on_step(rec):
        stats["steps"] += 1
        stats["newton"] += rec.newton
        stats["linear"] += rec.linear
        stats["cutbacks"] += rec.cutbacks
        stats["assemble"] += rec.assemble
        stats["solve"] += rec.solve
        if rec.min_J is not None:
            stats["min_J"] = min(stats["min_J"], rec.min_J)
        sample(rec.t)
        at_snapshot = any(abs(rec.t - s) < 1e-9 for s in fields_at)
        every = cfg.output.xdmf_every
        if at_snapshot or (every and rec.step % every == 0):
            writer.write(rec.t)
        if at_snapshot:
            snapshots[f"{rec.t:g}"] = writer.peaks()
        extra = f" minJ={rec.min_J:.4f}" if rec.min_J is not None else ""
        log(f"  step {rec.step:4d}  t={rec.t:8.3f} s  dt={rec.dt:.4g}  newton={rec.newton:2d}  "
            f"linear={rec.linear:3d}  cutbacks={rec.cutbacks}  wall={rec.wall:6.2f} s{extra}")

    summary = dict(scene=cfg.name, config_file=cfg.source, config=dict(cfg.raw),
                   resolved_config=asdict(cfg) | {"raw": None},
                   skin_fenicsx=__version__, git_revision=git_revision(),
                   versions=compat.versions(), ranks=comm.size, dofs=problem.num_dofs(),
                   cells=geo.num_cells(), cells_per_layer=geo.cells_per_layer(),
                   probe_depths_mm=list(cfg.probe_depths), probe_labels=labels,
                   temperature_unit_outputs="degC")
    sample(0.0)
    writer.write(0.0)
    status, message = "completed", ""
    t_final = 0.0
    try:
        t_final = stepper.run(0.0, cfg.time.dt_initial, on_step=on_step)
    except ConvergenceFailure as exc:
        status, message = "failed", str(exc)
        t_final = exc.t
    finally:
        writer.close()
        newton.destroy()
        stats["min_J"] = None if not np.isfinite(stats["min_J"]) else stats["min_J"]
        summary.update(status=status, message=message, t_final=t_final,
                       wall_time_s=_time.perf_counter() - wall0, steps=stats,
                       snapshots=snapshots, T_core_C=cfg.T_core - KELVIN)
        write_json(outdir / "summary.json", summary, comm)
    log(f"[skin-fenicsx] {status} at t = {t_final:g} s in {summary['wall_time_s']:.1f} s: "
        f"{stats['steps']} steps, {stats['newton']} Newton iterations, "
        f"{stats['cutbacks']} cutbacks; results in {outdir}/ (fields.xdmf, probes.csv, "
        f"summary.json)")
    if status != "completed":
        raise SceneFailed(f"{message}; results up to t = {t_final:g} s are in {outdir}")
    return summary
