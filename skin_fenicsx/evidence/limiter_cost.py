"""What each maximum-principle option of the heat equation costs in accuracy and time,
beside the undershoot it leaves (``scripts/limiter_cost.py`` → docs/limiter_cost.md).

Each setting (scene, mesh, time scheme, fixed Δt) is run with every heat discretisation
of :data:`VARIANTS`, through the CLI (:func:`skin_fenicsx.evidence.convergence.run_case`).
The probe curves are compared with the scene's stored converged reference
(docs/reference/, :func:`~skin_fenicsx.evidence.convergence.case_error`), and the
undershoot of the 90 °C shock on the same mesh is read from docs/stability.json (the
shock study of :mod:`skin_fenicsx.evidence.stability`).  The accuracy criterion of
issue 14 is that an option costs at most 0.1 K on any probe against the setting's
Gauss run (:data:`COST_LIMIT`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import convergence as cv
from .report import ROOT, revision, table

__all__ = ["VARIANTS", "SETTINGS", "SHOCK_CELLS", "COST_LIMIT", "Setting", "case_of",
           "measure", "findings", "render"]

#: An option may cost this much accuracy on a probe curve (K) against the Gauss run.
COST_LIMIT = 0.1

#: The heat discretisations: label -> :class:`~skin_fenicsx.evidence.convergence.Case`
#: fields, and the matching heat terms of the shock study (None: not in it).
VARIANTS = {
    "Gauss": ({}, "consistent"),
    "lumped capacity": ({"lumped": True}, "lumped"),
    "vertex rule": ({"heat": "vertex"}, "vertex"),
    "top-layer vertex rule": ({"lumped": True, "vertex_layers": cv.TOP_LAYERS}, "top-vertex"),
    "low-order (α = 0)": ({"lumped": True, "limiter": "low_order"}, None),
    "flux limiter": ({"lumped": True, "limiter": "afc"}, "afc"),
}

#: The mesh of each base in the shock study (docs/stability.json ``cell``).
SHOCK_CELLS = {"G1": "hexahedron", "P": "hexahedron, paper mesh"}


@dataclass(frozen=True)
class Setting:
    """A scene on a base mesh (level 0) at a fixed Δt."""
    scene: str
    mesh: str
    scheme: str
    dt: float

    @property
    def label(self) -> str:
        return f"{self.scene}, {self.mesh}, {self.scheme.upper()}, Δt {self.dt:g} s"


#: The demo mesh (G1) in both scenes, and the paper's rigid-conductor mesh (P).
SETTINGS = (Setting("rigid_conductor", "G1", "bdf2", 0.5),
            Setting("rigid_conductor", "P", "be", 0.5),
            Setting("full", "G1", "bdf2", 0.5))


def case_of(setting: Setting, variant: str) -> cv.Case:
    """The convergence-study case of a setting and a variant of :data:`VARIANTS`."""
    return cv.Case(setting.mesh, 0, setting.scheme, setting.dt, **VARIANTS[variant][0])


def _shock_undershoot(stability: dict, mesh: str, variant: str) -> dict:
    """{Δt: undershoot below 37 °C (K)} of the heat-only shock on the setting's mesh."""
    cell, scheme = SHOCK_CELLS.get(mesh), VARIANTS[variant][1]
    rows = (stability.get("shock") or {}).get("rows", [])
    return {r["dt"]: r["violation_cold_K"] for r in rows
            if r["cell"] == cell and r["scheme"] == scheme and not r.get("mechanics")}


def _row(setting: Setting, variant: str, run_dir: Path, ref) -> dict:
    err = cv.case_error(run_dir, ref)
    summary = json.loads((run_dir / "summary.json").read_text()) \
        if (run_dir / "summary.json").is_file() else {}
    steps = summary.get("steps") or {}
    return dict(scene=setting.scene, mesh=setting.mesh, scheme=setting.scheme, dt=setting.dt,
                variant=variant, status=summary.get("status", "missing"),
                dofs=summary.get("dofs"), wall_s=summary.get("wall_time_s"),
                steps=steps.get("steps"), newton=steps.get("newton"),
                cutbacks=steps.get("cutbacks"), revision=summary.get("git_revision"),
                probe_error_K=None if err["probe"] is None else [float(e) for e in err["probe"]],
                probes=list(ref.labels), run=str(run_dir))


