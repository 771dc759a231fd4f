"""Mesh, materials, residual and a few steps of the demo scene."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from dolfinx import fem
import dolfinx.fem.petsc as fem_petsc
from mpi4py import MPI

from conftest import shortened
from skin_fenicsx import compat
from skin_fenicsx.model.geometry import FACETS, block_spec_from_config, create_geometry
from skin_fenicsx.model.problem import SkinProblem
from skin_fenicsx.output.rundir import RunDirectory


def _integral(form, comm=MPI.COMM_WORLD):
    return comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


@pytest.mark.parametrize("cell_type", ["hexahedron", "tetrahedron"])
def test_layer_volumes_and_face_areas(demo_config, cell_type):
    cfg = replace(demo_config, mesh=replace(demo_config.mesh, cell_type=cell_type))
    geo = create_geometry(block_spec_from_config(cfg))
    one = fem.Constant(geo.mesh, 1.0)
    L, W, H, a = cfg.mesh.length, cfg.mesh.width, cfg.thickness, cfg.indenter.half_width
    dx, ds = geo.dx(1), geo.ds(1)
    for i, layer in enumerate(cfg.layers, start=1):
        assert _integral(one * dx(i)) == pytest.approx(L * W * layer.thickness, rel=1e-10)
    expected = {"bottom": L * W, "lateral_x": W * H, "lateral_y": L * H,
                "symmetry_x": W * H, "symmetry_y": L * H, "patch": a * a,
                "top_free": L * W - a * a}
    for name, area in expected.items():
        assert _integral(one * ds(FACETS[name])) == pytest.approx(area, rel=1e-10), name
    counts = geo.cells_per_layer()
    assert sum(counts.values()) == geo.num_cells()
    if cell_type == "hexahedron":
        n_plane = (cfg.mesh.patch_cells + cfg.mesh.outer_cells) ** 2
        for layer in cfg.layers:
            assert counts[layer.name] == n_plane * layer.cells


def test_materials_land_on_their_layers(demo_config):
    cfg = demo_config
    problem = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    mesh = problem.mesh
    n = mesh.topology.index_map(3).size_local
    # cell midpoints from the geometry: mean of cell vertex coordinates
    x = mesh.geometry.x
    conn = compat.adjacency_array(mesh.geometry.dofmap)
    z_mid = x[conn[:n], 2].mean(axis=1)
    depth = cfg.thickness - z_mid
    bounds = np.cumsum([0.0] + [l.thickness for l in cfg.layers])
    layer_of_cell = np.searchsorted(bounds, depth) - 1
    for key in ("E", "nu", "k0", "rho", "c", "omega_b", "q_met"):
        expected = np.array([getattr(cfg.layers[i], key) for i in layer_of_cell])
        assert np.allclose(problem.material_fields[key].x.array[:n], expected, rtol=0, atol=0), key


def test_residual_vanishes_at_reference_state(demo_config):
    """No sources, no cooling, patch at ϑ_core and not moving: the initial state solves."""
    cfg = demo_config
    cfg = replace(cfg, physics=replace(cfg.physics, perfusion=False, metabolism=False),
                  boundary=replace(cfg.boundary, cooling=False),
                  indenter=replace(cfg.indenter, depth=0.0, T_press=cfg.T_core))
    problem = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    problem.set_time(0.5, 0.5)
    b = fem_petsc.assemble_vector(fem.form(problem.residual))
    b.ghostUpdate(addv=1, mode=1)  # ADD, REVERSE
    # Entries scale like λ_SC h² ≈ 16200 N/mm² x 0.25 mm² = 4e3 N: 1e-10 is round-off.
    assert b.norm() < 1e-10
    # and it does not vanish when the sources are on (the test can fail)
    cfg2 = replace(cfg, physics=replace(cfg.physics, metabolism=True))
    p2 = SkinProblem(create_geometry(block_spec_from_config(cfg2)), cfg2)
    b2 = fem_petsc.assemble_vector(fem.form(p2.residual))
    b2.ghostUpdate(addv=1, mode=1)
    assert b2.norm() > 1e-6


def test_demo_steps_give_finite_fields_and_probe_csv(demo_config, shared_tmp):
    from skin_fenicsx.app.scene import run_scene

    cfg = shortened(demo_config, 1.5)
    out = shared_tmp / "run"
    summary = run_scene(cfg, out, quiet=True)
    assert summary["status"] == "completed"
    assert summary["steps"]["steps"] == 3
    MPI.COMM_WORLD.barrier()
    run = RunDirectory(out)
    head = (out / "probes.csv").read_text().splitlines()[0].split(",")
    assert head == ["t_s", *(f"dT_{layer.name}_K" for layer in cfg.layers)]
    probes = run.probes()
    assert probes.labels == tuple(layer.name for layer in cfg.layers)
    data = np.column_stack([probes.t, probes.values])
    assert np.allclose(data[:, 0], [0.0, 0.5, 1.0, 1.5])
    assert np.all(np.isfinite(data))
    assert np.all(np.abs(data[0, 1:]) < 1e-10)
    # the 90 °C patch heats the stratum corneum at once, deeper layers less
    assert data[-1, 1] > 10.0
    assert data[-1, 1] > data[-1, 2] > data[-1, 3] >= data[-1, 4] - 1e-9
    snap = run.snapshot(1.5)
    assert np.isfinite(snap["max_cauchy_stress_norm"]) and snap["max_cauchy_stress_norm"] > 0
    assert 0 < snap["min_J"] < 1
    for field in ("cauchy_stress_norm", "green_strain_norm"):  # per layer, and overall
        per_layer = [snap[f"max_{field}_{layer.name}"] for layer in cfg.layers]
        assert max(per_layer) == snap[f"max_{field}"] and min(per_layer) > 0
    assert 36.0 < snap["max_temperature_C"] <= 90.0 + 1e-6
    assert (out / "fields.xdmf").is_file() and (out / "fields.h5").is_file()


@pytest.mark.serial
def test_cli_missing_config_is_a_clear_error(tmp_path):
    missing = tmp_path / "nope.yaml"
    proc = subprocess.run([sys.executable, "-m", "skin_fenicsx", "run", str(missing)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert str(missing) in proc.stderr and "does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "results").exists()


def test_mesh_file_round_trip(demo_config, shared_tmp):
    """A mesh written by the builder reads back with the same layers and faces."""
    spec = block_spec_from_config(demo_config)
    path = shared_tmp / "block.msh"
    built = create_geometry(spec, write_to=path)
    MPI.COMM_WORLD.barrier()
    read = create_geometry(spec, mesh_file=path)
    assert read.num_cells() == built.num_cells()
    assert read.cells_per_layer() == built.cells_per_layer()
    one = fem.Constant(read.mesh, 1.0)
    ds = read.ds(1)
    assert _integral(one * ds(FACETS["patch"])) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
def test_collapsed_sub_spaces_carry_the_same_fields(cell):
    """compat.collapse builds the sub-spaces cell by cell (dolfinx 0.5.2's own collapse is
    minutes at 2.4 million dofs): its maps must carry a field of the mixed space onto the
    same field of the sub-space as dolfinx's collapse does."""
    from dolfinx import fem, mesh as dmesh
    from mpi4py import MPI

    from skin_fenicsx import compat

    comm = MPI.COMM_WORLD
    msh = dmesh.create_box(comm, [[0, 0, 0], [1, 2, 3]], [3, 4, 5],
                           getattr(dmesh.CellType, cell))
    name = compat.cell_name(msh)
    W = compat.function_space(msh, compat.mixed_element(
        [compat.lagrange_element(name, 1, shape=(3,)), compat.lagrange_element(name, 1)]))
    w = fem.Function(W)
    w.x.array[:] = np.random.default_rng(comm.rank).random(len(w.x.array))
    w.x.scatter_forward()
    for i in (0, 1):
        assert compat._collapse_by_cells(W, i) is not None  # the fast path applies
        V, wmap = compat.collapse(W, i)
        V_ref, wmap_ref = W.sub(i).collapse()
        x = V.tabulate_dof_coordinates()
        x_ref = V_ref.tabulate_dof_coordinates()
        bs = V.dofmap.index_map_bs
        ours = {(tuple(np.round(x[d // bs], 9)), d % bs): w.x.array[wmap[d]]
                for d in range(len(wmap))}
        theirs = {(tuple(np.round(x_ref[d // bs], 9)), d % bs): w.x.array[wmap_ref[d]]
                  for d in range(len(wmap_ref))}
        assert ours == theirs
        assert compat.collapse(W, i)[0] is V  # computed once
        own = V.dofmap.index_map.size_local * bs
        assert own == V_ref.dofmap.index_map.size_local * bs
