"""Linear solver stacks for the Newton systems of the coupled problem.

Each stack is a function that writes its choices into the PETSc options database under
the prefix of the SNES/KSP it serves (so ``setFromOptions`` cannot undo them) and, where
it needs more than options, attaches objects (index sets, near-nullspaces) to the KSP.

Stacks (``solver.linear`` in a config):

* ``mumps``: sparse LU by MUMPS.  Without reuse the KSP is ``preonly`` (one exact solve
  per Newton iteration, a fresh factorisation each time).  With ``solver.reuse`` the
  factors are kept across Newton iterations and time steps and GMRES (right
  preconditioned, so it monitors the true residual) corrects the stale factorisation;
  the Newton solver refreshes the factors when GMRES needs more than
  ``solver.refresh_its`` iterations or fails.  With ``solver.lag_jacobian`` as well the
  Jacobian is not even reassembled between refreshes (modified Newton): each iteration
  is one residual and one pair of triangular solves with the kept factors (``preonly``),
  refreshed when a field's residual falls by less than ``solver.lag_rate`` per iteration.
  ``solver.mumps_ooc`` keeps the factors on disk (MUMPS out of core, ICNTL(22) = 1) in
  ``$MUMPS_OOC_TMPDIR``, set to the system's temporary directory where it is not given:
  the mixed formulation on the paper's mesh needs that to fit in 23 GB
  (docs/direct_cost.md).
* ``fieldsplit``: GMRES on a multiplicative (block Gauss-Seidel) fieldsplit of
  displacement and temperature.  ``solver.blocks: direct`` (the default, and what
  ``linear: auto`` picks for the coupled scenes) factorises each block by MUMPS: LDLᵀ of
  the symmetric displacement block, LU of the temperature block, temperature first.  The
  two factors hold about a third of the entries of the coupled LU, and one application
  costs 50-60 % of a coupled triangular solve, for one or two more GMRES iterations; with
  ``solver.reuse`` they are kept like the coupled factors.  ``solver.blocks: amg`` puts
  GAMG (the six rigid-body modes as near-nullspace) on the displacement block and hypre
  BoomerAMG on the temperature block, with the system scaled symmetrically by its
  diagonal (``ksp_diagonal_scale``), because mechanical rows (N, stiffness contrast 2e5
  between layers) and thermal rows differ by orders of magnitude; it converges only
  where the layers are not that different (docs/performance.md).  ``solver.blocks: mg``
  keeps BoomerAMG on the temperature block and puts geometric multigrid on the
  displacement block (:mod:`skin_fenicsx.solve.multigrid`: nested lattice levels, Galerkin
  coarse operators, block-Jacobi smoothing over vertical node columns), temperature
  first as with direct blocks; its iterations grow little with the mesh
  (docs/scaling.md).  It needs a tensor-product mesh (hexahedra, or Kuhn tetrahedra).

``solver.ew`` switches on Eisenstat–Walker forcing terms for the Krylov stacks.  The
Newton convergence test (per field, in solver.py) is not changed by any stack: every
stack converges to the same discrete solution.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .. import compat

__all__ = ["STACKS", "MUMPS_ORDERINGS", "configure", "field_index_sets", "mumps_headroom",
           "mumps_options", "rigid_body_modes", "uses_krylov"]

STACKS = ("mumps", "fieldsplit")

#: solver.mumps_ordering -> MUMPS controls (ICNTL(7) sequential ordering; ICNTL(28)=2
#: parallel analysis with ICNTL(29) its ordering).
MUMPS_ORDERINGS = {
    "auto": {},
    "amd": {"mat_mumps_icntl_7": 0},
    "scotch": {"mat_mumps_icntl_7": 3},
    "pord": {"mat_mumps_icntl_7": 4},
    "metis": {"mat_mumps_icntl_7": 5},
    "ptscotch": {"mat_mumps_icntl_28": 2, "mat_mumps_icntl_29": 1},
    "parmetis": {"mat_mumps_icntl_28": 2, "mat_mumps_icntl_29": 2},
}


def uses_krylov(spec) -> bool:
    """Whether the stack runs a Krylov method (and so can use EW or a stale PC)."""
    return spec.linear != "mumps" or (bool(spec.reuse) and not spec.lag_jacobian)


def mumps_options(opts, p, spec, pc_prefix=""):
    """The coupled stack's LU by MUMPS, as options under the prefix ``p + pc_prefix``."""
    q = p + pc_prefix
    opts[q + "pc_type"] = "lu"
    opts[q + "pc_factor_mat_solver_type"] = "mumps"
    for key, value in MUMPS_ORDERINGS[spec.mumps_ordering].items():
        opts[q + key] = value
    if spec.mumps_blr > 0:  # block low-rank factors, dropping at this relative accuracy
        opts[q + "mat_mumps_icntl_35"] = 1
        opts[q + "mat_mumps_cntl_7"] = spec.mumps_blr
    opts[q + "mat_mumps_icntl_14"] = mumps_headroom(spec)
    if spec.mumps_ooc:  # factors on disk, in MUMPS's own directory
        opts[q + "mat_mumps_icntl_22"] = 1
        os.environ.setdefault("MUMPS_OOC_TMPDIR", tempfile.gettempdir())


