"""The paper's scenes (McBride et al. 2016, section 6), the physics switches, sections, plots.

Every run here is coarse and short: the layer cell counts and the in-plane mesh of the
scene configs are replaced by ``coarse`` (7 x 7 x 8 nodes, 1568 coupled dofs) and the
time by a few 0.5 s steps.
"""

from __future__ import annotations

import gc
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import ufl
from dolfinx import fem
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from conftest import CONFIGS, ROOT, coarse
from skin_fenicsx import compat
from skin_fenicsx.config import KELVIN, load_config
from skin_fenicsx.model.geometry import FACETS, block_spec_from_config, create_geometry
from skin_fenicsx.model.problem import SkinProblem, indenter_depth, patch_temperature
from skin_fenicsx.output.rundir import RunDirectory
from skin_fenicsx.app.scene import build_problem, run_scene

SCENES = ["full", "thermal_driven", "mechanical_driven", "rigid_conductor"]


def scene(name, t_end=None):
    return coarse(load_config(CONFIGS / f"{name}.yaml"), t_end)


def _vertices(mesh) -> int:
    return mesh.topology.index_map(0).size_global


def _integral(form, comm=MPI.COMM_WORLD):
    return comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


# ----------------------------------------------------------------------- configs
def test_scene_configs_state_the_paper_experiments():
    cfgs = {n: load_config(CONFIGS / f"{n}.yaml") for n in SCENES}
    full = cfgs["full"]
    # The paper's resolution (section 6): 24 x 24 in plane over the 12 mm quarter,
    # 36 through the 6 mm thickness, Q1 hexahedra; 4 dofs per node.
    m = full.mesh
    assert m.cell_type == "hexahedron" and m.outer_progression == 1.0
    assert m.patch_cells + m.outer_cells == 24 and m.length == m.width == 12.0
    assert m.patch_cells / full.indenter.half_width == pytest.approx(24 / 12.0)
    assert sum(l.cells for l in full.layers) == 36
    assert (24 + 1) ** 2 * (36 + 1) * 4 == 92_500
    for name, cfg in cfgs.items():
        # every scene states its switches
        assert "physics" in cfg.raw, name
        assert cfg.mesh == full.mesh and [l.cells for l in cfg.layers] == \
            [l.cells for l in full.layers], f"{name}: same mesh as the full model"
        assert cfg.time.t_end == 50.0 and cfg.time.dt_max == 0.5
        assert 25.0 in cfg.output.fields_at
    on = ("thermoelastic_heating", "duhamel_pullback", "perfusion", "metabolism")
    for name in ("full", "thermal_driven", "mechanical_driven"):
        ph = cfgs[name].physics
        assert ph.mechanics and ph.temperature and all(getattr(ph, k) for k in on), name
        assert ph.area_ratio == "none", f"{name}: the paper's reproductions use none"
    assert full.indenter.depth == 3.0 and full.indenter.T_press == pytest.approx(90 + KELVIN)
    assert full.indenter.T_release == pytest.approx(full.T_core)
    assert cfgs["thermal_driven"].indenter.depth == 0.0
    assert cfgs["thermal_driven"].indenter.T_press == full.indenter.T_press
    mech = cfgs["mechanical_driven"].indenter
    assert mech.depth == full.indenter.depth
    assert mech.T_press == pytest.approx(full.T_core)
    assert mech.T_release == pytest.approx(full.T_core)
    rigid = cfgs["rigid_conductor"].physics
    assert not rigid.mechanics and rigid.temperature and rigid.perfusion and rigid.metabolism


# ------------------------------------------------------------- physics switches
def test_mechanics_off_allocates_no_vector_field():
    """Rigid conductor: one scalar P1 space; the full model (the control) has u and ϑ."""
    rigid = build_problem(scene("rigid_conductor"))
    mesh = rigid.mesh
    n = _vertices(mesh)

    def shapes_on_mesh():
        gc.collect()
        return {f.ufl_shape for f in gc.get_objects()
                if isinstance(f, fem.Function) and f.function_space.mesh is mesh}

    # value shape, sub-spaces and block size of the unknown's space; dofs = vertices
    assert rigid.w.ufl_shape == () and rigid.W.num_sub_spaces == 0
    assert rigid.W.dofmap.index_map_bs == 1
    assert rigid.num_dofs() == n
    assert rigid.fields.u_space is None and rigid.displacement() is None
    assert rigid.temperature() is not None
    A = fem_petsc.create_matrix(fem.form(rigid.jacobian))  # the tangent is n x n
    assert A.getSize() == (n, n)
    A.destroy()
    # no vector-valued Function exists on the mesh at all ...
    assert shapes_on_mesh() == {()}
    # ... and the scan does see them when they exist: the full model on the same mesh
    full = SkinProblem(rigid.geometry, scene("full"))
    assert full.w.ufl_shape == (4,) and full.W.num_sub_spaces == 2 and full.num_dofs() == 4 * n
    assert {(4,), (3,)} <= shapes_on_mesh()
    # kinematics of the heat problem: F = I, J = 1
    dg = rigid.diagnostics
    dx = rigid.geometry.dx(2)
    assert _integral(ufl.inner(dg["F"] - ufl.Identity(3), dg["F"] - ufl.Identity(3)) * dx) == 0
    assert _integral((dg["J"] - 1) ** 2 * dx) == 0


