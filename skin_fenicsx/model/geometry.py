"""The layered quarter block: gmsh builder, tags and measures.

The top face (z = H) carries the indenter patch [0, a]² at the origin corner.  It is
split into four rectangles whose edges carry graded node distributions (fine across the
patch, growing geometrically away from it), then extruded down layer by layer, so every
layer interface is conforming and each layer is one volume.

* ``hexahedron``: transfinite quadrilaterals extruded with recombination (graded Q1 hexes);
* ``tetrahedron``, ``mesh.tetrahedra: extruded``: an unstructured triangulation of the
  top with a size field refined around the patch, extruded into prisms that gmsh splits
  into tetrahedra;
* ``tetrahedron``, ``mesh.tetrahedra: kuhn``: the graded hexahedra of the first item, each
  split into the six Kuhn tetrahedra around its diagonal from the (min x, min y, min z)
  corner to the opposite one.  Each is an orthoscheme (path x → y → z in some order), so
  the P1 conduction matrix couples only the axis-parallel edges of the box grid, with
  non-positive off-diagonal entries for any aspect ratio: an M-matrix, which keeps the
  discrete maximum principle of the heat equation (docs/stability.md).  The splits of
  neighbouring boxes agree on their shared face (its min-max diagonal).

gmsh runs on rank 0 only; the mesh is then distributed by dolfinx.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import ufl
from mpi4py import MPI

from .. import compat

__all__ = ["FACETS", "LayerSpec", "BlockSpec", "Geometry", "build_block", "create_geometry",
           "block_spec_from_config"]

#: Facet tags by name (layer cell tags are 1, 2, ... from the top).
FACETS = {"bottom": 11, "lateral_x": 12, "lateral_y": 13, "symmetry_x": 14,
          "symmetry_y": 15, "patch": 16, "top_free": 17}


@dataclass(frozen=True)
class LayerSpec:
    name: str
    thickness: float  # mm
    cells: int  # elements through the thickness


@dataclass(frozen=True)
class BlockSpec:
    layers: tuple[LayerSpec, ...]  # top to bottom
    length: float = 12.0
    width: float = 12.0
    patch: float = 1.0  # half-width of the indenter = side of the quarter patch
    patch_cells: int = 2
    outer_cells: int = 22
    outer_progression: float = 1.0
    patch_progression: float = 1.0  # ratio of consecutive patch cells, centre to edge
    outer_max_cell: float | None = None  # mm: the outer growth stops at this cell size
    cell_type: str = "hexahedron"
    refine: int = 0  # nested level k: every cell count times 2^k
    tetrahedra: str = "extruded"  # extruded | kuhn (cell_type tetrahedron only)

    @property
    def box_grid(self) -> bool:
        """Whether the mesh is the graded box grid (hexahedra or their Kuhn split)."""
        return self.cell_type == "hexahedron" or self.tetrahedra == "kuhn"

    @property
    def height(self) -> float:
        return sum(layer.thickness for layer in self.layers)

    @property
    def factor(self) -> int:
        """2^k: cells of level k per cell of level 0, along each edge."""
        return 2 ** self.refine

    @property
    def progression(self) -> float:
        """Growth of consecutive outer cells at this level: r^(1/2^k).

        A geometric spacing of n cells with ratio r, split into 2n cells with ratio
        √r, keeps every old node: the two halves of a cell h r^i are h r^i/(1 + √r) and
        that times √r.  So the levels are nested.
        """
        return self.outer_progression ** (1.0 / self.factor)

    @property
    def patch_ratio(self) -> float:
        """Ratio of consecutive patch cells, from the centre to the edge, at this level
        (patch_progression^(1/2^k), nested as :attr:`progression`)."""
        return self.patch_progression ** (1.0 / self.factor)


def block_spec_from_config(cfg) -> BlockSpec:
    """The geometry part of a :class:`skin_fenicsx.config.Config`."""
    m = cfg.mesh
    return BlockSpec(layers=tuple(LayerSpec(l.name, l.thickness, l.cells) for l in cfg.layers),
                     length=m.length, width=m.width, patch=cfg.indenter.half_width,
                     patch_cells=m.patch_cells, outer_cells=m.outer_cells,
                     outer_progression=m.outer_progression,
                     patch_progression=m.patch_progression, outer_max_cell=m.outer_max_cell,
                     cell_type=m.cell_type, refine=m.refine, tetrahedra=m.tetrahedra)


def _outer_cells(spec: BlockSpec, extent: float) -> int:
    """Outer cells along an edge of length ``extent`` (scaled from the x edge)."""
    if np.isclose(extent, spec.length):
        return spec.outer_cells
    return max(1, round(spec.outer_cells * (extent - spec.patch) / (spec.length - spec.patch)))


def outer_segments(spec: BlockSpec, extent: float) -> list[tuple[float, int, float]]:
    """The outer part of an edge of length ``extent`` at level 0, as (length, cells,
    growth) segments from the patch edge outwards.

    One geometric segment; with ``outer_max_cell`` and cells that would grow beyond it, a
    geometric segment of m cells h r^i (i < m) and a uniform one of n − m cells h r^m, with
    the largest m whose uniform cell is at most ``outer_max_cell``.
    """
    n, r, cap = _outer_cells(spec, extent), spec.outer_progression, spec.outer_max_cell
    E = extent - spec.patch
    if cap is None or r <= 1.0 or E * (r - 1) / (r ** n - 1) * r ** (n - 1) <= cap:
        return [(E, n, r)]
    for m in range(n - 1, -1, -1):
        h = E / ((r ** m - 1) / (r - 1) + (n - m) * r ** m)
        if h * r ** m <= cap * (1 + 1e-12):
            graded = h * (r ** m - 1) / (r - 1)
            return ([(graded, m, r)] if m else []) + [(E - graded, n - m, 1.0)]
    raise ValueError(f"mesh.outer_max_cell = {cap:g}: {n} cells of at most that size do not "
                     f"span the {E:g} mm outside the patch")


def _top_face(geo, spec: BlockSpec, hex_mesh: bool):
    """The top face as transfinite surfaces, 2 x 2 (3 x 3 with a uniform outer segment);
    returns (corner points, surfaces)."""
    H, L, W, a = spec.height, spec.length, spec.width, spec.patch
    k = spec.factor
    # per axis: the line ends and (cells, growth) per line, at this level (growth r^(1/k))
    axes = []
    for extent in (L, W):
        segs = [(a, k * spec.patch_cells, spec.patch_ratio)] + \
            [(s, k * n, g ** (1.0 / k)) for s, n, g in outer_segments(spec, extent)]
        axes.append((np.concatenate([[0.0], np.cumsum([s[0] for s in segs])]),
                     [s[1:] for s in segs]))
        axes[-1][0][-1] = extent  # exactly on the lateral face
    (xs, cx), (ys, cy) = axes
    pts = {(i, j): geo.addPoint(xs[i], ys[j], H) for i in range(len(xs)) for j in range(len(ys))}
    lines = {}
    for j in range(len(ys)):  # lines along x, oriented away from the centre
        for i in range(len(cx)):
            lines[("x", i, j)] = (geo.addLine(pts[(i, j)], pts[(i + 1, j)]), *cx[i])
    for i in range(len(xs)):  # lines along y
        for j in range(len(cy)):
            lines[("y", i, j)] = (geo.addLine(pts[(i, j)], pts[(i, j + 1)]), *cy[j])
    surfaces = []
    for i in range(len(cx)):
        for j in range(len(cy)):
            bottom, right = lines[("x", i, j)][0], lines[("y", i + 1, j)][0]
            top, left = lines[("x", i, j + 1)][0], lines[("y", i, j)][0]
            loop = geo.addCurveLoop([bottom, right, -top, -left])
            surfaces.append(geo.addPlaneSurface([loop]))
    for tag, n, prog in lines.values():
        geo.mesh.setTransfiniteCurve(tag, n + 1, "Progression", prog)
    if hex_mesh:
        for s in surfaces:
            geo.mesh.setTransfiniteSurface(s)
            geo.mesh.setRecombine(2, s)
    return pts, surfaces


def _extrude_layers(geo, spec: BlockSpec, surfaces, hex_mesh: bool) -> list[list[int]]:
    """Extrude the top down, one layer at a time; the volume tags of each layer."""
    current = [(2, s) for s in surfaces]
    volumes = []
    for layer in spec.layers:
        out = geo.extrude(current, 0.0, 0.0, -layer.thickness,
                          numElements=[layer.cells * spec.factor], recombine=hex_mesh)
        # per extruded surface: the new surface, the volume, 4 lateral surfaces
        current = [out[k] for k in range(0, len(out), 6)]
        volumes.append([out[k + 1][1] for k in range(0, len(out), 6)])
    return volumes


def _facet_group(bbox, spec: BlockSpec) -> str | None:
    """The FACETS name of a boundary surface from its bounding box (None: interior)."""
    H, L, W, a = spec.height, spec.length, spec.width, spec.patch
    tol = 1e-9 * max(L, W, H)
    x0, y0, z0, x1, y1, z1 = bbox
    planes = (("bottom", abs(z0) < tol and abs(z1) < tol),
              ("top", abs(z0 - H) < tol and abs(z1 - H) < tol),
              ("lateral_x", abs(x0 - L) < tol and abs(x1 - L) < tol),
              ("lateral_y", abs(y0 - W) < tol and abs(y1 - W) < tol),
              ("symmetry_x", abs(x0) < tol and abs(x1) < tol),
              ("symmetry_y", abs(y0) < tol and abs(y1) < tol))
    name = next((n for n, on in planes if on), None)
    if name == "top":
        return "patch" if x1 <= a + tol and y1 <= a + tol else "top_free"
    return name


def _tag(model, spec: BlockSpec, volumes) -> None:
    """Physical groups: one per layer (1, 2, ...), and the boundary parts of FACETS."""
    for idx, (layer, vols) in enumerate(zip(spec.layers, volumes), start=1):
        model.addPhysicalGroup(3, vols, idx)
        model.setPhysicalName(3, idx, layer.name)
    groups = {name: [] for name in FACETS}
    for _, s in model.getEntities(2):
        name = _facet_group(model.getBoundingBox(2, s), spec)
        if name is not None:
            groups[name].append(s)
    for name, tag in FACETS.items():
        model.addPhysicalGroup(2, groups[name], tag)
        model.setPhysicalName(2, tag, name)


def _tet_size_field(model, spec: BlockSpec, corners) -> None:
    """Size field of the tetrahedral mesh: fine over the patch, growing to the outer
    spacing far away."""
    L, W, a = spec.length, spec.width, spec.patch
    h_fine = a / (spec.patch_cells * spec.factor)
    h_far = (L - a) / max(1, spec.outer_cells * spec.factor)
    field = model.mesh.field
    f_dist = field.add("Distance")
    field.setNumbers(f_dist, "PointsList", corners)
    f_thr = field.add("Threshold")
    field.setNumber(f_thr, "InField", f_dist)
    field.setNumber(f_thr, "SizeMin", h_fine)
    field.setNumber(f_thr, "SizeMax", max(h_far, h_fine))
    field.setNumber(f_thr, "DistMin", 1.5 * a)
    field.setNumber(f_thr, "DistMax", 0.6 * max(L, W))
    field.setAsBackgroundMesh(f_thr)


def build_block(model, spec: BlockSpec):
    """Add the layered quarter block to a gmsh ``model`` and mesh it.

    Parameters
    ----------
    model
        ``gmsh.model``, with a model added.
    spec
        The block, its layers and its cell counts.

    Returns
    -------
    gmsh.model
        ``model``, meshed, with the physical groups of the layers and of FACETS.
    """
    hex_mesh = spec.box_grid
    pts, surfaces = _top_face(model.geo, spec, hex_mesh)
    volumes = _extrude_layers(model.geo, spec, surfaces, hex_mesh)
    model.geo.synchronize()
    _tag(model, spec, volumes)
    if not hex_mesh:
        _tet_size_field(model, spec, [pts[(0, 0)], pts[(1, 1)]])
    model.mesh.generate(3)
    if spec.cell_type == "tetrahedron" and spec.tetrahedra == "kuhn":
        _kuhn_split(model)
    return model


#: The six Kuhn tetrahedra of a box, as corner indices b = bx + 2 by + 4 bz: the paths
#: from corner 0 to corner 7 along the three axes, in each order.
_KUHN = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7],
                  [0, 4, 6, 7]])


def _corner_order(xyz: np.ndarray) -> np.ndarray:
    """For boxes ``xyz`` (n, 8, 3) the column of each corner b = bx + 2 by + 4 bz
    (bit set: the corner lies on the high side of that axis)."""
    high = xyz > xyz.mean(axis=1, keepdims=True)
    code = high[..., 0] + 2 * high[..., 1] + 4 * high[..., 2]
    if not np.all(np.sort(code, axis=1) == np.arange(8)):
        raise ValueError("the Kuhn split needs axis-aligned box cells")
    return np.argsort(code, axis=1)


def _split_quads(xyz: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Triangles (2 per quad) along each axis-aligned quad's min-max diagonal, the faces
    of the Kuhn tetrahedra of the boxes beside it."""
    key = xyz.sum(axis=2)  # the min and max corners have the extreme coordinate sums
    lo, hi = np.argmin(key, axis=1), np.argmax(key, axis=1)
    rows = np.arange(len(nodes))
    others = np.array([[j for j in range(4) if j not in (a, b)] for a, b in zip(lo, hi)])
    n_lo, n_hi = nodes[rows, lo], nodes[rows, hi]
    tris = [np.stack([n_lo, nodes[rows, others[:, i]], n_hi], axis=1) for i in range(2)]
    return np.concatenate(tris, axis=1).reshape(-1, 3)


