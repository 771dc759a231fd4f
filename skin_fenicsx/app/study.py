"""Parameter studies: one base scene, many points of ``--set`` overrides, one table.

A study file (YAML) names the base config (relative to the study file), the overrides
every point shares, and the points: a grid (``vary``: every combination), a list
(``points``) or a Latin-hypercube sample (``sample``: ``ranges``, ``n``, ``seed``)::

    base: ../full.yaml
    set: {time.t_end: 30}
    vary: {layers.stratum_corneum.E: [370, 1000, 2000], indenter.T_press: [60, 90]}
    report: {times: [25, 50], plot: [punch_force_N@25s, max_cauchy_stress_norm_dermis@25s]}

Each point runs as its own ``skin-fenicsx run`` process (under ``mpirun -n RANKS`` when
RANKS > 1) in ``<output>/p<NNN>_<overrides>/``; ``--jobs N`` runs N points at once.  A
study that is run again skips the points that finished (completed or failed), resumes a
point that was interrupted from its checkpoint and starts the others.  ``study.csv``
holds one row per point, rewritten after every point; ``study.png`` plots each output
against each varied key.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import ConfigError, load_yaml
from ..logs import get_logger
from ..output.writers import atomic_write_text
from .overrides import load_config_with, override_slug
from ..output.rundir import RunDirectory

__all__ = ["Study", "Point", "load_study", "run_study", "study_rows", "write_study_table"]

log = get_logger("study")
_KEYS = {"base", "set", "vary", "points", "sample", "report", "ranks", "name"}


@dataclass
class Point:
    """One point of a study: its index, overrides and run directory."""
    index: int
    values: dict[str, Any]  # the varied keys and their values
    overrides: list[str]  # the shared ones, then the varied ones, as KEY=VALUE
    directory: Path
    status: str = "pending"
    message: str = ""
    wall_s: float = math.nan


@dataclass
class Study:
    """A study read from its file, with its points."""
    path: Path
    base: Path
    points: list[Point]
    varied: list[str]
    times: tuple[float, ...]
    ranks: int = 1
    plot: tuple[str, ...] = ()  # the outputs study.png shows (default: the first 16)
    output: Path = field(default_factory=Path)


def _fail(path, key, value, why):
    raise ConfigError(f"{path}: {key} = {value!r}: {why}")


def _as_text(key: str, value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return f"{key}=[{', '.join(map(str, value))}]"
    return f"{key}={value}"


def _grid(path, vary) -> list[dict]:
    if not isinstance(vary, Mapping) or not vary:
        _fail(path, "vary", vary, "expected a mapping of key paths to lists of values")
    for k, v in vary.items():
        if not isinstance(v, list) or not v:
            _fail(path, f"vary.{k}", v, "expected a non-empty list of values")
    keys = list(vary)
    return [dict(zip(keys, combo)) for combo in itertools.product(*vary.values())]


def _listed(path, points) -> list[dict]:
    if not isinstance(points, list) or not points or \
            not all(isinstance(p, Mapping) and p for p in points):
        _fail(path, "points", points, "expected a non-empty list of mappings")
    return [dict(p) for p in points]


def _latin_hypercube(path, sample) -> list[dict]:
    """n points, one in each of n equal slices of every range, slices shuffled per key."""
    if not isinstance(sample, Mapping) or not isinstance(sample.get("ranges"), Mapping):
        _fail(path, "sample", sample, "expected {ranges: {key: [low, high]}, n: N, seed: S}")
    n = sample.get("n")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        _fail(path, "sample.n", n, "expected a positive integer")
    rng = np.random.default_rng(sample.get("seed", 0))
    cols = {}
    for k, lim in sample["ranges"].items():
        if not (isinstance(lim, list) and len(lim) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in lim)):
            _fail(path, f"sample.ranges.{k}", lim, "expected [low, high]")
        u = (rng.permutation(n) + rng.random(n)) / n
        cols[k] = [float(f"{lim[0] + (lim[1] - lim[0]) * x:.6g}") for x in u]
    return [{k: cols[k][i] for k in cols} for i in range(n)]


def _shared(path, data) -> list[str]:
    shared = data.get("set") or {}
    if isinstance(shared, list):
        return [str(s) for s in shared]
    if not isinstance(shared, Mapping):
        _fail(path, "set", shared, "expected a mapping of key paths to values")
    return [_as_text(k, v) for k, v in shared.items()]


def _point_values(path, data) -> list[dict]:
    kinds = [k for k in ("vary", "points", "sample") if k in data]
    if len(kinds) != 1:
        _fail(path, "vary/points/sample", kinds, "give exactly one of them")
    reader = {"vary": _grid, "points": _listed, "sample": _latin_hypercube}[kinds[0]]
    return reader(path, data[kinds[0]])


def load_study(path: Path, output: Path | None = None) -> Study:
    """Read a study file and check every point's config (nothing runs).

    Parameters
    ----------
    path
        The study YAML.
    output
        The study directory (default ``results/studies/<study name>``).

    Returns
    -------
    Study

    Raises
    ------
    ConfigError
        For a bad study key, or a point whose config is invalid (naming the point).
    """
    path = Path(path)
    data = load_yaml(path)
    unknown = set(data) - _KEYS
    if unknown:
        _fail(path, sorted(unknown)[0], data[sorted(unknown)[0]],
              f"unknown key; known keys: {', '.join(sorted(_KEYS))}")
    if "base" not in data:
        _fail(path, "base", None, "required key is missing")
    base = (path.parent / str(data["base"])).resolve()
    shared, values = _shared(path, data), _point_values(path, data)
    output = Path(output or Path("results") / "studies" / data.get("name", path.stem))
    points = []
    for i, vals in enumerate(values):
        texts = [_as_text(k, v) for k, v in vals.items()]
        slug = override_slug(texts)[:80]
        points.append(Point(i, vals, shared + texts, output / f"p{i:03d}_{slug}"))
    cfgs = [_check_point(path, base, p) for p in points]
    report = data.get("report") or {}
    times = tuple(float(t) for t in report.get("times", cfgs[0].output.fields_at))
    ranks = data.get("ranks", 1)
    if not isinstance(ranks, int) or isinstance(ranks, bool) or ranks < 1:
        _fail(path, "ranks", ranks, "expected a positive integer")
    return Study(path, base, points, list(dict.fromkeys(k for v in values for k in v)),
                 times, ranks, tuple(report.get("plot", ())), output)


def _check_point(path, base, point):
    try:
        return load_config_with(base, point.overrides)
    except ConfigError as exc:
        raise ConfigError(f"{path}: point {point.index} {point.values}: {exc}") from None


# ------------------------------------------------------------------------ running
def _state(point: Point) -> str:
    """'done' (completed or failed before), 'resume', or 'fresh'."""
    summary = RunDirectory(point.directory).summary()
    if summary.get("status") in ("completed", "failed"):
        point.status, point.message = summary["status"], summary.get("message", "")
        point.wall_s = summary.get("wall_time_s", math.nan)
        return "done"
    if (point.directory / "checkpoint" / "meta.json").is_file():
        return "resume"
    return "fresh"


def _command(study: Study, point: Point, how: str, ranks: int) -> list[str]:
    cmd = [sys.executable, "-m", "skin_fenicsx", "run", str(study.base), "--quiet"]
    for text in point.overrides:
        cmd += ["--set", text]
    cmd += ["--resume", str(point.directory)] if how == "resume" else \
        ["--output", str(point.directory), "--overwrite"]
    if ranks > 1:
        mpirun = shutil.which("mpirun") or "mpirun"
        cmd = [mpirun, "-n", str(ranks), *cmd]
    return cmd


def _finished(point: Point, proc: subprocess.Popen, started: float) -> None:
    """Status, message and wall time of a point whose process ended."""
    proc.stderr.close()
    err = Path(proc.stderr.name)
    if err.is_file():
        err.replace(point.directory / "stderr.txt")
    summary = RunDirectory(point.directory).summary()
    point.status = summary.get("status") or f"crashed (exit {proc.returncode})"
    point.message = summary.get("message", "")
    if not point.message and proc.returncode != 0:
        text = (point.directory / "stderr.txt").read_text() if \
            (point.directory / "stderr.txt").is_file() else ""
        lines = text.strip().splitlines()
        point.message = lines[-1] if lines else ""
    point.wall_s = summary.get("wall_time_s", time.perf_counter() - started)


class _Stop:
    """SIGINT/SIGTERM: stop starting points, pass the signal on to the running ones."""

    def __init__(self):
        self.flag, self.running = False, []

    def __enter__(self):
        self._old = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _handler(self, signum, frame):
        self.flag = True
        for proc in self.running:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)

    def __exit__(self, *exc):
        for s, old in self._old.items():
            signal.signal(s, old)


def _launch(study, point, how, ranks, env):
    log.info(f"[study] point {point.index} ({how}): {' '.join(point.overrides) or 'base'}")
    point.directory.mkdir(parents=True, exist_ok=True)
    err = open(point.directory.parent / f".{point.directory.name}.stderr.txt", "w")
    proc = subprocess.Popen(_command(study, point, how, ranks), env=env, text=True,
                            stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL)
    proc.stderr = err  # closed, and moved into the run directory, when it ends
    return proc


def run_study(study: Study, jobs: int = 1, ranks: int | None = None) -> int:
    """Run the points not yet finished, ``jobs`` at a time; writes ``study.csv``/``.png``.

    Parameters
    ----------
    study
        From :func:`load_study`.
    jobs
        Points run at once.
    ranks
        MPI ranks per point (default: the study's ``ranks``).

    Returns
    -------
    int
        0 when every point ran (completed or failed), 130 when interrupted.
    """
    ranks = ranks or study.ranks
    study.output.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    todo = [(p, how) for p in study.points if (how := _state(p)) != "done"]
    log.info(f"[study] {study.path}: {len(study.points)} points, {len(todo)} to run, "
             f"{jobs} at a time on {ranks} rank(s) each; results in {study.output}/")
    with _Stop() as stop:
        active: list[tuple[Point, subprocess.Popen, float]] = []
        while (todo and not stop.flag) or active:
            while todo and len(active) < jobs and not stop.flag:
                point, how = todo.pop(0)
                proc = _launch(study, point, how, ranks, env)
                stop.running.append(proc)
                active.append((point, proc, time.perf_counter()))
            time.sleep(0.1)
            for item in [a for a in active if a[1].poll() is not None]:
                active.remove(item)
                _finished(item[0], item[1], item[2])
                log.info(f"[study] point {item[0].index}: {item[0].status}")
                write_study_table(study)
    write_study_table(study)
    _plot(study)
    return 130 if stop.flag else 0


# ------------------------------------------------------------------------ the table
def _outputs(study: Study, point: Point) -> dict[str, float]:
    """Probe values at the report times; the snapshot figures there (peaks overall and
    per layer, min J, temperature range, punch force)."""
    run, out = RunDirectory(point.directory), {}
    if run.has_probes():
        probes = run.probes()
        for t in study.times:
            try:
                vals = probes.at(t)
            except KeyError:
                continue
            out.update({f"dT_{lab}_K@{t:g}s": float(v) for lab, v in zip(probes.labels, vals)})
    for t in study.times:
        for key, value in run.snapshot(t).items():
            if isinstance(value, (int, float)):
                out[f"{key}@{t:g}s"] = float(value)
    return out


def study_rows(study: Study) -> tuple[list[str], list[list]]:
    """(header, rows) of ``study.csv``: point, varied keys, status, wall, message, outputs."""
    outputs = [_outputs(study, p) for p in study.points]
    names = list(dict.fromkeys(k for o in outputs for k in o))
    header = ["point", *study.varied, "status", "wall_s", "message", *names, "directory"]
    rows = [[p.index, *(p.values.get(k, "") for k in study.varied), p.status,
             p.wall_s, p.message, *(o.get(k, math.nan) for k in names), p.directory.name]
            for p, o in zip(study.points, outputs)]
    return header, rows


def _cell(v) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.10g}"
    text = str(v).replace('"', "'")
    return f'"{text}"' if ("," in text or "\n" in text) else text


def write_study_table(study: Study) -> Path:
    """Write ``study.csv`` (and ``study.json`` with the study's set-up) atomically."""
    header, rows = study_rows(study)
    path = study.output / "study.csv"
    body = "\n".join(",".join(_cell(v) for v in row) for row in rows)
    atomic_write_text(path, ",".join(header) + "\n" + body + "\n")
    meta = dict(study=str(study.path), base=str(study.base), varied=study.varied,
                times=list(study.times), ranks=study.ranks,
                points=[dict(index=p.index, overrides=p.overrides, status=p.status,
                             directory=p.directory.name) for p in study.points])
    atomic_write_text(study.output / "study.json", json.dumps(meta, indent=2) + "\n")
    return path


def _plot(study: Study) -> Path | None:
    """``study.png``: every numeric output against every varied key (completed points)."""
    from ..output.plots import plot_study

    header, rows = study_rows(study)
    try:
        return plot_study(header, rows, study.varied, study.output / "study.png",
                          outputs=study.plot or None)
    except Exception as exc:  # noqa: BLE001 - the table on disk matters more
        log.warning(f"[study] warning: study.png failed ({type(exc).__name__}: {exc})")
        return None
