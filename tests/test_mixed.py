"""``physics.volumetric: mixed``: the three-field energy, its MMS rates, the absence of
volumetric locking, the nearly incompressible scene, its config rules, and the volume
anatomy observer (its exactness in homogeneous cases, its tangent and its checkpoints are
tested with F-bar's in tests/test_stability.py).

No expected number comes from a run: the checks are identities, closed forms, and the
locking criteria of the F-bar tests applied to the mixed element.
"""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

from skin_fenicsx.model import constitutive as cm
from skin_fenicsx.model.materials import NeoHookean, Parameters
from skin_fenicsx.model.materials.neo_hookean import bulk_modulus, lame_parameters
from skin_fenicsx.config import ConfigError, config_from_dict
from skin_fenicsx.evidence import stability as ST

from test_stability import small_scene

COMM = MPI.COMM_WORLD


# ============================================================== the energy
def _value(domain, expr):
    dx = ufl.Measure("dx", domain=domain, metadata={"quadrature_degree": 0})
    return domain.comm.allreduce(fem.assemble_scalar(fem.form(expr * dx)), op=MPI.SUM)


@pytest.mark.parametrize("seed", range(3))
def test_mixed_energy_is_the_free_energy_where_theta_is_J(seed):
    """Π(F, Θ = J, p, ϑ) = Ψ(F, ϑ) for any p; at Θ = J and p = ∂Ψ_λ/∂Θ the stress
    ∂Π/∂F is eq. 8 and ∂Π/∂Θ vanishes."""
    cube = mesh.create_unit_cube(COMM, 1, 1, 1)
    rng = np.random.default_rng(seed)
    Fv = np.eye(3) + 0.25 * rng.standard_normal((3, 3))
    if np.linalg.det(Fv) <= 0.2:
        Fv[:, 0] *= -1
    th_v, p_v = 300.0 + 60.0 * rng.random(), rng.standard_normal()
    E, nu, alpha, cF, th0 = 10.2, 0.4999, 1e-4, 3.6, 310.15
    lmbda, mu = lame_parameters(E, nu)
    kappa = bulk_modulus(lmbda, mu)
    law, prm = NeoHookean(), Parameters(dict(E=E, nu=nu, alpha=alpha, rho=cF, c=1.0, theta0=th0))
    const = lambda v: fem.Constant(cube, PETSc.ScalarType(v))  # noqa: E731
    F, theta = ufl.variable(const(Fv)), const(th_v)
    J = float(np.linalg.det(Fv))
    Theta = ufl.variable(const(J))
    psi = _value(cube, cm.free_energy(law, F, theta, prm))
    pi = cm.mixed_free_energy(law, F, Theta, const(p_v), theta, prm)
    assert _value(cube, pi) == pytest.approx(psi, rel=1e-12, abs=1e-9)
    # p at stationarity in Θ, from the closed form of ∂Ψ_λ/∂Θ
    lnJ = np.log(J)
    p_star = lmbda * lnJ / J - 3 * alpha * kappa * (th_v - th0) * (1 - lnJ) / J**2
    pi_star = cm.mixed_free_energy(law, F, Theta, const(p_star), theta, prm)
    P8 = law.closed_form_piola(F, theta, prm)
    dP = ufl.diff(pi_star, F) - P8
    assert np.sqrt(_value(cube, ufl.inner(dP, dP)) / _value(cube, ufl.inner(P8, P8))) < 1e-10
    assert abs(_value(cube, ufl.diff(pi_star, Theta))) < 1e-9 * abs(lmbda)


def test_shear_part_is_bounded_below_as_J_vanishes():
    """The split keeps −μ ln J with the shear part: Ψ_μ(F) → +∞ as J → 0."""
    cube = mesh.create_unit_cube(COMM, 1, 1, 1)
    prm = Parameters(dict(E=2.6, nu=0.3))  # μ = 1
    vals = [_value(cube, NeoHookean().shear_energy(fem.Constant(cube, PETSc.ScalarType(
        np.diag([1.0, 1.0, j]))), prm)) for j in (1e-1, 1e-3, 1e-6)]
    assert vals[0] < vals[1] < vals[2] and vals[2] > 5.0


