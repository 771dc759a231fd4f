"""Where the volume change goes inside the cells: why F-bar stops in the paper's scene at
ν = 0.4999, against the standard and the mixed formulations.

:class:`VolumeSpread` is an observer of the time loop.  After every Newton solve,
converged or not, it records the smallest J = det F over the quadrature points, and for
the cell that holds it: the largest J there, the cell average that the volumetric
energy sees (J̄ J_ϑ with F-bar, the dilatation Θ with the mixed option, J itself with the
standard formulation), the layer and the depth of the cell.
``scripts/volume_anatomy.py`` runs the stress cases with it (with ``solver.refresh: its``,
so that where a run stops does not depend on the machine's load) and writes
``docs/volume_anatomy.md``.
"""

from __future__ import annotations

import math

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from .. import compat
from ..model.constitutive import thermal_volume_change
from ..output.observers import Observer
from ..output.points import PointEvaluator

__all__ = ["VolumeSpread", "run_anatomy", "CASES"]

#: The ratio (cell average seen) / (min J) above which the findings call J collapsed
COLLAPSE = 10.0
#: The volume the energy sees counts as held if it is within this of 1 (thermal expansion
#: alone moves it by about 1e-2 in these scenes)
HELD = 0.1
#: The cases compared (keys of :data:`skin_fenicsx.evidence.stability.CASES`).
CASES = ("nu0.4999-fbar-unguarded", "nu0.4999", "nu0.4999-mixed")


class VolumeSpread(Observer):
    """Per Newton solve: min J over the quadrature points, and J's spread in its cell;
    the current thickness of each layer on the line A-B under the indenter centre.

    Parameters
    ----------
    problem
        A :class:`skin_fenicsx.model.problem.SkinProblem` with mechanics.
    degree
        Quadrature degree of the points (the forms' degree).
    """

    def __init__(self, problem, degree: int):
        mesh = problem.mesh
        self.problem, self.comm = problem, mesh.comm
        self.n = mesh.topology.index_map(mesh.topology.dim).size_local
        pts = compat.quadrature_points(compat.cell_name(mesh), degree)
        J = problem.diagnostics["J"]
        fields = problem.fields.extra
        parts = ufl.split(problem.w) if fields else None
        if "Jbar" in fields:
            mat = problem.material
            J_theta = thermal_volume_change(problem.theta, mat.alpha, mat.theta0)
            seen = parts[fields["Jbar"]] * J_theta
        elif "Theta" in fields:
            seen = parts[fields["Theta"]]
        else:
            seen = J
        self.J = fem.Expression(J, pts)
        self.seen = fem.Expression(seen, pts)
        mid = mesh.geometry.x[compat.adjacency_array(mesh.geometry.dofmap)[:self.n]]
        centre = mid.mean(axis=1) if self.n else np.zeros((0, 3))
        self.depth = centre[:, 2]
        # in-plane distance of the cell midpoint outside the square patch (< 0 under it)
        self.edge = np.abs(centre[:, :2]).max(axis=1, initial=-np.inf) - \
            problem.cfg.indenter.half_width
        self.layer = np.zeros(self.n, dtype=np.int32)
        for i in range(1, len(problem.geometry.layer_names) + 1):
            cells = problem.geometry.cell_tags.find(i)
            self.layer[cells[cells < self.n]] = i
        # the line A-B under the indenter centre: the top and the interfaces of the layers
        top = problem.cfg.thickness
        depths = np.concatenate([[0.0], np.cumsum([la.thickness for la in problem.cfg.layers])])
        self.column = PointEvaluator(mesh, np.column_stack(
            [np.zeros_like(depths), np.zeros_like(depths), top - depths]), "line A-B")
        self.rows: list[dict] = []

    def after_solve(self, result):
        cells = np.arange(self.n, dtype=np.int32)
        J = compat.expression_eval(self.J, self.problem.mesh, cells)
        seen = compat.expression_eval(self.seen, self.problem.mesh, cells)
        J = np.where(np.isnan(J), -np.inf, J)
        cell = int(np.unravel_index(np.argmin(J), J.shape)[0]) if J.size else -1
        mine = float(J.min()) if J.size else math.inf
        info = [float(J[cell].max()), float(seen[cell].mean()), float(seen[cell].min()),
                float(self.depth[cell]), int(self.layer[cell]), float(self.edge[cell])] \
            if J.size else [math.nan] * 6
        best = self.comm.allreduce((mine, self.comm.rank), op=MPI.MINLOC)
        info = self.comm.bcast(info, root=best[1])
        top = self.problem.cfg.thickness
        u_z = self.column(self.problem.displacement())[:, 2]
        z = self.column.points[:, 2] + u_z  # current heights of the top and the interfaces
        self.rows.append(dict(thickness=[float(a - b) for a, b in zip(z[:-1], z[1:])],
                              t=float(self.problem.t), dt=float(self.problem.dt.value),
                              converged=bool(result.converged),
                              newton=int(result.iterations), min_J=best[0],
                              max_J_cell=info[0], seen_mean=info[1], seen_min=info[2],
                              depth=top - info[3], layer=info[4], edge=info[5]))


