"""``physics.volumetric: mixed``: the three-field energy, its exactness, its tangent, its
checkpoints, and the absence of volumetric locking (issue 14, part 1).

No expected number comes from a run: the checks are identities, closed forms, and the
locking criteria of the F-bar tests applied to the mixed element.
"""

from dataclasses import replace

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

from conftest import CONFIGS
from skin_fenicsx import analytic as A
from skin_fenicsx import constitutive as cm
from skin_fenicsx.checkpoint import StateKeys, load_checkpoint, save_checkpoint
from skin_fenicsx.config import ConfigError, config_from_dict, load_config
from skin_fenicsx.evidence import stability as ST
from skin_fenicsx.scene import build_problem
from skin_fenicsx.verification import deformed_heated_state, random_direction, taylor_test

from test_stability import _dof_points, small_scene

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
    lmbda, mu = cm.lame_parameters(E, nu)
    kappa = cm.bulk_modulus(lmbda, mu)
    const = lambda v: fem.Constant(cube, PETSc.ScalarType(v))  # noqa: E731
    F, theta = ufl.variable(const(Fv)), const(th_v)
    J = float(np.linalg.det(Fv))
    Theta = ufl.variable(const(J))
    psi = _value(cube, cm.free_energy(F, theta, lmbda, mu, alpha, cF, th0))
    pi = cm.mixed_free_energy(F, Theta, const(p_v), theta, lmbda, mu, alpha, cF, th0)
    assert _value(cube, pi) == pytest.approx(psi, rel=1e-12, abs=1e-9)
    # p at stationarity in Θ, from the closed form of ∂Ψ_λ/∂Θ
    lnJ = np.log(J)
    p_star = lmbda * lnJ / J - 3 * alpha * kappa * (th_v - th0) * (1 - lnJ) / J**2
    pi_star = cm.mixed_free_energy(F, Theta, const(p_star), theta, lmbda, mu, alpha, cF, th0)
    P8 = cm.closed_form_piola(F, theta, lmbda, mu, alpha, th0)
    dP = ufl.diff(pi_star, F) - P8
    assert np.sqrt(_value(cube, ufl.inner(dP, dP)) / _value(cube, ufl.inner(P8, P8))) < 1e-10
    assert abs(_value(cube, ufl.diff(pi_star, Theta))) < 1e-9 * abs(lmbda)


def test_shear_part_is_bounded_below_as_J_vanishes():
    """The split keeps −μ ln J with the shear part: Ψ_μ(F) → +∞ as J → 0."""
    cube = mesh.create_unit_cube(COMM, 1, 1, 1)
    vals = [_value(cube, cm.shear_energy(fem.Constant(cube, PETSc.ScalarType(
        np.diag([1.0, 1.0, j]))), 1.0)) for j in (1e-1, 1e-3, 1e-6)]
    assert vals[0] < vals[1] < vals[2] and vals[2] > 5.0


# ================================================================ the scenes
def _nearly_incompressible_mixed(verification_case: str, cell_type: str):
    cfg = load_config(CONFIGS / "verification" / f"{verification_case}.yaml")
    return replace(cfg, layers=tuple(replace(layer, nu=0.4999) for layer in cfg.layers),
                   physics=replace(cfg.physics, volumetric="mixed"),
                   solver=replace(cfg.solver, linear="mumps", quadrature_degree=4),
                   mesh=replace(cfg.mesh, cell_type=cell_type))


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_mixed_exact_for_homogeneous_compression(cell_type, shared_tmp):
    """Confined compression to 70 % at 57 °C, ν = 0.4999: the mixed element reproduces
    eq. 8 (Θ = J and p = ∂Ψ_λ/∂Θ are constants, inside its spaces)."""
    cfg = _nearly_incompressible_mixed("confined_compression", cell_type)
    res = A.check_compression(cfg, shared_tmp / cell_type)
    scale = max(abs(p) for p in res["P_closed"])
    assert res["status"] == "completed"
    assert res["P_max_abs_error"] < 1e-8 * scale
    assert abs(res["top_force"][0] / res["top_force"][1] - 1) < 1e-8
    assert abs(res["J"][0] / res["J"][1] - 1) < 1e-9


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_mixed_exact_for_free_thermal_expansion(cell_type, shared_tmp):
    """A free block heated by 30 K, ν = 0.4999: the closed-form stretch and no stress."""
    cfg = _nearly_incompressible_mixed("free_expansion", cell_type)
    res = A.check_free_expansion(cfg, shared_tmp / cell_type)
    assert res["status"] == "completed"
    assert abs(res["J"][0] / res["J"][1] - 1) < 1e-9
    assert abs(res["green_strain_norm"][0] / res["green_strain_norm"][1] - 1) < 1e-8
    assert res["cauchy_stress_norm"][0] < 1e-8 * res["stress_scale"]