# ================================================================ the scenes
# (exact homogeneous compression and free expansion: tests/test_stability.py, with F-bar)


# (the Taylor test and the checkpoint keys: tests/test_stability.py, with F-bar)


@pytest.mark.slow
def test_mixed_removes_volumetric_locking():
    """Punch test, hexahedra, k = 1, 2, with the F-bar test's criteria: from k = 1 to 2
    the force at ν = 0.4999 changes by no more than twice its change at ν = 0.3, and the
    force at ν = 0.4999 is within 10 % of the force at ν = 0.49; the standard element
    at k = 2 gives more than 5 times the mixed force at ν = 0.4999."""
    F = {(nu, k): ST.punch_force(ST.punch_scene(nu, "mixed", k), COMM)["force"]
         for nu in (0.3, 0.49, 0.4999) for k in (1, 2)}
    change = {nu: abs(ST.punch_force_error(F[nu, 1], F[nu, 2])) for nu in (0.3, 0.4999)}
    assert change[0.4999] <= 2 * change[0.3], (change, F)
    assert abs(F[0.4999, 2] / F[0.49, 2] - 1) < 0.10, F
    std = ST.punch_force(ST.punch_scene(0.4999, "standard", 2), COMM)["force"]
    assert std > 5 * F[0.4999, 2]