def mumps_headroom(spec) -> int:
    """ICNTL(14), MUMPS's workspace headroom in per cent of its estimate: 80 in core (no
    failed re-allocations), 30 out of core, where memory is what the option is for (with
    80 the mixed paper-mesh factorisation ran out of this machine's 23 GB; with 30 it
    used 8 GB per process: docs/direct_cost.md)."""
    return 30 if spec.mumps_ooc else 80


def _krylov(opts, p, spec):
    opts[p + "ksp_type"] = "gmres"
    opts[p + "ksp_gmres_restart"] = 100
    opts[p + "ksp_pc_side"] = "right"
    opts[p + "ksp_rtol"] = spec.ksp_rtol
    opts[p + "ksp_atol"] = 0.0
    opts[p + "ksp_max_it"] = spec.ksp_max_it
    opts[p + "ksp_norm_type"] = "unpreconditioned"


def configure(snes: PETSc.SNES, spec, prefix: str, space=None, blocks=None,
              A: PETSc.Mat | None = None) -> list:
    """Set the linear stack ``spec.linear`` on ``snes``'s KSP under ``prefix``.

    ``space`` is the (mixed) function space and ``blocks`` {field: local owned dof
    indices} as given by ``SkinProblem.field_blocks()``; the fieldsplit stack needs
    both, and the Jacobian matrix ``A`` when displacement is the only field.  Returns
    the PETSc objects that must stay alive as long as the solver.
    """
    opts = PETSc.Options()
    p = prefix
    keep = []
    if spec.linear == "mumps":
        if uses_krylov(spec):
            _krylov(opts, p, spec)
        else:
            opts[p + "ksp_type"] = "preonly"
        mumps_options(opts, p, spec)
    elif spec.linear == "fieldsplit":
        if space is None or blocks is None:
            raise ValueError("the fieldsplit stack needs the function space and field blocks")
        if "T" in blocks and space.num_sub_spaces > 2:  # F-bar's J̄ is neither block
            raise ValueError("solver.linear = 'fieldsplit' knows only the u and ϑ blocks; "
                             "physics.volumetric: fbar needs solver.linear: mumps")
        _krylov(opts, p, spec)
        if spec.blocks == "amg":  # not with kept factors: scaling P in place would
            opts[p + "ksp_diagonal_scale"] = True  # change it and force a refactorisation
            opts[p + "ksp_diagonal_scale_fix"] = True
        keep += _fieldsplit(snes, opts, p, spec, space, blocks, A)
    else:
        raise ValueError(f"solver.linear = {spec.linear!r} is not one of {STACKS}")
    if uses_krylov(spec) and spec.ew:
        opts[p + "snes_ksp_ew"] = True
        opts[p + "snes_ksp_ew_version"] = 1
        opts[p + "snes_ksp_ew_rtol0"] = 0.1
        opts[p + "snes_ksp_ew_rtolmax"] = 0.1
    return keep


