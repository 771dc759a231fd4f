"""No lost results: refusing to overwrite, and kill-then-resume equals an uninterrupted run."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from conftest import coarse_scene_dict
from skin_fenicsx.output.rundir import read_probe_file

MPIRUN = shutil.which("mpirun")
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
           OMPI_MCA_rmaps_base_oversubscribe="1", OPENBLAS_NUM_THREADS="1")


def _scene(tmp_path, t_end=6.0):
    data = coarse_scene_dict("demo")
    data["name"] = "restart"
    data["time"] = {"t_end": t_end, "dt_max": 0.5}
    data["output"] = {"fields_at": [t_end], "checkpoint_every": 2}
    path = tmp_path / "restart.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _cmd(nproc, *args):
    base = [sys.executable, "-m", "skin_fenicsx", *args]
    return base if nproc == 1 else [MPIRUN, "-n", str(nproc), *base]


def _rows(path):
    p = read_probe_file(path)
    return np.column_stack([p.t, p.values])


def _kill_after(cmd, probes, n_rows, cwd):
    """Start ``cmd``, wait for ``n_rows`` probe rows, then SIGTERM it."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if probes.is_file() and len(probes.read_text().splitlines()) > n_rows:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "run ended before it could be interrupted: " + proc.stderr.read()
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


@pytest.mark.serial
@pytest.mark.slow
@pytest.mark.parametrize("ranks", [(1, 1), (2, 2), (2, 1)], ids=["1-1", "2-2", "2-then-1"])
def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path, ranks):
    if max(ranks) > 1 and MPIRUN is None:
        pytest.skip("mpirun not available")
    cfg = _scene(tmp_path, t_end=25.0)  # 50 steps: long enough to be killed after 4
    ref = tmp_path / "ref"
    subprocess.run(_cmd(ranks[0], "run", str(cfg), "--output", str(ref), "--quiet"),
                   cwd=tmp_path, env=ENV, check=True, capture_output=True, timeout=600,
                   stdin=subprocess.DEVNULL)
    run = tmp_path / "run"
    code, out, err = _kill_after(_cmd(ranks[0], "run", str(cfg), "--output", str(run)),
                                 run / "probes.csv", 4, tmp_path)
    assert code != 0
    assert "Traceback" not in err
    if ranks[0] == 1:  # under mpirun, forwarding of the ranks' stderr may stop at SIGTERM
        assert "--resume" in err
    partial = _rows(run / "probes.csv")
    assert 4 <= len(partial) < len(_rows(ref / "probes.csv"))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "interrupted" and "--resume" in summary["message"]
    proc = subprocess.run(_cmd(ranks[1], "run", str(cfg), "--resume", str(run)),
                          cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    a, b = _rows(run / "probes.csv"), _rows(ref / "probes.csv")
    assert a.shape == b.shape
    assert np.allclose(a[:, 0], b[:, 0])
    # solver tolerance: Newton stops at 1e-8 relative residual per field
    assert np.max(np.abs(a[:, 1:] - b[:, 1:])) < 1e-6
    assert '"status": "completed"' in (run / "summary.json").read_text()
    assert (run / "fields.xdmf").is_file()  # the first part's fields are kept


@pytest.mark.serial
def test_existing_results_are_not_overwritten(tmp_path):
    cfg = _scene(tmp_path, t_end=0.5)
    out = tmp_path / "out"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    proc = subprocess.run(_cmd(1, "run", str(cfg), "--output", str(out)), cwd=tmp_path,
                          env=ENV, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "--overwrite" in proc.stderr and str(out) in proc.stderr
    assert (out / "precious.txt").read_text() == "keep me"
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    proc = subprocess.run(_cmd(1, "run", str(cfg), "--output", str(out), "--overwrite",
                               "--quiet"), cwd=tmp_path, env=ENV, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert not (out / "precious.txt").exists() and (out / "summary.json").is_file()


@pytest.mark.serial
def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    cfg = _scene(tmp_path, t_end=0.5)
    proc = subprocess.run(_cmd(1, "run", str(cfg), "--resume", str(tmp_path / "none")),
                          cwd=tmp_path, env=ENV, capture_output=True, text=True)
    assert proc.returncode == 2 and "no checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr
