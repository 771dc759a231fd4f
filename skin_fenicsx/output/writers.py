"""Results on disk: XDMF fields, probe curves (CSV), run summary (JSON).

Rank 0 writes the small text files, each atomically (temporary name, then rename), so
a run that is killed leaves the previous complete version.  XDMF/HDF5 is written
collectively by dolfinx.  Temperatures leave the solver in °C here.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem, io
from mpi4py import MPI

from .. import compat
from ..config import KELVIN

__all__ = ["atomic_write_text", "prepare_run_directory", "OutputExists",
           "FieldWriter", "ProbeTable", "write_json", "write_csv", "log10_omega",
           "LOG10_OMEGA_FLOOR"]


class OutputExists(RuntimeError):
    """The output directory holds an earlier run and --overwrite was not given."""


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.chmod(tmp, 0o644)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_csv(path: Path, columns, rows, comm=MPI.COMM_WORLD, digits: int = 10) -> None:
    """A CSV table (header ``columns``, numbers with ``digits`` significant digits, None
    as an empty cell), written atomically by rank 0."""
    if comm.rank == 0:
        body = "\n".join(",".join("" if v is None else f"{v:.{digits}g}" for v in r)
                         for r in rows)
        atomic_write_text(path, ",".join(columns) + "\n" + body + "\n")


def write_json(path: Path, data: dict, comm=MPI.COMM_WORLD) -> None:
    if comm.rank == 0:
        atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")


def _clear(path: Path) -> None:
    """Remove everything inside the folder ``path``."""
    for child in path.iterdir():
        if child.is_file() or child.is_symlink():
            child.unlink()
        else:
            shutil.rmtree(child)


def _directory_problem(path: Path, overwrite: bool, resume: bool) -> str | None:
    """Why ``path`` cannot be a run directory, or None (then it is prepared)."""
    if path.exists() and not path.is_dir():
        return f"{path} exists and is not a directory"
    if path.is_dir() and any(path.iterdir()) and not (overwrite or resume):
        return (f"output directory {path} already holds results; choose another "
                f"--output, or pass --overwrite to replace them")
    if overwrite and path.is_dir() and not resume:
        _clear(path)
    path.mkdir(parents=True, exist_ok=True)
    return None


def prepare_run_directory(path: Path, overwrite: bool = False, resume: bool = False,
                          comm=MPI.COMM_WORLD) -> Path:
    """Create the run directory; refuse to reuse a non-empty one unless told to.

    Parameters
    ----------
    path
        The run directory.
    overwrite
        Empty an existing run directory first.
    resume
        Keep what is there (a run continues in it).
    comm
        Rank 0 checks and prepares; every rank raises the same error.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    error = _directory_problem(path, overwrite, resume) if comm.rank == 0 else None
    error = comm.bcast(error, root=0)
    if error:
        raise OutputExists(error)
    return path


class ProbeTable:
    """ϑ − ϑ_core at the probes (and further columns, e.g. the damage Ω there), one row
    per step, rewritten atomically each step."""

    def __init__(self, path: Path, labels, comm=MPI.COMM_WORLD, extra=()):
        self.path, self.labels, self.comm = Path(path), list(labels), comm
        self.extra = list(extra)  # names of the columns after the temperatures
        self.rows: list[list[float]] = []

    def header(self) -> str:
        return ",".join(["t_s", *(f"dT_{name}_K" for name in self.labels), *self.extra])

    def append(self, t: float, values) -> None:
        self.rows.append([t, *map(float, values)])
        write_csv(self.path, self.header().split(","), self.rows, self.comm, digits=12)

    def load(self) -> None:
        """Read rows back (to resume a run)."""
        if self.path.is_file():
            data = np.loadtxt(self.path, delimiter=",", skiprows=1, ndmin=2)
            self.rows = [list(r) for r in data]


#: log10 Ω written where Ω is 0 or below this (1e-8: far from any burn level)
LOG10_OMEGA_FLOOR = -8.0


def log10_omega(omega: np.ndarray) -> np.ndarray:
    """log10 Ω, clipped below at :data:`LOG10_OMEGA_FLOOR` (where Ω is zero)."""
    return np.log10(np.maximum(omega, 10.0 ** LOG10_OMEGA_FLOOR))


def _reduce(comm, arr: np.ndarray, op) -> float:
    """Global minimum (``op`` MPI.MIN) or maximum (MPI.MAX) of the local values ``arr``."""
    if op == MPI.MIN:
        return comm.allreduce(float(arr.min()) if arr.size else np.inf, op=MPI.MIN)
    return comm.allreduce(float(arr.max()) if arr.size else -np.inf, op=MPI.MAX)


