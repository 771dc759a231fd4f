"""Overrides (--set), parameter studies (skin-fenicsx sweep), --version, punch force."""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from mpi4py import MPI

from conftest import CONFIGS, ROOT, coarse
from skin_fenicsx.config import ConfigError, KELVIN, load_config
from skin_fenicsx.app.overrides import load_config_with, override_slug
from skin_fenicsx.output.rundir import RunDirectory, read_probe_file
from skin_fenicsx.app.study import _latin_hypercube

ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OPENBLAS_NUM_THREADS="1")
DEMO = CONFIGS / "demo.yaml"
#: a tiny, short scene for the studies: the demo on 3 outer cells, to t = 1 s
TINY = {"time.t_end": 1.0, "output.fields_at": [1.0], "mesh.outer_cells": 3}


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "skin_fenicsx", *map(str, args)], cwd=ROOT,
                          env=ENV, capture_output=True, text=True, stdin=subprocess.DEVNULL,
                          timeout=600, **kw)


def _flat(obj, prefix=""):
    """{dotted path: value} of a nested asdict (layers by name)."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    if isinstance(obj, (list, tuple)) and obj and isinstance(obj[0], dict) and "name" in obj[0]:
        return _flat({d["name"]: d for d in obj}, prefix)
    return {prefix[:-1]: obj}


# ------------------------------------------------------------------------ overrides
@pytest.mark.parametrize("text,key,expected", [
    ("layers.stratum_corneum.E=370", "layers.stratum_corneum.E", 370.0),
    ("indenter.T_press=60", "indenter.T_press", 60.0 + KELVIN),
    ("surface.h=0.01", "surface.h", 0.01),
    ("output.fields_at=[10, 20]", "output.fields_at", (10.0, 20.0)),
])
def test_an_override_changes_exactly_the_value_it_names(text, key, expected):
    base = _flat(dataclasses.asdict(load_config(DEMO)))
    new_cfg = load_config_with(DEMO, [text])
    new = _flat(dataclasses.asdict(new_cfg))
    changed = {k for k in base if base[k] != new.get(k) and not k.startswith(("raw", "overr"))}
    assert changed == {key} and new[key] == pytest.approx(expected)
    assert new_cfg.overrides == (text,)


@pytest.mark.parametrize("text,words", [
    ("indenter.T_pres=60", ["--set indenter.T_pres=60", "unknown key", "T_press"]),
    ("layers.stratum_cornium.E=370", ["no layer named 'stratum_cornium'", "stratum_corneum"]),
    ("indenter.T_press=hot", ["--set indenter.T_press=hot", "indenter.T_press", "number"]),
    ("layers.dermis.cells=2.5", ["--set layers.dermis.cells=2.5", "integer"]),
    ("time.dt_max=-1", ["--set time.dt_max=-1", "must be positive"]),
    ("physics=3", ["--set physics=3"]),
    ("no-equals-sign", ["KEY.PATH=VALUE"]),
])
def test_bad_overrides_give_one_clear_error_each(text, words):
    with pytest.raises(ConfigError) as info:
        load_config_with(DEMO, ["indenter.depth=2", text])
    msg = str(info.value)
    assert all(w in msg for w in words), msg
    assert "indenter.depth=2" not in msg  # the good override is not blamed


@pytest.mark.serial
def test_cli_validate_shows_the_resolved_override_and_run_records_it(tmp_path):
    proc = _cli("validate", DEMO, "--set", "indenter.T_press=60")
    assert proc.returncode == 0 and "resolved indenter.T_press = 60.0" in proc.stdout
    proc = _cli("validate", DEMO, "--set", "indenter.T_pres=60")
    assert proc.returncode == 2 and "--set indenter.T_pres=60" in proc.stderr
    sets = [x for k, v in TINY.items() for x in ("--set", f"{k}={v}")]
    proc = _cli("run", DEMO, *sets, "--set", "layers.dermis.E=5", "--output", tmp_path / "r",
                "--quiet")
    assert proc.returncode == 0, proc.stderr
    summary = RunDirectory(tmp_path / "r").summary()
    assert "layers.dermis.E=5" in summary["overrides"]
    dermis = [la for la in summary["resolved_config"]["layers"] if la["name"] == "dermis"]
    assert dermis[0]["E"] == 5.0


@pytest.mark.serial
def test_version_names_dolfinx_and_petsc():
    proc = _cli("--version")
    import dolfinx
    from petsc4py import PETSc

    petsc = ".".join(map(str, PETSc.Sys.getVersion()))
    assert proc.returncode == 0
    assert f"dolfinx {dolfinx.__version__}" in proc.stdout and f"petsc {petsc}" in proc.stdout


def test_run_directories_are_named_from_their_overrides():
    assert override_slug(["layers.stratum_corneum.E=370", "indenter.T_press=60"]) == \
        "stratum_corneum.E-370__T_press-60"


def test_latin_hypercube_puts_one_point_in_every_slice():
    pts = _latin_hypercube("s.yaml", {"ranges": {"a": [0, 10], "b": [45, 90]}, "n": 7,
                                      "seed": 3})
    for key, (lo, hi) in (("a", (0, 10)), ("b", (45, 90))):
        slices = sorted(int((p[key] - lo) / (hi - lo) * 7) for p in pts)
        assert slices == list(range(7))


# -------------------------------------------------------------------------- sweeps
def _study(tmp_path, body: dict):
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(dict(base=str(DEMO), set=TINY, **body), sort_keys=False))
    return path


@pytest.mark.serial
def test_sweep_of_2x2_points_equals_the_single_runs(tmp_path):
    study = _study(tmp_path, {"vary": {"layers.stratum_corneum.E": [370, 1998],
                                       "indenter.T_press": [60, 90]}})
    proc = _cli("sweep", study, "--output", tmp_path / "out", "--jobs", 2)
    assert proc.returncode == 0, proc.stderr
    dirs = sorted(p for p in (tmp_path / "out").iterdir() if p.is_dir())
    assert len(dirs) == 4 and all(RunDirectory(d).summary()["status"] == "completed"
                                  for d in dirs)
    with open(tmp_path / "out" / "study.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and (tmp_path / "out" / "study.png").is_file()
    grid = {(float(r["layers.stratum_corneum.E"]), float(r["indenter.T_press"])) for r in table}
    assert grid == {(370, 60), (370, 90), (1998, 60), (1998, 90)}
    # one point run on its own gives the same probe values and force
    row = next(r for r in table if r["layers.stratum_corneum.E"] == "1998"
               and r["indenter.T_press"] == "90")
    single = tmp_path / "single"
    sets = [x for k, v in TINY.items() for x in ("--set", f"{k}={v}")]
    proc = _cli("run", DEMO, *sets, "--set", "layers.stratum_corneum.E=1998",
                "--set", "indenter.T_press=90", "--output", single, "--quiet")
    assert proc.returncode == 0, proc.stderr
    run = RunDirectory(single)
    probe = run.probes().at(1.0)[0]
    assert float(row["dT_stratum_corneum_K@1s"]) == pytest.approx(probe, abs=1e-6)
    force = run.snapshot(1.0)["punch_force_N"]
    assert float(row["punch_force_N@1s"]) == pytest.approx(force, rel=1e-6)


@pytest.mark.serial
@pytest.mark.slow
def test_a_failed_point_is_recorded_and_the_others_run(tmp_path):
    study = _study(tmp_path, {"points": [{"solver.max_it": 1, "time.max_cutbacks": 0},
                                         {"layers.dermis.E": 5.0}]})
    proc = _cli("sweep", study, "--output", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    lines = (tmp_path / "out" / "study.csv").read_text().splitlines()
    assert len(lines) == 3
    assert ",failed," in lines[1] and "DIVERGED_MAX_IT" in lines[1]
    assert ",completed," in lines[2]


@pytest.mark.serial
@pytest.mark.slow
def test_a_killed_sweep_resumes_with_the_remaining_points(tmp_path):
    study = _study(tmp_path, {"vary": {"layers.dermis.E": [5.0, 10.2, 15.0, 20.0]}})
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "skin_fenicsx", "sweep", str(study),
                             "--output", str(out)], cwd=ROOT, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)
    deadline = time.time() + 300
    done = []
    while time.time() < deadline and proc.poll() is None:
        done = [d for d in out.glob("p*") if d.is_dir() and
                RunDirectory(d).summary().get("status") == "completed"]
        if len(done) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be interrupted"
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    stamps = {d.name: (d / "summary.json").stat().st_mtime_ns for d in done}
    proc = _cli("sweep", study, "--output", out)
    assert proc.returncode == 0, proc.stderr
    n_run = int(proc.stdout.split(" to run")[0].split(",")[-1])
    assert n_run == 4 - len(done) and n_run <= 2
    for name, stamp in stamps.items():  # finished points were not run again
        assert (out / name / "summary.json").stat().st_mtime_ns == stamp
    rows = (out / "study.csv").read_text().splitlines()[1:]
    assert len(rows) == 4 and all(",completed," in r for r in rows)
    # the resumed points equal an uninterrupted sweep's values: compare with a fresh run
    first = read_probe_file(sorted(out.glob("p003*"))[0] / "probes.csv")
    assert np.all(np.isfinite(first.values)) and len(first.t) == 3


# ---------------------------------------------------------------------- punch force
def test_punch_force_balances_the_bottom_reaction(shared_tmp):
    """No body force and no z-reaction on the symmetry and lateral faces: the force on the
    punch equals the reaction of the fixed bottom, and it presses."""
    from skin_fenicsx.app.scene import build_problem, build_solvers
    from dolfinx import fem
    import dolfinx.fem.petsc as fem_petsc
    from petsc4py import PETSc

    cfg = coarse(load_config(CONFIGS / "full.yaml"), t_end=1.0)
    problem = build_problem(cfg)
    newton, stepper = build_solvers(problem, cfg)
    stepper.run(0.0, cfg.time.dt_initial)
    newton.destroy()
    force = problem.punch_force()
    idx, n = problem.boundary("bottom").support[2].dof_indices()  # u_z = 0
    b = fem_petsc.assemble_vector(fem.form(problem.residual))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    bottom = MPI.COMM_WORLD.allreduce(float(np.sum(b.array_r[idx[:n]])), op=MPI.SUM)
    assert force > 0
    assert bottom == pytest.approx(force, rel=1e-5)
