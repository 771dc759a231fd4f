"""Material laws: the registry and its config checks, and for every registered law the
closed-form stress, the manufactured-solution rates and the Taylor test of the tangent.

The second law, Saint Venant–Kirchhoff with thermal expansion and convected fibre
conduction, is defined and registered by tests/materials_svk.py only (no package module
knows it).  Scenes with a different law per layer integrate each law over its own cells:
a copy of the neo-Hookean law under another name on some layers must give the residual
of the one-law scene.
"""

import numpy as np
import pytest
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from petsc4py import PETSc

import materials_svk  # noqa: F401  (registers svk_test)
from skin_fenicsx.app.cli import main as cli_main
from skin_fenicsx.config import ConfigError, PAPER_LAYERS, config_from_dict
from skin_fenicsx.evidence import verification as V
from skin_fenicsx.evidence import verify as ev
from skin_fenicsx.model import constitutive as cm
from skin_fenicsx.model.materials import (DEFAULT_MATERIAL, NeoHookean, law_names, layer_laws,
                                          register_law)

COMM = MPI.COMM_WORLD
LAWS = law_names()


class _NeoHookeanCopy(NeoHookean):
    """Eq. 7 under another name: a second law that must change nothing."""
    name = "neo_hookean_copy"


register_law(_NeoHookeanCopy())


def _layers(**dermis):
    layers = [{"name": n} for n in PAPER_LAYERS]
    layers[2].update(dermis)
    return {"layers": layers}


def _value(domain, expr):
    dx = ufl.Measure("dx", domain=domain, metadata={"quadrature_degree": 0})
    return domain.comm.allreduce(fem.assemble_scalar(fem.form(expr * dx)), op=MPI.SUM)


# ====================================================================== registry
def test_the_registered_laws():
    assert LAWS[0] == DEFAULT_MATERIAL == "neo_hookean" and "svk_test" in LAWS
    cfg = config_from_dict({})
    assert all(layer.material == "neo_hookean" for layer in cfg.layers)
    assert all(law.name == "neo_hookean" for law, _ in layer_laws(cfg))


def test_an_unknown_law_names_the_key_and_the_laws():
    cfg = config_from_dict(_layers(material="goh", fibres={"k1": 1.0}))
    with pytest.raises(ConfigError) as err:
        layer_laws(cfg)
    msg = str(err.value)
    assert "layers[2].material = 'goh'" in msg
    assert all(name in msg for name in ("neo_hookean", "svk_test"))


def test_law_keys_are_refused_by_the_default_law_and_checked_by_their_law():
    with pytest.raises(ConfigError, match=r"layers\[2\]\.fibre_conduction.*unknown key"):
        config_from_dict(_layers(fibre_conduction={"k_f": 0.1}))
    bad = config_from_dict(_layers(material="svk_test", fibre_conduction={"k_f": -0.1}))
    with pytest.raises(ConfigError, match=r"layers\[2\]\.fibre_conduction\.k_f = -0\.1"):
        layer_laws(bad)
    typo = config_from_dict(_layers(material="svk_test", fibre_conductio={"k_f": 0.1}))
    with pytest.raises(ConfigError, match=r"layers\[2\]\.fibre_conductio .*svk_test reads: "
                                          "fibre_conduction"):
        layer_laws(typo)
    good = config_from_dict(_layers(material="svk_test",
                                    fibre_conduction={"k_f": 0.1, "direction": [0, 3, 4]}))
    _, values = layer_laws(good)[2]
    assert values["k_f"] == 0.1 and (values["a_y"], values["a_z"]) == (0.6, 0.8)
    assert values["E"] == good.layers[2].E  # the layer fields the law reads


