"""Verification ladder, part 1: manufactured solutions, tangent, Newton, energy balance.

The cases, sizes and pass criteria are those of skin_fenicsx/evidence/verify.py, which
also renders docs/verification.md (scripts/verify.py); each test runs a case and asserts
that every check of its criterion function passes.
"""

import pytest
from mpi4py import MPI

from skin_fenicsx.evidence import verification as V
from skin_fenicsx.evidence import verify as ev

PLAN = ev.FULL


def _report(title, rows, keys):
    if MPI.COMM_WORLD.rank == 0:
        print(f"\n{title}")
        for r in rows:
            print("  " + "  ".join(f"{k}={r[k]:.4g}" if isinstance(r[k], float) else
                                   f"{k}={r[k]}" for k in keys))


@pytest.mark.parametrize("cell_type", ["hexahedron",
                                       pytest.param("tetrahedron", marks=pytest.mark.slow)])
def test_mms_spatial_rates(cell_type):
    """Fully coupled MMS, every term on: rates 2 (L2) and 1 (H1) for u and ϑ."""
    rows = V.spatial_study(cell_type, sizes=PLAN.mms_sizes, quadrature_degree=2)
    _report(f"MMS {cell_type}", rows, ("n", "dofs", "newton") + ev.FIELDS)
    assert not ev.failed(ev.mms_space_checks(cell_type, rows))


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_mms_affine_solution_is_reproduced(cell_type):
    """Patch test: with backward-Euler-consistent sources an affine (u, ϑ) is in the space
    and is reproduced to solver tolerance, on a coarse mesh."""
    assert not ev.failed(ev.patch_checks(cell_type, ev.patch_errors(cell_type)))


@pytest.mark.slow
def test_mms_backward_euler_rate():
    """Fixed mesh, non-polynomial time dependence, exact time derivative in the sources:
    the error at t = 1 s falls like Δt."""
    rows = V.temporal_study(n=PLAN.time_n, steps=PLAN.time_steps, t_end=1.0)
    _report(f"MMS backward Euler ({PLAN.time_n}^3 hexahedra)", rows, ("steps", "dt") + ev.FIELDS)
    assert not ev.failed(ev.mms_time_checks(rows))


def test_tangent_taylor_and_newton():
    """The assembled Jacobian is the derivative of the residual; Newton is quadratic."""
    out = ev.tangent()
    if MPI.COMM_WORLD.rank == 0:
        r, order = V.quadratic_tail(out["newton"]["history"])
        print(f"\nNewton scaled residuals {r}, observed order {order:.3f}")
    assert not ev.failed(ev.taylor_checks(out))
    assert not ev.failed(ev.newton_checks(out))


def test_energy_balance_rigid_conductor():
    """Stored heat change = boundary heat + source heat, over the run and per step."""
    out = ev.energy()
    if MPI.COMM_WORLD.rank == 0:
        print(f"\nenergy balance: stored {out['stored_change']:.9g} mJ, dirichlet "
              f"{out['dirichlet']:.9g}, cooling {out['cooling']:.9g}, source "
              f"{out['source']:.9g}; relative error {out['relative_error']:.2e}")
    assert not ev.failed(ev.energy_checks(out))


@pytest.mark.serial
@pytest.mark.slow
def test_the_amplitude_two_manufactured_state_is_an_unstable_equilibrium():
    """ν = 0.48, hexahedra: the displacement Hessian at the exact state is positive at
    amplitude 1 and has a negative eigenvalue at amplitude 2 on 16³, whose mode sits on
    the traction face; on the nested 8³ mesh the same λ is higher (Rayleigh-Ritz)."""
    rows = ev.manufactured_stability(sizes=(8, 16), amplitudes=(1.0, 2.0))
    lam = {(r["n"], r["amplitude"]): r for r in rows}
    _report("lowest λ of K_uu over M", rows, ("n", "amplitude", "top_share"))
    assert lam[(16, 1.0)]["values"][0] > 0 and lam[(8, 1.0)]["values"][0] > 0
    assert lam[(16, 2.0)]["values"][0] < 0
    assert lam[(16, 2.0)]["top_share"] > 0.9
    for a in (1.0, 2.0):
        assert lam[(16, a)]["values"][0] <= lam[(8, a)]["values"][0] * (1 + 1e-6) + 1e-6


@pytest.mark.slow
def test_the_amplitude_two_mms_case_converges_on_its_branch():
    """From the exact state, the amplitude-2 step on 16³ hexahedra (ν = 0.48) converges
    in a few Newton steps, to an error about twice that of amplitude 1 on the same mesh: the
    manufactured branch, not the stable solution far from it (error about 100 times)."""
    import functools

    big = functools.partial(V.smooth_solution, amplitude=2.0)
    two = V.spatial_level(16, "hexahedron", exact=big, guess="exact")
    one = V.spatial_level(16, "hexahedron", guess="exact")
    _report("amplitude 2 against 1, 16³", [one, two], ("newton", "u_L2", "T_L2"))
    assert two["newton"] <= 6
    assert two["u_L2"] < 3.0 * one["u_L2"] and two["T_L2"] < 3.0 * one["T_L2"]