def run_anatomy(data: dict, comm=MPI.COMM_WORLD) -> dict:
    """Run one scene dict with a :class:`VolumeSpread`; never raises on non-convergence.

    Returns
    -------
    dict
        ``status``, ``message``, ``t_final``, ``wall`` (s), ``layers`` (names, 1-based
        index) and ``rows`` of the observer.
    """
    from ..config import config_from_dict
    from .stability import run_observed, with_sections

    # the preconditioner's refresh by iteration count, not by measured wall time: a run
    # at the edge of convergence then stops at the same step every time
    cfg = config_from_dict(with_sections(data, solver={"refresh": "its"}))
    run = run_observed(cfg, lambda problem: [VolumeSpread(problem,
                                                          cfg.solver.quadrature_degree)],
                       comm)
    problem, (spread,) = run["problem"], run["observers"]
    return dict(status=run["status"], message=run["message"], t_final=float(problem.t),
                wall=run["wall"], dofs=problem.num_dofs(),
                layers=list(problem.geometry.layer_names), rows=spread.rows,
                reference_thickness=[la.thickness for la in cfg.layers])


def _accepted(rows: list[dict]) -> list[dict]:
    """The converged solves (the stepper accepts each unless J or the error rejects it)."""
    return [r for r in rows if r["converged"]]


def _layer_name(layers: list[str], index: int) -> str:
    """The name of layer ``index`` (1-based; '?' where no cell was found)."""
    return layers[index - 1] if 1 <= index <= len(layers) else "?"


def _row(r: dict, layers: list[str]) -> list[str]:
    name = _layer_name(layers, r["layer"])
    return [f"{r['t']:.4g}", f"{r['dt']:.3g}", "yes" if r["converged"] else "no",
            str(r["newton"]), f"{r['min_J']:.3g}", f"{r['max_J_cell']:.3g}",
            f"{r['seen_mean']:.4g}", name, f"{r['depth']:.3g}",
            f"{r['edge']:.3g}" if "edge" in r else "—"]


_HEAD = ["t s", "Δt s", "converged", "Newton", "min J", "max J in that cell",
         "cell average the energy sees", "layer", "depth mm",
         "outside the patch edge mm (< 0: under it)"]


def _stability_run(stability: dict, key: str) -> dict | None:
    """The last invocation recorded in docs/stability.json that ran case ``key``."""
    found = None
    for run in stability.get("runs", []):
        ran = not run.get("cases") or key in run["cases"]
        if "cases" in run.get("sections", []) and ran:
            found = run
    return found


def _same_cases(cases: dict, stability: dict | None) -> list[str]:
    """Each case's end here beside its end in docs/stability.md, with the runs behind them."""
    out = []
    for key, r in cases.items():
        s = (stability or {}).get("cases", {}).get(key)
        if not s:
            continue
        run = _stability_run(stability, key) or {}
        where = ", ".join(x for x in (f"`{run['command']}`" if run.get("command") else "",
                                      f"revision {run['revision']}" if run.get("revision")
                                      else "", f"{run['ranks']} rank(s)" if run.get("ranks")
                                      else "") if x)
        ranks = f", {r['ranks']} rank(s)" if r.get("ranks") else ""
        out.append(f"- {r['title']}: here {r['status']} at t = {r['t_final']:.4g} s "
                   f"(`solver.refresh: its`{ranks}); in docs/stability.md {s['status']} at t = "
                   f"{s['t_final']:.4g} s (`solver.refresh: cost`, the default"
                   f"{'; ' + where if where else ''}).")
    if not out:
        return []
    return ["## The same cases in docs/stability.md", "",
            "Two runs of one case that differ in the rule that rebuilds the kept "
            "preconditioner, or in their ranks, take different steps once Newton is near its "
            "iteration limit, so a run that stops, stops at a different time.  Each doc "
            "gives the end of its own run:", "", *out, ""]


