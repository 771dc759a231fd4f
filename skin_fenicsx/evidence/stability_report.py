"""``docs/stability.md`` from the results of :mod:`skin_fenicsx.evidence.stability`.

:func:`render` turns the content of ``stability.json`` into the Markdown page: the runs
that made it, the findings (sentences generated from the numbers), the stepper's
behaviour, and the tables of the hard cases, the locking study and the shock study.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..config import KELVIN, PAPER_LAYERS
from ..output.writers import atomic_write_text
from .report import table
from .stability import (CASES, LOCK_NU, LOCK_TARGET, check_runs, coupling_number,
                        reference_spread)

__all__ = ["render", "findings", "write_report"]

_MODULE = "`skin_fenicsx/evidence/stability.py`"
#: the formulations by name in the text
_NAMES = {"standard": "standard", "fbar": "F-bar", "mixed": "mixed"}


def _xyz(p) -> str:
    return "({:.2f}, {:.2f}, {:.2f})".format(*(round(v, 6) + 0.0 for v in p))


def _f(x, fmt="{:.3g}", none="—") -> str:
    return none if x is None else fmt.format(x)


# ------------------------------------------------------------------ header
def _run_line(run: dict) -> str:
    """One run: its command, then revision, date, ranks and load where recorded."""
    if "revision" not in run:
        return run["command"]
    load = run.get("load")
    if load is None:
        return (f"{run['command']}\n    # revision {run['revision']}; {run['date']}; "
                f"{run['ranks']} rank(s); load not recorded")
    return (f"{run['command']}\n    # revision {run['revision']}; {run['date']}; "
            f"{run['ranks']} rank(s); 1-min load average {load['min']:.2f} to "
            f"{load['max']:.2f} (mean {load['mean']:.2f}) on {load['cores']} cores")


def _header(results: dict) -> list[str]:
    versions = results.get("meta", {}).get("versions", {})
    runs = results.get("runs") or [dict(command=c) for c in results.get("commands", [])]
    return ["# Stability of the solver in hard cases", "",
            "Made by `scripts/stress_cases.py` (the numbers below are its output in "
            "`docs/stability.json`; each command re-renders the whole page, and a later "
            "command replaces the rows of the sections and cases it names; the cases, "
            f"runners and criteria are in {_MODULE}). Commands, with the code revision, "
            "the number of MPI ranks and the machine's load average sampled between the "
            "runs:", "", "```", *[_run_line(r) for r in runs], "```", "",
            "Stack: " + ", ".join(f"{k} {v}" for k, v in versions.items()) + ". Other "
            "jobs shared the machine's cores during the runs (the load above counts them): "
            "wall times are indicative only.", ""]


# ---------------------------------------------------------------- findings
def _case_findings(cases: dict) -> list[str]:
    conv = [r for r in cases.values() if r["status"] == "converged"]
    stop = [r for r in cases.values() if r["status"] != "converged"]
    cut = sum(r["cutbacks"] for r in cases.values())
    t_end = max(r.get("t_end", r["t_final"]) for r in cases.values())
    return [f"- Hard cases: {len(conv)} of {len(cases)} runs reach t = {t_end:g} s "
            f"({cut} cutbacks over all runs); " +
            ("none stopped." if not stop else
             "stopped cleanly, with the message of the solver: " +
             "; ".join(f"{r['title']} at t = {r['t_final']:.4g} s" for r in stop) + ".")]


def _fbar_findings(cases: dict) -> list[str]:
    fb = [(k, r) for k, r in cases.items() if k.endswith("-fbar") and
          r["status"] != "converged" and cases.get(k[:-5], {}).get("status") == "converged"]
    if not fb:
        return []
    return ["- F-bar is less robust than the standard formulation in the most extreme "
            "scenes: " + "; ".join(
                f"{r['title']} stopped at t = {r['t_final']:.4g} s after min J fell to "
                f"{r['min_J']:.2g}, where the standard run reached "
                f"{cases[k[:-5]]['t_final']:g} s with min J {cases[k[:-5]]['min_J']:.2g}"
                for k, r in fb) +
            ". Its volume constraint acts on the average of J over a cell, so J may "
            "vary inside a cell at the cost of shear energy only (the locked standard "
            "formulation forbids that, which keeps it stiff, robust and wrong); "
            "`docs/volume_anatomy.md` measures it, per Newton solve, up to the stop."]


def _mixed_findings(cases: dict) -> list[str]:
    """The mixed runs against the standard runs of the same scene (key without -mixed)."""
    mx = [(k, r) for k, r in cases.items() if k.endswith("-mixed")]
    if not mx:
        return []
    done = [r for _, r in mx if r["status"] == "converged"]
    viol = max(max(r.get("violation_cold_K", 0.0), r.get("violation_hot_K", 0.0))
               for _, r in mx)
    parts = []
    for k, r in mx:
        std = cases.get(k[:-6], {})
        against = f" (standard: min J {std['min_J']:.2g}, {std['cutbacks']} cutbacks)" \
            if "min_J" in std else ""
        parts.append(f"{r['title']}: {r['status']} at t = {r['t_final']:.4g} s, "
                     f"{r['cutbacks']} cutbacks, min J {r['min_J']:.2g}{against}, ϑ "
                     f"{r.get('T_min_C', float('nan')):.2f} to "
                     f"{r.get('T_max_C', float('nan')):.2f} °C, {r['dofs']} dofs")
    return [f"- The mixed formulation (`physics.volumetric: mixed`, Q2/P2 displacement with "
            f"P1/Q1 dilatation and pressure, coupled LU): {len(done)} of {len(mx)} runs reach "
            f"the end; largest violation of the widened data {viol:.3g} K. " +
            "; ".join(parts) + ". Its cost against the standard formulation, measured in "
            "one pair of runs, is in docs/performance.md (the wall times here come from "
            "runs with other rank counts and loads)."]


def _coupling_finding() -> list[str]:
    sc = PAPER_LAYERS["stratum_corneum"]
    return ["- Thermoelastic coupling ϑ(3ακ)²/(c_F κ) of the stratum corneum at 90 °C: "
            + ", ".join(f"{coupling_number(sc, nu):.2g} at ν = {nu}"
                        for nu in (0.48, 0.49, 0.499, 0.4999))
            + ". Near ν = 1/2 the heating terms, not conduction, set ϑ where the tissue "
            "changes volume: the allowance columns grow accordingly."]


def _finding_level(lock: dict, cell: str) -> int:
    """Level 4 (the level of the mixed formulation's 3 % criterion) if the study has it
    for ``cell``, else its finest level there (check runs aside)."""
    checks = check_runs(lock)
    ks = {r["k"] for r in lock["rows"] if r["cell"] == cell
          and (r["cell"], r["volumetric"], r["k"]) not in checks}
    return 4 if 4 in ks or not ks else max(ks)


def _spread_text(lock: dict) -> str:
    """The reference's error estimate at each ν, in words ('' without check runs)."""
    spread = reference_spread(lock)
    if not spread:
        return ""
    (cell, vol, k) = next(iter(spread.values()))[1]
    return (f" Its error estimate: {_NAMES.get(vol, vol)} on {cell} level k = {k} lies "
            + ", ".join(f"{100 * e:+.1f} % at ν = {nu}" for nu, (e, _) in spread.items())
            + " from it (the finest check run; the columns of levels beyond 4 are the check "
            "runs).")


def _locking_findings(lock: dict) -> list[str]:
    def err(cell, nu, vol, k):
        for r in lock["rows"]:
            if (r["cell"], r["nu"], r["volumetric"], r["k"]) == (cell, nu, vol, k):
                return 100 * r["rel_error"]
        return float("nan")

    vols = [v for v in ("standard", "fbar", "mixed")
            if any(r["volumetric"] == v for r in lock["rows"])]

    def errors(cell, nu, k):
        return ", ".join(f"{err(cell, nu, v, k):+.1f} % {_NAMES[v]}" for v in vols)

    def growth(cell, k):  # a formulation that does not lock keeps its error as ν → 1/2
        return ", ".join(f"{err(cell, 0.4999, v, k) - err(cell, 0.3, v, k):+.1f} points "
                         f"{_NAMES[v]}" for v in vols)

    ref = lock["reference"]
    out = []
    for cell, k in ((c, _finding_level(lock, c)) for c in ("hexahedron", "tetrahedron")):
        out.append(f"- Locking ({cell}, level k = {k}): punch-force error at ν = 0.4999 "
                   f"{errors(cell, 0.4999, k)} (at ν = 0.3: {errors(cell, 0.3, k)}); from "
                   f"ν = 0.3 to 0.4999 the error changes by {growth(cell, k)}.")
        mixed = abs(err(cell, 0.3, "mixed", k))
        if "mixed" in vols and mixed > 100 * LOCK_TARGET:
            out[-1] += (f" The mixed form misses {100 * LOCK_TARGET:g} % on {cell} already at "
                        f"ν = 0.3 ({mixed:.1f} %), where no formulation locks: that share of "
                        "its error is the mesh's resolution of the punch edge, not the "
                        "volumetric constraint.")
    out[-1] += (f" Reference: {_NAMES.get(ref['volumetric'], ref['volumetric'])} on "
                f"{ref['cell']} level k = {ref['k']}.{_spread_text(lock)}")
    return out


def _shock_findings(shock: dict) -> list[str]:
    heat = [r for r in shock["rows"] if not r.get("mechanics", False)]
    dts = sorted({r["dt"] for r in heat})
    out = []
    for cell in dict.fromkeys(r["cell"] for r in heat):
        v = {(r["dt"], r["scheme"]): r["violation_cold_K"] for r in heat if r["cell"] == cell}
        schemes = list(dict.fromkeys(r["scheme"] for r in heat if r["cell"] == cell))
        out.append(f"- Maximum principle, 90 °C shock, heat only, {cell}: undershoot below "
                   "37 °C " + ", ".join(
                       " / ".join(f"{v.get((dt, sc), float('nan')):.3g} K {sc}"
                                  for sc in schemes) + f" at Δt = {dt:g} s" for dt in dts) + ".")
    return out


def _guard_findings(cases: dict) -> list[str]:
    """Cutbacks and Newton iterations of each case with and without the domain guard."""
    pairs = [(k, cases[k], cases[k + "-unguarded"]) for k in cases
             if k + "-unguarded" in cases]
    if not pairs:
        return []
    parts = [f"{g['title']}: {g['cutbacks']} / {u['cutbacks']} cutbacks, {g['newton']} / "
             f"{u['newton']} Newton iterations" + ("" if g["t_final"] == u["t_final"] else
                                                   f", stops at {g['t_final']:.4g} / "
                                                   f"{u['t_final']:.4g} s")
             for _, g, u in pairs]
    same = [(g, u) for _, g, u in pairs if g["t_final"] == u["t_final"]]
    saved = sum(u["cutbacks"] - g["cutbacks"] for g, u in same)
    return ["- Newton's domain guard (`solver.domain_fraction` 0.1) against none: "
            + "; ".join(parts) + f". Cutbacks saved over the {len(same)} cases whose runs "
            f"end at the same time: {saved}."]


def findings(results: dict) -> list[str]:
    """The main numbers in sentences (generated from the results, not typed).

    Parameters
    ----------
    results
        The content of ``stability.json``.

    Returns
    -------
    list of str
        Markdown lines of the Findings section.
    """
    L = ["## Findings", ""]
    cases = results.get("cases")
    if cases:
        L += _case_findings(cases) + _fbar_findings(cases) + _mixed_findings(cases) + \
            _guard_findings(cases) + _coupling_finding()
    if results.get("locking"):
        L += _locking_findings(results["locking"])
    if results.get("shock"):
        L += _shock_findings(results["shock"])
    return L + [""]


# ----------------------------------------------------------------- stepper
_STEPPER = (
    "`skin_fenicsx.solve.stepping.TimeStepper` runs backward Euler with steps of at most "
    "`time.dt_max` that land on the stage breakpoints. A step is rejected, the state "
    "restored to the last accepted one and Δt halved when Newton fails (any negative SNES "
    "reason: maximum iterations, line-search failure, a NaN or Inf residual — e.g. ln J of "
    "an inverted quadrature point gives `DIVERGED_FNORM_NAN` — or a PETSc error inside the "
    "solve, which `NewtonSolver` turns into `DIVERGED_FUNCTION_DOMAIN`), or when the "
    "converged state has J ≤ 0 at a quadrature point. After an easy step (at most "
    "`time.easy_newton` Newton iterations, no cutback) Δt grows by `time.growth`, up to "
    "`dt_max`. A step may be cut back `time.max_cutbacks` times and Δt may not fall below "
    "`time.dt_min`; then the run stops with `ConvergenceFailure`, whose message names the "
    "step, the time it started from, Δt, the number of cutbacks, which limit was reached "
    "and the last reason. `skin-fenicsx run` writes `summary.json` with status `failed` and "
    "that message, keeps `probes.csv`, the XDMF fields and a checkpoint of the last "
    "accepted step, and exits with status 3. `tests/test_stability.py` checks each of "
    "these.")


# --------------------------------------------------------------- hard cases
def _cases_intro(m: dict) -> str:
    t_press, t_end = m.get("t_press", 25.0), m.get("t_end", 50.0)
    return (f"Scene: `configs/demo.yaml` (the paper's indenter scene: stage I presses 3 mm "
            f"in {t_press:g} s with the patch at 90 °C, stage II releases it with the patch "
            f"at 37 °C until {t_end:g} s; {m['cells']} Q1 hexahedra; Δt ≤ 0.5 s unless "
            "stated), changed as the first column says. *Cutbacks*: rejected attempts over "
            "the run. *min J*: over the quadrature points of all accepted steps. "
            "*ϑ min / max*: over all nodes and accepted steps. *Data*: the coldest and "
            "hottest temperature datum (initial value, patch, bottom, arterial, ambient). "
            "*Beyond data*: how far ϑ went below the coldest / above the hottest datum. "
            "*Allowance*: how far the heating terms could carry it beyond, "
            "∫ max_x(s⁻/c_F) dt and ∫ max_x(s⁺/c_F) dt with s = J q_met − H_e, the only "
            "source that conduction, perfusion and cooling cannot produce (a rigorous but "
            "loose bound: the maximum is over the whole mesh; see `Monitor` in "
            f"{_MODULE}). *Violation*: the largest excess, over the steps, beyond the data "
            "widened by the allowance accumulated up to that step, i.e. what no term of "
            "the model explains. *Probe error*: the largest difference of the four probe "
            "curves ϑ − ϑ_core (layer centres on the line A–B) from the same case run with "
            "Δt/4 (≤ 0.125 s), over the time both runs reached (—: the case ran without "
            "it, `--no-reference`). The Newton solver rebuilds "
            "its kept preconditioner when a linear solve takes longer than the mean "
            "(`solver.refresh: cost`, measured wall time), so the iteration counts, and in "
            "the runs at the edge of convergence (min J → 0, e.g. ν = 0.4999 with F-bar) the "
            "cutbacks and whether and where the run stops, vary from run to run with the "
            "machine's load.")


def _case_row(r: dict) -> list[str]:
    res = "converged" if r["status"] == "converged" else \
        f"**stopped at t = {r['t_final']:.4g} s**"
    bounds = beyond = allow = "—"
    if r.get("T_min_C") is not None:
        bounds = f"[{r['cold_K'] - KELVIN:.0f}, {r['hot_K'] - KELVIN:.0f}]"
        beyond = f"{r['below_data_K']:.3g} / {r['above_data_K']:.3g}"
        allow = f"{r['allow_cold_K']:.2g} / {r['allow_hot_K']:.2g}"
    viol = "—" if r.get("violation_cold_K") is None else \
        f"{max(r['violation_cold_K'], r['violation_hot_K']):.3g}"
    pe = r.get("probe_error")
    pes = "—" if pe is None or pe["probe"] is None else \
        f"{pe['max_K']:.3g} ({pe['probe']}, {pe['at_t']:.3g})"
    if r.get("reference") and r["reference"]["status"] != "converged":
        pes += f"; reference stopped at {r['reference']['t_final']:.4g} s"
    return [r["title"], res, str(r["steps"]), str(r["cutbacks"]), _f(r["min_J"], "{:.4g}"),
            f"{_f(r.get('T_min_C'), '{:.2f}')} ({_f(r.get('t_T_min'), '{:.3g}')})",
            _f(r.get("T_max_C"), "{:.2f}"), bounds, beyond, allow, viol, pes,
            f"{r['wall']:.0f}"]


_CASE_HEADER = ["case", "result", "steps", "cutbacks", "min J", "ϑ min °C (t s)", "ϑ max °C",
                "data °C", "beyond data K (below / above)", "allowance K (cold / hot)",
                "violation K", "probe error K (probe, t s)", "wall s"]


def _stage_two(cases: dict, order: list[str]) -> list[str]:
    late = [cases[k] for k in order if cases[k].get("T_min_II_C") is not None]
    if not late:
        return []
    t_press = late[0].get("t_press", 25.0)
    rows = [[r["title"], f"{r['T_min_II_C']:.3f} ({r['t_T_min_II']:.3g})",
             f"{r['T_max_II_C']:.2f}",
             f"[{r['cold_K'] - KELVIN:.0f}, {r['hot_K'] - KELVIN:.0f}]"] for r in late]
    return ["", f"Stage II alone (t > {t_press:g} s, after the patch temperature drops to "
            "37 °C):", "", table(["case", "ϑ min °C (t s)", "ϑ max °C", "data °C"], rows)]


def _cases_section(cases: dict) -> list[str]:
    known = [c.key for c in CASES]
    order = [k for k in known if k in cases] + [k for k in cases if k not in known]
    L = ["## Hard cases", "", _cases_intro(next(iter(cases.values()))), "",
         table(_CASE_HEADER, [_case_row(cases[k]) for k in order])]
    stopped = [cases[k] for k in order if cases[k]["status"] != "converged"]
    if stopped:
        L += ["", "Runs that stopped, with the solver's message:", ""]
        L += [f"- {r['title']}: `{r['message']}`" for r in stopped]
    return L + _stage_two(cases, order) + [""]


# ------------------------------------------------------------------ locking
def _locking_section(lock: dict) -> list[str]:
    ref = lock["reference"]
    levels = sorted({r["k"] for r in lock["rows"]})
    rows = []
    for cell in ("hexahedron", "tetrahedron"):
        for nu in LOCK_NU:
            for vol in dict.fromkeys(r["volumetric"] for r in lock["rows"]):
                got = {r["k"]: r for r in lock["rows"] if (r["cell"], r["nu"],
                                                           r["volumetric"]) == (cell, nu, vol)}
                if got:
                    rows.append([cell, str(nu), f"{ref['force'][str(nu)]:.4g}", vol] + [
                        f"{got[k]['force']:.4g} ({100 * got[k]['rel_error']:+.0f} %)"
                        if k in got else "" for k in levels])
    return ["## Volumetric locking: standard, F-bar and mixed", "",
            "One layer (E = 1 N/mm²) of 1 mm, a 2 × 2 mm quarter block, a rigid "
            "1 × 1 mm punch (quarter) pressed 0.15 mm, sides confined, bottom fixed, "
            f"mechanics only (`punch_scene` in {_MODULE}). Mesh level k: 2k cells "
            "through the layer and across the punch, 3k beside it. Reference: "
            f"`volumetric: {ref['volumetric']}` on {ref['cell']} level k = {ref['k']} "
            f"({ref['dofs']} dofs); punch force F in N, error relative to the reference."
            + _spread_text(lock), "",
            table(["cell", "ν", "reference F", "formulation"] + [f"k = {k}" for k in levels],
                  rows), ""] + _limits_section(lock)


def _force_levels(lock: dict) -> dict:
    """{(cell, ν, formulation): {k: force}}, with the reference level among them."""
    ref, out = lock["reference"], {}
    for r in lock["rows"]:
        out.setdefault((r["cell"], r["nu"], r["volumetric"]), {})[r["k"]] = r["force"]
    for nu, f in ref["force"].items():
        out.setdefault((ref["cell"], float(nu), ref["volumetric"]), {})[ref["k"]] = f
    return out


def _limits_section(lock: dict) -> list[str]:
    """Richardson limits F∞ of F(k) = F∞ + C k^−p through each formulation's three finest
    levels (:func:`skin_fenicsx.evidence.stability.force_limit`)."""
    from .stability import force_limit

    rows = []
    for (cell, nu, vol), lv in sorted(_force_levels(lock).items()):
        fit = force_limit(lv) if vol != "standard" else None
        ks = sorted(lv)[-3:]
        rows.append([cell, str(nu), vol, ", ".join(map(str, ks)),
                     "— (locks)" if vol == "standard" else
                     "not in the asymptotic range" if fit is None else f"{fit[1]:.2f}",
                     "—" if fit is None else f"{fit[0]:.4g}",
                     "—" if fit is None else
                     f"{100 * (lv[ks[-1]] / fit[0] - 1):+.1f} %"])
    return ["Limits extrapolated from each formulation's three finest levels "
            "(F(k) = F∞ + C k^−p; none where the forces are not monotone or no order in "
            "[0.05, 8] fits; the standard formulation is left out, it locks). Where the "
            "F-bar and mixed limits agree, they bound the reference's own error.", "",
            table(["cell", "ν", "formulation", "levels k", "order p", "limit F∞ N",
                   "finest level against F∞"], rows), ""]


# -------------------------------------------------------------------- shock
def _shock_row(r: dict) -> list[str]:
    at = r.get("T_min_at")
    return ["coupled" if r.get("mechanics") else "heat only", r["cell"], f"{r['dt']:g}",
            r["scheme"], f"{_f(r['T_min_C'], '{:.3f}')} ({_f(r['t_T_min'], '{:.3g}')})",
            "—" if at is None else _xyz(at), _f(r["T_max_C"], "{:.3f}"),
            _f(r["allow_cold_K"], "{:.2g}"), _f(r["violation_cold_K"], "{:.3g}"),
            _f(r["violation_hot_K"], "{:.3g}")]


_MMATRIX = (
    "Why: the Newton matrix of the heat-only scene at Δt = 0.5 s (capacity/Δt + conduction "
    f"+ perfusion, `mmatrix_check` in {_MODULE}). Backward Euler keeps the discrete maximum "
    "principle when it is an M-matrix, i.e. has no positive off-diagonal entry. The "
    "consistent capacity (and perfusion) matrix has positive off-diagonal entries "
    "everywhere; lumping the capacity removes most of its share, but the Gauss-integrated "
    "conduction matrix of flat Q1 cells (0.02 mm × 0.5 mm and flatter) couples in-plane "
    "neighbours with positive entries, and so do the obtuse tetrahedra of the extruded "
    "mesh. The coldest hexahedral node is the first top node beside the patch edge, in "
    "the 0.02 mm stratum corneum, whose cells are 25 times wider than thick: the hot patch "
    "node pulls it down through such an entry. The vertex rule for every volume term "
    "(`physics.heat_quadrature: vertex`) makes the conduction matrix of a box couple only "
    "its edge neighbours, with negative entries whatever the aspect ratio, and the Kuhn "
    "tetrahedra (`mesh.tetrahedra: kuhn`, orthoschemes of the same box grid) have the "
    "same property: with the capacity, perfusion and Newton-cooling matrices diagonal too "
    "(the same rule), no positive off-diagonal entry is left (the rows below at round-off, "
    "1e-16).")


def _mmatrix_table(mm: list[dict]) -> list[str]:
    rows = [[r["cell"], r["scheme"], str(r["rows"]), str(r["n"]),
             f"{r['max_ratio']:.3g}", "—" if r["at"] is None else _xyz(r["at"])] for r in mm]
    return [_MMATRIX, "", table(["cell", "heat terms", "rows with a positive off-diagonal",
                                 "of dofs", "largest positive off-diagonal / diagonal",
                                 "at (x, y, depth) mm"], rows), ""]


def _shock_section(shock: dict) -> list[str]:
    L = ["## Thermal shock: the discrete maximum principle", "",
         "The 90 °C patch on the unindented demo block, heat conduction only (rigid "
         "conductor, `physics.mechanics: false`) or the full coupled model, "
         f"0 ≤ t ≤ {shock['t_end']:g} s with constant Δt, Newton cooling towards "
         "ϑ_ext = 37 °C instead of 25 °C so that every temperature datum is 37 or 90 °C: "
         "any ϑ below 37 °C minus the heating allowance is a violation of the maximum "
         "principle (heat only: the allowance is zero but for q_met, 1e-4 K/s). "
         "Hexahedra: the demo mesh; tetrahedra: the same block and layers (gmsh, "
         "prisms split into tetrahedra); Kuhn tetrahedra: the demo's hexahedra, each split "
         "into six orthoschemes (`mesh.tetrahedra: kuhn`, the same nodes); *paper mesh* "
         "and *accurate rigid-conductor mesh*: the mesh sections and layer cells of "
         "configs/rigid_conductor.yaml (0.01 mm × 0.5 mm stratum corneum cells) and "
         "configs/accurate/rigid_conductor.yaml (0.01 mm × 0.0625 mm); *accurate full "
         "mesh*: those of configs/accurate/full.yaml (0.02 mm × 0.125 mm under the patch, "
         "outer cells from 0.063 mm at its edge), as hexahedra and as extruded tetrahedra, "
         "and with a *wide first outer cell* (14 outer cells at growth 1.25 instead of 17, "
         "the first 0.127 mm wide); heat only, GMRES on AMG. Heat terms: "
         "*consistent* (Gauss quadrature), *lumped* (the capacity by the vertex rule, "
         "`physics.lumped_capacity`), *vertex* (capacity, conduction, perfusion and "
         "metabolic heat by the vertex rule, `physics.heat_quadrature: vertex`), "
         "*top-vertex* (the lumped capacity, and the vertex rule in the stratum corneum and "
         "viable epidermis only, `physics.vertex_layers`), *afc* (the lumped capacity and "
         "the algebraic flux correction of the heat rows, `physics.heat_limiter: afc`, "
         "skin_fenicsx/limiter.py: low-order diffusion wherever the Newton matrix couples "
         "two nodes with a positive entry, taken back by a limiter except where it would "
         "make a new extremum; no M-matrix check, its low-order matrix is one by "
         "construction). What each costs in accuracy on "
         "the probe curves of the paper's scenes, against the converged reference, is in "
         "docs/accuracy.md (rows *lumped capacity*, *vertex-rule heat terms*, *vertex rule "
         "in stratum corneum and viable epidermis* and *Kuhn tetrahedra*) and, side by side "
         "with this undershoot, in docs/limiter_cost.md.", "",
         table(["model", "cell", "Δt s", "heat terms", "ϑ min °C (t s)",
                "where (x, y, depth) mm", "ϑ max °C", "cold allowance K",
                "violation below K", "violation above K"],
               [_shock_row(r) for r in shock["rows"]]), ""]
    if shock.get("mmatrix"):
        L += _mmatrix_table(shock["mmatrix"])
    return L


# ------------------------------------------------------------------- page
def render(results: dict) -> str:
    """The Markdown page of ``results``.

    Parameters
    ----------
    results
        The content of ``stability.json`` (:func:`skin_fenicsx.evidence.stability.
        run_sections`).

    Returns
    -------
    str
        ``docs/stability.md``.
    """
    L = _header(results) + findings(results)
    L += ["## What the solver does when a step is hard", "", _STEPPER, ""]
    if results.get("cases"):
        L += _cases_section(results["cases"])
    if results.get("locking"):
        L += _locking_section(results["locking"])
    if results.get("shock"):
        L += _shock_section(results["shock"])
    return "\n".join(L)


def write_report(results: dict, doc: Path, data: Path) -> None:
    """Write ``results`` as JSON to ``data`` and the rendered page to ``doc``.

    Parameters
    ----------
    results
        The content of ``stability.json``.
    doc
        The Markdown file (None: the JSON only).
    data
        The JSON file.
    """
    data.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(data, json.dumps(results, indent=1, default=float) + "\n")
    if doc is not None:
        doc.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(doc, render(results) + "\n")
