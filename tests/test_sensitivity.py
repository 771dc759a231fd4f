"""Forward sensitivities: against central differences of whole runs, exact zeros where a
parameter cannot act, the primary solution untouched, serial equals 2 ranks."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from copy import deepcopy

import numpy as np
import pytest
import yaml
from mpi4py import MPI

from conftest import CONFIGS, run_with_problem
from skin_fenicsx.config import ConfigError, config_from_dict
from skin_fenicsx.app.scene import run_scene

COMM = MPI.COMM_WORLD
PARAMS = ["dermis.E", "dermis.k0", "surface.h"]


def _scene(t_end=1.0, params=PARAMS, **changes) -> dict:
    """The demo scene on a coarse mesh, two backward Euler steps, exact linear solves and
    a tight Newton tolerance (so that differences of runs resolve 1e-4)."""
    data = yaml.safe_load((CONFIGS / "demo.yaml").read_text())
    data["mesh"].update(outer_cells=3)
    data["layers"] = [dict(name=n, cells=c) for n, c in (
        ("stratum_corneum", 1), ("viable_epidermis", 1), ("dermis", 2), ("subcutaneous_fat", 3))]
    data["time"] = dict(t_end=t_end, dt_max=0.5)
    data["output"] = dict(fields_at=[t_end], checkpoint_every=0)
    data["solver"] = dict(linear="mumps", rtol=1e-12, atol_u=1e-13, atol_T=1e-14, max_it=25)
    data["sensitivity"] = dict(parameters=list(params))
    for key, value in changes.items():
        data.setdefault(key, {}).update(value)
    return data


def _read(path):
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    return head, np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def _set(data, name, factor):
    out = deepcopy(data)
    out.pop("sensitivity")
    group, key = name.split(".")
    if group == "surface":
        base = config_from_dict(data).surface.h
        out.setdefault("surface", {})[key] = base * factor
    else:
        base = getattr(next(la for la in config_from_dict(data).layers if la.name == group), key)
        for layer in out["layers"]:
            if layer["name"] == group:
                layer[key] = base * factor
    return out


def _run(data, out):
    """Run a scene; its probe temperatures and punch force at the end (full precision)."""
    from skin_fenicsx.output.observers import probe_points
    from skin_fenicsx.output.points import PointEvaluator

    cfg = config_from_dict(data)
    _, p = run_with_problem(cfg, out)
    T = PointEvaluator(p.mesh, probe_points(cfg))(p.temperature())[:, 0]
    return np.append(T, p.punch_force())


def test_sensitivities_equal_central_differences(shared_tmp):
    data = _scene()
    run_scene(config_from_dict(data), shared_tmp / "s", comm=COMM, quiet=True)
    delta = 1e-3
    fd = {}
    for name in PARAMS:
        plus, minus = (shared_tmp / f"{name}+", shared_tmp / f"{name}-")
        fd[name] = (_run(_set(data, name, 1 + delta), plus)
                    - _run(_set(data, name, 1 - delta), minus)) / (2 * delta)
    if COMM.rank != 0:
        return
    head, rows = _read(shared_tmp / "s" / "sensitivity.csv")
    labels = ["stratum_corneum", "viable_epidermis", "dermis", "subcutaneous_fat",
              "punch_force"]
    for name in PARAMS:
        got = np.array([rows[-1, head.index(f"{lab}:{name}")] for lab in labels])
        scale = np.abs(fd[name][:4]).max()
        assert scale > 1e-5, (name, fd[name])  # the parameter moves the probes
        assert np.all(np.abs(got[:4] - fd[name][:4]) <= 1e-4 * scale), (name, got, fd[name])
        if name != "surface.h":  # h moves the force by 3e-5 N (5e-4 of it): below what
            # differences of runs resolve at the Newton tolerance (they scatter by 5e-4
            # of it between 1 and 2 ranks)
            assert abs(got[4] - fd[name][4]) <= 1e-4 * abs(fd[name][4]), (name, got, fd)


def test_mechanical_parameters_do_not_act_on_a_rigid_conductor(shared_tmp):
    params = ["dermis.E", "dermis.nu", "subcutaneous_fat.alpha", "indenter.depth",
              "dermis.k0"]
    data = _scene(params=params, physics={"mechanics": False})
    data["solver"] = dict(rtol=1e-12, atol_T=1e-14)
    run_scene(config_from_dict(data), shared_tmp / "r", comm=COMM, quiet=True)
    if COMM.rank == 0:
        head, rows = _read(shared_tmp / "r" / "sensitivity.csv")
        for c in head[1:]:
            if c.split(":")[1] != "dermis.k0":
                assert np.all(rows[:, head.index(c)] == 0.0), c
        assert np.abs(rows[-1, head.index("dermis:dermis.k0")]) > 1e-3


@pytest.mark.parametrize("solver", [dict(linear="mumps", refresh="its"),
                                    dict(linear="mumps", reuse=False),
                                    dict(linear="fieldsplit", refresh="its")])
def test_the_primary_solution_is_bitwise_unchanged(shared_tmp, solver):
    """With the solver's choices independent of wall time (not ``refresh: cost``).

    One exception to "bitwise": the fieldsplit stack on more than one rank with MUMPS 5.7
    (Debian 13). Its two block factorisations are not reproducible run to run there even
    without sensitivities: 8 repeated runs of this scene in one process on 2 ranks gave
    probes that differ in the 12th digit in 1 to 5 of them, while SuperLU_dist on both
    blocks, the coupled MUMPS stack and MUMPS 5.6 (Debian 12) gave 8 identical runs. There
    the two runs must agree to round-off instead."""
    data = _scene()
    data["solver"] = solver
    run_scene(config_from_dict(data), shared_tmp / "with", comm=COMM, quiet=True)
    plain = deepcopy(data)
    plain.pop("sensitivity")
    run_scene(config_from_dict(plain), shared_tmp / "without", comm=COMM, quiet=True)
    if COMM.rank == 0:
        a, b = (shared_tmp / "with" / "probes.csv"), (shared_tmp / "without" / "probes.csv")
        if solver["linear"] == "fieldsplit" and COMM.size > 1:
            (ha, ra), (hb, rb) = _read(a), _read(b)
            assert ha == hb and ra.shape == rb.shape
            np.testing.assert_allclose(ra, rb, rtol=1e-10, atol=1e-13)
        else:
            assert a.read_text() == b.read_text()


@pytest.mark.slow
def test_adaptive_bdf2_sensitivities_match_differences(shared_tmp):
    """Error control (step doubling at the start, rejections) and BDF2's two-level
    history: the sensitivity of the thermal probes still equals the difference."""
    data = _scene(t_end=1.0, params=["dermis.k0"],
                  time=dict(scheme="bdf2", tol_T=0.05, dt_initial=0.1))
    data["solver"] = dict(linear="mumps", rtol=1e-10)  # the steps reach 1e-6 s
    run_scene(config_from_dict(data), shared_tmp / "s", comm=COMM, quiet=True)
    delta = 1e-3
    ends = [_run(_set(data, "dermis.k0", f), shared_tmp / tag)
            for tag, f in (("+", 1 + delta), ("-", 1 - delta))]
    if COMM.rank == 0:
        head, rows = _read(shared_tmp / "s" / "sensitivity.csv")
        got = rows[-1, head.index("dermis:dermis.k0")]
        fd = (ends[0][2] - ends[1][2]) / (2 * delta)
        # the perturbed runs choose their own steps: agreement to the time tolerance
        assert abs(got - fd) < 0.02 * abs(fd), (got, fd)


@pytest.mark.serial
@pytest.mark.slow
def test_serial_equals_two_ranks(tmp_path):
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        pytest.skip("mpirun not available")
    cfg = tmp_path / "s.yaml"
    cfg.write_text(yaml.safe_dump(_scene()))
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", OPENBLAS_NUM_THREADS="1")
    base = [sys.executable, "-m", "skin_fenicsx", "run", str(cfg), "--quiet", "-o"]
    for n, out in ((1, "one"), (2, "two")):
        cmd = base + [str(tmp_path / out)]
        if n > 1:
            cmd = [mpirun, "-n", str(n), *cmd]
        subprocess.run(cmd, check=True, capture_output=True, env=env, timeout=600,
                       stdin=subprocess.DEVNULL)
    head, a = _read(tmp_path / "one" / "sensitivity.csv")
    _, b = _read(tmp_path / "two" / "sensitivity.csv")
    assert np.allclose(a, b, rtol=1e-8, atol=1e-12 * np.abs(a).max())


def test_bad_parameter_names_list_the_valid_ones():
    data = _scene(params=["dermis.Young"])
    with pytest.raises(ConfigError) as err:
        config_from_dict(data, source="s.yaml")
    msg = str(err.value)
    assert "sensitivity.parameters[0]" in msg and "'dermis.Young'" in msg
    assert "dermis.E" in msg and "surface.h" in msg
    data = _scene(params=["all"])
    assert len(config_from_dict(data).sensitivity.parameters) == 4 * 8 + 5


@pytest.mark.serial
def test_sensitivity_script_quick(tmp_path):
    from conftest import ROOT

    out = tmp_path / "sensitivity.md"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "sensitivity.py"), "--quick",
                           "--out", str(out), "--runs", str(tmp_path / "runs")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    text = out.read_text()
    assert "### Which parameters decide the answer" in text and "dermis.k0" in text
    assert (tmp_path / "sensitivity_tornado.png").is_file()


def test_resume_continues_the_sensitivities(shared_tmp):
    """BDF2, fixed steps: a run to 0.5 s resumed to 1.5 s equals the uninterrupted run."""
    data = _scene(t_end=1.5, params=["dermis.E", "dermis.k0", "indenter.depth"],
                  time=dict(scheme="bdf2"))
    data["solver"] = dict(linear="mumps", rtol=1e-10)
    data["output"]["checkpoint_every"] = 1
    run_scene(config_from_dict(data), shared_tmp / "full", comm=COMM, quiet=True)
    part = deepcopy(data)
    part["time"]["t_end"] = 0.5
    part["output"]["fields_at"] = [0.5]
    run_scene(config_from_dict(part), shared_tmp / "part", comm=COMM, quiet=True)
    run_scene(config_from_dict(data), shared_tmp / "part", comm=COMM, quiet=True, resume=True)
    if COMM.rank == 0:
        _, a = _read(shared_tmp / "full" / "sensitivity.csv")
        _, b = _read(shared_tmp / "part" / "sensitivity.csv")
        assert a.shape == b.shape and np.abs(a[-1, 1:]).max() > 1e-3
        # Newton's tolerance 1e-10: the resumed steps agree to 1e-9; a lost history, O(1)
        assert np.allclose(a, b, rtol=1e-7, atol=1e-9 * np.abs(a).max())


def _burn(params, k0=1.0, A=1.0, Ea=1.0):
    """70 °C for 2 s on the contact-burn column (coarse), lifted, to 4 s; fixed steps;
    damage by the custom model at Henriques's values (scaled by A and Ea)."""
    data = yaml.safe_load((CONFIGS / "contact_burn.yaml").read_text())
    for layer in data["layers"]:
        layer["cells"] = max(2, layer["cells"] // 4)
        layer.update(damage_A=3.1e98 * A, damage_Ea=6.28e5 * Ea)
        if layer["name"] == "dermis":
            layer["k0"] = 0.445 * k0
    data["indenter"].update(t_press=2.0, t_release=4.0, T_press=70.0)
    data["time"] = dict(t_end=4.0, dt_max=0.05, scheme="be")
    data["damage"] = dict(model="custom")
    data["solver"] = dict(rtol=1e-12, atol_T=1e-14)
    data["output"] = dict(fields_at=[4.0], checkpoint_every=0, probe_depths=[0.1, 0.3])
    if params:
        data["sensitivity"] = dict(parameters=params)
    return data


def _burn_outputs(data, out):
    from skin_fenicsx.output.observers import probe_points
    from skin_fenicsx.output.points import PointEvaluator

    cfg = config_from_dict(data)
    summary, p = run_with_problem(cfg, out)
    om = PointEvaluator(p.mesh, probe_points(cfg))(p.omega)[:, 0]
    return np.append(om, summary["damage"]["final_depth_mm"]["omega_1"])


def test_damage_sensitivities_equal_central_differences(shared_tmp):
    """p dΩ/dp at two depths and p d(depth of Ω = 1)/dp, for a conductivity (through ϑ)
    and for the damage model's A and E_a, against differences of whole runs."""
    params = ["dermis.k0", "damage.A", "damage.Ea"]
    run_scene(config_from_dict(_burn(params)), shared_tmp / "s", comm=COMM, quiet=True)
    delta = 1e-4
    fd = {}
    for name, key in zip(params, ("k0", "A", "Ea")):
        up = _burn_outputs(_burn(None, **{key: 1 + delta}), shared_tmp / f"{key}+")
        down = _burn_outputs(_burn(None, **{key: 1 - delta}), shared_tmp / f"{key}-")
        fd[name] = (up - down) / (2 * delta)
    if COMM.rank != 0:
        return
    head, rows = _read(shared_tmp / "s" / "sensitivity.csv")
    for name in params:
        got = np.array([rows[-1, head.index(f"omega_z0.1mm:{name}")],
                        rows[-1, head.index(f"omega_z0.3mm:{name}")],
                        rows[-1, head.index(f"burn_depth_omega1:{name}")]])
        assert np.all(np.abs(fd[name]) > 1e-6), (name, fd[name])
        assert np.allclose(got, fd[name], rtol=1e-4, atol=0.0), (name, got, fd[name])
