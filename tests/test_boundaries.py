"""The boundary seam (skin_fenicsx.model.boundaries): a boundary defined here only, a
prescribed heat flux, against the closed-form steady profile; and the built-in boundaries
(the contact's lift, where Newton cooling acts, the sensitivities' accessor)."""

from __future__ import annotations

from dataclasses import replace

import dolfinx.fem.petsc as fem_petsc
import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from conftest import CONFIGS, coarse
from skin_fenicsx.config import load_config
from skin_fenicsx.model.boundaries import Boundary, boundaries_from_config
from skin_fenicsx.model.geometry import block_spec_from_config, create_geometry
from skin_fenicsx.model.problem import SkinProblem
from skin_fenicsx.model.weakform import coupled_residual
from skin_fenicsx.solve.newton import NewtonSolver


class PrescribedFlux(Boundary):
    """A heat flux q (N/(mm s)) into the block through the named top facets: the outward
    referential flux data −q in the heat residual.  Defined in this test only: the seam
    needs no change of the package for it."""

    name = "flux"

    def __init__(self, q: float, facets=("patch",)):
        super().__init__()
        self.q_value, self.facets = q, tuple(facets)

    def residual(self, ctx):
        self.q = fem.Constant(ctx.mesh, PETSc.ScalarType(self.q_value))
        return -self.q * ctx.s * ctx.measure(self.facets)

    def holds_top(self):
        return self.facets

    def constants(self):
        return {"test.q": self.q}


def _heat_slab():
    """The rigid conductor on the coarse mesh: conduction only (no perfusion, metabolism,
    cooling), nothing on the top, ϑ_core on the bottom, a direct linear solver."""
    cfg = coarse(load_config(CONFIGS / "rigid_conductor.yaml"))
    return replace(cfg, physics=replace(cfg.physics, perfusion=False, metabolism=False),
                   boundary=replace(cfg.boundary, top="none", cooling=False),
                   solver=replace(cfg.solver, linear="mumps", atol_T=1e-13))


def _steady(problem, steps=3, dt=1e12):
    """Backward Euler steps of ``dt`` (each divides the distance to the steady state by
    about dt/(c_F H²/k) ~ 1e9)."""
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), problem.cfg.solver)
    t = 0.0
    for _ in range(steps):
        t += dt
        problem.set_time(t, dt)
        problem.predict(dt, None)
        result = newton.solve()
        assert result.converged, f"Newton did not converge: {result}"
        problem.commit()


def _slab_profile(cfg, q, z):
    """ϑ(z) = ϑ_core + q ∫_0^z dζ/k0(ζ): the steady 1-D profile of the layered slab with
    q in at the top (z = H) and ϑ_core at the bottom (z = 0)."""
    bottoms = cfg.thickness - np.cumsum([layer.thickness for layer in cfg.layers])
    out = np.full_like(z, cfg.T_core)
    for layer, z0 in zip(cfg.layers, bottoms):
        out += q * np.clip(z - z0, 0.0, layer.thickness) / layer.k0
    return out


def test_a_flux_boundary_of_a_test_module_gives_the_closed_form_profile():
    """q in through the whole top (patch and free part): the steady nodal ϑ is the layered
    1-D profile ϑ_core + q ∫ dz/k0 to round-off (it lies in the Q1 space)."""
    cfg, q = _heat_slab(), 0.05
    geo = create_geometry(block_spec_from_config(cfg))
    flux = PrescribedFlux(q, facets=("patch", "top_free"))
    p = SkinProblem(geo, cfg, boundaries=boundaries_from_config(cfg, geo.mesh) + [flux])
    assert p.boundary("flux") is flux and p.parameter_constant("test.q") is flux.q
    _steady(p)
    T = p.temperature()
    z = T.function_space.tabulate_dof_coordinates()[:, 2]
    exact = _slab_profile(cfg, q, z)
    rise = MPI.COMM_WORLD.allreduce(float(np.max(exact - cfg.T_core)), op=MPI.MAX)
    assert rise > 1.0  # a profile of more than a kelvin: the check below can fail
    err = MPI.COMM_WORLD.allreduce(float(np.max(np.abs(T.x.array - exact))), op=MPI.MAX)
    assert err < 1e-10 * rise


