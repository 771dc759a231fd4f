"""The algebraic flux correction of the heat rows (``physics.heat_limiter``,
skin_fenicsx/limiter.py).

* The limiter on made-up fluxes: α_ij = α_ji (so the correction conserves heat), no
  antidiffusion into a local extremum, full antidiffusion where nothing is at an
  extremum.
* The low-order matrix of the demo mesh's extruded tetrahedra is an M-matrix where the
  Galerkin one is not, and its residual is linear with the exact Jacobian (one Newton
  iteration per step).
* The 90 °C shock on the extruded tetrahedra at Δt = 0.05 s, where every quadrature
  option leaves an undershoot of 0.15 K: with the limiter no node falls below 37 °C.
* The config rules of the key.

No expected number comes from a run: every check is an identity or a property the
method must have.
"""

import numpy as np
import pytest
from dolfinx import fem
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI

from skin_fenicsx.solve import limiter as L
from skin_fenicsx.config import ConfigError, config_from_dict
from skin_fenicsx.evidence import stability as ST
from skin_fenicsx.app.scene import build_problem

COMM = MPI.COMM_WORLD


def _chain(T):
    """A 1D chain of nodes, each coupled to both neighbours with d = 1 and |l| = 1."""
    n = len(T)
    rows = np.array([i for i in range(n) for j in (i - 1, i + 1) if 0 <= j < n])
    cols = np.array([j for i in range(n) for j in (i - 1, i + 1) if 0 <= j < n])
    d = np.ones(len(rows))
    R_plus, R_minus, f = L.bound_factors(rows, n, d, d, T[rows], T[cols])
    alpha = L.limited_alpha(f, R_plus[rows], R_minus[rows], R_plus[cols], R_minus[cols])
    g = L.correction(rows, n, alpha, f)
    return rows, cols, f, alpha, g


def test_the_limiter_is_symmetric_and_conserves_heat():
    T = np.array([37.0, 37.0, 90.0, 60.0, 61.0, 40.0, 37.5])
    rows, cols, f, alpha, g = _chain(T)
    pair = {(i, j): a for i, j, a in zip(rows, cols, alpha)}
    assert all(pair[(i, j)] == pair[(j, i)] for i, j in pair)
    assert abs(g.sum()) < 1e-12 * np.abs(f).sum()


def test_the_limiter_on_a_chain_worked_by_hand():
    """ϑ = 37, 38, 47, 48 with d = |l| = 1 (q = 2 at the ends, 4 inside), entries in the
    order (0,1), (1,0), (1,2), (2,1), (2,3), (3,2); by hand from the formulas of
    skin_fenicsx/solve/limiter.py:
    f = −1, 1, −9, 9, −1, 1.  The ends are extrema (one neighbour is both bounds):
    R⁻_0 = 0, R⁺_3 = 0.  Node 1: P⁻ = −9, Q⁻ = 4 (37 − 38) = −4, R⁻ = 4/9; node 2:
    P⁺ = 9, Q⁺ = 4 (48 − 47) = 4, R⁺ = 4/9; every other factor is 1.  So α = 0 on the
    end edges and min(4/9, 4/9) on the middle one, and the correction Σ (1 − α) f is
    −1, 1 − 5/9·9 = −4, 4, 1: the antidiffusion into node 1, 4/9 · (−9) = −4, takes it
    exactly to Q⁻_1."""
    T = np.array([37.0, 38.0, 47.0, 48.0])
    rows, cols, f, alpha, g = _chain(T)
    assert rows.tolist() == [0, 1, 1, 2, 2, 3] and cols.tolist() == [1, 0, 2, 1, 3, 2]
    assert np.array_equal(f, [-1.0, 1.0, -9.0, 9.0, -1.0, 1.0])
    assert np.allclose(alpha, [0.0, 0.0, 4 / 9, 4 / 9, 0.0, 0.0], rtol=0.0, atol=1e-15)
    assert np.allclose(g, [-1.0, -4.0, 4.0, 1.0], rtol=0.0, atol=1e-13)


def test_no_antidiffusion_enters_a_local_extremum():
    """At a local maximum every flux into it is antidiffusive and cancelled: its row
    gets the whole low-order diffusion back (the correction is the raw flux sum)."""
    T = np.array([37.0, 40.0, 90.0, 60.0, 61.0, 40.0, 37.5])
    rows, cols, f, alpha, g = _chain(T)
    for node in (2, 4):  # local maxima
        mine = rows == node
        assert (f[mine] >= 0.0).all() and (alpha[mine] == 0.0).all()
        assert g[node] == pytest.approx(f[mine].sum())
    # every node here is an extremum (the ends too: one neighbour is both bounds; node 1
    # is not, but each of its edges ends at one), so no antidiffusion is left and the
    # correction is the raw flux sum, by hand: −3, 3 − 50, 50 + 30, −30 − 1, 1 + 21,
    # −21 + 2.5, −2.5
    assert np.array_equal(alpha, np.zeros(len(rows)))
    assert np.allclose(g, [-3.0, -47.0, 80.0, -31.0, 22.0, -18.5, -2.5], rtol=0.0, atol=1e-12)


def test_a_monotone_profile_keeps_the_galerkin_scheme():
    """On a strictly monotone chain no inner node is an extremum: every flux between
    inner nodes is taken back in full (α = 1)."""
    T = np.linspace(37.0, 90.0, 9) ** 1.3
    rows, cols, f, alpha, g = _chain(T)
    inner = (rows > 0) & (rows < 8) & (cols > 0) & (cols < 8)
    assert np.all(alpha[inner] == 1.0), alpha


def _tet_shock(scheme, **physics):
    data = ST.shock_scene(scheme, 0.05, "tetrahedron", t_end=0.5)
    data["physics"].update(physics)
    return data


def test_the_low_order_matrix_of_the_extruded_tetrahedra_is_an_m_matrix():
    """The Newton matrix of the heat-only shock on the demo's extruded tetrahedra (lumped
    capacity) has positive off-diagonal entries; with the low-order diffusion added
    (``low_order``: α = 0) none is left, and its row sums are unchanged."""
    cfg = config_from_dict(_tet_shock("lumped", heat_limiter="low_order"))
    problem = build_problem(cfg, COMM)
    problem.set_time(0.05, 0.05)
    J = fem.form(problem.jacobian)
    T_owned, row_start, bcs, mode = problem.limiter_dofs()
    lim = L.HeatLimiter(J, T_owned, row_start, np.zeros(0, dtype=np.int64), COMM, mode)
    lim.refresh()
    A = fem_petsc.assemble_matrix(J)
    A.assemble()
    before = _offdiag_max(A)
    sums = A.getRowSum().array.copy()
    x = A.createVecRight()
    x.array[:] = problem.w.x.array[:len(x.array)]
    lim.add_jacobian(x, A)
    A.assemble()
    after = _offdiag_max(A)
    assert COMM.allreduce(before, op=MPI.MAX) > 1e-3
    assert COMM.allreduce(after, op=MPI.MAX) <= 1e-12
    assert np.allclose(A.getRowSum().array, sums, rtol=1e-12, atol=1e-9 * np.abs(sums).max())
    lim.destroy()
    A.destroy()


def _offdiag_max(A) -> float:
    """The largest off-diagonal entry relative to its row's diagonal (owned rows)."""
    indptr, cols, vals = A.getValuesCSR()
    r0 = A.getOwnershipRange()[0]
    worst = -np.inf
    for i in range(len(indptr) - 1):
        c, v = cols[indptr[i]:indptr[i + 1]], vals[indptr[i]:indptr[i + 1]]
        diag, off = v[c == r0 + i], v[c != r0 + i]
        if diag.size and off.size:
            worst = max(worst, float(off.max() / diag[0]))
    return worst


def test_the_low_order_scheme_has_the_exact_jacobian():
    """``low_order`` adds a constant matrix to a linear heat equation: with its exact
    Jacobian Newton takes as many iterations as without it (one per step, and more at
    the first, where the patch's data enter), and no node leaves [37, 90]."""
    r = ST.run_case(_tet_shock("lumped", heat_limiter="low_order"), COMM)
    plain = ST.run_case(_tet_shock("lumped"), COMM)
    assert r["status"] == plain["status"] == "converged", r
    assert r["steps"] == plain["steps"] and r["newton"] == plain["newton"], (r, plain)
    assert r["violation_cold_K"] < 1e-9 and r["violation_hot_K"] < 1e-9, r


