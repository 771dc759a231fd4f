"""Checkpoints of the solver state that survive a change of the number of ranks.

Each P1 degree of freedom is keyed by the gmsh input index of its mesh node and its
component (u_x, u_y, u_z, ϑ, J̄ of the F-bar option on tetrahedra, Θ and p of the mixed
option), each DG0 degree of freedom (J̄ of the F-bar option on hexahedra) by the input
index of its cell, after all node keys; the P2/Q2 displacement of the mixed option at
the vertices like P1, elsewhere by a pair of node indices (edge or diagonal midpoint),
after all the others; so a state saved on N ranks restores on M ranks.  Rank 0
writes one ``.npz`` atomically (temporary name, then rename) beside a JSON record of
the time stepper and of the state of every observer with a ``key`` (outputs so far,
statistics).  The damage integral Ω of a scene with ``damage.model`` is model state
(:class:`skin_fenicsx.model.damage_state.DamageState`) on the ϑ space; it is keyed the
same way, in the same file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from mpi4py import MPI

from .. import compat
from .observers import Observer
from .writers import atomic_write_text

__all__ = ["StateKeys", "save_checkpoint", "load_checkpoint", "CheckpointError",
           "Checkpointer"]


class CheckpointError(RuntimeError):
    """A checkpoint is missing, damaged or belongs to another scene."""


class StateKeys:
    """Partition-independent keys of the owned dofs of a (mixed) P1/P2 (and DG0) space."""

    def __init__(self, W):
        mesh = W.mesh
        tdim = mesh.topology.dim
        n_cells = mesh.topology.index_map(tdim).size_local + \
            mesh.topology.index_map(tdim).num_ghosts
        geo_dofs = compat.adjacency_array(mesh.geometry.dofmap)[:n_cells]
        node_ids = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
        n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
        subspaces = self._components(W)
        cell_dofs = [compat.adjacency_array(sp.dofmap.list)[:n_cells] for sp, _, _ in subspaces]
        # a component's kind by its dofs per cell: 1 DG0 (keyed by cell), as many as the
        # cell's nodes P1 (by node), more P2 (vertex dofs by node, the others by node pair)
        kinds = ["cell" if d.shape[1] == 1 else "node" if d.shape[1] == geo_dofs.shape[1]
                 else "pair" for d in cell_dofs]
        ncomp = len(subspaces) - kinds.count("cell")
        n_nodes = mesh.comm.allreduce(int(node_ids.max()) + 1 if node_ids.size else 0,
                                      op=MPI.MAX)
        cell_ids = np.asarray(mesh.topology.original_cell_index, dtype=np.int64)[:n_cells]
        n_cells_global = mesh.comm.allreduce(int(cell_ids.max()) + 1 if cell_ids.size else 0,
                                             op=MPI.MAX)
        pair_base = n_nodes * ncomp + n_cells_global * kinds.count("cell")
        keys = np.full(n_owned + W.dofmap.index_map.num_ghosts * W.dofmap.index_map_bs, -1,
                       dtype=np.int64)
        comp = cell_comp = pair_comp = 0
        for (space, bs, j), dofs, kind in zip(subspaces, cell_dofs, kinds):
            if bs > 1:  # a blocked (vector) space: dof = block * bs + j
                dofs = dofs * bs + j
            if kind == "cell":
                keys[dofs[:, 0]] = n_nodes * ncomp + cell_ids * kinds.count("cell") + cell_comp
                cell_comp += 1
                continue
            if kind == "pair":
                vertex, pair = _degree2_keys(compat.cell_name(mesh), node_ids[geo_dofs],
                                             dofs.shape[1], n_nodes)
                n_pair = kinds.count("pair")
                keys[dofs[:, ~vertex].ravel()] = pair_base + (pair * n_pair + pair_comp).ravel()
                pair_comp += 1
                dofs = dofs[:, vertex]
            keys[dofs.ravel()] = node_ids[geo_dofs.ravel()] * ncomp + comp
            comp += 1
        self.owned = np.arange(n_owned)
        self.keys = keys
        self.ncomp = ncomp
        if np.any(keys[:n_owned] < 0):
            raise CheckpointError("not every dof of the state space is a P1/P2 node dof "
                                  "or a DG0 cell dof")

    @staticmethod
    def _components(W):
        """(space whose dofmap gives parent indices, block size, component) per field."""
        n_sub = W.num_sub_spaces
        if n_sub == 0:  # scalar P1
            return [(W, 1, 0)]
        if W.dofmap.index_map_bs > 1:  # blocked vector P1
            return [(W, W.dofmap.index_map_bs, j) for j in range(W.dofmap.index_map_bs)]
        out = []
        for i in range(n_sub):  # mixed: u components, then ϑ
            Wi = W.sub(i)
            if Wi.num_sub_spaces:
                out += [(Wi.sub(j), 1, 0) for j in range(Wi.num_sub_spaces)]
            else:
                out.append((Wi, 1, 0))
        return out


def _degree2_keys(cell: str, cell_nodes, n_dofs: int, n: int):
    """(is a vertex dof, node-pair key per cell and non-vertex dof) of the P2/Q2 element.

    Every non-vertex dof of P2 (tetrahedra) and Q2 (hexahedra) sits at the midpoint of
    a pair of the cell's vertices: of an edge, of a face diagonal, of a body diagonal.
    Among the pairs with that midpoint (one edge; two diagonals of a face; four of the
    cell) the one holding the smallest input node index gives the key a·n + b (n: the
    global number of nodes), the same from every cell and partition.  The vertex dofs come
    first, in the order of the cell's nodes (basix numbering).
    """
    import itertools

    import basix

    ctype = getattr(basix.CellType, cell)
    points = basix.create_element(basix.ElementFamily.P, ctype, 2,
                                  basix.LagrangeVariant.gll_warped).points
    verts = basix.geometry(ctype)
    nv = len(verts)
    if points.shape[0] != n_dofs or not np.allclose(points[:nv], verts):
        raise CheckpointError(f"the {cell} element with {n_dofs} dofs per cell is not P2/Q2")
    pairs = np.array(list(itertools.combinations(range(nv), 2)))
    mids = 0.5 * (verts[pairs[:, 0]] + verts[pairs[:, 1]])
    out = np.zeros((len(cell_nodes), n_dofs - nv), dtype=np.int64)
    for k, x in enumerate(points[nv:]):
        cand = pairs[np.linalg.norm(mids - x, axis=1) < 1e-9]  # (m, 2) local vertex pairs
        a, b = cell_nodes[:, cand[:, 0]], cell_nodes[:, cand[:, 1]]  # (cells, m)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        pick = np.argmin(lo, axis=1)
        rows = np.arange(len(cell_nodes))
        out[:, k] = lo[rows, pick] * n + hi[rows, pick]
    vertex = np.zeros(n_dofs, dtype=bool)
    vertex[:nv] = True
    return vertex, out


def _gather_group(keys: StateKeys, functions: dict, comm):
    """(sorted keys, {name: values in key order}) of one keyed space, on rank 0."""
    gathered_keys = comm.gather(keys.keys[keys.owned], root=0)
    arrays = {name: comm.gather(f.x.array[keys.owned].copy(), root=0)
              for name, f in functions.items()}
    if comm.rank != 0:
        return None, None
    all_keys = np.concatenate(gathered_keys)
    order = np.argsort(all_keys)
    return all_keys[order], {k: np.concatenate(v)[order] for k, v in arrays.items()}


def save_checkpoint(directory: Path, keys: StateKeys, functions: dict, meta: dict,
                    comm=MPI.COMM_WORLD, extra=()) -> None:
    """Write ``functions`` (name -> dolfinx Function on the keyed space) and ``meta``.

    ``extra``: further (StateKeys, functions) pairs on other spaces (the damage Ω on the
    ϑ space), stored in the same ``state.npz`` with keys ``keys1``, ``keys2``, ... so that
    one rename makes the whole state current.
    """
    directory = Path(directory)
    payload = {}
    for g, (k, funcs) in enumerate([(keys, functions), *extra]):
        sorted_keys, arrays = _gather_group(k, funcs, comm)
        if comm.rank == 0:
            payload["keys" if g == 0 else f"keys{g}"] = sorted_keys
            payload.update(arrays)
    if comm.rank == 0:
        directory.mkdir(parents=True, exist_ok=True)
        tmp = directory / ".state.tmp.npz"
        np.savez(tmp, **payload)
        os.replace(tmp, directory / "state.npz")
        atomic_write_text(directory / "meta.json", json.dumps(meta, indent=2, default=str))
    comm.barrier()


def _fill(directory: Path, data, key_name: str, keys: StateKeys, functions: dict) -> None:
    if key_name not in data:
        raise CheckpointError(f"checkpoint in {directory} has no '{key_name}' (written "
                              f"without the fields {sorted(functions)})")
    saved = data[key_name]
    mine = keys.keys
    pos = np.searchsorted(saved, mine)
    pos = np.clip(pos, 0, len(saved) - 1)
    if mine.size and not np.array_equal(saved[pos], mine):
        raise CheckpointError(f"checkpoint in {directory} does not match this mesh")
    for name, f in functions.items():
        if name not in data:
            raise CheckpointError(f"checkpoint in {directory} has no field '{name}'")
        f.x.array[:] = data[name][pos]
        f.x.scatter_forward()


def load_checkpoint(directory: Path, keys: StateKeys, functions: dict, extra=()) -> dict:
    """Fill ``functions`` (and those of ``extra``, as in :func:`save_checkpoint`) from a
    checkpoint; returns its ``meta`` record."""
    directory = Path(directory)
    try:
        meta = json.loads((directory / "meta.json").read_text())
        data = np.load(directory / "state.npz")
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"no usable checkpoint in {directory}: {exc}") from None
    for g, (k, funcs) in enumerate([(keys, functions), *extra]):
        _fill(directory, data, "keys" if g == 0 else f"keys{g}", k, funcs)
    return meta


class Checkpointer(Observer):
    """Saves the state every ``every`` steps, and at the end of a run that did not complete.

    Parameters
    ----------
    directory
        The ``checkpoint/`` folder of the run directory.
    problem
        The problem whose ``w``, ``w_n`` and ``w_nm1`` are saved.
    fingerprint
        Identifies the scene; a resume with another one is refused.
    every
        Steps between checkpoints (0: only at the end of an unfinished run).
    stepper
        Has ``state()``/``load_state()`` (the time stepper's history).
    comm
        The run's communicator.

    The observers whose ``state()`` is saved under their ``key`` are named with
    :meth:`track` (once they exist: on resume they are built after :meth:`restore`).
    """

    def __init__(self, directory: Path, problem, fingerprint: str, every: int, stepper,
                 comm=MPI.COMM_WORLD):
        self.directory, self.fingerprint, self.every = Path(directory), fingerprint, every
        self.stepper, self.comm = stepper, comm
        self.stateful: list = []
        self._space_keys: dict = {}  # StateKeys of the observers' field spaces
        self.keys = StateKeys(problem.W)
        self.functions = {"w": problem.w, "w_n": problem.w_n, "w_nm1": problem.w_nm1}
        if problem.w_nm2 is not None:  # BDF2's history
            self.functions["w_nm2"] = problem.w_nm2
        # the model's damage state (Ω, on the ϑ space), saved and restored with the state
        damage = problem.damage.fields() if problem.damage is not None else {}
        self.extra = [(StateKeys(next(iter(damage.values())).function_space), damage)] \
            if damage else []

    def track(self, observers) -> None:
        """Save and restore the state of these observers too (those with a ``key``).

        An observer with ``checkpoint_fields()`` (name -> Function, on any space of the
        mesh) also has those fields saved with the state: it fills them in
        ``before_save()`` and reads them back in ``after_load()``.
        """
        keys = [o.key for o in self.stateful]
        for o in observers:
            if o.key is not None:
                if o.key in keys:
                    raise ValueError(f"two observers share the checkpoint key '{o.key}'")
                self.stateful.append(o)
                keys.append(o.key)

    def _field_observers(self):
        return [o for o in self.stateful if hasattr(o, "checkpoint_fields")]

    def _observer_groups(self) -> list:
        """The observers' fields as (StateKeys, {name: Function}) per function space, in
        the order of their names (the same on save and load)."""
        fields = {}
        for o in self._field_observers():
            fields.update(o.checkpoint_fields())
        groups: dict = {}
        for name in sorted(fields):
            V = fields[name].function_space
            if id(V) not in groups:
                if id(V) not in self._space_keys:
                    self._space_keys[id(V)] = StateKeys(V)
                groups[id(V)] = (self._space_keys[id(V)], {})
            groups[id(V)][1][name] = fields[name]
        return list(groups.values())

    def save(self, t: float, step: int) -> None:
        """Write the current state as the checkpoint of time ``t`` after ``step`` steps."""
        meta = dict(t=t, step=step, fingerprint=self.fingerprint, stepper=self.stepper.state(),
                    observers={o.key: o.state() for o in self.stateful})
        for o in self._field_observers():
            o.before_save()
        save_checkpoint(self.directory, self.keys, self.functions, meta, self.comm,
                        [*self.extra, *self._observer_groups()])

    def restore(self) -> dict:
        """Fill the problem's functions from the checkpoint; returns its record."""
        meta = load_checkpoint(self.directory, self.keys, self.functions, self.extra)
        if meta.get("fingerprint") != self.fingerprint:
            raise CheckpointError(f"--resume {self.directory.parent}: the checkpoint was "
                                  f"written by a different scene configuration")
        if "observers" not in meta:
            raise CheckpointError(f"--resume {self.directory.parent}: the checkpoint was "
                                  f"written by an older skin_fenicsx; run the scene again")
        return meta

    def load_states(self, meta: dict) -> None:
        """Restore the stepper and every stateful observer from a checkpoint record (and
        the observers' own fields from the state file)."""
        self.stepper.load_state(meta["stepper"])
        for o in self.stateful:
            o.load_state(meta["observers"].get(o.key, {}))
        groups = self._observer_groups()
        if groups:
            data = np.load(self.directory / "state.npz")
            for g, (keys, fields) in enumerate(groups, start=len(self.extra) + 1):
                _fill(self.directory, data, f"keys{g}", keys, fields)
            for o in self._field_observers():
                o.after_load()

    def on_step(self, rec):
        if self.every and rec.step % self.every == 0:
            self.save(rec.t, rec.step)

    def finish(self, status, t, step):
        if status != "completed":
            self.save(t, step)
