"""Every linear solver stack gives the same answer as MUMPS (no timings asserted).

Two time steps of a coarse demo-like scene are solved with each stack; the final
displacement and temperature must agree with those of the fresh-LU MUMPS stack to
``REL_U`` (relative to the largest displacement) and ``ABS_T`` kelvin.  The Newton test
(per field, relative 1e-8) is the same for all stacks, so the solutions may differ only
at the level of that tolerance.  Runs serially and under mpirun.
"""

from dataclasses import replace

import numpy as np
import pytest
from mpi4py import MPI

from conftest import shortened
from skin_fenicsx.config import ConfigError, config_from_dict
from skin_fenicsx.app.scene import build_problem
from skin_fenicsx.output.observers import StepRecorder
from skin_fenicsx.solve.newton import NewtonSolver
from skin_fenicsx.solve.stepping import TimeStepper

REL_U = 1e-6  # max |u - u_mumps| / max |u_mumps|
ABS_T = 1e-6  # K, max |ϑ - ϑ_mumps|

#: name -> changes of the `solver:` section
STACKS = {
    "mumps-metis": dict(reuse=False, mumps_ordering="metis"),
    "mumps-pord": dict(reuse=False, mumps_ordering="pord"),
    "mumps-reuse": dict(reuse=True),
    "mumps-reuse-loose": dict(reuse=True, ksp_rtol=1e-6),
    "mumps-reuse-ew": dict(reuse=True, ew=True),
    "mumps-reuse-blr": dict(reuse=True, mumps_blr=1e-6),
    "mumps-reuse-ooc": dict(reuse=True, mumps_ooc=True),
    "mumps-modified-newton": dict(reuse=True, lag_jacobian=True),
    "mumps-reuse-its-rule": dict(reuse=True, refresh="its", refresh_its=10),
    "fieldsplit-direct": dict(linear="fieldsplit", blocks="direct", reuse=False),
    "fieldsplit-direct-reuse": dict(linear="fieldsplit", blocks="direct", reuse=True),
}