def _kuhn_split(model) -> None:
    """Replace the meshed hexahedral model by its Kuhn tetrahedra, as a discrete model of
    the same name with the same physical groups (volumes and boundary facets)."""
    tags, coords, _ = model.mesh.getNodes()
    xyz_of = dict(zip(tags.tolist(), coords.reshape(-1, 3)))
    groups = {dim: [(t, model.getPhysicalName(dim, t), model.getEntitiesForPhysicalGroup(dim, t))
                    for d, t in model.getPhysicalGroups(dim) if d == dim] for dim in (2, 3)}
    cells = {}  # (dim, entity) -> new element connectivity
    for dim, etype, npe, split in ((3, 5, 8, None), (2, 3, 4, _split_quads)):
        for _, _, entities in groups[dim]:
            for e in entities:
                _, el_nodes = model.mesh.getElementsByType(etype, e)
                nodes = np.asarray(el_nodes, dtype=np.int64).reshape(-1, npe)
                xyz = np.array([[xyz_of[n] for n in row] for row in nodes])
                if split is not None:
                    cells[(dim, e)] = split(xyz, nodes)
                    continue
                boxed = np.take_along_axis(nodes, _corner_order(xyz), axis=1)
                cells[(dim, e)] = boxed[:, _KUHN].reshape(-1, 4)
    name = model.getCurrent()
    model.remove()
    model.add(name)
    for (dim, e) in cells:
        model.addDiscreteEntity(dim, e)
    first = next(iter(cells))
    model.mesh.addNodes(first[0], first[1], tags, coords)
    for (dim, e), conn in cells.items():
        model.mesh.addElementsByType(e, 4 if dim == 3 else 2, [], conn.ravel())
    for dim in (3, 2):
        for t, pname, entities in groups[dim]:
            model.addPhysicalGroup(dim, list(entities), t)
            model.setPhysicalName(dim, t, pname)


