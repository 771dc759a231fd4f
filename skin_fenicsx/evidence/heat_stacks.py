"""Heat-only scenes: the direct stack against GMRES on AMG, over the size of the mesh.

`solver.linear: auto` gives a heat-only scene (``physics.mechanics: false``) with error
control in ϑ (``time.tol_T``) GMRES on hypre BoomerAMG (``solver.linear: fieldsplit``,
``solver.blocks: amg``) when it is larger than :data:`~skin_fenicsx.config.
HEAT_AMG_CROSSOVER_DOFS`, and MUMPS on the whole temperature system otherwise (fixed
steps, small scenes).  This study measures the two stacks against each other.

Every case is the rigid conductor (configs/rigid_conductor.yaml) on the nested levels of
the demo mesh G1 (1,500 / 10,469 / 78,033 / 602,000 dofs), over its first :data:`T_END`
seconds (the shock of the 90 °C patch and the start of its diffusion), in two time
settings: backward Euler at a fixed Δt = 0.5 s (one matrix for the whole run: the kept
factors and the kept AMG set-up are reused at every step) and BDF2 with error control at
``tol_T`` 0.02 K (the step, and so the matrix, changes nearly every step).  Each case is
its own ``mpirun -n RANKS skin-fenicsx run`` (:func:`skin_fenicsx.evidence.convergence.
run_case`); wall time, peak memory per rank, steps and Newton iterations come from its
``summary.json``, and the probe curves of the two stacks are compared.
``scripts/heat_stacks.py`` is the command line; it writes docs/heat_stacks.md.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..config import HEAT_AMG_CROSSOVER_DOFS
from ..output.rundir import RunDirectory
from . import convergence as cv
from .report import revision, stack_line, table
from .scaling import crossover

__all__ = ["T_END", "LEVELS", "REGIMES", "study", "cases", "run", "rows", "render"]

T_END = 5.0
#: Nested levels of the demo mesh (heat only); level 3 in the fixed-step setting only: with
#: error control its first steps after the shock are milliseconds long (docs/accuracy.md).
LEVELS = {"be": (0, 1, 2, 3), "bdf2": (0, 1, 2)}
#: The two time settings: scheme -> (label, case keywords).
REGIMES = {"be": ("backward Euler, fixed Δt 0.5 s", dict(dt=0.5)),
           "bdf2": ("BDF2, tol_T 0.02 K", dict(dt=None, tol_T=0.02))}


def study(scene: str = "rigid_conductor") -> cv.Study:
    """The study whose scene file the cases run (the rigid conductor for every ``scene``;
    the smoke cases differ in their end time only)."""
    return cv.Study("rigid_conductor", (), (), stress_times=(T_END,))


def cases(scene: str = "rigid_conductor") -> list[cv.Case]:
    """Every level × time setting × stack (``smoke``: level 0, fixed steps, to 1 s)."""
    if scene == "smoke":
        return [cv.Case("G1", 0, "be", 0.5, t_end=1.0, amg=amg, mumps=not amg)
                for amg in (False, True)]
    return [cv.Case("G1", k, scheme, t_end=T_END, amg=amg, mumps=not amg, **REGIMES[scheme][1])
            for scheme, levels in LEVELS.items() for k in levels for amg in (False, True)]


def run(scene: str, out: Path, ranks: int, force: bool = False) -> None:
    """Run every case of ``scene`` not stored under ``out/heat_stacks/``."""
    for case in cases(scene):
        cv.run_case(study(scene), case, Path(out) / "heat_stacks", ranks, force)


def _info(path: Path) -> dict | None:
    run_dir = RunDirectory(path)
    s = run_dir.summary() if run_dir.is_run() else {}
    if s.get("status") != "completed":
        return None
    steps = s.get("steps") or {}
    return dict(dofs=s.get("dofs"), wall=s.get("wall_time_s"), rss=s.get("peak_rss_mb_per_rank"),
                steps=steps.get("steps"), newton=steps.get("newton"),
                linear=steps.get("linear"), ranks=s.get("ranks"), rev=s.get("git_revision"),
                probes=run_dir.probes())


def rows(out: Path, scene: str = "rigid_conductor") -> list[dict]:
    """One dict per (time setting, level) whose two runs are stored: their figures, the
    ratios AMG / MUMPS of wall time and peak memory and the probe difference."""
    base = Path(out) / "heat_stacks"
    found = {(c.scheme, c.level, c.amg): _info(base / c.name) for c in cases(scene)}
    out_rows = []
    for (scheme, level, amg), info in found.items():
        if amg:
            continue
        other = found.get((scheme, level, True))
        row = dict(scheme=scheme, level=level, direct=info, amg=other)
        if info and other:
            row.update(time_ratio=other["wall"] / info["wall"],
                       memory_ratio=other["rss"] / info["rss"] if info["rss"] else math.nan,
                       probe_diff=info["probes"].max_difference(other["probes"]))
        out_rows.append(row)
    return out_rows


def crossovers(found: list[dict]) -> dict:
    """Per time setting: the dofs where AMG's wall time meets MUMPS's (log-log
    interpolation, :func:`skin_fenicsx.evidence.scaling.crossover`), or, where they do
    not cross within the levels, the stack that is faster at every level."""
    out = {}
    for scheme in dict.fromkeys(r["scheme"] for r in found):
        both = [r for r in found if r["scheme"] == scheme and r["direct"] and r["amg"]]
        direct = {r["direct"]["dofs"]: r["direct"]["wall"] for r in both}
        amg = {r["direct"]["dofs"]: r["amg"]["wall"] for r in both}
        at = crossover(direct, amg)
        if at is not None:
            out[scheme] = f"{at:,.0f} dofs"
        elif both:
            faster = {r["time_ratio"] < 1.0 for r in both}
            out[scheme] = ("AMG" if faster == {True} else "MUMPS" if faster == {False}
                           else "neither") + " faster at every level"
        else:
            out[scheme] = "—"
    return out


def _f(x, spec="{:.3g}") -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else spec.format(x)


def render(out: Path, doc: Path, command: str, ranks: int, scene: str = "rigid_conductor") -> Path:
    """Write the report ``doc`` from the runs stored under ``out``; return its path."""
    found = rows(out, scene)
    cross = crossovers(found)
    body = []
    for r in found:
        d, a = r["direct"] or {}, r["amg"] or {}
        body.append([REGIMES[r["scheme"]][0], str(r["level"]), _f(d.get("dofs"), "{:,d}"),
                     _f(d.get("steps"), "{:d}"),
                     _f(d.get("newton"), "{:d}") + " / " + _f(a.get("newton"), "{:d}"),
                     _f(a.get("linear"), "{:d}"),
                     _f(d.get("wall"), "{:.1f}"), _f(a.get("wall"), "{:.1f}"),
                     _f(r.get("time_ratio"), "{:.2f}"), _f(d.get("rss"), "{:.0f}"),
                     _f(a.get("rss"), "{:.0f}"), _f(r.get("memory_ratio"), "{:.2f}"),
                     _f(r.get("probe_diff"))])
    revs = sorted({x["rev"] for r in found for x in (r["direct"], r["amg"]) if x and x["rev"]})
    L = ["# Heat-only scenes: MUMPS against GMRES on AMG", "",
         f"Written by `{command}` from the runs under `{Path(out).name}/heat_stacks/`; do not "
         "edit by hand.  " + stack_line() + f".  Report at code revision {revision()}; runs at "
         + (", ".join(revs) or "—") + f"; {ranks} ranks per run unless the runs say otherwise.",
         "",
         "The rigid conductor (configs/rigid_conductor.yaml: heat conduction, perfusion, "
         f"metabolic heat, Newton cooling) on the nested levels of the demo mesh G1, 0 ≤ t ≤ "
         f"{T_END:g} s.  *MUMPS*: `solver.linear: mumps` (LU factors kept across Newton "
         "iterations and steps and refreshed by the cost rule).  *GMRES/AMG*: "
         "`solver.linear: fieldsplit`, `solver.blocks: amg` (hypre BoomerAMG, its set-up "
         "kept the same way).  Wall time of the whole `mpirun` job but start-up (form "
         "compilation included when a form was new), peak resident memory of the largest "
         "rank, and the largest difference of the probe curves of the two stacks.", "",
         table(["time setting", "level", "dofs", "steps", "Newton MUMPS / AMG",
                "GMRES (AMG)", "MUMPS s", "AMG s",
                "time AMG / MUMPS", "MUMPS MB/rank", "AMG MB/rank", "memory AMG / MUMPS",
                "probe difference K"], body), "",
         "Crossover (AMG faster above): " + "; ".join(
             f"{REGIMES[s][0]}: {x}" for s, x in cross.items()) + ".  "
         "At a fixed step the kept MUMPS factors serve every step and each Newton "
         "iteration is one pair of triangular solves; with error control the step, and "
         "so the matrix, changes nearly every step, and a new AMG hierarchy costs far "
         "less than a new factorisation.  `solver.linear: auto` therefore takes AMG for "
         "heat-only scenes with error control in ϑ (`time.tol_T`) above "
         f"{HEAT_AMG_CROSSOVER_DOFS:,} estimated dofs (`HEAT_AMG_CROSSOVER_DOFS` in "
         "skin_fenicsx/config.py) and MUMPS for the others.  Memory sets the other "
         "limit: the factors grow faster than the AMG hierarchy (column *memory AMG / "
         "MUMPS*), so a fixed-step scene well above the largest level here needs "
         "`solver.linear: fieldsplit` with `solver.blocks: amg` to fit in memory, at the "
         "time ratio of the table.", ""]
    doc = Path(doc)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text("\n".join(L))
    return doc