def test_a_flux_on_the_patch_only_leaves_through_the_bottom():
    """q on the patch alone: in the steady state the heat through the bottom data is
    q a² (a the patch half width), not q over the whole top."""
    cfg, q = _heat_slab(), 0.05
    geo = create_geometry(block_spec_from_config(cfg))
    p = SkinProblem(geo, cfg, boundaries=boundaries_from_config(cfg, geo.mesh)
                    + [PrescribedFlux(q)])
    _steady(p)
    b = fem_petsc.assemble_vector(fem.form(p.residual))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    bottom = p.boundary("bottom").bcs
    idx, n_owned = bottom[0].dof_indices()
    out = -MPI.COMM_WORLD.allreduce(float(np.sum(b.array_r[idx[:n_owned]])), op=MPI.SUM)
    a = cfg.indenter.half_width
    assert out == pytest.approx(q * a * a, rel=1e-9)
    # not the 1-D profile: the top under the patch is warmer than the rest of the top
    T = p.temperature()
    z = T.function_space.tabulate_dof_coordinates()[:, 2]
    top = T.x.array[np.isclose(z, cfg.thickness)]
    hi = MPI.COMM_WORLD.allreduce(float(top.max(initial=-np.inf)), op=MPI.MAX)
    lo = MPI.COMM_WORLD.allreduce(float(top.min(initial=np.inf)), op=MPI.MIN)
    assert hi - lo > 0.1 * (hi - cfg.T_core)


def test_a_boundary_with_fields_of_its_own_is_refused_by_name():
    class Body(Boundary):
        name = "body"

        def fields(self):
            return (("T_body", None),)

    cfg = _heat_slab()
    geo = create_geometry(block_spec_from_config(cfg))
    with pytest.raises(NotImplementedError, match="body"):
        SkinProblem(geo, cfg, boundaries=[Body()])


# ---------------------------------------------------------------- the contact
def _rigid(**changes):
    cfg = coarse(load_config(CONFIGS / "rigid_conductor.yaml"))
    return replace(cfg, indenter=replace(cfg.indenter, **changes))


def test_lift_at_release_removes_the_contact_temperature_data():
    cfg = _rigid(release="lift")
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    contact, bottom = p.boundary("contact"), p.boundary("bottom")
    held = p.bcs
    in_list = lambda bcs: [any(bc is b for b in p.bcs) for bc in bcs]  # noqa: E731
    t_press = cfg.indenter.t_press
    p.set_time(t_press, 0.5)
    assert contact.T_bcs and all(in_list(contact.T_bcs)) and all(in_list(bottom.bcs))
    assert float(p.T_patch.value) == cfg.indenter.T_press
    p.set_time(t_press + 0.5, 0.5)
    assert p.bcs is held, "the solver's list is edited in place"
    assert not any(in_list(contact.T_bcs)) and all(in_list(bottom.bcs))
    assert p.data_derivatives("indenter.T_press") == []
    # hold keeps them through stage II, at T_release
    cfg = _rigid(release="hold")
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    p.set_time(t_press + 0.5, 0.5)
    assert all(in_list(p.boundary("contact").T_bcs))
    assert float(p.T_patch.value) == cfg.indenter.T_release


@pytest.mark.parametrize("top, release, cooled", [
    ("patch", "hold", ("top_free",)), ("whole", "hold", ()),
    ("none", "hold", ("patch", "top_free")), ("patch", "lift", ("patch", "top_free"))])