@dataclass
class Geometry:
    """A distributed mesh with its layer and boundary tags and measures."""
    mesh: object
    cell_tags: object
    facet_tags: object
    layer_names: tuple[str, ...]
    spec: BlockSpec | None = None

    def layer_tag(self, name: str) -> int:
        return self.layer_names.index(name) + 1

    def dx(self, degree: int):
        return ufl.Measure("dx", domain=self.mesh, subdomain_data=self.cell_tags,
                           metadata={"quadrature_degree": degree})

    def ds(self, degree: int):
        return ufl.Measure("ds", domain=self.mesh, subdomain_data=self.facet_tags,
                           metadata={"quadrature_degree": degree})

    def facets(self, name: str) -> np.ndarray:
        return self.facet_tags.find(FACETS[name])

    def cells_per_layer(self) -> dict[str, int]:
        """Global number of cells in each layer (owned cells summed over ranks)."""
        n_owned = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        out = {}
        for i, name in enumerate(self.layer_names, start=1):
            cells = self.cell_tags.find(i)
            out[name] = self.mesh.comm.allreduce(int(np.sum(cells < n_owned)), op=MPI.SUM)
        return out

    def num_cells(self) -> int:
        return self.mesh.topology.index_map(self.mesh.topology.dim).size_global


_GMSH_STARTED = False


