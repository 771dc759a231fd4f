"""Burn injury of a run: burn depth and degree from the damage integral Ω.

:class:`DamageOutput` is an observer of the time loop (scenes with ``damage.model``).
It only reads Ω, which is model state: the problem advances it when a step is accepted
(:class:`skin_fenicsx.model.damage_state.DamageState`), so every observer, in any order,
sees the Ω of the state it is called at.  A checkpoint stores Ω with the state and this
observer's rows, so ``--resume`` continues the integral and the outputs.

Its outputs:

* ``damage.csv``: per step, the depth (mm below the current surface, on the line A-B
  x = y = 0) of the contours Ω = first/second/third-degree level, Ω at the basal layer
  (the viable epidermis-dermis interface) and at the dermis-fat interface on A-B, the
  largest Ω in each layer, and the damaged volume of each layer for each level (mm³ of
  the quarter block that is modelled: the whole body under a square indenter has 4
  times as much);
* the ``damage`` record of ``summary.json``: the model and its parameters, the burn
  degree reached, the time each degree was first reached, the final depths and the
  largest Ω of each layer.

The burn degree follows the criteria of Henriques & Moritz (1947) as used by the
skin-burn literature: first degree when Ω at the basal layer reaches the first level
(0.53), second degree at the second level (1), third degree when Ω at the dermis-fat
interface reaches the third level (10⁴).  A nodal Ω on a layer interface is integrated
with the damage model of the layer above it (only ``custom`` models differ by layer).
"""

from __future__ import annotations

import time as _time

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from .. import compat
from ..config import Config
from ..model import damage_state
from .observers import Observer
from .writers import write_csv
from .points import PointEvaluator

__all__ = ["DamageOutput", "interface_depths", "contour_depth", "contour_depth_derivative",
           "axis_points", "node_groups"]

_DEGREES = ("first", "second", "third")


def interface_depths(cfg: Config) -> dict[str, float | None]:
    """Reference depths (mm) of the basal layer (bottom of ``viable_epidermis``, else top
    of ``dermis``) and of the dermis-fat interface (bottom of ``dermis``); None where the
    scene has no such layer."""
    top, tops, bottoms = 0.0, {}, {}
    for layer in cfg.layers:
        tops[layer.name], bottoms[layer.name] = top, top + layer.thickness
        top += layer.thickness
    basal = bottoms.get("viable_epidermis", tops.get("dermis"))
    return dict(basal=basal, dermis_base=bottoms.get("dermis"))


def contour_depth(depth: np.ndarray, omega: np.ndarray, level: float) -> float:
    """Depth of the deepest point of a line where the piecewise linear Ω reaches
    ``level`` (``depth`` increasing); 0 where Ω stays below it everywhere."""
    above = np.flatnonzero(omega >= level)
    if above.size == 0:
        return 0.0
    i = int(above[-1])
    if i + 1 >= len(depth):
        return float(depth[i])
    w = (omega[i] - level) / (omega[i] - omega[i + 1])
    return float(depth[i] + w * (depth[i + 1] - depth[i]))


def contour_depth_derivative(depth, omega, d_depth, d_omega, level: float) -> float:
    """The derivative of :func:`contour_depth` along a direction in which the line's
    depths change by ``d_depth`` and its Ω by ``d_omega`` (0 where the level is not
    reached, or reached at the last point)."""
    above = np.flatnonzero(omega >= level)
    if above.size == 0 or above[-1] + 1 >= len(depth):
        return 0.0 if above.size == 0 else float(d_depth[above[-1]])
    i = int(above[-1])
    gap = omega[i] - omega[i + 1]
    w = (omega[i] - level) / gap
    dw = (d_omega[i] * gap - (omega[i] - level) * (d_omega[i] - d_omega[i + 1])) / gap ** 2
    return float(d_depth[i] + w * (d_depth[i + 1] - d_depth[i])
                 + dw * (depth[i + 1] - depth[i]))


def node_groups(problem) -> list[tuple[object, np.ndarray]]:
    """(model, local dofs of Ω) per distinct damage model of the problem
    (:func:`skin_fenicsx.model.damage_state.node_groups`)."""
    return damage_state.node_groups(problem.omega.function_space, problem.geometry.cell_tags,
                                    problem.damage_models())


def axis_points(mesh) -> np.ndarray:
    """The mesh nodes on the line x = y = 0, top first (reference coordinates)."""
    x = mesh.geometry.x
    on = (np.abs(x[:, 0]) < 1e-9) & (np.abs(x[:, 1]) < 1e-9)
    z = np.concatenate(mesh.comm.allgather(x[on, 2]))
    z = np.unique(np.round(z, 12))[::-1]
    return np.column_stack([np.zeros_like(z), np.zeros_like(z), z])


