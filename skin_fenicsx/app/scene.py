"""One run of a scene: config -> geometry -> problem -> solver -> output."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import time as _time
from dataclasses import asdict
from pathlib import Path

from mpi4py import MPI

from .. import __version__, compat, logs
from ..output.checkpoint import Checkpointer, CheckpointError
from ..config import KELVIN, Config, known_risks
from ..model.geometry import block_spec_from_config, create_geometry
from ..output.observers import (FieldOutput, ProbeOutput, ProgressLine, RunStatistics, StepTable,
                                probe_labels)
from ..output.injury import DamageOutput
from ..solve.sensitivity import SensitivityOutput
from ..output.writers import prepare_run_directory, write_json
from ..model.problem import SkinProblem
from ..solve.newton import NewtonSolver
from ..solve.stepping import ConvergenceFailure, TimeStepper

__all__ = ["run_scene", "scene_observers", "SceneFailed", "SceneInterrupted", "build_problem",
           "build_solvers", "git_revision"]


log = logs.get_logger("run")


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
                          problem.field_blocks(), cfg.solver, comm, det_F=problem.det_F(),
                          degree=cfg.solver.quadrature_degree,
                          limiter_dofs=problem.limiter_dofs())
    ind = cfg.indenter
    stepper = TimeStepper(problem, newton, cfg.time,
                          breakpoints=[ind.t_press, ind.t_release, *cfg.output.fields_at],
                          restarts=[ind.t_press] if cfg.time.restart_at_jumps else (),
                          check_J=cfg.physics.mechanics,
                          quadrature_degree=cfg.solver.quadrature_degree)
    return newton, stepper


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
    for key in ("raw", "source", "output", "overrides"):
        d.pop(key, None)
    d["time"].pop("t_end", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _plot_figures(outdir: Path, comm) -> None:
    """The run's PNG figures, on rank 0; a plotting failure is reported, never fatal."""
    if comm.rank != 0:
        return
    try:
        from ..output.plots import plot_run

        files = plot_run(outdir)
        log.info(f"[skin-fenicsx] figures: {', '.join(f.name for f in files) or 'none'}")
    except Exception as exc:  # noqa: BLE001 - the results on disk matter more
        log.warning(f"[skin-fenicsx] warning: figures failed ({type(exc).__name__}: {exc}); "
                    f"the results are complete; retry with: skin-fenicsx plot {outdir}")


def scene_observers(cfg: Config, problem: SkinProblem, outdir: Path,
                    xdmf_name: str = "fields.xdmf") -> list:
    """The observers of a scene run, in call order: statistics, (the damage integral,)
    probe curves, fields and sections, the step table, the progress line."""
    comm = problem.mesh.comm
    damage = [DamageOutput(cfg, problem, outdir / "damage.csv")] if cfg.damage.on else []
    sens = [SensitivityOutput(cfg, problem, outdir / "sensitivity.csv")] \
        if cfg.sensitivity.on else []
    return [RunStatistics(), *damage, ProbeOutput(cfg, problem, outdir / "probes.csv"),
            FieldOutput(cfg, problem, outdir, xdmf_name), *sens,
            StepTable(outdir / "steps.csv", comm), ProgressLine(cfg.time.t_end)]


def _observer(observers, cls):
    """The first observer of type ``cls`` (None if there is none)."""
    return next((o for o in observers if isinstance(o, cls)), None)


def _summary_head(cfg: Config, problem: SkinProblem, comm, resumed_from) -> dict:
    geo = problem.geometry
    return dict(scene=cfg.name, config_file=cfg.source, config=dict(cfg.raw),
                resolved_config=asdict(cfg) | {"raw": None},
                skin_fenicsx=__version__, git_revision=git_revision(),
                versions=compat.versions(), ranks=comm.size, dofs=problem.num_dofs(),
                cells=geo.num_cells(), cells_per_layer=geo.cells_per_layer(),
                probe_depths_mm=list(cfg.probe_depths), probe_labels=probe_labels(cfg),
                temperature_unit_outputs="degC", resumed_from=resumed_from,
                overrides=list(cfg.overrides))


def _starting_point(ckpt: Checkpointer, cfg: Config, resume: bool):
    """(checkpoint record or None, (t, dt, step) to start from, XDMF file name)."""
    if not resume:
        return None, (0.0, cfg.time.dt_initial, 0), "fields.xdmf"
    meta = ckpt.restore()
    start = (meta["t"], meta["stepper"]["dt_next"] or cfg.time.dt_initial, meta["step"])
    return meta, start, f"fields_from_t{start[0]:g}.xdmf"