def test_temperature_off_gives_isothermal_mechanics():
    cfg = scene("full")
    cfg = replace(cfg, physics=replace(cfg.physics, temperature=False))
    p = build_problem(cfg)
    n = _vertices(p.mesh)
    assert p.w.ufl_shape == (3,) and p.num_dofs() == 3 * n
    assert p.fields.T_space is None and p.temperature() is None
    assert p.theta is p.material.theta0  # ϑ = ϑ0 in the stress


def _set_state(p, w, shift=0.0):
    """A smooth non-trivial state: u ~ 0.05 mm, ϑ between 37 and 60 °C."""
    H = p.cfg.thickness
    u = lambda x: np.vstack([0.02 * np.sin(x[0]) * x[2] / H, 0.01 * x[1] * x[2] / H,  # noqa
                             -(0.05 + shift) * np.exp(-x[0] ** 2 - x[1] ** 2) * x[2] / H])
    T = lambda x: p.cfg.T_core + (20.0 + 5 * shift) * np.exp(  # noqa: E731
        -(x[0] ** 2 + x[1] ** 2) / 4.0 - (H - x[2]) ** 2)
    w.sub(0).interpolate(u)
    w.sub(1).interpolate(T)
    w.x.scatter_forward()


def _residual(p, form=None):
    b = fem_petsc.assemble_vector(fem.form(p.residual if form is None else form))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    arr = b.getArray().copy()
    b.destroy()
    return arr


def _norm(a, comm=MPI.COMM_WORLD):
    return np.sqrt(comm.allreduce(float(np.dot(a, a)), op=MPI.SUM))


def _expected_terms(p):
    """Each switch's term of R_ϑ (eq. 11) at p's state, written from the spec's equations."""
    m = p.material
    u, th, u_n = p.u, p.theta, p.u_n
    s = ufl.TestFunctions(p.W)[1]
    I = ufl.Identity(3)
    F = I + ufl.grad(u)
    J, C = ufl.det(F), F.T * F
    dx, ds = p.dx, p.ds
    lmbda = m.E * m.nu / ((1 + m.nu) * (1 - 2 * m.nu))
    kappa = lmbda + 2 * m.E / (2 * (1 + m.nu)) / 3
    F_dot = (F - (I + ufl.grad(u_n))) / p.dt
    dP_dtheta = -3 * m.alpha * kappa / J * (1 - ufl.ln(J)) * ufl.inv(F).T  # from eq. 8
    N = ufl.FacetNormal(p.mesh)
    nanson = J * ufl.sqrt(ufl.dot(N, ufl.inv(C) * N))
    return {  # R(switch on) - R(switch off)
        "thermoelastic_heating": -th * ufl.inner(dP_dtheta, F_dot) * s * dx,
        "duhamel_pullback": m.k0 * ufl.dot((ufl.inv(C) - I) * ufl.grad(th), ufl.grad(s)) * dx,
        "perfusion": -J * m.rho_b * m.c_b * m.omega_b * (m.theta_art - th) * s * dx,
        "metabolism": -J * m.q_met * s * dx,
        "area_ratio": p.h * (nanson - 1) * (th - p.T_ext) * s * ds(FACETS["top_free"]),
    }


@pytest.mark.parametrize("switch", ["thermoelastic_heating", "duhamel_pullback", "perfusion",
                                    "metabolism", "area_ratio"])
def test_each_switch_removes_exactly_its_term(switch):
    """R(full) − R(switch off) equals the switch's term of eq. 11 and leaves R_u alone."""
    cfg = replace(scene("full"), physics=replace(scene("full").physics, area_ratio="nanson"))
    off = {"area_ratio": "none"}.get(switch, False)
    geo = create_geometry(block_spec_from_config(cfg))
    p_on = SkinProblem(geo, cfg)
    p_off = SkinProblem(geo, replace(cfg, physics=replace(cfg.physics, **{switch: off})))
    for p in (p_on, p_off):
        p.set_time(1.0, 0.5)
        _set_state(p, p.w)
        _set_state(p, p.w_n, shift=0.01)
    diff = _residual(p_on) - _residual(p_off)
    expected = _residual(p_on, _expected_terms(p_on)[switch])
    blocks = p_on.field_blocks()
    scale = _norm(_residual(p_on)[blocks["T"]])
    assert _norm(diff[blocks["u"]]) == 0.0, "a thermal switch changed the mechanical residual"
    # the term is not negligible at this state (so the comparison below can fail) ...
    assert _norm(expected[blocks["T"]]) > 1e-4 * scale
    # ... and the difference is that term, to round-off of the assembly (relative 1e-9)
    err = _norm(diff[blocks["T"]] - expected[blocks["T"]])
    assert err <= 1e-9 * _norm(expected[blocks["T"]]) + 1e-14 * scale


