"""`mpirun -n 2` gives the serial results: probe curves and summary figures."""

import shutil
import subprocess
import sys

import numpy as np
import pytest

from skin_fenicsx.output.rundir import RunDirectory
from test_restart import ENV, _scene

MPIRUN = shutil.which("mpirun")


@pytest.mark.serial
@pytest.mark.slow
@pytest.mark.skipif(MPIRUN is None, reason="mpirun not available")
def test_two_ranks_reproduce_the_serial_run(tmp_path):
    cfg = _scene(tmp_path, t_end=3.0)
    runs = {}
    for n in (1, 2):
        out = tmp_path / f"n{n}"
        cmd = [sys.executable, "-m", "skin_fenicsx", "run", str(cfg), "--output", str(out)]
        if n > 1:
            cmd = [MPIRUN, "-n", str(n), *cmd]
        proc = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True,
                              timeout=600, stdin=subprocess.DEVNULL)
        assert proc.returncode == 0, proc.stderr
        # progress is printed once, by rank 0
        assert proc.stdout.count("step    1 ") == 1
        run = RunDirectory(out)
        runs[n] = (run.probes().values, run.summary())
    (p1, s1), (p2, s2) = runs[1], runs[2]
    assert s2["ranks"] == 2 and s1["ranks"] == 1
    assert s1["dofs"] == s2["dofs"] and s1["cells"] == s2["cells"]
    assert s1["cells_per_layer"] == s2["cells_per_layer"]
    assert p1.shape == p2.shape
    # Newton stops at a 1e-8 relative residual per field: agreement far below 1e-6 K
    assert np.max(np.abs(p1 - p2)) < 1e-6
    for t, snap in s1["snapshots"].items():
        for key, value in snap.items():
            assert s2["snapshots"][t][key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
