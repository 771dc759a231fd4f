"""One run of a scene: config -> geometry -> problem -> solver -> output."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import time as _time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import __version__, compat
from .checkpoint import CheckpointError, StateKeys, load_checkpoint, save_checkpoint
from .config import KELVIN, Config
from .geometry import block_spec_from_config, create_geometry
from .output import FieldWriter, ProbeSampler, ProbeTable, prepare_run_directory, write_json
from .problem import SkinProblem
from .sections import SectionSampler
from .solver import ConvergenceFailure, NewtonSolver, TimeStepper

__all__ = ["run_scene", "SceneFailed", "SceneInterrupted", "build_problem", "build_solvers",
           "git_revision"]


class SceneFailed(RuntimeError):
    """The run stopped before t_end; results up to the last good step are on disk."""


class SceneInterrupted(RuntimeError):
    """SIGINT/SIGTERM: a checkpoint was written; ``--resume`` continues the run."""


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


def build_solvers(problem: SkinProblem, cfg: Config, comm=MPI.COMM_WORLD):
    """The Newton solver and the time stepper of a scene's problem."""
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver, comm)
    ind = cfg.indenter
    stepper = TimeStepper(problem, newton, cfg.time,
                          breakpoints=[ind.t_press, ind.t_release, *cfg.output.fields_at],
                          check_J=cfg.physics.mechanics,
                          quadrature_degree=cfg.solver.quadrature_degree)
    return newton, stepper


def _log(comm, msg):
    if comm.rank == 0:
        print(msg, flush=True)


class _StopRequest:
    """SIGINT/SIGTERM set a flag; ranks agree on it after each step (collectively)."""

    def __init__(self, comm):
        self.comm, self.flag, self.signal = comm, False, None
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not the main thread
                pass
        return self

    def _handler(self, signum, frame):
        self.flag, self.signal = True, signal.Signals(signum).name

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def __call__(self) -> bool:
        return bool(self.comm.allreduce(int(self.flag), op=MPI.MAX))


def _config_fingerprint(cfg: Config) -> str:
    d = asdict(cfg)
    for key in ("raw", "source", "output"):
        d.pop(key, None)
    d["time"].pop("t_end", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _plot_figures(outdir: Path, comm, log) -> None:
    """The run's PNG figures, on rank 0; a plotting failure is reported, never fatal."""
    if comm.rank != 0:
        return
    try:
        from .plots import plot_run

        files = plot_run(outdir)
        log(f"[skin-fenicsx] figures: {', '.join(f.name for f in files) or 'none'}")
    except Exception as exc:  # noqa: BLE001 - the results on disk matter more
        print(f"[skin-fenicsx] warning: figures failed ({type(exc).__name__}: {exc}); "
              f"the results are complete; retry with: skin-fenicsx plot {outdir}", flush=True)


def run_scene(cfg: Config, outdir: Path, overwrite: bool = False, comm=MPI.COMM_WORLD,
              quiet: bool = False, resume: bool = False) -> dict:
    """Run ``cfg`` and write its results into ``outdir``; returns the summary.

    With ``resume`` the run continues from the checkpoint in ``outdir``.
    """
    wall0 = _time.perf_counter()
    log = (lambda m: None) if quiet else (lambda m: _log(comm, m))
    outdir = Path(outdir)
    ckpt_dir = outdir / "checkpoint"
    if resume and not (ckpt_dir / "meta.json").is_file():
        raise CheckpointError(f"--resume {outdir}: no checkpoint found in {ckpt_dir}")
    outdir = prepare_run_directory(outdir, overwrite=overwrite, resume=resume, comm=comm)
    problem = build_problem(cfg, comm)
    geo = problem.geometry
    log(f"[skin-fenicsx] scene '{cfg.name}': {geo.num_cells()} {cfg.mesh.cell_type} cells "
        f"{geo.cells_per_layer()}, {problem.num_dofs()} dofs, {comm.size} rank(s)")

    newton, stepper = build_solvers(problem, cfg, comm)
    names = [layer.name for layer in cfg.layers]
    labels = names if cfg.output.probe_depths is None else \
        [f"z{d:g}mm" for d in cfg.probe_depths]
    pts = np.array([[0.0, 0.0, cfg.thickness - d] for d in cfg.probe_depths])
    probes = ProbeSampler(problem.mesh, pts)
    table = ProbeTable(outdir / "probes.csv", labels, comm)
    fields_at = sorted(cfg.output.fields_at)
    keys = StateKeys(problem.W)
    state = {"w": problem.w, "w_n": problem.w_n, "w_nm1": problem.w_nm1}
    fingerprint = _config_fingerprint(cfg)
    snapshots = {}
    stats = dict(steps=0, newton=0, linear=0, cutbacks=0, assemble=0.0, solve=0.0,
                 min_J=None)  # None until a step with mechanics reports one
    t_start, dt_start, step_start = 0.0, cfg.time.dt_initial, 0
    xdmf_name = "fields.xdmf"
    if resume:
        meta = load_checkpoint(ckpt_dir, keys, state)
        if meta.get("fingerprint") != fingerprint:
            raise CheckpointError(f"--resume {outdir}: the checkpoint was written by a "
                                  f"different scene configuration")
        t_start, dt_start, step_start = meta["t"], meta["dt_next"], meta["step"]
        stepper.dt_prev = meta["dt_prev"]
        stats.update(meta["stats"])
        snapshots.update(meta["snapshots"])
        table.rows = [list(r) for r in meta["probe_rows"]]
        xdmf_name = f"fields_from_t{t_start:g}.xdmf"
        log(f"[skin-fenicsx] resuming at t = {t_start:g} s (step {step_start}); fields "
            f"after it go to {xdmf_name}")
    writer = FieldWriter(outdir / xdmf_name, problem, comm)
    try:  # ϑ, ‖σ‖, ‖E‖ on the symmetry plane y = 0 at the snapshots (for figures)
        sections = SectionSampler(problem.mesh, y=0.0)
    except ValueError as exc:  # e.g. a mesh file without that plane
        sections = None
        log(f"[skin-fenicsx] no sections: {exc}")

    def sample(t):
        T = problem.temperature()
        if T is not None:
            table.append(t, probes(T) - cfg.T_core)

    def checkpoint(t, step):
        meta = dict(t=t, step=step, dt_next=stepper.dt_next or dt_start,
                    dt_prev=stepper.dt_prev, fingerprint=fingerprint,
                    stats=dict(stats),
                    snapshots=snapshots, probe_rows=table.rows)
        save_checkpoint(ckpt_dir, keys, state, meta, comm)

    def on_step(rec):
        stats["steps"] += 1
        stats["newton"] += rec.newton
        stats["linear"] += rec.linear
        stats["cutbacks"] += rec.cutbacks
        stats["assemble"] += rec.assemble
        stats["solve"] += rec.solve
        if rec.min_J is not None:
            stats["min_J"] = rec.min_J if stats["min_J"] is None else min(stats["min_J"],
                                                                          rec.min_J)
        sample(rec.t)
        at_snapshot = any(abs(rec.t - s) < 1e-9 for s in fields_at)
        every = cfg.output.xdmf_every
        if at_snapshot or (every and rec.step % every == 0):
            cells = writer.cell_values()  # ‖σ‖, ‖E‖, J: interpolated once per output
            writer.write(rec.t, cells)
            if at_snapshot:
                snapshots[f"{rec.t:g}"] = writer.peaks(cells)
                if sections is not None:
                    sections.write(outdir, problem, cells, rec.t, cfg.T_core)
        n_ck = cfg.output.checkpoint_every
        if n_ck and rec.step % n_ck == 0:
            checkpoint(rec.t, rec.step)
        extra = f" minJ={rec.min_J:.4f}" if rec.min_J is not None else ""
        log(f"  step {rec.step:4d}  t={rec.t:8.3f} s  dt={rec.dt:.4g}  newton={rec.newton:2d}  "
            f"linear={rec.linear:3d}  cutbacks={rec.cutbacks}  wall={rec.wall:6.2f} s{extra}")
        last[:] = [rec.t, rec.step]

    summary = dict(scene=cfg.name, config_file=cfg.source, config=dict(cfg.raw),
                   resolved_config=asdict(cfg) | {"raw": None},
                   skin_fenicsx=__version__, git_revision=git_revision(),
                   versions=compat.versions(), ranks=comm.size, dofs=problem.num_dofs(),
                   cells=geo.num_cells(), cells_per_layer=geo.cells_per_layer(),
                   probe_depths_mm=list(cfg.probe_depths), probe_labels=labels,
                   temperature_unit_outputs="degC", resumed_from=t_start if resume else None)
    if not resume:
        sample(0.0)
        writer.write(0.0)
    status, message = "completed", ""
    last = [t_start, step_start]
    with _StopRequest(comm) as stop:
        try:
            stepper.run(t_start, dt_start, step0=step_start, on_step=on_step,
                        should_stop=stop)
            if stop.flag or last[0] < cfg.time.t_end - 1e-12:
                status = "interrupted"
                message = (f"stopped by {stop.signal or 'request'} at t = {last[0]:g} s; "
                           f"continue with --resume {outdir}")
        except ConvergenceFailure as exc:
            status, message = "failed", str(exc)
        finally:
            writer.close()
            newton.destroy()
            if status != "completed":
                checkpoint(*last)
            summary.update(status=status, message=message, t_final=last[0],
                           wall_time_s=_time.perf_counter() - wall0, steps=stats,
                           snapshots=snapshots, T_core_C=cfg.T_core - KELVIN)
            write_json(outdir / "summary.json", summary, comm)
    log(f"[skin-fenicsx] {status} at t = {last[0]:g} s in {summary['wall_time_s']:.1f} s: "
        f"{stats['steps']} steps, {stats['newton']} Newton iterations, "
        f"{stats['cutbacks']} cutbacks; results in {outdir}/ ({xdmf_name}, probes.csv, "
        f"summary.json)")
    _plot_figures(outdir, comm, log)
    if status == "interrupted":
        raise SceneInterrupted(message)
    if status != "completed":
        raise SceneFailed(f"{message}; results up to t = {last[0]:g} s are in {outdir}")
    return summary
