"""Verification ladder, part 1: manufactured solutions, tangent, Newton, energy balance.

See skin_fenicsx/verification.py for the manufactured solutions and docs/verification.md
for the published numbers (scripts/verify.py).
"""

import numpy as np
import pytest
from mpi4py import MPI

from conftest import CONFIGS
from skin_fenicsx import verification as V
from skin_fenicsx.config import load_config

VCONF = CONFIGS / "verification"
FIELDS = ("u_L2", "u_H1", "T_L2", "T_H1")
THEORY = {"u_L2": 2.0, "u_H1": 1.0, "T_L2": 2.0, "T_H1": 1.0}


def _report(title, rows, keys):
    if MPI.COMM_WORLD.rank == 0:
        print(f"\n{title}")
        for r in rows:
            print("  " + "  ".join(f"{k}={r[k]:.4g}" if isinstance(r[k], float) else
                                   f"{k}={r[k]}" for k in keys))


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_mms_spatial_rates(cell_type):
    """Fully coupled MMS, every term on, 4 meshes: rates 2 (L2) and 1 (H1) for u and ϑ."""
    rows = V.spatial_study(cell_type, sizes=(2, 4, 8, 16), quadrature_degree=2)
    _report(f"MMS {cell_type}", rows, ("n", "dofs", "newton") + FIELDS)
    h = [r["h"] for r in rows]
    # the exact solution really deforms and heats the cube
    assert 0.15 < rows[-1]["grad_u_rms"] < 0.3
    assert 15.0 < rows[-1]["theta_range"] < 25.0
    for key in FIELDS:
        rates = V.observed_rates(h, [r[key] for r in rows])
        assert np.all(np.abs(rates[-2:] - THEORY[key]) < 0.1), (key, rates)


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_mms_affine_solution_is_reproduced(cell_type):
    """Patch test: with backward-Euler-consistent sources an affine (u, ϑ) is in the space
    and is reproduced to solver tolerance, on a coarse mesh."""
    prob = V.ManufacturedProblem(V.unit_cube(3, cell_type), V.affine_solution, mode="spatial",
                                 dt=0.5)
    prob.step(0.5)
    err = prob.errors()
    prob.destroy()
    assert err["u_L2"] < 1e-10 and err["u_H1"] < 1e-9, err
    assert err["T_L2"] < 1e-8 and err["T_H1"] < 1e-7, err


def test_mms_backward_euler_rate():
    """Fixed mesh, non-polynomial time dependence, exact time derivative in the sources:
    the error at t = 1 s falls like Δt."""
    rows = V.temporal_study(n=8, steps=(4, 8, 16, 32), t_end=1.0)
    _report("MMS backward Euler (8^3 hexahedra)", rows, ("steps", "dt") + FIELDS)
    dt = [r["dt"] for r in rows]
    for key in FIELDS:
        rates = V.observed_rates(dt, [r[key] for r in rows])
        assert np.all(np.abs(rates[-2:] - 1.0) < 0.1), (key, rates)


def test_tangent_taylor_and_newton():
    """The assembled Jacobian is the derivative of the residual; Newton is quadratic."""
    out = V.tangent_check(load_config(VCONF / "taylor.yaml"))
    comm = MPI.COMM_WORLD
    for direction, res in out["taylor"].items():
        for block in ("u", "T"):
            r0, r1 = np.array(res[block]["r0"]), np.array(res[block]["r1"])
            if comm.rank == 0:
                print(f"\nTaylor, direction {direction}, block {block}: r1 = {r1}, "
                      f"orders {np.round(res[block]['order1'], 3)}")
            assert np.all(r0 > 0)
            if direction == "T":
                # R is affine in ϑ at fixed u (P, H_e, Pennes, cooling are linear in ϑ):
                # the remainder is round-off, far below the first-order change
                assert np.all(r1 < 1e-9 * r0), (direction, block, r1, r0)
            else:
                assert min(res[block]["order1"]) >= 1.9, (direction, block, res[block])
                # and the remainder without the tangent is first order
                assert np.all(np.abs(np.array(res[block]["order0"][-3:]) - 1) < 0.1)
    hist = out["newton"]["history"]
    r, order = V.quadratic_tail(hist)
    if comm.rank == 0:
        print("\nNewton residual history (max over fields of |R_f|/|R_f^0|):")
        for k, (h, rk) in enumerate(zip(hist, r)):
            print(f"  it {k:2d}  u {h['u']:.3e}  T {h['T']:.3e}  scaled {rk:.3e}")
        print(f"  observed order over the last three steps: {order:.3f}")
    assert out["newton"]["reason"].startswith("CONVERGED")
    assert r[-1] < 1e-12
    assert order >= 1.8, (order, r)


def test_energy_balance_rigid_conductor():
    """Stored heat change = boundary heat + source heat over the run, to 1e-6."""
    out = V.energy_balance(load_config(VCONF / "energy_rigid.yaml"))
    if MPI.COMM_WORLD.rank == 0:
        print(f"\nenergy balance: stored {out['stored_change']:.9g} mJ, dirichlet "
              f"{out['dirichlet']:.9g}, cooling {out['cooling']:.9g}, source "
              f"{out['source']:.9g}; relative error {out['relative_error']:.2e}")
    # every part of the balance is present in this scene
    assert out["dirichlet"] > 0 and out["cooling"] < 0 and out["source"] != 0
    assert out["relative_error"] < 1e-6
    # per step, too (the stage change at t_press included)
    for s in out["steps"]:
        parts = s["source"] + s["cooling"] + s["dirichlet"]
        assert abs(s["stored_change"] - parts) <= 1e-6 * max(abs(s["stored_change"]),
                                                           abs(s["dirichlet"]))
