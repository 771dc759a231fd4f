#!/usr/bin/env python3
"""Run the verification ladder and write docs/verification.md and docs/verification.png.

    .venv/bin/python scripts/verify.py            # or: make verify

Rungs: (1) manufactured solutions of the fully coupled problem, hexahedra and tetrahedra,
space and time; (2) Taylor test of the tangent and Newton's convergence; (3) analytic
solutions through configs/verification/*.yaml and the real run path; (4) the energy
balance of a rigid-conductor run.  The pass criteria are those of tests/test_verification.py
and tests/test_analytic.py.  Exit status 1 if any criterion fails.  Run it serially.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from skin_fenicsx import analytic as A  # noqa: E402
from skin_fenicsx import compat  # noqa: E402
from skin_fenicsx import verification as V  # noqa: E402
from skin_fenicsx.config import load_config  # noqa: E402
from skin_fenicsx.scene import git_revision  # noqa: E402

VCONF = ROOT / "configs" / "verification"
FIELDS = ("u_L2", "u_H1", "T_L2", "T_H1")
THEORY = {"u_L2": 2.0, "u_H1": 1.0, "T_L2": 2.0, "T_H1": 1.0}
CHECKS: list[tuple[str, str, bool]] = []  # (rung, criterion, passed)


def revision() -> str:
    """HEAD's short hash, and the code files that differ from it, if any."""
    rev = git_revision()
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                              "skin_fenicsx", "configs", "scripts"], cwd=ROOT,
                             capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return rev
    dirty = [line[3:] for line in out if line.strip()]
    return rev + (f" with uncommitted changes in {', '.join(dirty)}" if dirty else "")


def check(rung, criterion, ok):
    CHECKS.append((rung, criterion, bool(ok)))
    return ok


def fmt(x, digits=3):
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    if isinstance(x, (int, np.integer)):
        return str(x)
    return f"{x:.{digits}e}" if (abs(x) < 1e-2 or abs(x) >= 1e4) and x != 0 else f"{x:.{digits + 1}g}"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def rate_rows(rows, xkey, keys):
    """Rows with errors and the observed rate to the previous level."""
    x = [r[xkey] for r in rows]
    rates = {k: np.concatenate([[np.nan], V.observed_rates(x, [r[k] for r in rows])])
             for k in keys}
    return [[r.get("n", r.get("steps")), *(r[c] for c in ("dofs", "newton") if c in r)]
            + sum(([r[k], rates[k][i]] for k in keys), []) for i, r in enumerate(rows)], rates