class DamageOutput(Observer):
    """Writes ``damage.csv`` and the summary record from the problem's Ω (read only)."""

    key = "damage"

    def __init__(self, cfg: Config, problem, path):
        self.cfg, self.problem, self.path = cfg, problem, path
        self.comm = problem.mesh.comm
        self.omega = problem.omega
        self.levels = cfg.damage.levels
        pts = axis_points(problem.mesh)
        self.axis = PointEvaluator(problem.mesh, pts, "points of the line A-B")
        self.axis_depth = cfg.thickness - pts[:, 2]
        where = interface_depths(cfg)
        self.where = {k: v for k, v in where.items() if v is not None}
        self.at = PointEvaluator(problem.mesh, np.array(
            [[0.0, 0.0, cfg.thickness - d] for d in self.where.values()]).reshape(-1, 3),
            "interface points") if self.where else None
        self._volume_forms = self._volumes()
        self._layer_dofs = self._dofs_per_layer()
        self.rows: list[list[float]] = []
        self.wall = 0.0  # s spent in this observer (its outputs)
        self.first_reached: dict[str, float | None] = {d: None for d in _DEGREES}

    def _volumes(self):
        geo = self.problem.geometry
        dx = ufl.Measure("dx", domain=self.problem.mesh, subdomain_data=geo.cell_tags)
        return {(layer, level): fem.form(ufl.conditional(ufl.ge(self.omega, level), 1.0, 0.0)
                                         * dx(i))
                for i, layer in enumerate(geo.layer_names, start=1) for level in self.levels}

    def _dofs_per_layer(self) -> dict[str, np.ndarray]:
        """Owned Ω dofs of each layer's cells (interface dofs count in both layers)."""
        V = self.omega.function_space
        n_owned = V.dofmap.index_map.size_local
        cell_dofs = compat.adjacency_array(V.dofmap.list)
        geo = self.problem.geometry
        out = {}
        for i, layer in enumerate(geo.layer_names, start=1):
            dofs = np.unique(cell_dofs[geo.cell_tags.find(i)].ravel())
            out[layer] = dofs[dofs < n_owned]
        return out

    def columns(self) -> list[str]:
        cols = ["t_s"] + [f"depth_omega{lv:g}_mm" for lv in self.levels]
        cols += [f"omega_{k}" for k in self.where]
        cols += [f"max_omega_{layer}" for layer in self._layer_dofs]
        cols += [f"volume_{layer}_omega{lv:g}_mm3" for layer, lv in self._volume_forms]
        return cols

    def layer_maxima(self) -> list[float]:
        """The largest Ω in each layer."""
        arr = self.omega.x.array
        return [self.comm.allreduce(float(arr[d].max()) if d.size else 0.0, op=MPI.MAX)
                for d in self._layer_dofs.values()]

    # ------------------------------------------------------------------ hooks
    def start(self, t, step):
        if not self.rows:
            self._record(t)

    def on_step(self, rec):
        wall0 = _time.perf_counter()
        self._record(rec.t)
        self.wall += _time.perf_counter() - wall0

    def finish(self, status, t, step):
        self._write()

    # ---------------------------------------------------------------- outputs
    def _depths(self) -> list[float]:
        om = self.axis(self.omega)[:, 0]
        depth = self.axis_depth
        u = self.problem.displacement()
        if u is not None:  # below the current surface: z_top + u_z(top) − (z + u_z)
            uz = self.axis(u)[:, 2]
            depth = depth + (uz[0] - uz)
        return [contour_depth(depth, om, lv) for lv in self.levels]

    def _record(self, t: float) -> None:
        row = [t, *self._depths()]
        at = self.at(self.omega)[:, 0] if self.at is not None else []
        row += [float(v) for v in at]
        row += self.layer_maxima()
        row += [self.comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM)
                for f in self._volume_forms.values()]
        self.rows.append(row)
        values = dict(zip(self.where, at))
        reached = dict(first=values.get("basal", 0.0) >= self.levels[0],
                       second=values.get("basal", 0.0) >= self.levels[1],
                       third=values.get("dermis_base", 0.0) >= self.levels[2])
        for degree, yes in reached.items():
            if yes and self.first_reached[degree] is None:
                self.first_reached[degree] = t
        if len(self.rows) % 10 == 1:
            self._write()

    def _write(self) -> None:
        write_csv(self.path, self.columns(), self.rows, self.comm)

    def summary(self) -> dict:
        """The ``damage`` record of ``summary.json``."""
        d = self.cfg.damage
        models = self.problem.damage_models()
        last = self.rows[-1] if self.rows else None
        degree = max([i + 1 for i, k in enumerate(_DEGREES) if self.first_reached[k] is not None]
                     or [0])
        out = dict(model=d.model, threshold_C=d.threshold - 273.15,
                   levels=dict(zip(_DEGREES, self.levels)),
                   parameters={layer.name: m.describe() for layer, m in
                               zip(self.cfg.layers, models)},
                   judged_at_depth_mm=self.where,
                   # s in the damage: the step integrals of the model and these outputs
                   wall_time_s=self.comm.allreduce(self.wall + self.problem.damage.wall,
                                                   op=MPI.MAX),
                   max_omega=dict(zip(self._layer_dofs, self.layer_maxima())),
                   burn_degree=degree,
                   time_first_reached_s={k: v for k, v in self.first_reached.items()},
                   final_depth_mm=({f"omega_{lv:g}": v for lv, v in
                                    zip(self.levels, last[1:1 + len(self.levels)])}
                                   if last else None))
        return out

    def state(self):
        return dict(rows=self.rows, first_reached=self.first_reached)

    def load_state(self, state):
        self.rows = [list(r) for r in state.get("rows", [])]
        self.first_reached.update(state.get("first_reached", {}))