def _gamg(opts, q):
    opts[q + "ksp_type"] = "preonly"
    opts[q + "pc_type"] = "gamg"
    opts[q + "pc_gamg_type"] = "agg"
    opts[q + "pc_gamg_agg_nsmooths"] = 1
    opts[q + "pc_gamg_threshold"] = 0.02
    opts[q + "pc_gamg_square_graph"] = 1
    opts[q + "mg_levels_ksp_type"] = "chebyshev"
    opts[q + "mg_levels_pc_type"] = "jacobi"
    opts[q + "mg_levels_ksp_max_it"] = 3
    opts[q + "mg_levels_esteig_ksp_type"] = "cg"


def _hypre(opts, q):
    opts[q + "ksp_type"] = "preonly"
    opts[q + "pc_type"] = "hypre"
    opts[q + "pc_hypre_type"] = "boomeramg"
    opts[q + "pc_hypre_boomeramg_strong_threshold"] = 0.5
    opts[q + "pc_hypre_boomeramg_coarsen_type"] = "HMIS"
    opts[q + "pc_hypre_boomeramg_interp_type"] = "ext+i"


def _fieldsplit(snes, opts, p, spec, space, blocks, A):
    sets = field_index_sets(space, blocks)
    keep = list(sets.values())
    ns = None
    if "u" in sets:
        ns = rigid_body_modes(space, blocks, sets["u"].getComm())
        keep.append(ns)
    if len(sets) == 1:  # one field only: its own preconditioner on the whole matrix
        (name,) = sets
        if spec.blocks == "direct":
            _direct_block(opts, p, "lu")
            return keep
        if name == "u" and spec.blocks == "mg":
            keep += [k for k in (_lattice_mg(opts, p, space, blocks, None),) if k]
        elif name == "u":
            _gamg(opts, p)
            A.setNearNullSpace(ns)
        else:
            _hypre(opts, p)
        # the block helpers make a block's KSP a single application of its
        # preconditioner; here that KSP is the outer one, whose Krylov method stays
        _krylov(opts, p, spec)
        return keep
    opts[p + "pc_type"] = "fieldsplit"
    opts[p + "pc_fieldsplit_type"] = "multiplicative"
    pc = snes.getKSP().getPC()
    pc.setType("fieldsplit")
    if spec.blocks == "direct":
        # Temperature first: block Gauss-Seidel then neglects only the weak effect of u
        # on the heat equation (thermoelastic heating, pull-back of the conductivity),
        # not the strong thermal expansion in the momentum balance.
        _direct_block(opts, p + "fieldsplit_T_", "lu")
        _direct_block(opts, p + "fieldsplit_u_", "cholesky")  # symmetric u block: LDLᵀ
        pc.setFieldSplitIS(("T", sets["T"]), ("u", sets["u"]))
        return keep
    if spec.blocks == "mg":
        _hypre(opts, p + "fieldsplit_T_")
        keep += [k for k in (_lattice_mg(opts, p + "fieldsplit_u_", space, blocks, 1),) if k]
        pc.setFieldSplitIS(("T", sets["T"]), ("u", sets["u"]))
        return keep
    _gamg(opts, p + "fieldsplit_u_")
    _hypre(opts, p + "fieldsplit_T_")
    sets["u"].compose("nearnullspace", ns)  # PCFieldSplit hands it to the u block
    pc.setFieldSplitIS(("u", sets["u"]), ("T", sets["T"]))
    return keep


def _lattice_mg(opts, q, space, blocks, split):
    """Geometric multigrid on the u block (its levels go in at the first Jacobian)."""
    from .multigrid import LatticeMG, configure_options

    _, comp, x = _u_dof_coordinates(space, blocks)
    mg = LatticeMG(x, comp, space.mesh.comm, split)
    if mg.num_levels == 1:  # nothing coarser (an odd number of intervals on an axis)
        mg.destroy()
        _direct_block(opts, q, "cholesky")  # the coarse solve of multigrid, on its own
        return None
    configure_options(opts, q)
    return mg


