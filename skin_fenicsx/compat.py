"""Every call whose API differs between the FEniCSx releases we support.

Debian 12 ships dolfinx 0.5.2 (ufl 2022.2, petsc4py 3.18); Debian 13 ships dolfinx
0.9.0 (ufl 2024.2, basix 0.9, petsc4py 3.22).  Differences are detected by feature
(``hasattr``) where possible; each shim names the release it serves.  No other module
of skin_fenicsx may branch on the release.
"""

from __future__ import annotations

import numpy as np
import dolfinx
import dolfinx.fem
import dolfinx.geometry
import ufl

__all__ = [
    "DOLFINX_VERSION",
    "collapse",
    "cell_name",
    "lagrange_element",
    "mixed_element",
    "function_space",
    "model_to_mesh",
    "petsc_vec",
    "interpolation_points",
    "colliding_cells",
    "expression_eval",
    "apply_lifting",
    "set_bc",
    "quadrature_points",
    "write_meshtags",
    "adjacency_array",
    "versions",
]

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])

# 0.9: elements come from basix.ufl; 0.5: from ufl.
try:  # dolfinx >= 0.7
    import basix.ufl as _basix_ufl

    _HAVE_BASIX_UFL = hasattr(_basix_ufl, "element")
except ImportError:  # dolfinx 0.5
    _HAVE_BASIX_UFL = False


def cell_name(mesh) -> str:
    """Name of the mesh's cell type ("hexahedron", "tetrahedron")."""
    if hasattr(mesh.topology, "cell_name"):  # 0.9
        return mesh.topology.cell_name()
    return mesh.ufl_cell().cellname()  # 0.5


def lagrange_element(cell_name: str, degree: int, shape: tuple = (), family: str = "Lagrange"):
    """A Lagrange (or DG) element on ``cell_name`` with value ``shape`` (() or (3,))."""
    if _HAVE_BASIX_UFL:  # 0.9
        fam = "DG" if family in ("DG", "Discontinuous Lagrange") else "Lagrange"
        return _basix_ufl.element(fam, cell_name, degree, shape=shape,
                                  discontinuous=(fam == "DG"))
    # 0.5
    if shape:
        return ufl.VectorElement(family, cell_name, degree, dim=shape[0])
    return ufl.FiniteElement(family, cell_name, degree)


def mixed_element(elements):
    """Mixed element of ``elements`` (vector-scalar for the coupled problem)."""
    if _HAVE_BASIX_UFL:  # 0.9
        return _basix_ufl.mixed_element(list(elements))
    return ufl.MixedElement(list(elements))  # 0.5


def element_degree(space) -> int:
    """Polynomial degree of a function space's element."""
    el = space.ufl_element()
    if hasattr(el, "embedded_superdegree"):  # 0.9 (basix.ufl), and ufl's own in 0.5
        deg = el.embedded_superdegree
        return deg() if callable(deg) else int(deg)
    return el.degree()


def function_space(mesh, element):
    """Function space on ``mesh`` of a ufl/basix element."""
    if hasattr(dolfinx.fem, "functionspace"):  # 0.9
        return dolfinx.fem.functionspace(mesh, element)
    return dolfinx.fem.FunctionSpace(mesh, element)  # 0.5


def model_to_mesh(model, comm, rank: int, gdim: int = 3):
    """(mesh, cell_tags, facet_tags) from a gmsh model held on ``rank``."""
    from dolfinx.io import gmshio

    out = gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
    if hasattr(out, "cell_tags"):  # 0.10 returns a named tuple
        return out.mesh, out.cell_tags, out.facet_tags
    return out[0], out[1], out[2]  # 0.5 and 0.9


def petsc_vec(f):
    """The PETSc Vec that shares memory with a dolfinx Function."""
    x = f.x
    if hasattr(x, "petsc_vec"):  # 0.9
        return x.petsc_vec
    return f.vector  # 0.5


def interpolation_points(V):
    """Reference interpolation points of the element of function space ``V``."""
    p = V.element.interpolation_points
    return p() if callable(p) else p  # method in 0.5, property in 0.9


def _bb_tree(mesh, dim):
    if hasattr(dolfinx.geometry, "bb_tree"):  # 0.9
        return dolfinx.geometry.bb_tree(mesh, dim)
    return dolfinx.geometry.BoundingBoxTree(mesh, dim)  # 0.5


def colliding_cells(mesh, points: np.ndarray) -> np.ndarray:
    """For each point (N x 3), one local cell that contains it, or -1.

    An owned cell is preferred to a ghost: a point on a face between two ranks' cells
    must be claimed by a rank that owns one of them (see points.PointEvaluator).
    """
    tdim = mesh.topology.dim
    n_owned = mesh.topology.index_map(tdim).size_local
    tree = _bb_tree(mesh, tdim)
    points = np.ascontiguousarray(points, dtype=np.float64)
    if hasattr(dolfinx.geometry, "compute_collisions_points"):  # 0.9
        candidates = dolfinx.geometry.compute_collisions_points(tree, points)
    else:  # 0.5
        candidates = dolfinx.geometry.compute_collisions(tree, points)
    colliding = dolfinx.geometry.compute_colliding_cells(mesh, candidates, points)
    cells = np.full(len(points), -1, dtype=np.int32)
    for i in range(len(points)):
        links = np.asarray(colliding.links(i))
        if len(links) > 0:
            owned = links[links < n_owned]
            cells[i] = owned[0] if len(owned) else links[0]
    return cells