@pytest.mark.serial
def test_validate_refuses_an_unknown_law(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("layers:\n  - {name: stratum_corneum}\n  - {name: viable_epidermis}\n"
                    "  - {name: dermis, material: nope}\n  - {name: subcutaneous_fat}\n")
    assert cli_main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "layers[2].material = 'nope'" in err and "neo_hookean" in err


def test_a_scene_with_an_unknown_law_is_not_built():
    from skin_fenicsx.app.scene import build_problem
    from test_stability import small_scene

    data = small_scene()
    data["layers"] = [{"name": n} for n in PAPER_LAYERS]
    data["layers"][3]["material"] = "nope"
    with pytest.raises(ConfigError, match=r"layers\[3\]\.material = 'nope'.*neo_hookean"):
        build_problem(config_from_dict(data), COMM)


# ============================================================= closed forms
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("name", LAWS)
def test_derived_stress_is_the_laws_closed_form(name, seed):
    """P = ∂Ψ/∂F (derived by the generic code) against the law's hand-typed stress, at a
    random F and ϑ with the manufactured solutions' parameters."""
    cube = mesh.create_unit_cube(COMM, 1, 1, 1)
    rng = np.random.default_rng(seed)
    Fv = np.eye(3) + 0.3 * rng.standard_normal((3, 3))
    if np.linalg.det(Fv) <= 0.2:
        Fv[:, 0] *= -1
    part = V.mms_material(cube, law=name).laws[0]
    Fc = fem.Constant(cube, PETSc.ScalarType(Fv))
    theta = fem.Constant(cube, PETSc.ScalarType(300.0 + 60.0 * rng.random()))
    P = cm.piola_stress(part.law, ufl.variable(Fc), theta, part.params)
    P_hand = part.law.closed_form_piola(Fc, theta, part.params)
    assert P_hand is not None, f"law {name} gives no closed-form stress to check"
    scale = _value(cube, ufl.inner(P_hand, P_hand))
    assert scale > 1e-2
    assert np.sqrt(_value(cube, ufl.inner(P - P_hand, P - P_hand)) / scale) < 1e-12


def test_svk_closed_form_in_numpy():
    """The test law's stress, independently of UFL: P = F S, S = λ tr E I + 2μE −
    3ακ(ϑ − ϑ0) C⁻¹; its flux Q = −(k0 C⁻¹ + k_f a0⊗a0) Grad ϑ."""
    cube = mesh.create_unit_cube(COMM, 1, 1, 1)
    rng = np.random.default_rng(11)
    Fv = np.eye(3) + 0.2 * rng.standard_normal((3, 3))
    th, g = 330.0, rng.standard_normal(3)
    part = V.mms_material(cube, law="svk_test").laws[0]
    p = V.MMS_PARAMETERS
    Fc = fem.Constant(cube, PETSc.ScalarType(Fv))
    P = cm.piola_stress(part.law, ufl.variable(Fc), fem.Constant(cube, PETSc.ScalarType(th)),
                        part.params)
    Cv = Fv.T @ Fv
    Q = cm.heat_flux(part.law, Fc, Fc.T * Fc, fem.Constant(cube, PETSc.ScalarType(g)),
                     part.params)
    lm = p.E * p.nu / ((1 + p.nu) * (1 - 2 * p.nu))
    mu = p.E / (2 * (1 + p.nu))
    Ev = 0.5 * (Cv - np.eye(3))
    S = lm * np.trace(Ev) * np.eye(3) + 2 * mu * Ev \
        - 3 * p.alpha * (lm + 2 * mu / 3) * (th - p.T0) * np.linalg.inv(Cv)
    a0 = np.array([0.6, 0.0, 0.8])
    Q_np = -(p.k0 * np.linalg.inv(Cv) + 0.3 * np.outer(a0, a0)) @ g
    for i in range(3):
        assert _value(cube, Q[i]) == pytest.approx(Q_np[i], rel=1e-12)
        for j in range(3):
            assert _value(cube, P[i, j]) == pytest.approx((Fv @ S)[i, j], rel=1e-11, abs=1e-12)


# ======================================================== manufactured solutions
@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
@pytest.mark.parametrize("name", LAWS)
def test_mms_rates_for_every_law(name, cell):
    """The coupled MMS with every term on, the data derived from the law: L2 order 2 and
    H1 order 1 in u and ϑ between the two finest meshes (2, 4, 8 cells a side)."""
    rows = V.spatial_study(cell, sizes=(2, 4, 8), quadrature_degree=2, law=name)
    h = [r["h"] for r in rows]
    for key, order in ev.SPACE_ORDER.items():
        rate = V.observed_rates(h, [r[key] for r in rows])[-1]
        assert rate > order - ev.RATE_TOL, (name, cell, key, rate)


@pytest.mark.parametrize("name", LAWS)
def test_taylor_for_every_law(name):
    """The assembled Jacobian is the derivative of the residual: r1 of order 2 in the
    MMS problem of the law (every term on, a deformed and heated state)."""
    prob = V.ManufacturedProblem(V.unit_cube(3, "hexahedron", COMM), law=name)
    try:
        prob.set_exact_state(1.0)
        blocks = V.block_indices(prob.W)
        rng = np.random.default_rng(5 + COMM.rank)
        dw = fem.Function(prob.W)
        for key, scale in (("u", 1e-3), ("T", 0.1)):
            dw.x.array[blocks[key]] = scale * rng.uniform(-1, 1, len(blocks[key]))
        dw.x.scatter_forward()
        out = V.taylor_test(prob.residual, prob.jacobian, prob.w, dw,
                            [2.0 ** -k for k in range(5)], blocks, COMM)
    finally:
        prob.destroy()
    for key in ("u", "T"):
        assert min(out[key]["order1"]) >= ev.TAYLOR_MIN_ORDER, (name, key, out[key])


# ============================================================ laws per layer
def _scene_residual(physics=None, layers=None):
    """A coarse demo scene (``layers``: index -> extra keys of that layer) at a deformed,
    heated state, and its residual vector there."""
    import dolfinx.fem.petsc as fem_petsc

    from skin_fenicsx.app.scene import build_problem
    from test_stability import small_scene

    data = small_scene(**({"physics": physics} if physics else {}))
    data["layers"] = [dict(la, **(layers or {}).get(i, {})) for i, la in enumerate(
        data.get("layers") or [{"name": n} for n in PAPER_LAYERS])]
    problem = build_problem(config_from_dict(data), COMM)
    V.deformed_heated_state(problem, problem.w, 1.0)
    V.deformed_heated_state(problem, problem.w_n, 0.8)
    problem.set_time(0.5, 0.5)
    b = fem_petsc.assemble_vector(fem.form(problem.residual))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    out = b.array.copy()
    b.destroy()
    return problem, out


def _by_position(problem, r):
    """The residual's owned rows keyed by (field, component, dof coordinates), gathered
    and sorted: comparable between two problems whatever their mesh partitions."""
    n_owned = len(r)
    rows = []
    for i, (name, dofs) in enumerate(sorted(problem._maps.items())):
        V = problem._out[name].function_space
        bs = V.dofmap.index_map_bs
        x = np.repeat(V.tabulate_dof_coordinates(), bs, axis=0)
        comp = np.tile(np.arange(bs), len(x) // bs)
        keep = dofs < n_owned
        rows.append(np.column_stack([np.full(keep.sum(), i), comp[keep],
                                     np.round(x[keep], 10), r[dofs[keep]]]))
    rows = np.concatenate(COMM.allgather(np.concatenate(rows)))
    return rows[np.lexsort(rows[:, 4::-1].T)]


@pytest.mark.parametrize("physics", [{}, {"volumetric": "fbar"},
                                     {"vertex_layers": ["stratum_corneum", "dermis"],
                                      "lumped_capacity": True}])
def test_a_law_per_layer_integrates_each_over_its_cells(physics):
    """Two names of eq. 7 on alternate layers: each law's terms over its own cells sum to
    the residual of the one-law scene (momentum, capacity, conduction, thermoelastic
    heating, the J̄ equation of F-bar, the vertex rule of named layers)."""
    one, r1 = _scene_residual(physics)
    two, r2 = _scene_residual(physics, {i: {"material": "neo_hookean_copy"} for i in (1, 3)})
    assert len(one.material.laws) == 1 and len(two.material.laws) == 2
    assert two.material.laws[1].cells == (2, 4)
    a, b = _by_position(one, r1), _by_position(two, r2)
    assert np.array_equal(a[:, :5], b[:, :5])  # the same rows
    scale = float(np.abs(a[:, 5]).max())
    assert scale > 0 and float(np.abs(a[:, 5] - b[:, 5]).max()) <= 1e-12 * scale


def test_a_scene_with_the_test_law_in_the_dermis_has_an_exact_tangent():
    """The Taylor test of a scene whose dermis is Saint Venant–Kirchhoff with fibre
    conduction (the other layers eq. 7)."""
    problem, _ = _scene_residual(layers={2: dict(
        material="svk_test", fibre_conduction={"k_f": 0.2, "direction": [1, 0, 1]})})
    assert [p.law.name for p in problem.material.laws] == ["neo_hookean", "svk_test"]
    rng = np.random.default_rng(3 + COMM.rank)
    dw = V.random_direction(problem, {"u": 1e-3, "T": 0.1}, rng)
    out = V.taylor_test(problem.residual, problem.jacobian, problem.w, dw,
                        [2.0 ** -k for k in range(5)], problem.field_blocks(), COMM)
    for key in ("u", "T"):
        assert min(out[key]["order1"]) >= ev.TAYLOR_MIN_ORDER, (key, out[key])
