"""The protocol of the objects the time loop calls, and the scene's own observers.

:class:`~skin_fenicsx.solve.stepping.TimeStepper` calls every observer of a run, in order:

* ``start(t, step)`` once, before the first step (``step`` > 0 on a resumed run);
* ``after_solve(result)`` after each Newton solve of a step attempt, before the step is
  accepted (the problem still holds the previous state in ``w_n``);
* ``on_reject(t, dt, reason)`` after an attempt failed and the state was restored;
* ``on_step(record)`` after an accepted step, once the state is committed;
* ``finish(status, t, step)`` once at the end (``completed``, ``interrupted`` or
  ``failed``), by the scene runner.

An observer with a ``key`` carries state: ``state()`` returns a JSON-serialisable dict
that the checkpoint stores under that key, ``load_state(dict)`` restores it on resume.
New outputs and integrated quantities are further observers: the time loop and
:func:`skin_fenicsx.app.scene.run_scene` do not change for them.
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..config import Config
from ..logs import get_logger
from .writers import FieldWriter, ProbeTable, write_csv
from .points import PointEvaluator
from .sections import SectionSampler

__all__ = ["Observer", "StepRecorder", "RunStatistics", "ProbeOutput", "FieldOutput",
           "StepTable", "ProgressLine", "probe_points", "probe_labels"]

log = get_logger("run")


class Observer:
    """Base class: every hook does nothing; override those you need."""

    #: checkpoint key of the observer's state; None: it has none
    key: str | None = None

    def start(self, t: float, step: int) -> None:
        """Before the first step of a run (or of a resumed run)."""

    def after_solve(self, result) -> None:
        """After each Newton solve of a step attempt (:class:`NewtonResult`)."""

    def on_reject(self, t: float, dt: float, reason: str) -> None:
        """After a failed attempt from ``t`` with ``dt``; the state is restored."""

    def on_step(self, record) -> None:
        """After an accepted, committed step (:class:`StepRecord`)."""

    def finish(self, status: str, t: float, step: int) -> None:
        """At the end of the run, whatever its status."""

    def state(self) -> dict:
        """JSON-serialisable state for a checkpoint."""
        return {}

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state` (on resume)."""


class StepRecorder(Observer):
    """Keeps every :class:`StepRecord`, every rejected attempt and every Newton result."""

    def __init__(self):
        self.records: list = []
        self.rejects: list[tuple[float, float, str]] = []
        self.results: list = []

    def after_solve(self, result):
        self.results.append(result)

    def on_reject(self, t, dt, reason):
        self.rejects.append((t, dt, reason))

    def on_step(self, rec):
        self.records.append(rec)


def probe_points(cfg: Config) -> np.ndarray:
    """Reference coordinates (mm) of the probes on the line A-B (x = y = 0)."""
    return np.array([[0.0, 0.0, cfg.thickness - d] for d in cfg.probe_depths])


def probe_labels(cfg: Config) -> list[str]:
    """Probe labels: layer names at the layer centres, else ``z<depth>mm``."""
    if cfg.output.probe_depths is None:
        return [layer.name for layer in cfg.layers]
    return [f"z{d:g}mm" for d in cfg.probe_depths]


class RunStatistics(Observer):
    """Steps, iterations, cutbacks, timings, min J and the last accepted (t, step)."""

    key = "stats"

    def __init__(self):
        self.stats = dict(steps=0, newton=0, linear=0, cutbacks=0, assemble=0.0, solve=0.0,
                          setup=0.0,
                          min_J=None,  # None until a step with mechanics reports one
                          error_rejects=0, max_error=None)  # with time error control
        self.rejected = 0
        self.t, self.step = 0.0, 0

    def start(self, t, step):
        self.t, self.step = t, step

    def on_reject(self, t, dt, reason):
        self.rejected += 1

    def on_step(self, rec):
        s = self.stats
        s["steps"] += 1
        for key, value in (("newton", rec.newton), ("linear", rec.linear),
                           ("cutbacks", rec.cutbacks), ("assemble", rec.assemble),
                           ("solve", rec.solve), ("setup", rec.setup)):
            s[key] += value
        if rec.min_J is not None:
            s["min_J"] = rec.min_J if s["min_J"] is None else min(s["min_J"], rec.min_J)
        s["error_rejects"] = s.get("error_rejects", 0) + rec.rejected
        if rec.error is not None:
            s["max_error"] = max(rec.error, s.get("max_error") or 0.0)
        self.t, self.step = rec.t, rec.step

    def state(self):
        return dict(self.stats)

    def load_state(self, state):
        self.stats.update(state)