def _direct_block(opts, q, factor):
    opts[q + "ksp_type"] = "preonly"
    opts[q + "pc_type"] = factor
    opts[q + "pc_factor_mat_solver_type"] = "mumps"
    opts[q + "mat_mumps_icntl_14"] = 80


def field_index_sets(space, blocks) -> dict:
    """{field: PETSc IS of the global indices of its owned dofs} (sorted)."""
    im = space.dofmap.index_map
    bs = space.dofmap.index_map_bs
    start = im.local_range[0] * bs
    comm = space.mesh.comm
    out = {}
    for name in ("u", "T"):
        if name not in blocks:
            continue
        idx = np.sort(np.asarray(blocks[name], dtype=np.int64)) + start
        iset = PETSc.IS().createGeneral(idx.astype(PETSc.IntType), comm=comm)
        if name == "u" and _interleaved_u(space, blocks):
            iset.setBlockSize(3)
        out[name] = iset
    return out


def _u_dof_coordinates(space, blocks):
    """Owned u dofs of ``space`` in ascending order: (W index, component, coordinates).

    Kept on the space: a stack asks for them up to three times.
    """
    cache = space.__dict__
    if "_skin_u_dofs" not in cache:
        cache["_skin_u_dofs"] = _u_dofs_uncached(space, blocks)
    return cache["_skin_u_dofs"]


def _u_dofs_uncached(space, blocks):
    n_owned = space.dofmap.index_map.size_local * space.dofmap.index_map_bs
    if "T" not in blocks:  # a vector space of its own
        x = space.tabulate_dof_coordinates()
        bs = space.dofmap.index_map_bs
        dofs = np.arange(n_owned)
        return dofs, dofs % bs, x[dofs // bs]
    V, wmap = compat.collapse(space, 0)
    wmap = np.asarray(wmap)
    x = V.tabulate_dof_coordinates()
    bs = V.dofmap.index_map_bs
    j = np.arange(len(wmap))
    own = wmap < n_owned
    order = np.argsort(wmap[own])
    return wmap[own][order], (j[own] % bs)[order], x[(j[own] // bs)[order]]


def _interleaved_u(space, blocks) -> bool:
    """Whether owned u dofs come as (x, y, z) triples of one node (then bs = 3)."""
    dofs, comp, x = _u_dof_coordinates(space, blocks)
    ok = len(dofs) % 3 == 0 and np.array_equal(comp, np.tile([0, 1, 2], len(dofs) // 3))
    if ok:
        xx = x.reshape(-1, 3, 3)
        ok = bool(np.allclose(xx[:, 0], xx[:, 1]) and np.allclose(xx[:, 0], xx[:, 2]))
    return bool(space.mesh.comm.allreduce(ok, op=MPI.LAND))


def rigid_body_modes(space, blocks, comm) -> PETSc.NullSpace:
    """The six rigid-body modes of the owned u dofs, orthonormalised, as a near-nullspace.

    Vector entries follow the ascending global order of the u dofs, which is the row
    order of the displacement block that PCFieldSplit extracts.
    """
    _, comp, x = _u_dof_coordinates(space, blocks)
    n = len(comp)
    modes = np.zeros((6, n))
    for c in range(3):
        modes[c, comp == c] = 1.0
    X, Y, Z = x[:, 0], x[:, 1], x[:, 2]
    # rotations about z, x, y: (-y, x, 0), (0, -z, y), (z, 0, -x)
    for k, (a, b, fa, fb) in enumerate(((0, 1, -Y, X), (1, 2, -Z, Y), (2, 0, -X, Z))):
        modes[3 + k, comp == a] = fa[comp == a]
        modes[3 + k, comp == b] = fb[comp == b]
    vecs = []
    for row in modes:  # modified Gram-Schmidt, in parallel
        v = PETSc.Vec().createMPI((n, PETSc.DECIDE), comm=comm)
        v.setArray(row)
        for w in vecs:
            v.axpy(-v.dot(w), w)
        v.scale(1.0 / v.norm())
        vecs.append(v)
    return PETSc.NullSpace().create(vectors=vecs, comm=comm)