def _gmsh():
    """The gmsh module, initialised once per process (gmsh 4.8 has no isInitialized)."""
    global _GMSH_STARTED
    import gmsh

    if not _GMSH_STARTED:
        gmsh.initialize(interruptible=False) if _accepts_interruptible(gmsh) else gmsh.initialize()
        _GMSH_STARTED = True
    gmsh.option.setNumber("General.Terminal", 0)
    return gmsh


def _accepts_interruptible(gmsh) -> bool:
    import inspect

    try:
        return "interruptible" in inspect.signature(gmsh.initialize).parameters
    except (TypeError, ValueError):
        return False


def create_geometry(spec: BlockSpec, comm=MPI.COMM_WORLD, mesh_file: str | Path | None = None,
                    write_to: str | Path | None = None) -> Geometry:
    """Build (or read from ``mesh_file``) the block on rank 0 and distribute it."""
    gmsh = _gmsh()
    try:
        gmsh.model.add("skin_block")
        if comm.rank == 0:
            if mesh_file is not None:
                gmsh.open(str(mesh_file))
            else:
                build_block(gmsh.model, spec)
            if write_to is not None:
                Path(write_to).parent.mkdir(parents=True, exist_ok=True)
                gmsh.write(str(write_to))
        mesh, ct, ft = compat.model_to_mesh(gmsh.model, comm, 0, gdim=3)
    finally:
        gmsh.model.remove()
    mesh.topology.create_connectivity(mesh.topology.dim - 1, mesh.topology.dim)
    names = tuple(layer.name for layer in spec.layers)
    return Geometry(mesh=mesh, cell_tags=ct, facet_tags=ft, layer_names=names, spec=spec)