class ProbeOutput(Observer):
    """``probes.csv``: ϑ − ϑ_core at the probes after every step (and at t = 0).

    With time error control it also adds up, per probe, the magnitudes of the steps'
    local error estimates of ϑ there (:attr:`time_error`, K): an estimate of the global time
    error at the probes that ignores the damping of earlier errors by conduction, so it
    bounds the error rather than tracking it.
    """

    key = "probes"

    def __init__(self, cfg: Config, problem, path):
        self.cfg, self.problem = cfg, problem
        self.labels = probe_labels(cfg)
        self.omega = getattr(problem, "omega", None)  # damage Ω: columns omega_<label>
        extra = [f"omega_{k}" for k in self.labels] if self.omega is not None else []
        self.table = ProbeTable(path, self.labels, problem.mesh.comm, extra)
        T = problem.temperature()
        self.evaluate = PointEvaluator(problem.mesh, probe_points(cfg), "probe points") \
            if T is not None else None
        self.time_error: list[float] | None = None  # accumulated local estimates, K

    def sample(self, t: float) -> None:
        """Append the probe row of the current state at time ``t``."""
        if self.evaluate is not None:
            vals = self.evaluate(self.problem.temperature())[:, 0] - self.cfg.T_core
            if self.omega is not None:
                vals = np.concatenate([vals, self.evaluate(self.omega)[:, 0]])
            self.table.append(t, vals)

    def start(self, t, step):
        if not self.table.rows:
            self.sample(t)

    def on_step(self, rec):
        self.sample(rec.t)
        if rec.local_error is not None and self.evaluate is not None:
            e = np.abs(self.evaluate(self.problem.temperature(rec.local_error))[:, 0])
            self.time_error = list(e + (self.time_error or 0.0))

    def time_error_summary(self) -> dict | None:
        """{probe label: accumulated local time error estimate (K)}, or None."""
        if self.time_error is None:
            return None
        return {k: float(v) for k, v in zip(self.labels, self.time_error)}

    def state(self):
        return dict(rows=self.table.rows, time_error=self.time_error)

    def load_state(self, state):
        self.table.rows = [list(r) for r in state.get("rows", [])]
        self.time_error = state.get("time_error")


class FieldOutput(Observer):
    """XDMF fields at ``output.fields_at`` (and every ``xdmf_every`` steps), with the
    peaks of the cell fields (summary ``snapshots``) and the y = 0 sections there."""

    key = "snapshots"

    def __init__(self, cfg: Config, problem, outdir, xdmf_name: str = "fields.xdmf"):
        self.cfg, self.problem, self.outdir = cfg, problem, outdir
        self.fields_at = sorted(cfg.output.fields_at)
        self.snapshots: dict = {}
        self.writer = FieldWriter(outdir / xdmf_name, problem, problem.mesh.comm)
        try:  # ϑ, ‖σ‖, ‖E‖ on the symmetry plane y = 0 at the snapshots (for figures)
            self.sections = SectionSampler(problem.mesh, y=0.0)
        except ValueError as exc:  # e.g. a mesh file without that plane
            self.sections = None
            log.info(f"[skin-fenicsx] no sections: {exc}")

    def start(self, t, step):
        if step == 0:
            self.writer.write(t)

    def on_step(self, rec):
        at_snapshot = any(abs(rec.t - s) < 1e-9 for s in self.fields_at)
        every = self.cfg.output.xdmf_every
        if not (at_snapshot or (every and rec.step % every == 0)):
            return
        cells = self.writer.cell_values()  # ‖σ‖, ‖E‖, J: interpolated once per output
        self.writer.write(rec.t, cells)
        if at_snapshot:
            peaks = self.writer.peaks(cells)
            force = self.problem.punch_force()
            if force is not None:
                peaks["punch_force_N"] = force
            self.snapshots[f"{rec.t:g}"] = peaks
            if self.sections is not None:
                sampled = dict(cells)
                if getattr(self.problem, "omega", None) is not None:
                    sampled["omega"] = self.problem.omega
                self.sections.write(self.outdir, self.problem, sampled, rec.t, self.cfg.T_core)

    def finish(self, status, t, step):
        self.writer.close()

    def state(self):
        return dict(self.snapshots)

    def load_state(self, state):
        self.snapshots.update(state)


class StepTable(Observer):
    """``steps.csv``: one row per accepted step (t, Δt, order, Newton and linear
    iterations, cutbacks, rejections, weighted error estimate, wall time)."""

    key = "step_rows"
    COLUMNS = ("step", "t_s", "dt_s", "order", "newton", "linear", "cutbacks", "rejected",
               "error", "wall_s")

    def __init__(self, path, comm):
        self.path, self.comm, self.rows = path, comm, []

    def on_step(self, rec):
        self.rows.append([rec.step, rec.t, rec.dt, rec.order, rec.newton, rec.linear,
                          rec.cutbacks, rec.rejected, rec.error, rec.wall])

    def finish(self, status, t, step):
        write_csv(self.path, self.COLUMNS, self.rows, self.comm)

    def state(self):
        return dict(rows=self.rows)

    def load_state(self, state):
        self.rows = [list(r) for r in state.get("rows", [])]


class ProgressLine(Observer):
    """One log line per accepted step, with an estimate of the time to finish.

    The estimate divides the wall time of this process so far by the simulated time it
    advanced, and multiplies by the simulated time left.
    """

    def __init__(self, t_end: float):
        self.t_end = t_end
        self._wall0 = _time.perf_counter()
        self._t0 = 0.0

    def start(self, t, step):
        self._wall0, self._t0 = _time.perf_counter(), t

    def eta(self, t: float) -> float | None:
        """Seconds of wall time to ``t_end`` at the mean rate so far (None at the start)."""
        advanced = t - self._t0
        if advanced <= 0:
            return None
        return (_time.perf_counter() - self._wall0) / advanced * max(self.t_end - t, 0.0)

    def on_step(self, rec):
        extra = f" minJ={rec.min_J:.4f}" if rec.min_J is not None else ""
        if rec.error is not None:  # weighted local error estimate (1 = the tolerance)
            extra += f"  err={rec.error:.2f} (order {rec.order}, {rec.rejected} rejected)"
        eta = self.eta(rec.t)
        extra += f"  eta={_clock(eta)}" if eta is not None else ""
        log.info(f"  step {rec.step:4d}  t={rec.t:8.3f} s  dt={rec.dt:.4g}  "
                 f"newton={rec.newton:2d}  linear={rec.linear:3d}  cutbacks={rec.cutbacks}  "
                 f"wall={rec.wall:6.2f} s{extra}")


def _clock(seconds: float) -> str:
    """``h:mm:ss`` or ``m:ss``."""
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