def render(results: dict, stability: dict | None = None) -> str:
    """The Markdown page of :func:`run_anatomy` results (by case key; ``_meta``), with the
    ends of the same cases in ``stability`` (docs/stability.json) beside them."""
    from .report import table

    L = ["# Volume change inside the cells", "",
         "Cases of `docs/stability.md`: the paper's scene on the demo mesh, all layers at "
         "ν = 0.4999 in the ν cases, the paper's ν = 0.48 in the 5 mm indentation. Each "
         "case's command and ranks are in the table. After every Newton solve "
         "(`VolumeSpread` in `skin_fenicsx/evidence/volume_anatomy.py`): the smallest "
         "J = det F over the quadrature points, the largest J in the same cell, and the "
         "cell average of the volume the volumetric energy sees there (F-bar: J̄ J_ϑ; "
         "mixed: the dilatation Θ; standard: J itself). The runs rebuild the kept "
         "preconditioner by iteration count (`solver.refresh: its`): with the default, "
         "which measures wall time, a run at the edge of convergence stops at a step that "
         "depends on the machine's load (the F-bar case of docs/stability.md stopped at "
         "t = 0.80 s and at 25.3 s in two runs).", ""]
    cases = {k: v for k, v in results.items() if not k.startswith("_")}
    summary = []
    for key, r in cases.items():
        acc = _accepted(r["rows"])
        worst = min(acc, key=lambda x: x["min_J"]) if acc else None
        run_by = f"`{r['command']}`, {r.get('ranks', 1)} rank(s)" if "command" in r else \
            "not recorded"
        if r.get("revision"):
            run_by += f", revision {r['revision']}"
        summary.append([r["title"], run_by,
                        f"{r['status']} at t = {r['t_final']:.4g} s",
                        f"{r['wall']:.0f}", "—" if worst is None else f"{worst['min_J']:.3g}",
                        "—" if worst is None else f"{worst['t']:.4g}",
                        "—" if worst is None else f"{worst['seen_mean']:.4g}",
                        "—" if worst is None else f"{worst['max_J_cell']:.3g}"])
    L += [table(["case", "run by", "result", "wall s", "min J (accepted)", "at t s",
                 "cell average seen there", "max J in that cell"], summary), ""]
    for key, r in cases.items():
        if r["status"] != "failed":
            continue
        L += [f"## {r['title']}: the last solves before the stop", "",
              f"`{r['message']}`", "",
              table(_HEAD, [_row(x, r["layers"]) for x in r["rows"][-12:]]), ""]
    return "\n".join(L + _findings(cases) + _same_cases(cases, stability)) + "\n"


def _findings(cases: dict) -> list[str]:
    out = []
    for key, r in cases.items():
        acc = _accepted(r["rows"])
        if not acc:
            continue
        w = min(acc, key=lambda x: x["min_J"])
        line = (f"- {r['title']}: smallest J {w['min_J']:.3g} at t = {w['t']:.4g} s, in a "
                f"cell whose average seen by the volumetric energy is {w['seen_mean']:.4g} "
                f"and whose largest J is {w['max_J_cell']:.3g}")
        if "edge" in w:
            where = _layer_name(r["layers"], w["layer"])
            line += (f" ({where}, {w['depth']:.3g} mm deep, {abs(w['edge']):.3g} mm "
                     f"{'outside' if w['edge'] >= 0 else 'inside'} the patch edge)")
        if w["min_J"] > 0 and w["seen_mean"] / w["min_J"] > COLLAPSE:
            line += f": J at a quadrature point is {w['seen_mean'] / w['min_J']:.3g} times " \
                "smaller than the volume the energy sees"
            if abs(w["seen_mean"] - 1.0) < HELD:
                line += (", which stays near that of the thermal expansion. The volume inside "
                         "the cell collapses at one point and swells at another while the "
                         "average holds: a mode the volumetric energy does not see, resisted "
                         "by the shear energy alone")
            else:
                line += (f". The cell as a whole is compressed to {w['seen_mean']:.3g} of its "
                         f"volume, and inside it J ranges from {w['min_J']:.3g} to "
                         f"{w['max_J_cell']:.3g}: the displacement distorts the cell far "
                         "beyond its mean compression, which the energy does see")
        out.append(line + ".")
        column = _column_finding(r, acc[-1])
        if column:
            out.append(column + _crushed(r, acc))
    return ["## Findings", ""] + out + [""] if out else []


#: A layer on the line A-B counts as crushed below this share of its thickness
CRUSHED = 0.01


def _crushed(r: dict, accepted: list[dict]) -> str:
    """When a layer on the line A-B first fell below :data:`CRUSHED` of its thickness,
    in words ('' if none did)."""
    ref = r["reference_thickness"]
    for row in accepted:
        low = [i for i, (a, b) in enumerate(zip(row["thickness"], ref)) if a < CRUSHED * b]
        if low:
            i = low[0]
            return (f" The {r['layers'][i]} there fell below {100 * CRUSHED:g} % of its "
                    f"thickness at t = {row['t']:.4g} s ({row['thickness'][i]:.3g} mm), "
                    f"the column then {sum(row['thickness']):.3g} mm high: the layers above "
                    "it lie on the fixed base, and a deeper indentation can only thin them "
                    "or invert the cells between.")
    return ""


def _column_finding(r: dict, last: dict) -> str:
    """The layers' current thicknesses on the line A-B at the last accepted solve."""
    if "thickness" not in last or "reference_thickness" not in r:
        return ""
    now, ref = last["thickness"], r["reference_thickness"]
    names = r["layers"]
    skin = sum(now[:-1])
    return (f"- {r['title']}, under the indenter centre at t = {last['t']:.4g} s (the last "
            f"accepted solve): the column is {sum(now):.3g} mm high, of {sum(ref):.3g} mm. "
            + ", ".join(f"{n} {a:.3g} mm ({a / b:.2f} of {b:g})"
                        for n, a, b in zip(names, now, ref))
            + f". The layers above the fat hold {skin:.3g} mm of their {sum(ref[:-1]):.3g} mm.")