# ----------------------------------------------------------------- scenes run
@pytest.mark.parametrize("name", SCENES)
def test_scene_runs_a_few_steps(name, shared_tmp):
    t_end = 1.5
    cfg = scene(name, t_end)
    out = shared_tmp / name
    summary = run_scene(cfg, out, quiet=True)
    MPI.COMM_WORLD.barrier()
    assert summary["status"] == "completed" and summary["steps"]["steps"] == 3
    snap = summary["snapshots"][f"{t_end:g}"]
    sec = RunDirectory(out).section(t_end)
    assert float(sec["t"]) == t_end
    H, a = cfg.thickness, cfg.indenter.half_width
    top = np.isclose(sec["z"], H)
    patch = top & (sec["x"] <= a + 1e-12)
    assert patch.sum() >= 3
    # the patch carries the scene's data: ϑ (°C) and u_z
    T_patch_C = patch_temperature(cfg.indenter, t_end) - KELVIN
    assert np.allclose(sec["temperature_C"][patch], T_patch_C, atol=1e-8)
    probes = RunDirectory(out).probes()
    assert np.allclose(probes.t, [0.0, 0.5, 1.0, 1.5]) and np.all(np.isfinite(probes.values))
    if name == "rigid_conductor":
        assert summary["dofs"] == _vertices(build_problem(cfg).mesh)
        assert "u" not in sec and "cauchy_stress_norm" not in sec
        assert "max_cauchy_stress_norm" not in snap
        assert np.array_equal(sec["z_def"], sec["z"])
    else:
        uz = sec["u"][..., 2]
        assert np.allclose(uz[patch], -indenter_depth(cfg.indenter, t_end), atol=1e-10)
        assert np.all(np.isfinite(sec["cauchy_stress_norm"])) and snap["max_cauchy_stress_norm"] > 0
        assert 0 < snap["min_J"] <= 1.0 + 1e-3
        if name == "thermal_driven":  # deformation by thermal expansion only
            assert np.abs(sec["u"]).max() > 0
            assert snap["max_green_strain_norm"] < 10 * cfg.layers[0].alpha * 53.0
    if name == "mechanical_driven":
        # patch at ϑ_core: the probes stay within 1 % of the 53 K thermal load of the full
        # scene, which heats the stratum corneum probe by > 10 K in the same 1.5 s
        assert np.abs(probes.values).max() < 0.5
    else:
        assert probes.values[-1, 0] > 10.0
    # figures written by the run itself
    for png in (["probes.png"] + [f"section_t{t_end:g}.png"]):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png


def test_isothermal_mechanics_scene_runs(shared_tmp):
    cfg = scene("full", 1.0)
    cfg = replace(cfg, physics=replace(cfg.physics, temperature=False))
    out = shared_tmp / "iso"
    summary = run_scene(cfg, out, quiet=True)
    MPI.COMM_WORLD.barrier()
    assert summary["status"] == "completed"
    snap = summary["snapshots"]["1"]
    assert snap["max_cauchy_stress_norm"] > 0 and "max_temperature_C" not in snap
    sec = RunDirectory(out).section(1.0)
    assert "temperature_C" not in sec and "green_strain_norm" in sec
    assert not (out / "probes.png").exists()
    assert (out / "section_t1.png").is_file()


def _probe_curves(path):
    p = RunDirectory(path).probes()
    return np.column_stack([p.t, p.values])