# ---------------------------------------------------------------- rung 1: MMS
def rung_mms(sizes, steps):
    md, plots = [], {}
    for cell in ("hexahedron", "tetrahedron"):
        t0 = time.perf_counter()
        rows = V.spatial_study(cell, sizes=sizes, quadrature_degree=2)
        wall = time.perf_counter() - t0
        body, rates = rate_rows(rows, "h", FIELDS)
        plots[cell] = rows
        md.append(f"### {cell}: unit cube, n³ {'cells' if cell == 'hexahedron' else '× 6 cells'}"
                  f", quadrature degree 2 ({wall:.0f} s)\n")
        md.append(table(["n", "dofs", "Newton", "‖e_u‖ L2", "rate", "‖∇e_u‖ L2", "rate",
                         "‖e_ϑ‖ L2 (K)", "rate", "‖∇e_ϑ‖ L2", "rate"], body))
        for k in FIELDS:
            last = rates[k][-2:]
            check("1 MMS space", f"{cell}: {k} rate within 0.1 of {THEORY[k]:g} over the last "
                  f"two refinements ({', '.join(f'{v:.3f}' for v in last)})",
                  np.all(np.abs(last - THEORY[k]) < 0.1))
        md.append("")
    scales = plots["hexahedron"][-1]
    md.insert(0, f"Size of the exact solution at t = 1 s: RMS of ‖Grad u‖ = "
                 f"{scales['grad_u_rms']:.3f}, range of ϑ = {scales['theta_range']:.1f} K.\n")

    # quadrature degree: does 2 lose anything against 4?
    qrows, qdiff = [], 0.0
    for cell in ("hexahedron", "tetrahedron"):
        for n in sizes[-2:]:
            r2 = next(r for r in plots[cell] if r["n"] == n)
            r4 = V.spatial_level(n, cell, quadrature_degree=4)
            qrows.append([f"{cell} n={n}"] + [r2[k] for k in FIELDS] + [r4[k] for k in FIELDS])
            qdiff = max([abs(r2[k] - r4[k]) / r4[k] for k in FIELDS] + [qdiff])
    md.append("### Quadrature degree 2 against 4 (same meshes)\n")
    md.append(table(["mesh"] + [f"{k} q=2" for k in FIELDS] + [f"{k} q=4" for k in FIELDS],
                    qrows))
    md.append("")

    # near-incompressibility: the same study at ν = 0.3, and at twice the amplitude
    extra, sens = [], {}
    for label, kw in (("tetrahedron, ν = 0.3", dict(cell="tetrahedron",
                                                      params=replace(V.MMS_PARAMETERS, nu=0.3))),
                      ("hexahedron, ν = 0.48, amplitude 2",
                       dict(cell="hexahedron",
                            exact=functools.partial(V.smooth_solution, amplitude=2.0))),
                      ("hexahedron, ν = 0.3, amplitude 2",
                       dict(cell="hexahedron", params=replace(V.MMS_PARAMETERS, nu=0.3),
                            exact=functools.partial(V.smooth_solution, amplitude=2.0)))):
        cell = kw.pop("cell")
        rows = []
        for n in sizes[1:]:
            try:
                rows.append(V.spatial_level(n, cell, **kw))
            except RuntimeError as exc:
                rows.append(dict(n=n, failed=str(exc).split(": ")[-1]))
        good = [r for r in rows if "failed" not in r]
        sens[label] = rows
        rates = {k: V.observed_rates([r["h"] for r in good], [r[k] for r in good])
                 if len(good) > 1 else [] for k in FIELDS}
        for i, r in enumerate(rows):
            if "failed" in r:
                extra.append([label, r["n"], "Newton failed: " + r["failed"]] + [""] * 7)
                continue
            j = good.index(r)
            extra.append([label, r["n"], r["newton"]] + sum(
                ([r[k], rates[k][j - 1] if j > 0 else np.nan] for k in ("u_L2", "u_H1")), [])
                + [r["T_L2"], rates["T_L2"][j - 1] if j > 0 else np.nan,
                   f"{r['grad_u_rms']:.2f}"])
    md.append("### Sensitivity: Poisson's ratio and amplitude (not part of the pass criteria)\n")
    md.append(table(["case", "n", "Newton", "‖e_u‖ L2", "rate", "‖∇e_u‖ L2", "rate",
                     "‖e_ϑ‖ L2", "rate", "RMS ‖Grad u‖"], extra))
    md.append("")
    md.append(_notes(plots, sens, qdiff))
    md.append("")

    # size of each term of the balance
    prob = V.ManufacturedProblem(V.unit_cube(8, "hexahedron"), V.smooth_solution)
    sizes_t = prob.term_sizes()
    prob.destroy()
    md.append("### Size of each term of the exact solution's balance (RMS, n = 8 mesh)\n")
    md.append(table(["term", "RMS"], [[k, v] for k, v in sizes_t.items()]))
    md.append("")

    # time
    t0 = time.perf_counter()
    trows = V.temporal_study(n=8, steps=steps, t_end=1.0)
    wall = time.perf_counter() - t0
    body, rates = rate_rows(trows, "dt", FIELDS)
    for r, row in zip(trows, body):
        row[0] = f"{r['steps']} (Δt = {r['dt']:g} s)"
    plots["time"] = trows
    md.append(f"### Backward Euler: 8³ hexahedra, errors at t = 1 s ({wall:.0f} s)\n")
    md.append(table(["steps", "‖e_u‖ L2", "rate", "‖∇e_u‖ L2", "rate", "‖e_ϑ‖ L2 (K)", "rate",
                     "‖∇e_ϑ‖ L2", "rate"], body))
    for k in FIELDS:
        last = rates[k][-2:]
        check("1 MMS time", f"{k} rate within 0.1 of 1 over the last two refinements "
              f"({', '.join(f'{v:.3f}' for v in last)})", np.all(np.abs(last - 1) < 0.1))
    md.append("")

    # patch test
    prow = []
    for cell in ("hexahedron", "tetrahedron"):
        p = V.ManufacturedProblem(V.unit_cube(3, cell), V.affine_solution, mode="spatial", dt=0.5)
        p.step(0.5)
        e = p.errors()
        p.destroy()
        prow.append([cell] + [e[k] for k in FIELDS])
        check("1 MMS patch", f"{cell}: affine (u, ϑ) reproduced (errors {e['u_L2']:.1e} mm, "
              f"{e['T_L2']:.1e} K)", e["u_L2"] < 1e-10 and e["T_L2"] < 1e-8)
    md.append("### Patch test: the affine solution on 3³ cells, one step\n")
    md.append(table(["cell"] + list(FIELDS), prow))
    md.append("")
    return "\n".join(md), plots