def _advance(stepper, start, observers, stats: RunStatistics, t_end: float, outdir, comm):
    """Run the stepper from ``start`` = (t, dt, step); returns (status, message)."""
    t0, dt0, step0 = start
    status, message = "failed", "stopped by an unexpected error"
    with _StopRequest(comm) as stop:
        try:
            stepper.run(t0, dt0, step0=step0, observers=observers, should_stop=stop)
            status, message = "completed", ""
            if stop.flag or stats.t < t_end - 1e-12:
                status = "interrupted"
                message = (f"stopped by {stop.signal or 'request'} at t = {stats.t:g} s; "
                           f"continue with --resume {outdir}")
        except ConvergenceFailure as exc:
            status, message = "failed", str(exc)
        finally:
            for obs in observers:
                obs.finish(status, stats.t, stats.step)
    return status, message


def run_scene(cfg: Config, outdir: Path, overwrite: bool = False, comm=MPI.COMM_WORLD,
              quiet: bool = False, resume: bool = False, observers=()) -> dict:
    """Run ``cfg`` and write its results into ``outdir``.

    Parameters
    ----------
    cfg
        The scene.
    outdir
        The run directory; refused if it holds results, unless ``overwrite``.
    comm
        The communicator of the run.
    quiet
        No progress lines (warnings stay).
    resume
        Continue from the checkpoint in ``outdir``.
    observers
        Further observers of the time loop (:class:`skin_fenicsx.output.observers.Observer`),
        called after the scene's own; those with a ``key`` are checkpointed too.

    Returns
    -------
    dict
        The summary (also written to ``summary.json``).
    """
    wall0 = _time.perf_counter()
    logs.configure(quiet, comm)
    outdir = Path(outdir)
    ckpt_dir = outdir / "checkpoint"
    if resume and not (ckpt_dir / "meta.json").is_file():
        raise CheckpointError(f"--resume {outdir}: no checkpoint found in {ckpt_dir}")
    outdir = prepare_run_directory(outdir, overwrite=overwrite, resume=resume, comm=comm)
    problem = build_problem(cfg, comm)
    geo = problem.geometry
    log.info(f"[skin-fenicsx] scene '{cfg.name}': {geo.num_cells()} {cfg.mesh.cell_type} "
             f"cells {geo.cells_per_layer()}, {problem.num_dofs()} dofs, {comm.size} rank(s)")
    for risk in known_risks(cfg):
        log.warning(f"[skin-fenicsx] warning: {risk}")
    newton, stepper = build_solvers(problem, cfg, comm)
    ckpt = Checkpointer(ckpt_dir, problem, _config_fingerprint(cfg),
                        cfg.output.checkpoint_every, stepper, comm)
    meta, start, xdmf_name = _starting_point(ckpt, cfg, resume)
    obs = [*scene_observers(cfg, problem, outdir, xdmf_name), *observers]
    ckpt.track(obs)
    if meta is not None:
        ckpt.load_states(meta)
        log.info(f"[skin-fenicsx] resuming at t = {start[0]:g} s (step {start[2]}); fields "
                 f"after it go to {xdmf_name}")
    summary = _summary_head(cfg, problem, comm, start[0] if resume else None)
    stats = obs[0]
    try:
        status, message = _advance(stepper, start, [*obs, ckpt], stats, cfg.time.t_end,
                                   outdir, comm)
    finally:
        newton.destroy()
    _summary_tail(summary, obs, cfg, status, message, _time.perf_counter() - wall0, comm)
    write_json(outdir / "summary.json", summary, comm)
    return _conclude(summary, outdir, xdmf_name, comm)


def _summary_tail(summary: dict, obs: list, cfg: Config, status: str, message: str,
                  wall: float, comm) -> None:
    """The results part of the summary, from the observers of the run."""
    stats = _observer(obs, RunStatistics)
    summary.update(status=status, message=message, t_final=stats.t, wall_time_s=wall,
                   steps=stats.stats, snapshots=_observer(obs, FieldOutput).snapshots,
                   T_core_C=cfg.T_core - KELVIN,
                   time_error_at_probes_K=_observer(obs, ProbeOutput).time_error_summary(),
                   peak_rss_mb_per_rank=_peak_rss_mb(comm))
    for key, cls in (("damage", DamageOutput), ("sensitivity", SensitivityOutput)):
        found = _observer(obs, cls)
        if found is not None:
            summary[key] = found.summary()


def _peak_rss_mb(comm) -> float:
    """The largest resident set of any rank so far (MB; Linux reports ru_maxrss in kB)."""
    import resource

    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                          op=MPI.MAX)


def _conclude(summary: dict, outdir: Path, xdmf_name: str, comm) -> dict:
    """Final log line and figures; raises for a run that did not complete."""
    status, t, s = summary["status"], summary["t_final"], summary["steps"]
    log.info(f"[skin-fenicsx] {status} at t = {t:g} s in {summary['wall_time_s']:.1f} s: "
             f"{s['steps']} steps, {s['newton']} Newton iterations, {s['cutbacks']} "
             f"cutbacks; results in {outdir}/ ({xdmf_name}, probes.csv, summary.json)")
    _plot_figures(outdir, comm)
    if status == "interrupted":
        raise SceneInterrupted(summary["message"])
    if status != "completed":
        raise SceneFailed(f"{summary['message']}; results up to t = {t:g} s are in {outdir}")
    return summary