def test_rigid_conductor_agrees_with_thermally_driven(shared_tmp):
    """Without indentation, mechanics enters the heat equation only through thermal
    expansion: C⁻¹ − I ≈ −2E, J − 1 and H_e are all of relative size ~α Δϑ.  With
    Δϑ ≤ ΔΘ = T_press − T_core = 53 K, the temperature change they cause is of order
    α ΔΘ · ΔΘ = 0.28 K; we allow 2 α ΔΘ² = 0.56 K (about 1 % of the thermal load) at
    every probe over 0-5 s.  That the difference is the coupling and not a mismatch of
    the scalar and the mixed discretisation is checked by its scaling: with α / 10 it
    must shrink at least five-fold (it is linear in α for small α)."""
    t_end = 5.0
    rigid = scene("rigid_conductor", t_end)
    thermal = scene("thermal_driven", t_end)
    alpha = thermal.layers[0].alpha
    assert all(l.alpha == alpha for l in thermal.layers)
    dTheta = thermal.indenter.T_press - thermal.T_core
    tol = 2 * alpha * dTheta ** 2
    run_scene(rigid, shared_tmp / "rigid", quiet=True)
    run_scene(thermal, shared_tmp / "thermal", quiet=True)
    weak = replace(thermal, layers=tuple(replace(l, alpha=alpha / 10) for l in thermal.layers))
    run_scene(weak, shared_tmp / "weak", quiet=True)
    MPI.COMM_WORLD.barrier()
    r, t, w = (_probe_curves(shared_tmp / k) for k in ("rigid", "thermal", "weak"))
    assert np.array_equal(r[:, 0], t[:, 0]) and len(r) == 11
    d = np.abs(t[:, 1:] - r[:, 1:]).max(axis=0)
    d_weak = np.abs(w[:, 1:] - r[:, 1:]).max(axis=0)
    assert np.all(d <= tol), f"max |Δϑ| per probe {d} K exceeds {tol:.3g} K"
    assert d.max() > 0 and d_weak.max() <= 0.2 * d.max(), (d, d_weak)
    # the heating itself is far above the tolerance (the comparison is not vacuous)
    assert np.abs(r[:, 1:3]).max() > 10 * tol


# --------------------------------------------------------- sections and plots
@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_section_sampler_is_exact_for_p1_and_cell_fields(cell_type):
    from skin_fenicsx.output.sections import SectionSampler

    cfg = coarse(load_config(CONFIGS / "full.yaml"), cell_type=cell_type)
    geo = create_geometry(block_spec_from_config(cfg))
    mesh = geo.mesh
    s = SectionSampler(mesh)
    X, Z = s.X, s.Z
    assert X.min() == 0 and X.max() == pytest.approx(cfg.mesh.length)
    assert Z.min() == pytest.approx(0.0, abs=1e-12) and Z.max() == pytest.approx(cfg.thickness)
    assert s.vertex_z.sum() == sum(l.cells for l in cfg.layers) + 1
    if cell_type == "hexahedron":
        assert s.vertex_x.sum() == cfg.mesh.patch_cells + cfg.mesh.outer_cells + 1
    V = compat.function_space(mesh, compat.lagrange_element(compat.cell_name(mesh), 1))
    f = fem.Function(V)
    f.interpolate(lambda x: 1.0 + 2.0 * x[0] - 0.5 * x[1] + 3.0 * x[2])
    f.x.scatter_forward()
    assert np.allclose(s.evaluate(f)[:, 0].reshape(X.shape), 1 + 2 * X + 3 * Z, atol=1e-11)
    if cell_type == "hexahedron":  # DG0 of x: the cell-centre x, seen at the midlines
        V0 = compat.function_space(
            mesh, compat.lagrange_element(compat.cell_name(mesh), 0, family="DG"))
        g = fem.Function(V0)
        g.interpolate(lambda x: x[0])
        g.x.scatter_forward()
        vals = s.evaluate(g)[:, 0].reshape(X.shape)
        mid = np.ix_(~s.vertex_z, ~s.vertex_x)
        assert np.allclose(vals[mid], X[mid], atol=1e-11)


def test_plot_failure_does_not_lose_the_run(shared_tmp, monkeypatch, capsys):
    import skin_fenicsx.output.plots as plots

    def broken(run_dir):
        raise RuntimeError("no display")

    monkeypatch.setattr(plots, "plot_run", broken)
    out = shared_tmp / "noplot"
    summary = run_scene(scene("rigid_conductor", 0.5), out, quiet=True)
    MPI.COMM_WORLD.barrier()
    assert summary["status"] == "completed"
    assert (out / "summary.json").is_file() and (out / "probes.csv").is_file()
    assert (out / "section_t0.5.npz").is_file() and not list(out.glob("*.png"))
    if MPI.COMM_WORLD.rank == 0:
        assert "figures failed" in capsys.readouterr().out


@pytest.mark.serial
def test_plot_command_redraws_the_figures(tmp_path):
    out = tmp_path / "run"
    run_scene(scene("full", 1.0), out, quiet=True)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["probes.png", "section_t1.png"]
    for p in out.glob("*.png"):
        p.unlink()
    proc = subprocess.run([sys.executable, "-m", "skin_fenicsx", "plot", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    for name in pngs:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run([sys.executable, "-m", "skin_fenicsx", "plot", str(tmp_path / "x")],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "not a run directory" in bad.stderr