def test_cooling_acts_on_the_top_face_outside_the_indenter_data(top, release, cooled):
    cfg = _rigid(release=release)
    cfg = replace(cfg, boundary=replace(cfg.boundary, top=top))
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    ds = p.cooling_measure()
    assert p.boundary("cooling").facet_names == cooled
    if not cooled:
        assert ds is None
        return
    L, W, a = cfg.mesh.length, cfg.mesh.width, cfg.indenter.half_width
    area = {"patch": a * a, "top_free": L * W - a * a}
    one = fem.Constant(p.mesh, PETSc.ScalarType(1.0))
    got = MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(one * ds)), op=MPI.SUM)
    assert got == pytest.approx(sum(area[n] for n in cooled), rel=1e-12)


def test_no_cooling_boundary_without_the_switch():
    cfg = _rigid()
    cfg = replace(cfg, boundary=replace(cfg.boundary, cooling=False))
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    assert p.boundary("cooling") is None and p.cooling_measure() is None and p.h is None


def _vector(form):
    b = fem_petsc.assemble_vector(fem.form(form))
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    out = b.array.copy()
    b.destroy()
    return out


def test_the_cooling_boundary_adds_the_term_coupled_residual_would():
    """The scene's residual (cooling as a boundary) equals coupled_residual with the
    cooling measure passed in (the manufactured-solution path), with the Nanson ratio."""
    cfg = coarse(load_config(CONFIGS / "demo.yaml"))
    cfg = replace(cfg, physics=replace(cfg.physics, area_ratio="nanson"))
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    p.set_time(1.0, 0.5)
    rng = np.random.default_rng(1 + MPI.COMM_WORLD.rank)
    p.w.x.array[:] += 1e-4 * rng.standard_normal(len(p.w.x.array))  # no cell inverts
    p.w.x.scatter_forward()
    v, s = ufl.TestFunctions(p.W)
    geo = p.geometry
    direct, _ = coupled_residual(
        u=p.u, theta=p.theta, u_n=p.u_n, theta_n=p.theta_n, v=v, s=s, mat=p.material,
        dt=p.rate, dx=p.dx, ds_cool=p.cooling_measure(), h=p.h, theta_ext=p.T_ext,
        sw=p.switches, layer_tags={n: geo.layer_tag(n) for n in geo.layer_names})
    without, _ = coupled_residual(
        u=p.u, theta=p.theta, u_n=p.u_n, theta_n=p.theta_n, v=v, s=s, mat=p.material,
        dt=p.rate, dx=p.dx, sw=p.switches,
        layer_tags={n: geo.layer_tag(n) for n in geo.layer_names})
    T = p.field_blocks()["T"]
    R, R_direct, R_without = (_vector(f)[T] for f in (p.residual, direct, without))
    norm = lambda a: np.sqrt(MPI.COMM_WORLD.allreduce(float(a @ a), op=MPI.SUM))  # noqa
    cooling = norm(R_direct - R_without)
    assert cooling > 1e-9 * norm(R)  # the term is far above the round-off of R ...
    assert norm(R - R_direct) <= 1e-14 * norm(R)  # ... and the two paths agree to it


def test_the_sensitivity_accessor_returns_the_contact_and_depth_data():
    cfg = coarse(load_config(CONFIGS / "demo.yaml"))
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    contact, ind = p.boundary("contact"), cfg.indenter
    p.set_time(10.0, 0.5)
    T_data = p.data_derivatives("indenter.T_press")
    assert [bc for bc, _ in T_data] == contact.T_bcs and len(contact.T_bcs) == 1
    assert [g for _, g in T_data] == [1.0]
    depth = p.data_derivatives("indenter.depth")
    assert [bc for bc, _ in depth] == contact.uz_bcs
    assert depth[0][1] == pytest.approx(-10.0 / ind.t_press)
    assert float(contact.u_z.value) == pytest.approx(ind.depth * depth[0][1])
    assert p.data_derivatives("dermis.E") == [] and p.data_derivatives("surface.h") == []
    p.set_time(30.0, 0.5)  # stage II: ϑ = T_release does not depend on T_press
    assert [g for _, g in p.data_derivatives("indenter.T_press")] == [0.0]
    t = 30.0
    ramp = (ind.t_release - t) / (ind.t_release - ind.t_press)
    assert p.data_derivatives("indenter.depth")[0][1] == pytest.approx(-ramp)
    # the punch's reaction dofs are the contact's u_z dofs
    idx, n_owned = contact.uz_bcs[0].dof_indices()
    assert np.array_equal(contact.force_dofs(), np.unique(idx[:n_owned]))
    assert p.punch_force() is not None