class FieldWriter:
    """XDMF of u (mm), ϑ (°C), ‖σ‖ (N/mm²) and ‖E‖ at chosen times."""

    def __init__(self, path: Path, problem, comm=MPI.COMM_WORLD):
        mesh = problem.mesh
        self.problem = problem
        self.file = io.XDMFFile(comm, str(path), "w")
        self.file.write_mesh(mesh)
        compat.write_meshtags(self.file, problem.geometry.cell_tags, mesh)
        # XDMF takes fields of the mesh's degree: P2/Q2 ones (mixed option, mesh.degree: 2)
        # are written at the nodes, interpolated into P1/Q1
        self.u_out = self._nodal_function(problem.displacement(), "displacement")
        self.T_C = self._nodal_function(problem.temperature(), "temperature_C")
        self.log_omega = self._nodal_function(getattr(problem, "omega", None), "log10_omega")
        self.cell_fields = {}
        if problem.fields.u_space is not None:
            V0 = problem.V0
            pts = compat.interpolation_points(V0)
            dg = problem.diagnostics
            for name, expr in (("cauchy_stress_norm", dg["sigma"]), ("green_strain_norm", dg["E"]),
                               ("J", dg["J"])):
                fn = fem.Function(V0, name=name)
                e = ufl.sqrt(ufl.inner(expr, expr)) if expr.ufl_shape else expr
                self.cell_fields[name] = (fn, fem.Expression(e, pts))

    def cell_values(self) -> dict:
        """Update and return the cell fields (DG0 functions)."""
        for fn, ex in self.cell_fields.values():
            fn.interpolate(ex)
            fn.x.scatter_forward()
        return {k: v[0] for k, v in self.cell_fields.items()}

    def patch_means(self, sigma) -> dict:
        """Mean ‖σ‖ over each layer's cells under the patch (centroid within the indenter's
        half-width in x and y, reference configuration): ``mean_cauchy_stress_norm_under_patch_
        <layer>``.  Unlike the peak cell value, which sits on the singular punch edge, these
        integrals converge under mesh refinement."""
        if getattr(self, "_patch_forms", None) is None:
            geo, V0 = self.problem.geometry, sigma.function_space
            hw = self.problem.cfg.indenter.half_width
            xc = V0.tabulate_dof_coordinates()
            chi = fem.Function(V0)
            chi.x.array[:] = ((np.abs(xc[:, 0]) < hw) & (np.abs(xc[:, 1]) < hw)).astype(float)
            dx = ufl.Measure("dx", domain=self.problem.mesh, subdomain_data=geo.cell_tags)
            self._patch_forms = {
                layer: (fem.form(chi * sigma * dx(i)), fem.form(chi * dx(i)))
                for i, layer in enumerate(geo.layer_names, start=1)}
        comm, out = self.problem.mesh.comm, {}
        for layer, (num, den) in self._patch_forms.items():
            vol = comm.allreduce(fem.assemble_scalar(den), op=MPI.SUM)
            if vol > 0:
                out[f"mean_cauchy_stress_norm_under_patch_{layer}"] = \
                    comm.allreduce(fem.assemble_scalar(num), op=MPI.SUM) / vol
        return out

    def peaks(self, cells: dict | None = None) -> dict:
        """Global extremes of the cell fields (overall, and of ‖σ‖ and ‖E‖ per layer:
        ``max_cauchy_stress_norm_<layer>``), and the extreme temperatures (°C).

        ``cells``: the current :meth:`cell_values`, if the caller has them already.
        """
        out = {}
        mesh = self.problem.mesh
        n = mesh.topology.index_map(mesh.topology.dim).size_local
        cells = self.cell_values() if cells is None else cells
        for name, fn in cells.items():
            arr = fn.x.array[:n]
            if name == "J":
                out["min_J"] = _reduce(mesh.comm, arr, MPI.MIN)
                continue
            out[f"max_{name}"] = _reduce(mesh.comm, arr, MPI.MAX)
            geo = self.problem.geometry
            for i, layer in enumerate(geo.layer_names, start=1):
                sel = geo.cell_tags.find(i)
                out[f"max_{name}_{layer}"] = _reduce(mesh.comm, arr[sel[sel < n]], MPI.MAX)
        if "cauchy_stress_norm" in cells:
            out.update(self.patch_means(cells["cauchy_stress_norm"]))
        T = self.problem.temperature()
        if T is not None:
            arr = T.x.array[:T.function_space.dofmap.index_map.size_local]
            out["min_temperature_C"] = _reduce(mesh.comm, arr, MPI.MIN) - KELVIN
            out["max_temperature_C"] = _reduce(mesh.comm, arr, MPI.MAX) - KELVIN
        return out

    def _nodal_function(self, f, name: str):
        """The function that carries ``f`` into the XDMF (None for None): on ``f``'s space
        if it is P1/Q1, else on P1/Q1 (its values at the mesh nodes)."""
        if f is None:
            return None
        space = f.function_space
        if compat.element_degree(space) > 1:
            mesh = self.problem.mesh
            el = compat.lagrange_element(compat.cell_name(mesh), 1, shape=f.ufl_shape)
            space = compat.function_space(mesh, el)
        return fem.Function(space, name=name)

    def _write_nodal(self, out, f, t: float, transform=None) -> None:
        if out.function_space is f.function_space:
            out.x.array[:] = f.x.array
        else:
            out.interpolate(f)
        if transform is not None:
            out.x.array[:] = transform(out.x.array)
        self.file.write_function(out, t)

    def write(self, t: float, cells: dict | None = None) -> None:
        """Append the fields at time t (``cells``: current :meth:`cell_values`, if known)."""
        if self.u_out is not None:
            self._write_nodal(self.u_out, self.problem.displacement(), t)
        if self.T_C is not None:
            self._write_nodal(self.T_C, self.problem.temperature(), t, lambda a: a - KELVIN)
        if self.log_omega is not None:
            self._write_nodal(self.log_omega, self.problem.omega, t, log10_omega)
        cells = self.cell_values() if cells is None else cells
        for fn in cells.values():
            self.file.write_function(fn, t)

    def close(self) -> None:
        self.file.close()
