"""Verification ladder, part 2: analytic solutions through configs and the real run path.

Every case is a YAML file in configs/verification/; the closed forms are in
skin_fenicsx/analytic.py (NumPy/SciPy, independent of the UFL code under test).
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

from conftest import CONFIGS, ROOT
from skin_fenicsx import analytic as A
from skin_fenicsx.config import load_config

VCONF = CONFIGS / "verification"


def _rel(pair):
    got, want = pair
    return abs(got - want) / abs(want)


@pytest.mark.serial
def test_free_thermal_expansion_via_cli(tmp_path):
    """3a: uniformly heated free block through `skin-fenicsx run`: s from P(sI, ϑ) = 0."""
    cfg_path = VCONF / "free_expansion.yaml"
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "skin_fenicsx", "run", str(cfg_path),
                           "--output", str(out), "--quiet"], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    res = A.check_free_expansion(load_config(cfg_path), out, run=False, comm=MPI.COMM_SELF)
    print(f"\nfree expansion: s = {res['stretch']:.12f}, J {res['J']}, "
          f"|E| {res['green_strain_norm']}, |sigma| {res['cauchy_stress_norm'][0]:.2e}")
    assert res["status"] == "completed"
    # the nonlinear stretch differs from the linear estimate 1 + α ΔT: the test sees it
    cfg = load_config(cfg_path)
    linear = 1 + cfg.layers[0].alpha * (cfg.T_initial - cfg.T_core)
    assert abs(res["stretch"] - linear) > 1e-3
    assert _rel(res["J"]) < 1e-9
    assert _rel(res["green_strain_norm"]) < 1e-9
    assert res["cauchy_stress_norm"][0] < 1e-9 * res["stress_scale"]
    (tmin, tmax), want = res["temperature_C"]
    assert abs(tmin - want) < 1e-9 and abs(tmax - want) < 1e-9


@pytest.mark.parametrize("name", ["confined_compression", "uniaxial_compression"])
def test_homogeneous_compression(name, shared_tmp):
    """3b: one layer compressed to 70 % at 57 °C: P against eq. 8 in closed form."""
    cfg = load_config(VCONF / f"{name}.yaml")
    res = A.check_compression(cfg, shared_tmp / name)
    if MPI.COMM_WORLD.rank == 0:
        print(f"\n{name}: stretches {res['stretches']}, P {res['P_closed']}, "
              f"max |P_h - P| {res['P_max_abs_error']:.2e}, force {res['top_force']}")
    assert res["status"] == "completed"
    scale = max(abs(p) for p in res["P_closed"])
    assert res["P_max_abs_error"] < 1e-9 * scale
    assert _rel(res["top_force"]) < 1e-9
    assert _rel(res["J"]) < 1e-9
    assert _rel(res["green_strain_norm"]) < 1e-9
    assert _rel(res["cauchy_stress_norm"]) < 1e-9
    if name == "uniaxial_compression":
        a = res["stretches"][0]
        assert a > 1.0 and abs(res["P_closed"][0]) < 1e-9 * scale  # free sides bulge


def test_pennes_closed_form_is_a_solution():
    """The reference itself: ODE, interface continuity of ϑ and k ϑ', boundary values."""
    cfg = load_config(VCONF / "pennes_steady.yaml")
    theta = A.pennes_steady(cfg.layers, cfg.blood, cfg.indenter.T_press, cfg.T_core)
    assert theta(0.0)[0] == pytest.approx(cfg.indenter.T_press, abs=1e-10)
    assert theta(cfg.thickness)[0] == pytest.approx(cfg.T_core, abs=1e-10)
    for z in theta.interfaces:
        assert theta(z - 1e-9)[0] == pytest.approx(theta(z + 1e-9)[0], abs=1e-8)
        fl, fr = theta.flux(z - 1e-12)[0], theta.flux(z + 1e-12)[0]
        assert fl == pytest.approx(fr, rel=1e-9)
    top = 0.0
    for layer in cfg.layers:  # (k ϑ')' + ρ_b c_b ω_b (ϑ_art − ϑ) + q_met = 0 in each layer
        z, d = top + 0.5 * layer.thickness, 1e-3 * layer.thickness
        div_flux = (theta.flux(z + d)[0] - theta.flux(z - d)[0]) / (2 * d)
        perf = cfg.blood.rho * cfg.blood.c * layer.omega_b * (cfg.blood.T_art - theta(z)[0])
        res = div_flux + perf + layer.q_met
        assert abs(res) < 1e-6 * (abs(div_flux) + abs(perf) + layer.q_met), layer.name
        top += layer.thickness


def test_pennes_steady_four_layers(shared_tmp):
    """3c: steady 1D Pennes through the stack: max error < 1e-3 K, rate 2."""
    cfg = load_config(VCONF / "pennes_steady.yaml")
    res = A.check_pennes(cfg, shared_tmp / "pennes", factors=(1, 2, 4, 8))
    lv = res["levels"]
    errs = [l["max_error"] for l in lv]
    rates = np.log(np.array(errs[:-1]) / errs[1:]) / np.log(2.0)
    if MPI.COMM_WORLD.rank == 0:
        print(f"\nPennes: cells {[l['cells'] for l in lv]}, max errors {errs} K, "
              f"rates {rates}")
    assert all(l["status"] == "completed" for l in lv)
    assert errs[-1] < 1e-3
    assert np.all(np.abs(rates[-2:] - 2.0) < 0.1), rates


def test_erfc_early_times(shared_tmp):
    """3d: sudden surface temperature change of one layer against erfc at early times."""
    cfg = load_config(VCONF / "erfc_transient.yaml")
    res = A.check_erfc(cfg, shared_tmp / "erfc", levels=((1, 1), (2, 4)))
    e1, e2 = (np.array(l["max_error"]) for l in res["levels"])
    order = np.log(e1 / e2) / np.log(2.0)  # per halving of h (Δt / 4)
    if MPI.COMM_WORLD.rank == 0:
        print(f"\nerfc: times {res['times']}, max errors {e1} -> {e2} K, order {order}")
    assert all(l["status"] == "completed" for l in res["levels"])
    assert np.all(e1 < 0.01 * res["dT"]) and np.all(e2 < 0.01 * res["dT"])
    assert np.all(np.abs(order - 2.0) < 0.1), order
    # the semi-infinite assumption holds over the layer at the last time
    depth = cfg.thickness
    assert math.erfc(depth / (2 * math.sqrt(res["diffusivity"] * max(res["times"])))) < 1e-4
