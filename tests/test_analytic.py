"""Verification ladder, part 2: analytic solutions through configs and the real run path.

Every case is a YAML file in configs/verification/; the closed forms are in
skin_fenicsx/analytic.py (NumPy/SciPy, independent of the UFL code under test); the
runners and pass criteria are those of skin_fenicsx/evidence/verify.py, which also
renders docs/verification.md.
"""

import pytest
from mpi4py import MPI

from skin_fenicsx.evidence import verify as ev

PLAN = ev.FULL


@pytest.mark.serial
def test_free_thermal_expansion_via_cli(tmp_path):
    """3a: uniformly heated free block through `skin-fenicsx run`: s from P(sI, ϑ) = 0."""
    res = ev.free_expansion_via_cli(tmp_path / "run")
    print(f"\nfree expansion: s = {res['stretch']:.12f}, J {res['J']}, "
          f"|E| {res['green_strain_norm']}, |sigma| {res['cauchy_stress_norm'][0]:.2e}")
    assert not ev.failed(ev.free_expansion_checks(res))


@pytest.mark.parametrize("name", ["confined_compression", "uniaxial_compression"])
def test_homogeneous_compression(name, shared_tmp):
    """3b: one layer compressed to 70 % at 57 °C: P against eq. 8 in closed form."""
    res = ev.compression(name, shared_tmp / name)
    if MPI.COMM_WORLD.rank == 0:
        print(f"\n{name}: stretches {res['stretches']}, P {res['P_closed']}, "
              f"max |P_h - P| {res['P_max_abs_error']:.2e}, force {res['top_force']}")
    assert not ev.failed(ev.compression_checks(name, res))


def test_pennes_closed_form_is_a_solution():
    """The reference itself: ODE, interface continuity of ϑ and k ϑ', boundary values."""
    assert not ev.failed(ev.pennes_reference_checks())


def test_pennes_steady_four_layers(shared_tmp):
    """3c: steady 1D Pennes through the stack: max nodal error and rate 2."""
    res = ev.pennes(shared_tmp / "pennes", PLAN.pennes_factors)
    if MPI.COMM_WORLD.rank == 0:
        print(f"\nPennes: cells {[l['cells'] for l in res['levels']]}, max errors "
              f"{[l['max_error'] for l in res['levels']]} K")
    assert not ev.failed(ev.pennes_checks(res))


def test_erfc_early_times(shared_tmp):
    """3d: sudden surface temperature change of one layer against erfc at early times
    (the report's first two levels; its third costs about half a minute more)."""
    res = ev.erfc(shared_tmp / "erfc", PLAN.erfc_levels[:2])
    if MPI.COMM_WORLD.rank == 0:
        print(f"\nerfc: times {res['times']}, max errors "
              f"{[l['max_error'] for l in res['levels']]} K")
    assert not ev.failed(ev.erfc_checks(res))