def test_the_scene_boundaries_facets_and_data():
    """The composed list of the demo: bottom (u = 0, ϑ_core), sides, contact, cooling;
    the Dirichlet data sit on the facets named."""
    cfg = coarse(load_config(CONFIGS / "demo.yaml"))
    p = SkinProblem(create_geometry(block_spec_from_config(cfg)), cfg)
    assert [b.name for b in p.boundaries] == ["bottom", "sides", "contact", "cooling"]
    assert len(p.boundary("bottom").bcs) == 4  # u_x, u_y, u_z, ϑ
    assert len(p.boundary("sides").bcs) == 2 + 4  # symmetry planes, confined sides
    assert sum(len(b.bcs) for b in p.boundaries) == len(p.bcs)
    assert float(p.boundary("bottom").T_bottom.value) == cfg.T_core
    # the contact's data: the nodes of the patch, (patch_cells + 1)² of them
    (bc,) = p.boundary("contact").T_bcs
    n = MPI.COMM_WORLD.allreduce(int(bc.dof_indices()[1]), op=MPI.SUM)
    assert n == (cfg.mesh.patch_cells + 1) ** 2


# ---------------------------------------------------------- the sensitivities
def _shifted(data, name, delta):
    """``data`` with the indenter parameter ``name`` moved: T_press by ``delta`` K, depth
    by the factor 1 + ``delta``."""
    from copy import deepcopy

    out = deepcopy(data)
    out.pop("sensitivity")
    key = name.split(".")[1]
    ind = out.setdefault("indenter", {})
    ind[key] = ind[key] + delta if key == "T_press" else ind[key] * (1 + delta)
    return out


@pytest.mark.parametrize("case", ["coupled", "lift"])
def test_the_contact_data_sensitivities_equal_central_differences(shared_tmp, case):
    """indenter.T_press (K per K) and indenter.depth (p ∂/∂p) through the contact's
    data_derivative: the coupled demo in stage I; heat only with the contact lifted at
    t_press = 0.5 s before the end (the data gone, the history carries the sensitivity)."""
    from test_sensitivity import _read, _run, _scene

    from skin_fenicsx.app.scene import run_scene
    from skin_fenicsx.config import config_from_dict

    if case == "coupled":
        params = ["indenter.T_press", "indenter.depth"]
        data = _scene(params=params)
    else:
        params = ["indenter.T_press"]
        data = _scene(params=params, physics={"mechanics": False},
                      indenter={"release": "lift", "t_press": 0.5})
    run_scene(config_from_dict(data), shared_tmp / "s", quiet=True)
    deltas = {"indenter.T_press": 1e-2, "indenter.depth": 1e-3}
    probes = lambda d, out: np.asarray(_run(d, out)[:4], dtype=float)  # noqa: E731
    fd = {n: (probes(_shifted(data, n, deltas[n]), shared_tmp / f"{n}+")
              - probes(_shifted(data, n, -deltas[n]), shared_tmp / f"{n}-")) / (2 * deltas[n])
          for n in params}
    if MPI.COMM_WORLD.rank != 0:
        return
    head, rows = _read(shared_tmp / "s" / "sensitivity.csv")
    labels = ["stratum_corneum", "viable_epidermis", "dermis", "subcutaneous_fat"]
    for name in params:
        got = np.array([rows[-1, head.index(f"{lab}:{name}")] for lab in labels])
        scale = np.abs(fd[name]).max()
        assert scale > 1e-3, (name, fd[name])
        assert np.all(np.abs(got - fd[name]) <= 1e-4 * scale), (name, got, fd[name])