def _solve(cfg):
    """Two steps of ``cfg``; returns (u, ϑ) gathered on all ranks and the Newton totals."""
    problem = build_problem(cfg, MPI.COMM_WORLD)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver)
    totals = dict(newton=0, setups=0, linear=0, solves=0)

    real_solve = newton.solve

    def solve():
        res = real_solve()
        totals["solves"] += 1
        totals["newton"] += res.iterations
        totals["setups"] += res.pc_setups
        totals["linear"] += res.linear_iterations
        return res

    newton.solve = solve
    stepper = TimeStepper(problem, newton, cfg.time, check_J=True,
                          quadrature_degree=cfg.solver.quadrature_degree)
    stepper.run(0.0, cfg.time.dt_initial)
    out = []
    for f in (problem.displacement(), problem.temperature()):
        if f is None:  # a scene without this field
            out.append(None)
            continue
        n = f.function_space.dofmap.index_map.size_local * f.function_space.dofmap.index_map_bs
        x = f.function_space.tabulate_dof_coordinates()
        bs = f.function_space.dofmap.index_map_bs
        # rounded: dof coordinates carry partition-dependent round-off
        coords = np.round(np.repeat(x[: n // bs], bs, axis=0), 9)
        comp = np.tile(np.arange(bs), n // bs)
        local = np.column_stack([coords, comp, f.x.array[:n]])
        allv = np.vstack(MPI.COMM_WORLD.allgather(local))
        order = np.lexsort((allv[:, 3], allv[:, 2], allv[:, 1], allv[:, 0]))
        out.append(allv[order, 4])
    newton.destroy()
    return out[0], out[1], totals


def _with_solver(cfg, **changes):
    return replace(cfg, solver=replace(cfg.solver, **changes))


@pytest.fixture(scope="module")
def coarse():
    from skin_fenicsx.config import load_config
    from conftest import CONFIGS

    cfg = shortened(load_config(CONFIGS / "demo.yaml"), 1.0)
    cfg = _with_solver(cfg, linear="mumps", reuse=False, lag_jacobian=False, ew=False,
                       mumps_ordering="auto", mumps_blr=0.0)  # the reference: fresh LU
    return cfg, _solve(cfg)


@pytest.mark.parametrize("name", sorted(STACKS))
def test_stack_matches_mumps(coarse, name):
    cfg, (u_ref, T_ref, ref_totals) = coarse
    u, T, totals = _solve(_with_solver(cfg, **STACKS[name]))
    assert np.max(np.abs(u - u_ref)) <= REL_U * np.max(np.abs(u_ref)), name
    assert np.max(np.abs(T - T_ref)) <= ABS_T, name
    if STACKS[name].get("reuse"):
        # the factorisation is kept: fewer set-ups than Newton iterations
        assert totals["setups"] < totals["newton"], totals


def test_fieldsplit_matches_mumps_where_amg_converges(coarse):
    """GAMG/hypre fieldsplit against MUMPS on the demo block with one stiffness.

    With the real layers (E from 1998 to 0.0102 N/mm², a 0.02 mm stiff skin on soft
    fat) GAMG does not converge on the displacement block (see docs/performance.md),
    so the stack is checked where AMG applies: uniform E = 10.2 N/mm².
    """
    cfg, _ = coarse
    cfg = replace(cfg, layers=tuple(replace(layer, E=10.2) for layer in cfg.layers))
    u_ref, T_ref, _ = _solve(cfg)
    u, T, totals = _solve(_with_solver(cfg, linear="fieldsplit", blocks="amg", reuse=False,
                                       ksp_rtol=1e-6))
    assert totals["linear"] > totals["newton"]  # a Krylov method really ran
    assert np.max(np.abs(u - u_ref)) <= REL_U * np.max(np.abs(u_ref))
    assert np.max(np.abs(T - T_ref)) <= ABS_T


@pytest.mark.parametrize("field", ["T", "u"])
def test_one_field_scenes_keep_the_krylov_method_around_amg(coarse, field):
    """A scene with one field puts its AMG on the whole matrix: the outer Krylov method
    must keep running around it (one V-cycle per Newton step instead would need many
    more Newton iterations than the exact solve, or not reach the tolerance)."""
    cfg, _ = coarse
    physics = dict(mechanics=False) if field == "T" else dict(temperature=False)
    cfg = replace(cfg, physics=replace(cfg.physics, **physics),
                  layers=tuple(replace(layer, E=10.2) for layer in cfg.layers))
    u_ref, T_ref, ref = _solve(cfg)
    u, T, totals = _solve(_with_solver(cfg, linear="fieldsplit", blocks="amg", reuse=False,
                                       ksp_rtol=1e-6))
    assert totals["linear"] > totals["newton"]  # a Krylov method really ran
    assert totals["newton"] <= ref["newton"] + 2, (totals, ref)
    if field == "T":
        assert np.max(np.abs(T - T_ref)) <= ABS_T
    else:
        assert np.max(np.abs(u - u_ref)) <= REL_U * np.max(np.abs(u_ref))


def _block_factors(newton):
    """The MUMPS factor matrices of the fieldsplit blocks of ``newton``'s KSP."""
    pc = newton.snes.getKSP().getPC()
    return [sub.getPC().getFactorMatrix() for sub in pc.getFieldSplitSubKSP()]


def test_fieldsplit_direct_keeps_its_block_factors(coarse):
    """With reuse, the block factors survive Newton iterations and time steps.

    Nothing may touch the preconditioning matrix between refreshes (a diagonal scaling
    of the system in place did, and refactorised both blocks at every linear solve);
    the factor matrices' PETSc states must not change over four steps, while GMRES
    needs more iterations on the aging factors than on fresh ones.
    """
    cfg, _ = coarse
    cfg = _with_solver(cfg, linear="fieldsplit", blocks="direct", reuse=True,
                       refresh="its", refresh_its=1000)
    problem = build_problem(cfg, MPI.COMM_WORLD)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver)
    stepper = TimeStepper(problem, newton, cfg.time, check_J=True)
    recorder = StepRecorder()
    records = recorder.records
    stepper.run(0.0, cfg.time.dt_initial, observers=[recorder])
    assert len(records) >= 2
    factors = _block_factors(newton)
    assert len(factors) == 2
    states = [F.stateGet() for F in factors]
    problem.set_time(records[-1].t + cfg.time.dt_max, cfg.time.dt_max)
    res = newton.solve()
    assert res.converged and res.pc_setups == 0
    assert [F.stateGet() for F in _block_factors(newton)] == states
    # the first step's solves ran on fresh factors, the last on the oldest ones
    assert res.linear_iterations / res.iterations > records[0].linear / records[0].newton
    newton.destroy()


def test_cost_rule_refreshes_and_bounds_the_cost(coarse):
    """The cost rule rebuilds the kept factors now and then, but not at every solve."""
    cfg, _ = coarse
    cfg = _with_solver(cfg, reuse=True, refresh="cost")
    cfg = replace(cfg, time=replace(cfg.time, t_end=4.0))
    _, _, totals = _solve(cfg)
    assert 1 < totals["setups"] < totals["newton"] / 2, totals


def test_auto_picks_the_block_stack_for_coupled_scenes():
    from skin_fenicsx.config import MG_CROSSOVER_DOFS

    small = {"mesh": {"patch_cells": 2, "outer_cells": 7, "outer_progression": 1.3},
             "layers": [{"name": n, "cells": c} for n, c in
                        zip(("stratum_corneum", "viable_epidermis", "dermis",
                             "subcutaneous_fat"), (1, 2, 5, 6))]}
    assert 4 * 10 * 10 * 15 < MG_CROSSOVER_DOFS  # the demo mesh: direct blocks
    coupled = config_from_dict(small, source="x.yaml").solver
    assert (coupled.linear, coupled.blocks) == ("fieldsplit", "direct")
    # level 3 of the demo mesh (2.4 million dofs): multigrid on u
    big = dict(small, mesh=dict(small["mesh"], refine=3))
    assert config_from_dict(big, source="x.yaml").solver.blocks == "mg"
    # not a lattice (extruded tetrahedra): direct blocks at any size
    tets = dict(big, mesh=dict(big["mesh"], cell_type="tetrahedron"))
    assert config_from_dict(tets, source="x.yaml").solver.blocks == "direct"
    fbar = config_from_dict({"physics": {"volumetric": "fbar"}}, source="x.yaml").solver
    assert fbar.linear == "mumps"
    heat = config_from_dict({"physics": {"mechanics": False}}, source="x.yaml").solver
    assert heat.linear == "mumps"
    assert config_from_dict({"solver": {"linear": "mumps"}}, source="x.yaml").solver.linear \
        == "mumps"


#: The demo mesh G1 (level 0: 1,500 dofs), heat only.
_HEAT_SCENE = {"mesh": {"patch_cells": 2, "outer_cells": 7, "outer_progression": 1.3},
               "physics": {"mechanics": False},
               "layers": [{"name": n, "cells": c} for n, c in
                          zip(("stratum_corneum", "viable_epidermis", "dermis",
                               "subcutaneous_fat"), (1, 2, 5, 6))]}


def test_auto_picks_amg_for_large_error_controlled_heat_only_scenes():
    """Heat only with error control in ϑ: MUMPS up to HEAT_AMG_CROSSOVER_DOFS estimated
    dofs, GMRES on AMG above; at a fixed step MUMPS at any size (docs/heat_stacks.md); a
    stack that is given is kept."""
    from skin_fenicsx.config import HEAT_AMG_CROSSOVER_DOFS, _estimated_dofs

    small = dict(_HEAT_SCENE, time={"scheme": "bdf2", "tol_T": 0.02})
    for k, want in ((0, ("mumps", "direct")), (1, ("fieldsplit", "amg"))):
        tree = dict(small, mesh=dict(small["mesh"], refine=k))
        cfg = config_from_dict(tree, source="x.yaml")
        assert (_estimated_dofs(cfg) > HEAT_AMG_CROSSOVER_DOFS) == (k == 1)
        assert (cfg.solver.linear, cfg.solver.blocks) == want, k
        given = config_from_dict(dict(tree, solver={"linear": "mumps"}), source="x.yaml")
        assert given.solver.linear == "mumps"
    fixed = dict(small, mesh=dict(small["mesh"], refine=3), time={"dt_max": 0.5})
    assert config_from_dict(fixed, source="x.yaml").solver.linear == "mumps"


#: Level 1 of it: 10,469 dofs, which `linear: auto` puts on GMRES/AMG (error control).
_HEAT_AMG = dict(_HEAT_SCENE, mesh=dict(_HEAT_SCENE["mesh"], refine=1),
                 time={"scheme": "bdf2", "tol_T": 0.02, "dt_initial": 0.05, "t_end": 0.2})


@pytest.mark.slow
def test_heat_only_krylov_scenes_take_one_newton_step_per_solve():
    """The heat problem is linear: its GMRES tolerance (on AMG here) becomes
    HEAT_KSP_SHARE × solver.rtol unless given, and each Newton solve takes one step; the
    general 1e-6, given, takes more, and coupled scenes keep the general value."""
    from skin_fenicsx.config import HEAT_KSP_SHARE

    cfg = config_from_dict(_HEAT_AMG, source="x.yaml")
    assert (cfg.solver.linear, cfg.solver.blocks) == ("fieldsplit", "amg")
    assert cfg.solver.ksp_rtol == pytest.approx(HEAT_KSP_SHARE * cfg.solver.rtol)
    on_lu = config_from_dict(dict(_HEAT_AMG, solver={"linear": "mumps"}), source="x.yaml")
    assert on_lu.solver.ksp_rtol == pytest.approx(HEAT_KSP_SHARE * on_lu.solver.rtol)
    loose = config_from_dict(dict(_HEAT_AMG, solver={"ksp_rtol": 1e-6}), source="x.yaml")
    assert loose.solver.ksp_rtol == 1e-6
    coupled = config_from_dict(dict(_HEAT_AMG, physics={}), source="x.yaml")
    assert coupled.solver.linear == "fieldsplit" and coupled.solver.ksp_rtol == 1e-6
    *_, tight = _solve(cfg)
    *_, slack = _solve(loose)
    assert tight["solves"] >= 2 and tight["newton"] == tight["solves"], tight
    assert slack["newton"] > slack["solves"], slack


@pytest.mark.serial
@pytest.mark.parametrize("solver, key", [
    (dict(linear="gamg"), "solver.linear"),
    (dict(reuse=False, mumps_blr=1e-6), "solver.mumps_blr"),
    (dict(linear="fieldsplit", mumps_ooc=True), "solver.mumps_ooc"),
    (dict(linear="mumps", reuse=False, ew=True), "solver.ew"),
    (dict(mumps_ordering="nested"), "solver.mumps_ordering"),
    (dict(refresh_its=0), "solver.refresh_its"),
    (dict(refresh="sometimes"), "solver.refresh"),
    (dict(linear="fieldsplit", blocks="ilu"), "solver.blocks"),
    (dict(linear="mumps", blocks="mg"), "solver.blocks"),
    (dict(reuse=False, lag_jacobian=True), "solver.lag_jacobian"),
    (dict(lag_jacobian=True, ew=True), "solver.lag_jacobian"),
    (dict(reuse=True, lag_rate=1.5), "solver.lag_rate"),
])
def test_solver_section_errors_name_the_key(solver, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config_from_dict({"solver": solver}, source="x.yaml")


@pytest.mark.serial
def test_mg_off_the_lattice_names_the_key():
    tree = {"mesh": {"cell_type": "tetrahedron"},
            "solver": {"linear": "fieldsplit", "blocks": "mg"}}
    with pytest.raises(ConfigError, match=r"solver\.blocks.*box grid"):
        config_from_dict(tree, source="x.yaml")
    tree["mesh"]["tetrahedra"] = "kuhn"  # the Kuhn split keeps the lattice
    assert config_from_dict(tree, source="x.yaml").solver.blocks == "mg"