# ================================================================ the config
@pytest.mark.parametrize("changes, key", [
    (dict(physics={"volumetric": "mixed", "mechanics": False}), "physics.volumetric"),
    (dict(physics={"volumetric": "mixed"}, solver={"quadrature_degree": 2}),
     "solver.quadrature_degree"),
    (dict(physics={"volumetric": "mixed"}, solver={"linear": "fieldsplit"}), "solver.linear"),
])
def test_mixed_config_errors_name_the_key(changes, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config_from_dict(small_scene(**changes))


def test_mixed_takes_degree_four_and_the_direct_solver_by_default():
    cfg = config_from_dict(small_scene(physics={"volumetric": "mixed"}))
    assert cfg.solver.quadrature_degree == 4 and cfg.solver.linear == "mumps"
    given = config_from_dict(small_scene(physics={"volumetric": "mixed"},
                                         solver={"quadrature_degree": 6}))
    assert given.solver.quadrature_degree == 6


# ============================================================ volume anatomy
def test_volume_spread_sees_J_itself_in_the_standard_formulation():
    """With the standard formulation the volume the energy sees is J at every point, so
    the smallest value seen in the cell of min J is min J; the cell's largest J bounds
    both; with the mixed option the cell average is Θ's, and close to J's on a mild run."""
    from skin_fenicsx.evidence import volume_anatomy as V

    for vol in ("standard", "mixed"):
        data = small_scene(physics={"volumetric": vol}, time={"t_end": 1.0})
        r = V.run_anatomy(data, COMM)
        assert r["status"] == "converged" and len(r["rows"]) >= 2
        for row in r["rows"]:
            assert 0 < row["min_J"] <= row["max_J_cell"]
            assert -1.0 < row["edge"] < 11.0  # a cell midpoint of the 12 mm block, hw 1 mm
            if vol == "standard":
                assert row["seen_min"] == pytest.approx(row["min_J"], rel=1e-12)
            else:
                assert abs(row["seen_mean"] - row["min_J"]) < 0.05
            # the column under the punch centre: fixed bottom, top at the punch's depth
            depth = row["t"] / 25.0 * 3.0
            assert sum(row["thickness"]) == pytest.approx(6.0 - depth, abs=1e-9)
            assert all(0 < h for h in row["thickness"])
        page = V.render({"x": dict(r, title=vol)})
        assert "## Findings" in page
        assert f"the column is {6.0 - r['rows'][-1]['t'] * 0.12:.3g} mm high, of 6 mm" in page


def test_volume_findings_tell_a_hidden_mode_from_a_compressed_cell():
    """The findings call a collapse at a held cell average a mode the energy does not see,
    and one inside a cell compressed as a whole a distortion beyond its mean compression."""
    from skin_fenicsx.evidence import volume_anatomy as V

    def result(seen):
        row = dict(t=1.0, dt=0.1, converged=True, newton=3, min_J=0.01, max_J_cell=1.2,
                   seen_mean=seen, seen_min=seen, depth=2.7, layer=4, edge=-0.75)
        return dict(title=f"seen {seen}", status="failed", message="m", t_final=1.0, wall=1.0,
                    layers=["a", "b", "c", "d"], rows=[row])

    text = V.render({"held": result(1.01), "squeezed": result(0.36)})
    held, squeezed = [line for line in text.splitlines() if line.startswith("- seen")]
    assert "a mode the volumetric energy does not see" in held and "compressed" not in held
    assert "compressed to 0.36 of its volume" in squeezed and "does not see" not in squeezed
    assert "(d, 2.7 mm deep, 0.75 mm inside the patch edge)" in squeezed


@pytest.mark.slow
def test_mixed_runs_the_nearly_incompressible_scene_through():
    """The paper's scene at ν = 0.4999 on the coarse demo mesh with stages of 2.5 s (ten
    times faster loading than the paper's): the mixed run reaches t_end and keeps ϑ
    within the data widened by the heating allowance."""
    r = ST.run_case(ST.case_scene("nu0.4999-mixed", coarse=True, time_scale=0.1), COMM)
    assert r["status"] == "converged", r["message"]
    assert r["t_final"] == pytest.approx(r["t_end"])
    assert r["violation_cold_K"] < 1e-9 and r["violation_hot_K"] < 1e-9
    assert r["min_J"] > 0.3


@pytest.mark.slow
@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
def test_mixed_mms_rates(cell):
    """Coupled manufactured solution (ν = 0.48, one backward-Euler step), n = 2, 4, 8:
    P2/Q2 displacement converges at order 3 in L2 and 2 in H1, P1/Q1 ϑ at 2 and 1.

    Newton starts from the interpolated exact solution of the new time level: from the
    previous level's, on 8³ hexahedra it converges (to 1e-12) to another discrete solution
    with six times the displacement error, which the study would report as a rate of −2.6.
    """
    from skin_fenicsx.evidence import verification as VER

    rows = [VER.spatial_level(n, cell, quadrature_degree=4, volumetric="mixed",
                              guess="exact", comm=COMM) for n in (2, 4, 8)]
    h = [r["h"] for r in rows]
    rate = {k: VER.observed_rates(h, [r[k] for r in rows])[-1]
            for k in ("u_L2", "u_H1", "T_L2", "T_H1")}
    assert rate["u_L2"] > 2.6 and rate["u_H1"] > 1.9, rate
    assert rate["T_L2"] > 1.9 and rate["T_H1"] > 0.9, rate


def test_volume_findings_say_when_a_layer_under_the_punch_is_crushed():
    """The column finding gives the first accepted solve at which a layer on the line
    A-B fell below 1 % of its thickness, and nothing when none did."""
    from skin_fenicsx.evidence import volume_anatomy as V

    def row(t, fat):
        return dict(t=t, dt=0.5, converged=True, newton=3, min_J=0.5, max_J_cell=1.0,
                    seen_mean=0.6, seen_min=0.5, depth=2.0, layer=2, edge=-0.5,
                    thickness=[1.5, fat])

    r = dict(title="squeeze", layers=["dermis", "fat"], reference_thickness=[1.5, 4.5],
             status="failed", message="m", t_final=3.0, wall=1.0,
             rows=[row(1.0, 2.0), row(2.0, 0.04), row(3.0, -0.01)])
    page = V.render({"s": r})
    assert "The fat there fell below 1 % of its thickness at t = 2 s (0.04 mm)" in page
    assert "the column then 1.54 mm high" in page
    r["rows"] = r["rows"][:1]
    assert "fell below" not in V.render({"s": r})