def test_mixed_tangent_is_the_derivative_of_the_residual():
    """Taylor test in random directions of u, ϑ, Θ and p at a deformed, heated state."""
    cfg = config_from_dict(small_scene(physics={"volumetric": "mixed"}))
    problem = build_problem(cfg, COMM)
    rng = np.random.default_rng(11 + COMM.rank)
    for f, s in ((problem.w, 1.0), (problem.w_n, 0.8)):
        deformed_heated_state(problem, f, s)
        f.x.array[problem._maps["Theta"]] = 1.0 - s * 0.05
        f.x.array[problem._maps["p"]] = 0.3 * s
        f.x.scatter_forward()
    problem.set_time(0.5, 0.5)
    dw = random_direction(problem, dict(u=1e-3, T=0.1, Theta=1e-3, p=1e-2), rng)
    eps = [2.0 ** -k for k in range(6)]
    res = taylor_test(problem.residual, problem.jacobian, problem.w, dw, eps,
                      problem.field_blocks(), COMM)
    for block in ("u", "T"):
        assert min(res[block]["order1"]) >= 1.9, (block, res[block])
        assert np.all(np.abs(np.array(res[block]["order0"]) - 1) < 0.1), (block, res[block])


def test_mixed_state_checkpoint_is_independent_of_rank_count(shared_tmp):
    """The Q2/P2 displacement's edge, face and cell dofs are keyed by node pairs: every
    owned dof has a unique key, and a state saved on this partition loads on one rank."""
    for cell in ("hexahedron", "tetrahedron"):
        cfg = config_from_dict(small_scene(physics={"volumetric": "mixed"},
                                           mesh={"cell_type": cell}))
        problem = build_problem(cfg, COMM)
        keys = StateKeys(problem.W)
        x = _dof_points(problem)
        problem.w.x.array[:] = x[:, 0] + 2 * x[:, 1] + 3 * x[:, 2] + 10 * x[:, 3]
        d = shared_tmp / f"ck-mixed-{cell}"
        save_checkpoint(d, keys, {"w": problem.w}, {"t": 1.0}, COMM)
        all_keys = np.concatenate(COMM.allgather(keys.keys[keys.owned]))
        assert len(np.unique(all_keys)) == len(all_keys) == problem.num_dofs()
        if COMM.rank == 0:
            self_p = build_problem(cfg, MPI.COMM_SELF)
            load_checkpoint(d, StateKeys(self_p.W), {"w": self_p.w})
            y = _dof_points(self_p)
            want = y[:, 0] + 2 * y[:, 1] + 3 * y[:, 2] + 10 * y[:, 3]
            assert np.allclose(self_p.w.x.array, want, atol=1e-12)
        COMM.barrier()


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
            if vol == "standard":
                assert row["seen_min"] == pytest.approx(row["min_J"], rel=1e-12)
            else:
                assert abs(row["seen_mean"] - row["min_J"]) < 0.05
        assert "## Findings" in V.render({"x": dict(r, title=vol)})


def test_mixed_runs_the_nearly_incompressible_scene_through():
    """The paper's scene at ν = 0.4999 on the coarse demo mesh with stages of 2.5 s (ten
    times faster loading than the paper's): the mixed run reaches t_end and keeps ϑ
    within the data widened by the heating allowance."""
    r = ST.run_case(ST.case_scene("nu0.4999-mixed", coarse=True, time_scale=0.1), COMM)
    assert r["status"] == "converged", r["message"]
    assert r["t_final"] == pytest.approx(r["t_end"])
    assert r["violation_cold_K"] < 1e-9 and r["violation_hot_K"] < 1e-9
    assert r["min_J"] > 0.3


@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
def test_mixed_mms_rates(cell):
    """Coupled manufactured solution (ν = 0.48, one backward-Euler step), n = 2, 4, 8:
    P2/Q2 displacement converges at order 3 in L2 and 2 in H1, P1/Q1 ϑ at 2 and 1.

    Newton starts from the interpolated exact solution of the new time level: from the
    previous level's, on 8³ hexahedra it converges (to 1e-12) to another discrete solution
    with six times the displacement error, which the study would report as a rate of −2.6.
    """
    from skin_fenicsx import verification as VER

    rows = [VER.spatial_level(n, cell, quadrature_degree=4, volumetric="mixed",
                              guess="exact", comm=COMM) for n in (2, 4, 8)]
    h = [r["h"] for r in rows]
    rate = {k: VER.observed_rates(h, [r[k] for r in rows])[-1]
            for k in ("u_L2", "u_H1", "T_L2", "T_H1")}
    assert rate["u_L2"] > 2.6 and rate["u_H1"] > 1.9, rate
    assert rate["T_L2"] > 1.9 and rate["T_H1"] > 0.9, rate