def _u_rates(rows):
    good = [r for r in rows if "failed" not in r]
    if len(good) < 2:
        return "no rate"
    rates = V.observed_rates([r["h"] for r in good], [r["u_L2"] for r in good])
    return "u L2 rates " + ", ".join(f"{v:.2f}" for v in rates)


def _notes(plots, sens, qdiff):
    """The observations of the sensitivity runs, in words, from their numbers."""
    tet = plots["tetrahedron"]
    r48 = V.observed_rates([r["h"] for r in tet], [r["u_L2"] for r in tet])[-1]
    r30 = _u_rates(sens["tetrahedron, ν = 0.3"])
    fails = {k: [f"n = {r['n']}: Newton failed ({r['failed']})" for r in v if "failed" in r]
             for k, v in sens.items()}
    a48, a30 = "hexahedron, ν = 0.48, amplitude 2", "hexahedron, ν = 0.3, amplitude 2"
    return (f"**Notes.**  Quadrature degree 4 changes the errors of the two finest meshes by "
            f"at most {qdiff:.1e} (relative): degree 2 keeps the rates.  With the skin's "
            f"ν = 0.48 the last tetrahedral L2 rate of u is {r48:.3f}; at ν = 0.3 the same "
            f"study gives {r30}: the difference is the mild volumetric locking of P1 at "
            f"λ/μ = 24.  At twice the amplitude (RMS ‖Grad u‖ ≈ 0.44, J up to 1.3): ν = 0.48 "
            f"gives {_u_rates(sens[a48])}{'; ' + '; '.join(fails[a48]) if fails[a48] else ''}"
            f", ν = 0.3 gives {_u_rates(sens[a30])}"
            f"{'; ' + '; '.join(fails[a30]) if fails[a30] else ''}.  Large volume changes of "
            "the nearly incompressible layers are at the limit of P1/Q1 displacement "
            "elements on meshes of this size.")