def measure(out: Path, ranks: int = 1, settings=SETTINGS, variants=tuple(VARIANTS),
            stability: Path | None = None, on_row=None) -> dict:
    """Run (or reuse) every case and collect its errors, cost and undershoot.

    Parameters
    ----------
    out
        Folder of the runs (``out/<scene>/<case>``).
    ranks
        MPI ranks of each run.
    settings, variants
        What to run (defaults: all).
    stability
        The shock study's JSON (default docs/stability.json).
    on_row
        Called with the results so far after each case.

    Returns
    -------
    dict
        ``rows`` (one per setting and variant), ``ranks``, ``cost_limit_K``, ``revision``.
    """
    shock = json.loads(Path(stability or ROOT / "docs" / "stability.json").read_text())
    results = dict(rows=[], ranks=ranks, cost_limit_K=COST_LIMIT, revision=revision())
    for setting in settings:
        study, ref = cv.STUDIES[setting.scene], cv.load_reference(setting.scene)
        for variant in variants:
            run_dir = cv.run_case(study, case_of(setting, variant), Path(out) / setting.scene,
                                  ranks)
            row = _row(setting, variant, run_dir, ref)
            row["undershoot_K"] = {f"{k:g}": v for k, v in
                                   _shock_undershoot(shock, setting.mesh, variant).items()}
            results["rows"].append(row)
            if on_row is not None:
                on_row(results)
    return results


def _cost(row: dict, base: dict | None) -> float | None:
    """The largest increase of a probe's error against ``base`` (K), or None."""
    if base is None or row["probe_error_K"] is None or base["probe_error_K"] is None:
        return None
    return float(np.max(np.subtract(row["probe_error_K"], base["probe_error_K"])))


def _groups(rows):
    """(setting, its rows, its Gauss row or None) in the order of the rows."""
    def key(r):
        return r["scene"], r["mesh"], r["scheme"], r["dt"]
    for k in dict.fromkeys(key(r) for r in rows):
        group = [r for r in rows if key(r) == k]
        yield Setting(*k), group, next((r for r in group if r["variant"] == "Gauss"), None)


def findings(results: dict) -> list[str]:
    """One sentence per setting: which options keep the maximum principle (no undershoot
    above 1e-6 K at any Δt of the shock study) and what each costs against Gauss."""
    out = []
    for setting, rows, base in _groups(results["rows"]):
        parts = []
        for r in rows:
            if r["variant"] == "Gauss":
                continue
            cost = _cost(r, base)
            under = r.get("undershoot_K") or {}
            keeps = ("keeps the maximum principle" if under and max(under.values()) <= 1e-6
                     else f"undershoots by up to {max(under.values()):.3g} K" if under
                     else "no shock run")
            ok = cost is not None and cost <= results["cost_limit_K"]
            parts.append(f"{r['variant']}: {keeps}, costs "
                         + ("—" if cost is None else f"{cost:+.2f} K")
                         + (" (within" if ok else " (over") + f" {results['cost_limit_K']:g} K)")
        out.append(f"- {setting.label}: " + "; ".join(parts) + ".")
    return out


def render(results: dict, command: str) -> str:
    """The Markdown page."""
    rows = []
    for setting, group, base in _groups(results["rows"]):
        for r in group:
            errs = r["probe_error_K"] or [None] * len(r["probes"])
            under = r.get("undershoot_K") or {}
            rows.append([setting.label, r["variant"], r["status"], r["dofs"], r["steps"],
                         r["newton"], r["cutbacks"], r["wall_s"], *errs, _cost(r, base),
                         " / ".join(f"{under[k]:.3g}" for k in sorted(under, key=float))
                         if under else "—"])
    probes = results["rows"][0]["probes"] if results["rows"] else []
    L = ["# Maximum-principle options: accuracy, cost and undershoot", "",
         "Generated by `" + command + "` (skin_fenicsx/evidence/limiter_cost.py) at "
         f"revision {results.get('revision', '?')} from runs made at revision "
         + ", ".join(sorted({str(r.get("revision")) for r in results["rows"]}))
         + f"; {results['ranks']} rank(s) per run.  Wall times are the runs' own "
         "(summary.json); the machine was not otherwise idle, so compare them within a "
         "setting only.", "",
         "Each setting runs the scene at a fixed Δt with every discretisation of the heat "
         "equation. The probe error is the largest distance of the run's probe curve from the "
         "scene's converged reference (docs/reference/, docs/accuracy.md); *cost* is the "
         "largest increase of a probe's error against the Gauss run of the same setting. "
         "The undershoot is that of the 90 °C shock cooled towards 37 °C on the same mesh "
         "at Δt = 0.05 / 0.5 / 2.5 s (docs/stability.md, heat only). *low-order*: "
         "`physics.heat_limiter: low_order`; *flux limiter*: `physics.heat_limiter: afc` "
         "(skin_fenicsx/limiter.py); both with the lumped capacity.", "",
         "## Findings", "", *findings(results), "",
         "## Runs", "",
         table(["setting", "heat terms", "status", "dofs", "steps", "Newton", "cutbacks",
                "wall s", *[f"error {p} K" for p in probes], "cost K",
                "shock undershoot K"], rows), ""]
    return "\n".join(L)