def test_the_flux_limiter_keeps_the_shock_on_the_extruded_tetrahedra_in_bounds():
    """The 90 °C shock cooled towards 37 °C on the demo's extruded tetrahedra at
    Δt = 0.05 s: the lumped capacity (and every vertex-rule option, docs/stability.md)
    leaves a node 0.15 K below 37 °C; with the flux limiter none falls below it."""
    lumped = ST.run_case(_tet_shock("lumped"), COMM)
    assert lumped["violation_cold_K"] > 0.1, lumped
    afc = ST.run_case(_tet_shock("afc"), COMM)
    assert afc["status"] == "converged" and afc["cutbacks"] == 0, afc
    assert afc["violation_cold_K"] < 1e-9 and afc["violation_hot_K"] < 1e-9, afc


@pytest.mark.parametrize("physics, key", [
    ({"mechanics": True, "temperature": False, "heat_limiter": "afc"}, "physics.heat_limiter"),
])
def test_the_limiter_needs_temperature(physics, key):
    data = ST.shock_scene("consistent", 0.5, coarse=True, t_end=1.0)
    data["physics"].update(physics)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config_from_dict(data)


def test_the_limiter_refuses_quadratic_temperature_and_sensitivities():
    data = ST.shock_scene("afc", 0.5, coarse=True, t_end=1.0)
    data["mesh"]["degree"] = 2
    data["physics"]["lumped_capacity"] = False
    with pytest.raises(ConfigError, match=r"physics\.heat_limiter.*afc"):
        config_from_dict(data)
    data = ST.shock_scene("afc", 0.5, coarse=True, t_end=1.0)
    data["sensitivity"] = {"parameters": ["dermis.k0"]}
    with pytest.raises(ConfigError, match=r"sensitivity\.parameters.*heat_limiter"):
        config_from_dict(data)


def test_the_flux_limiter_converges_at_large_steps_on_the_flat_hexahedra():
    """Δt = 0.5 s on the demo's hexahedra from the 90 °C jump: with α free at every
    iterate Newton cycles between limiter states (and cuts back); α that may only fall
    within a solve settles, and Newton converges at every step."""
    r = ST.run_case(ST.shock_scene("afc", 0.5, "hexahedron", t_end=2.5), COMM)
    assert r["status"] == "converged" and r["cutbacks"] == 0, r
    assert r["violation_cold_K"] < 1e-9 and r["violation_hot_K"] < 1e-9, r


def _made_up(variant, errors, under):
    return dict(scene="rigid_conductor", mesh="G1", scheme="bdf2", dt=0.5, variant=variant,
                status="completed", dofs=10, wall_s=1.0, steps=2, newton=2, cutbacks=0,
                probe_error_K=errors, probes=["sc", "d"], run="x",
                undershoot_K={"0.05": under, "0.5": under / 2})


def test_the_cost_report_compares_each_option_with_the_gauss_run():
    from skin_fenicsx.evidence import limiter_cost as C
    results = dict(ranks=1, cost_limit_K=0.1, rows=[
        _made_up("Gauss", [1.0, 2.0], 9.0),
        _made_up("lumped capacity", [1.05, 1.5], 5.0),
        _made_up("flux limiter", [1.0, 2.5], 0.0)])
    text = " ".join(C.findings(results))
    assert "lumped capacity: undershoots by up to 5 K, costs +0.05 K (within 0.1 K)" in text
    assert "flux limiter: keeps the maximum principle, costs +0.50 K (over 0.1 K)" in text
    page = C.render(results, "scripts/limiter_cost.py")
    assert "| rigid_conductor, G1, BDF2, Δt 0.5 s | flux limiter |" in page
    assert "0 / 0" in page and "9 / 4.5" in page


def test_a_shock_run_of_one_scheme_keeps_the_stored_rows_of_the_others():
    old = dict(t_end=5.0, rows=[dict(cell="hexahedron", dt=0.5, scheme=s, mechanics=m, v=1)
                                for s in ("consistent", "afc") for m in (False, True)],
               mmatrix=[dict(cell="hexahedron", scheme="consistent", n=1)])
    new = dict(t_end=5.0, rows=[dict(cell="hexahedron", dt=0.5, scheme="afc", mechanics=False,
                                     v=2)], mmatrix=[])
    merged = ST.merge_shock(old, new)
    keys = [(r["scheme"], r["mechanics"], r["v"]) for r in merged["rows"]]
    assert keys == [("consistent", False, 1), ("afc", False, 2), ("consistent", True, 1),
                    ("afc", True, 1)]
    assert merged["mmatrix"] == old["mmatrix"]
    assert ST.merge_shock(dict(old, t_end=2.5), new) == new