# ------------------------------------------------------- rung 2: tangent, Newton
def rung_tangent():
    out = V.tangent_check(load_config(VCONF / "taylor.yaml"))
    md = [f"Config `configs/verification/taylor.yaml` ({out['dofs']} dofs), state "
          "`deformed_heated_state` (w_n at 0.8 of it, Δt = 0.5 s).\n"]
    for direction, res in out["taylor"].items():
        rows = []
        for i, e in enumerate(res["eps"]):
            rows.append([e] + sum(([res[b]["r0"][i], res[b]["r1"][i],
                                    res[b]["order1"][i - 1] if i else np.nan]
                                   for b in ("u", "T")), []))
        what = {"u": "random dof values of u, up to 1e-3 mm; ϑ unchanged",
                "T": "random dof values of ϑ, up to 0.1 K; u unchanged",
                "u+T": "random dof values of both, up to 1e-3 mm and 0.1 K"}[direction]
        md.append(f"**Direction {direction}** ({what})\n")
        md.append(table(["ε", "r0 u", "r1 u", "order", "r0 ϑ", "r1 ϑ", "order"], rows))
        md.append("")
        for b in ("u", "T"):
            if direction == "T":
                r0, r1 = np.array(res[b]["r0"]), np.array(res[b]["r1"])
                check("2 Taylor", f"direction ϑ, block {b}: remainder at round-off "
                      f"(max r1/r0 = {np.max(r1 / r0):.1e}; R is affine in ϑ)",
                      np.all(r1 < 1e-9 * r0))
            else:
                o = min(res[b]["order1"])
                check("2 Taylor", f"direction {direction}, block {b}: min order {o:.3f} ≥ 1.9",
                      o >= 1.9)
    hist = out["newton"]["history"]
    r, order = V.quadratic_tail(hist)
    md.append("**Newton** from w_n to the scene's data at t = 0.5 s (indenter 0.1 mm, patch "
              "60 °C), full steps:\n")
    md.append(table(["iteration", "‖R_u‖ (N)", "‖R_ϑ‖ (N mm/s)", "max_f ‖R_f‖/‖R_f⁰‖"],
                    [[k, h["u"], h["T"], rk] for k, (h, rk) in enumerate(zip(hist, r))]))
    md.append(f"\nObserved order (slope of log r_k+1 against log r_k, last three steps above "
              f"1e-14): **{order:.3f}**\n")
    check("2 Newton", f"converged ({out['newton']['reason']}), order {order:.3f} ≥ 1.8",
          out["newton"]["reason"].startswith("CONVERGED") and order >= 1.8 and r[-1] < 1e-12)
    return "\n".join(md), out