def expression_eval(expr, mesh, cells: np.ndarray) -> np.ndarray:
    """Evaluate a dolfinx Expression on local ``cells``: array (cells, points*values)."""
    cells = np.asarray(cells, dtype=np.int32)
    try:  # 0.9: eval(mesh, entities)
        return expr.eval(mesh, cells)
    except TypeError:  # 0.5: eval(cells)
        return expr.eval(cells)


def apply_lifting(b, a_forms, bcs, x0, alpha):
    """b -= alpha A (g - x0) for the Dirichlet rows (``scale`` in 0.5, ``alpha`` in 0.9)."""
    import dolfinx.fem.petsc as fp

    fp.apply_lifting(b, a_forms, bcs, x0, alpha)


def set_bc(b, bcs, x0, alpha):
    """b[bc] = alpha (g - x0[bc]) (positional arguments: names differ by release)."""
    import dolfinx.fem.petsc as fp

    fp.set_bc(b, bcs, x0, alpha)


def quadrature_points(cell: str, degree: int) -> np.ndarray:
    """Reference quadrature points of the default scheme of ``degree`` on ``cell``."""
    import basix

    ct = getattr(basix.CellType, cell)
    try:  # basix 0.9: keyword-only scheme arguments
        pts, _ = basix.make_quadrature(ct, degree)
    except TypeError:  # pragma: no cover - older signature
        pts, _ = basix.make_quadrature(basix.QuadratureType.Default, ct, degree)
    return np.asarray(pts)


def write_meshtags(xdmf, tags, mesh) -> None:
    """Write mesh tags to an open XDMFFile (0.9 also wants the geometry)."""
    try:  # 0.9
        xdmf.write_meshtags(tags, mesh.geometry)
    except TypeError:  # 0.5
        xdmf.write_meshtags(tags)


def adjacency_array(adj, ncols: int | None = None) -> np.ndarray:
    """A dofmap/geometry dofmap as a 2D array (cells x dofs per cell).

    0.5 returns an AdjacencyList, 0.9 a NumPy array already.
    """
    if isinstance(adj, np.ndarray):  # 0.9
        return adj
    offsets = adj.offsets  # 0.5
    width = int(offsets[1] - offsets[0]) if ncols is None else ncols
    return adj.array.reshape(-1, width)


def versions() -> dict:
    """Versions of the numerical stack, for run summaries."""
    import petsc4py
    import mpi4py

    from petsc4py import PETSc

    out = {"dolfinx": dolfinx.__version__, "ufl": getattr(ufl, "__version__", "?"),
           "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
           "petsc4py": petsc4py.__version__, "mpi4py": mpi4py.__version__,
           "numpy": np.__version__}
    try:
        import basix

        out["basix"] = basix.__version__
    except ImportError:
        pass
    try:
        import gmsh

        out["gmsh"] = gmsh.__version__
    except (ImportError, AttributeError):
        pass
    return out


def collapse(W, i: int):
    """``W.sub(i).collapse()`` as (space, dof map into W), computed once per space.

    dolfinx 0.5.2 collapses a sub-space in a time that grows faster than linearly (minutes
    per call at 2.4 million dofs); the problem, the solver stacks and the verification
    code all need the same maps.
    """
    cache = W.__dict__.setdefault("_skin_collapsed", {})  # by identity, not ufl equality
    if i not in cache:
        cache[i] = _collapse_by_cells(W, i) or W.sub(i).collapse()
    return cache[i]


def _cell_dofs(dofmap):
    """The cell dofs of a dofmap as a (cells, dofs) array, blocks unrolled."""
    lst = dofmap.list
    if hasattr(lst, "offsets"):  # 0.5: an AdjacencyList
        arr = np.asarray(lst.array).reshape(len(lst.offsets) - 1, -1)
    else:  # 0.9: a (cells, dofs) array
        arr = np.asarray(lst)
    bs = dofmap.bs
    return (arr[:, :, None] * bs + np.arange(bs)).reshape(len(arr), -1)


def _collapse_by_cells(W, i: int):
    """(space, map) of sub-space ``i`` from a fresh space of its element, matched to W cell
    by cell; None (collapse instead) unless every rank owns exactly the dofs it owns in W.
    """
    sub = W.sub(i)
    element = sub.ufl_element() if hasattr(sub, "ufl_element") else sub.element
    try:
        V = function_space(W.mesh, element)
    except Exception:  # an element this release cannot build a space from on its own
        return None
    v_cells, w_cells = _cell_dofs(V.dofmap), _cell_dofs(sub.dofmap)
    n_v = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
    n_v *= V.dofmap.index_map_bs
    ok = v_cells.shape == w_cells.shape
    wmap = np.full(n_v, -1, dtype=np.int32)
    if ok:
        wmap[v_cells.ravel()] = w_cells.ravel()
        own_v = V.dofmap.index_map.size_local * V.dofmap.index_map_bs
        own_w = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
        ok = bool(np.all(wmap >= 0) and np.all(wmap[:own_v] < own_w)
                  and np.all(wmap[own_v:] >= own_w))
    if not W.mesh.comm.allreduce(ok, op=_mpi_land()):
        return None
    return V, wmap


def _mpi_land():
    from mpi4py import MPI

    return MPI.LAND
