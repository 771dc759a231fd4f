"""The benchmark, the scene comparison and the run checks (skin_fenicsx.evidence).

Smoke runs of ``scripts/bench.py --quick`` and ``scripts/compare_scenes.py --quick`` (as
subprocesses, serial only: bench's workers start mpirun themselves), and unit tests of
the error measures and run checks on run directories written here by hand.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from skin_fenicsx.evidence import bench, runs
from skin_fenicsx.output.rundir import RunDirectory

LABELS = ("stratum_corneum", "viable_epidermis", "dermis", "subcutaneous_fat")


def write_run(path, t, values, status="completed", t_end=None, snapshots=None,
              fields=True):
    """A run directory by hand: probes.csv, summary.json, empty field files."""
    path.mkdir(parents=True, exist_ok=True)
    head = "t_s," + ",".join(f"dT_{lab}_K" for lab in LABELS)
    rows = [",".join(repr(float(v)) for v in (ti, *vals)) for ti, vals in zip(t, values)]
    (path / "probes.csv").write_text("\n".join([head, *rows]) + "\n")
    summary = dict(status=status, message="", ranks=1, versions=dict(dolfinx="test"),
                   probe_labels=list(LABELS), snapshots=snapshots or {},
                   resolved_config=dict(time=dict(t_end=t[-1] if t_end is None else t_end)))
    (path / "summary.json").write_text(json.dumps(summary))
    if fields:
        for name in ("fields.xdmf", "fields.h5"):
            (path / name).write_text("")
    return path


def ref_curves():
    t = np.arange(0.0, 3.01, 0.5)
    return t, np.outer(t, [1.0, 2.0, 4.0, 8.0])


# ------------------------------------------------------------------- error measures
def test_probe_error_common_times_exact(tmp_path):
    """The largest difference at the times both runs have, found exactly; an extra
    (cut-back) time of the case is not compared by interpolating the reference."""
    t_ref, v_ref = ref_curves()
    t = np.array([0.0, 1.0, 2.0, 2.25, 3.0])
    v = np.outer(t, [1.0, 2.0, 4.0, 8.0])
    v[1, 2] += 0.375  # the largest difference, t = 1, dermis
    v[2, 0] -= 0.25
    v[3, :] = 1e3     # at t = 2.25 only: would dominate if interpolated
    ref = write_run(tmp_path / "ref", t_ref, v_ref)
    case = write_run(tmp_path / "case", t, v)
    err = bench.probe_error(RunDirectory(case).probes(), RunDirectory(ref).probes())
    assert err == 0.375
    assert bench.probe_error(RunDirectory(ref).probes(), RunDirectory(ref).probes()) == 0.0


def test_probe_error_no_common_time_is_nan(tmp_path):
    a = write_run(tmp_path / "a", [0.25, 0.75], np.ones((2, 4)))
    b = write_run(tmp_path / "b", [0.5, 1.0], np.ones((2, 4)))
    assert np.isnan(bench.probe_error(RunDirectory(a).probes(), RunDirectory(b).probes()))


def test_case_errors_and_stress_error(tmp_path):
    t, v = ref_curves()
    snap = lambda s: {"25": {"max_cauchy_stress_norm": s}}  # noqa: E731
    write_run(tmp_path / "ref" / "run", t, v)
    w = v.copy()
    w[-1, 3] += 0.5
    write_run(tmp_path / "case" / "run", t, w)
    ref, res = dict(status="completed", snapshots=snap(8.0)), \
        dict(status="completed", snapshots=snap(10.0))
    eT, es = bench.case_errors(tmp_path / "case", tmp_path / "ref", res, ref, 25.0)
    assert eT == 0.5 and es == 0.25
    assert bench.stress_error(res, dict(snapshots={}), 25.0) is None
    failed = dict(res, status="failed: step 3")
    assert bench.case_errors(tmp_path / "case", tmp_path / "ref", failed, ref, 25.0) == \
        (None, None)


def test_per_step_window():
    recs = [dict(t=0.5 * (k + 1), newton=2 + k % 2, linear=10, cutbacks=0, wall=1.0 + k,
                 assemble=0.5, solve=0.25) for k in range(4)]
    ps = bench.per_step(dict(records=recs), window=1.0)
    assert ps["steps"] == 2 and ps["newton"] == 2.5 and ps["step_wall"] == 1.5
    assert bench.per_step(dict(records=recs))["assemble"] == 2.0


def test_case_names_and_plans():
    smoke = bench.PLANS["smoke"]
    assert smoke.paper_cases(2, 1.0)["whole"] in smoke.matrix_cases(2)
    full = bench.PLANS["full"]
    assert full.paper_cases(2, 2.0)["whole"] == full.reference_case(2)
    assert full.reference_case(2).name == "P_dt0.5_fs-direct_n2"
    assert bench.Case("G1", 0.5, "mumps", 1, 2.0).name == "G1_dt0.5_mumps_n1_to2"
    tree = bench.case_tree(bench.Case("G2", 1.0, "mumps", 2, 3.0))
    assert tree["time"]["t_end"] == 3.0 and tree["output"]["fields_at"] == [3.0]
    assert [layer["cells"] for layer in tree["layers"]] == [2, 3, 7, 8]


# ------------------------------------------------------------------- run checks
def test_check_run_complete_and_failing(tmp_path):
    t, v = ref_curves()
    good = write_run(tmp_path / "good", t, v)
    assert runs.check_run(good) == []
    v_bad = v.copy()
    v_bad[3, 1] = np.nan
    bad = write_run(tmp_path / "bad", t, v_bad)
    problems = runs.check_run(bad)
    assert len(problems) == 1 and "non-finite" in problems[0] and "viable_epidermis" in \
        problems[0] and "t = 1.5 s" in problems[0]
    v_bad[3, 1] = np.inf
    assert "non-finite" in runs.check_run(write_run(tmp_path / "inf", t, v_bad))[0]
    short = write_run(tmp_path / "short", t, v, status="failed", t_end=50.0)
    assert len(runs.check_run(short)) == 2
    assert runs.check_run(write_run(tmp_path / "nofields", t, v, fields=False)) == \
        ["missing fields.xdmf", "missing fields.h5"]
    empty = write_run(tmp_path / "empty", t, v)
    (empty / "probes.csv").write_text("t_s,dT_a_K\n")
    assert runs.check_run(empty) == ["probes.csv has no rows"]


def test_compare_runs(tmp_path):
    t, v = ref_curves()
    snaps = {"25": {"max_cauchy_stress_norm": 10.0, "min_J": 0.5}}
    a = write_run(tmp_path / "a", t, v, snapshots=snaps)
    ok, lines = runs.compare_runs(a, write_run(tmp_path / "b", t, v, snapshots=snaps))
    assert ok and lines[-1] == "agree"
    w = v.copy()
    w[2, 2] += 1e-5
    ok, lines = runs.compare_runs(a, write_run(tmp_path / "c", t, w, snapshots=snaps))
    assert not ok and lines[-1] == "DIFFER"
    w[2, 2] = np.nan
    assert not runs.compare_runs(a, write_run(tmp_path / "d", t, w, snapshots=snaps))[0]
    other = {"25": {"max_cauchy_stress_norm": 10.0}}  # min_J missing in B
    assert not runs.compare_runs(a, write_run(tmp_path / "e", t, v, snapshots=other))[0]
    assert not runs.compare_runs(a, write_run(tmp_path / "f", t[:-1], v[:-1]))[0]


def _script(*args, timeout=120):
    """Run a script in a fresh process (without this process's MPI launcher variables)."""
    return subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=bench.launcher_free_env())


def test_check_run_and_compare_runs_exit_codes(tmp_path):
    t, v = ref_curves()
    good = write_run(tmp_path / "good", t, v)
    w = v.copy()
    w[-1, 0] = np.nan
    bad = write_run(tmp_path / "bad", t, w)
    assert _script("scripts/check_run.py", good).returncode == 0
    r = _script("scripts/check_run.py", bad)
    assert r.returncode == 1 and "non-finite" in r.stderr
    assert _script("scripts/compare_runs.py", good, good).returncode == 0
    r = _script("scripts/compare_runs.py", good, bad)
    assert r.returncode == 1 and "DIFFER" in r.stdout


# ------------------------------------------------------------------- smoke runs
@pytest.mark.serial
@pytest.mark.slow
def test_bench_quick(tmp_path):
    r = _script("scripts/bench.py", "--quick", "--out", tmp_path, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = (tmp_path / "performance.md").read_text()
    assert (tmp_path / "performance.png").stat().st_size > 0
    assert "## Work-precision, plan `smoke`" in doc and "## Paper stage" in doc
    rows = [ln for ln in doc.splitlines() if ln.startswith("| G1_dt")]
    assert len(rows) == 3 and all("| completed |" in ln for ln in rows)
    assert doc.count("| `fs-direct` (direct blocks) |") == 2
    assert "Same answer" in doc


@pytest.mark.serial
def test_compare_scenes_quick(tmp_path):
    r = _script("scripts/compare_scenes.py", "--quick", "--out", tmp_path / "runs", "--docs",
                tmp_path, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = (tmp_path / "scenes.md").read_text()
    for title in ("### Errors of the reduced models", "### Cost of each run",
                  "### The paper's three experiments"):
        assert title in doc
    assert len([ln for ln in doc.splitlines() if ln.startswith("| ")]) == 3 + 6 + 8 + 4
    assert (tmp_path / "figures" / "compare_probes.png").is_file()
    assert json.loads((tmp_path / "runs" / "comparison.json").read_text())["full"]["steps"] == 6