# ------------------------------------------------------------ rung 3: analytic
def rung_analytic(work: Path):
    md = []
    # a. through the CLI
    cfg_path = VCONF / "free_expansion.yaml"
    cmd = [sys.executable, "-m", "skin_fenicsx", "run", str(cfg_path), "--output",
           str(work / "free_expansion"), "--overwrite", "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    cfg = load_config(cfg_path)
    a = A.check_free_expansion(cfg, work / "free_expansion", run=False)
    rel = lambda p: abs(p[0] - p[1]) / abs(p[1])  # noqa: E731
    md.append("### a. Free thermal expansion (`skin-fenicsx run "
              "configs/verification/free_expansion.yaml`)\n")
    md.append(f"Uniform ϑ − ϑ0 = {cfg.T_initial - cfg.T_core:g} K, α = {cfg.layers[0].alpha:g}"
              f"/K: the stretch solving P(sI, ϑ) = 0 is s = {a['stretch']:.12f} (the linear "
              f"estimate 1 + αΔϑ would be {1 + cfg.layers[0].alpha * (cfg.T_initial - cfg.T_core):g}).\n")
    md.append(table(["quantity", "run (summary.json)", "closed form", "relative error"], [
        ["min J", a["J"][0], a["J"][1], rel(a["J"])],
        ["max ‖E‖", a["green_strain_norm"][0], a["green_strain_norm"][1],
         rel(a["green_strain_norm"])],
        ["max ‖σ‖ (N/mm²)", a["cauchy_stress_norm"][0], 0.0,
         a["cauchy_stress_norm"][0] / a["stress_scale"]]]))
    md.append(f"\n(‖σ‖ relative to the confined thermal stress 3ακ|Δϑ| = {a['stress_scale']:.3g} "
              "N/mm².)\n")
    check("3a free expansion", "J, ‖E‖ to 1e-9, ‖σ‖ < 1e-9 of 3ακΔϑ",
          rel(a["J"]) < 1e-9 and rel(a["green_strain_norm"]) < 1e-9
          and a["cauchy_stress_norm"][0] < 1e-9 * a["stress_scale"])

    # b. compression
    md.append("### b. Homogeneous compression of the dermis to 70 % at 57 °C\n")
    rows = []
    for name in ("confined_compression", "uniaxial_compression"):
        b = A.check_compression(load_config(VCONF / f"{name}.yaml"), work / name)
        scale = max(abs(p) for p in b["P_closed"])
        rows.append([name, ", ".join(f"{s:.6f}" for s in b["stretches"]),
                     f"{b['P_closed'][0]:.6g}", f"{b['P_closed'][2]:.6g}",
                     b["P_max_abs_error"], b["top_force"][0], rel(b["top_force"]),
                     rel(b["cauchy_stress_norm"])])
        check("3b compression", f"{name}: P per cell to 1e-9, force, J, ‖E‖, ‖σ‖ to 1e-9",
              b["P_max_abs_error"] < 1e-9 * scale and rel(b["top_force"]) < 1e-9
              and rel(b["J"]) < 1e-9 and rel(b["green_strain_norm"]) < 1e-9
              and rel(b["cauchy_stress_norm"]) < 1e-9)
    md.append(table(["config", "stretches", "P_xx (N/mm²)", "P_zz (N/mm²)",
                     "max over cells of abs(P_h − P)", "top force (N)", "rel. error",
                     "‖σ‖ rel. error"], rows))
    md.append("")

    # c. Pennes
    c = A.check_pennes(load_config(VCONF / "pennes_steady.yaml"), work / "pennes")
    errs = [l["max_error"] for l in c["levels"]]
    rates = np.concatenate([[np.nan], np.log(np.array(errs[:-1]) / errs[1:]) / np.log(2)])
    md.append("### c. Steady Pennes through the four layers (`pennes_steady.yaml`)\n")
    md.append("Top 25 °C, bottom 37 °C, perfusion and metabolism of Table 1; maximum nodal "
              "error on the line x = y = 0 against the piecewise closed form (exponentials in "
              "the perfused dermis and fat, parabolas in the epidermis).  Closed-form flux at "
              "the interfaces (left/right): " + "; ".join(f"{l:.9f}/{r:.9f}"
                                                          for l, r in c["interface_flux"])
              + " N/mm².\n")
    md.append(table(["cells through the stack", "largest h (mm)", "max error (K)", "rate"],
                    [[l["cells"], l["h_max"], l["max_error"], rt]
                     for l, rt in zip(c["levels"], rates)]))
    md.append("")
    check("3c Pennes", f"max error {errs[-1]:.2e} K < 1e-3 K, rates "
          f"{', '.join(f'{v:.3f}' for v in rates[-2:])} within 0.1 of 2",
          errs[-1] < 1e-3 and np.all(np.abs(rates[-2:] - 2) < 0.1))

    # d. erfc
    d = A.check_erfc(load_config(VCONF / "erfc_transient.yaml"), work / "erfc",
                     levels=((1, 1), (2, 4), (4, 16)))
    md.append("### d. Sudden surface heating of one layer against erfc (`erfc_transient.yaml`)"
              "\n")
    md.append(f"37 → 90 °C at t = 0, diffusivity κ = k0/(ρc) = {d['diffusivity']:.5f} mm²/s; "
              "maximum error over the probes (depth 0.05–0.7 mm).  Each level halves h and "
              "quarters Δt.\n")
    rows, prev = [], None
    for l in d["levels"]:
        e = np.array(l["max_error"])
        order = np.log(prev / e) / np.log(2) if prev is not None else [np.nan] * len(e)
        rows.append([f"h = {l['h']:g} mm, Δt = {l['dt']:g} s"]
                    + sum(([ei, oi] for ei, oi in zip(e, order)), []))
        prev = e
    md.append(table(["level"] + sum(([f"error t={t:g} s (K)", "order"] for t in d["times"]),
                                    []), rows))
    md.append("")
    e1, e2 = (np.array(l["max_error"]) for l in d["levels"][:2])
    o = np.log(e1 / e2) / np.log(2)
    check("3d erfc", f"errors < 1 % of Δϑ, order {', '.join(f'{v:.3f}' for v in o)} within 0.1 "
          "of 2 (first two levels, as in the test)",
          np.all(e1 < 0.01 * d["dT"]) and np.all(e2 < 0.01 * d["dT"])
          and np.all(np.abs(o - 2) < 0.1))
    return "\n".join(md), dict(pennes=c, erfc=d)


# -------------------------------------------------------------- rung 4: energy
def rung_energy():
    e = V.energy_balance(load_config(VCONF / "energy_rigid.yaml"))
    md = ["Config `configs/verification/energy_rigid.yaml`: rigid conductor, the paper's four "
          "layers, patch at 90 °C then 37 °C, Newton cooling, perfusion and metabolism on.\n",
          table(["t (s)", "Δ stored (mJ)", "Dirichlet faces", "Newton cooling", "sources",
                 "stored − supplied"],
                [[s["t"], s["stored_change"], s["dirichlet"], s["cooling"], s["source"],
                  s["stored_change"] - s["dirichlet"] - s["cooling"] - s["source"]]
                 for s in e["steps"]]),
          "",
          f"Over the run: stored {e['stored_change']:.10g} mJ, supplied {e['supplied']:.10g} mJ "
          f"(Dirichlet {e['dirichlet']:.6g}, cooling {e['cooling']:.6g}, sources "
          f"{e['source']:.6g}); relative error **{e['relative_error']:.2e}**.\n"]
    check("4 energy", f"relative error {e['relative_error']:.1e} < 1e-6",
          e["relative_error"] < 1e-6)
    return "\n".join(md), e


# ------------------------------------------------------------------------ plot
def plot(path: Path, mms, tangent, analytic):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    styles = {"u_L2": ("o-", "u, L2"), "u_H1": ("s-", "u, H1"), "T_L2": ("^--", "ϑ, L2"),
              "T_H1": ("v--", "ϑ, H1")}
    for ax, cell in zip(axes[0, :2], ("hexahedron", "tetrahedron")):
        rows = mms[cell]
        h = np.array([r["h"] for r in rows])
        for k, (st, lab) in styles.items():
            e = np.array([r[k] for r in rows])
            ax.loglog(h, e / e[-1], st, label=lab)
        ax.loglog(h, (h / h[-1]) ** 2, "k:", label="h²")
        ax.loglog(h, h / h[-1], "k-.", label="h")
        ax.set(title=f"MMS, {cell} (errors / finest)", xlabel="h (mm)")
        ax.legend(fontsize=8)
    rows = mms["time"]
    dt = np.array([r["dt"] for r in rows])
    ax = axes[0, 2]
    for k, (st, lab) in styles.items():
        e = np.array([r[k] for r in rows])
        ax.loglog(dt, e / e[-1], st, label=lab)
    ax.loglog(dt, dt / dt[-1], "k-.", label="Δt")
    ax.set(title="MMS, backward Euler (errors / finest)", xlabel="Δt (s)")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    res = tangent["taylor"]["u+T"]
    eps = np.array(res["eps"])
    for b, st in (("u", "o-"), ("T", "s--")):
        ax.loglog(eps, res[b]["r0"], st, label=f"‖R(w+εδ) − R(w)‖, {b}")
        ax.loglog(eps, res[b]["r1"], st, label=f"… − ε J δ, {b}")
    ax.loglog(eps, res["u"]["r1"][0] * (eps / eps[0]) ** 2, "k:", label="ε²")
    ax.set(title="Taylor test (direction u+ϑ)", xlabel="ε")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    r, _ = V.quadratic_tail(tangent["newton"]["history"])
    ax.semilogy(range(len(r)), r, "o-")
    ax.set(title="Newton: max_f ‖R_f‖/‖R_f⁰‖", xlabel="iteration")
    ax = axes[1, 2]
    p = analytic["pennes"]["levels"]
    h = np.array([l["h_max"] for l in p])
    ax.loglog(h, [l["max_error"] for l in p], "o-", label="Pennes steady, max error (K)")
    ax.loglog(h, p[-1]["max_error"] * (h / h[-1]) ** 2, "k:", label="h²")
    d = analytic["erfc"]["levels"]
    hd = np.array([l["h"] for l in d])
    for j, t in enumerate(analytic["erfc"]["times"]):
        ax.loglog(hd, [l["max_error"][j] for l in d], "s--", label=f"erfc, t = {t:g} s")
    ax.set(title="Analytic solutions", xlabel="h (mm)  (erfc: Δt ∝ h²)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs", type=Path, default=ROOT / "docs", help="output folder")
    ap.add_argument("--workdir", type=Path, default=None, help="run folder (default: temporary)")
    args = ap.parse_args(argv)
    from mpi4py import MPI

    if MPI.COMM_WORLD.size != 1:
        print("scripts/verify.py runs serially", file=sys.stderr)
        return 2
    wall0 = time.perf_counter()
    work = args.workdir or Path(tempfile.mkdtemp(prefix="skin-verify-"))
    work.mkdir(parents=True, exist_ok=True)
    timings = {}

    def timed(name, fn, *a):
        t0 = time.perf_counter()
        out = fn(*a)
        timings[name] = time.perf_counter() - t0
        print(f"[verify] {name}: {timings[name]:.0f} s", flush=True)
        return out

    md_mms, mms = timed("1 MMS", rung_mms, (2, 4, 8, 16), (4, 8, 16, 32))
    md_tan, tangent = timed("2 tangent", rung_tangent)
    md_ana, analytic = timed("3 analytic", rung_analytic, work)
    md_en, _ = timed("4 energy", rung_energy)
    args.docs.mkdir(parents=True, exist_ok=True)
    plot(args.docs / "verification.png", mms, tangent, analytic)
    total = time.perf_counter() - wall0
    passed = all(ok for _, _, ok in CHECKS)
    text = TEMPLATE.format(
        date=datetime.datetime.now().strftime("%Y-%m-%d %H:%M"), rev=revision(),
        versions=", ".join(f"{k} {v}" for k, v in compat.versions().items()),
        total=total, timings=", ".join(f"{k} {v:.0f} s" for k, v in timings.items()),
        summary=table(["rung", "criterion", "result"],
                      [[r, c, "pass" if ok else "**FAIL**"] for r, c, ok in CHECKS]),
        verdict="All criteria pass." if passed else "**Some criteria FAIL (see the table).**",
        p=V.MMS_PARAMETERS, mms=md_mms, tangent=md_tan, analytic=md_ana, energy=md_en)
    (args.docs / "verification.md").write_text(text)
    print(f"[verify] wrote {args.docs / 'verification.md'} and verification.png "
          f"in {total:.0f} s: {'all pass' if passed else 'FAILURES'}")
    return 0 if passed else 1


TEMPLATE = """# Verification of skin_fenicsx

Made by `.venv/bin/python scripts/verify.py` (`make verify`), serially, on {date}, git
revision {rev}; {versions}.  Wall time {total:.0f} s ({timings}).  The same criteria are
asserted by `tests/test_verification.py` and `tests/test_analytic.py`, which run in CI
(`make test`: serially, then on 2 ranks; alone: `.venv/bin/python -m pytest -s
tests/test_verification.py tests/test_analytic.py`, and under `mpirun -n 2 ... -m "not
serial"`).  {verdict}

![convergence plots](verification.png)

## Summary

{summary}

## 1. Manufactured solutions of the fully coupled problem

Code: `skin_fenicsx/verification.py`.  Every term of the model specification is on:
finite-strain P = ∂Ψ/∂F (eq. 8 of McBride et al. 2016, by UFL `diff`), thermal expansion,
thermoelastic heating H_e with the backward-Euler Ḟ, the Duhamel flux Q = −k0 C⁻¹ Grad ϑ,
Pennes perfusion and metabolism per current volume (×J), and Newton cooling with the
Nanson area ratio a = J √(N·C⁻¹N) of the discrete u.

* **Domain and boundary data.**  Unit cube (mm), built with `dolfinx.mesh.create_unit_cube`
  (hexahedra: n³ cells; tetrahedra: 6n³).  On the top face Z = 1 the exact dead-load
  traction P N and the exact outward heat flux Q·N, the latter as Newton cooling
  h a (ϑ − ϑ_ext) (a from the discrete u) plus the remaining flux data; on the other five
  faces u and ϑ are the exact solution (Dirichlet, interpolated).
* **Data from the same UFL.**  B = −Div P(u*, ϑ*), r = c_F ϑ̇* + Div Q* − J q* + H_e*, traction
  and flux data are built from the exact (u*, ϑ*) with the functions of
  `skin_fenicsx/constitutive.py` and enter `weakform.coupled_residual` as `body_force`,
  `extra_supply`, `flux_data`/`ds_flux`.
* **Space.**  (u*, ϑ*) = `smooth_solution`: sines and cosines in X, affine in t,
  (u*, ϑ* − ϑ0) = (1 + t/2)(U(X), Θ(X)).  One step 0 → 1 s from the exact previous state;
  the rates in r use the backward-Euler difference, which for an affine t is exact, so the
  error is the spatial error alone.  Quadrature degree 2 (the project's default) in the
  solve, degree 6 in the error integrals; errors at t = 1 s.  "H1" is the seminorm
  ‖∇e‖ in L2.
* **Time.**  `affine_solution`: u* = (1 + 0.8 sin 2t) G X, ϑ* = ϑ0 + (1 − 0.5 cos 3t) a·X + 2e^(−t),
  exact time derivatives in r, steps of Δt from the interpolated initial state on a fixed
  8³ hexahedral mesh.  P1/Q1 contain affine fields, so the spatial error is negligible and
  the error is that of backward Euler.
* **Parameters** (`MMSParameters`): the dermis of Table 1 (E = {p.E} N/mm², ν = {p.nu},
  ρ = {p.rho:g} kg/mm³, c = {p.c:g} N mm/(kg K), k0 = {p.k0} N/(s K)), with four values scaled so
  that each term is a fair part of the balance on a 1 mm cube: α = {p.alpha:g}/K (×10),
  ω_b = {p.omega_b}/s (×100), q_met = {p.q_met} N/(mm² s) (×1000), h = {p.h} N/(mm s K) (×50);
  ϑ0 = ϑ_art = {p.T0} K, ϑ_ext = {p.T_ext} K.
* **Newton** tolerances 1e-11 relative per field, so the algebraic error is negligible.

{mms}

## 2. Consistency of the tangent and Newton's convergence

Taylor test on the assembled residual and Jacobian of a scene's problem (`SkinProblem`,
built from a config, every term on, Nanson cooling): r0(ε) = ‖R(w + εδ) − R(w)‖ must fall
like ε, r1(ε) = ‖R(w + εδ) − R(w) − ε J δ‖ like ε², per field block.  No boundary
conditions are applied, so the whole form is checked.  R is affine in ϑ at fixed u (P and
H_e are linear in ϑ, so are Pennes and cooling), so along a pure-ϑ direction r1 is
round-off.

{tangent}

## 3. Analytic solutions through configs and the run path

Configs in `configs/verification/`; closed forms in `skin_fenicsx/analytic.py` (NumPy/SciPy
only).  Each run goes through `skin_fenicsx.scene.run_scene` (3a through the `skin-fenicsx
run` command), and the values compared are read back from the run's `summary.json` and
`probes.csv`; 3b also solves the same config with `build_problem` + `TimeStepper` to compare
every component of P in every cell and the reaction force on the top face (sum of the u_z
residual rows there).

{analytic}

## 4. Energy balance

Stored heat E = ∫ c_F (ϑ − ϑ0) dV.  Per step the boundary heat is the Newton cooling
−Δt ∫ h (ϑ − ϑ_ext) dA plus the heat through the Dirichlet faces (Δt times the sum of the
residual, assembled without boundary conditions, over the Dirichlet dofs: the discrete
reaction), and the source heat is Δt ∫ (q_per + q_met) dV.

{energy}
"""

if __name__ == "__main__":
    sys.exit(main())
