"""Weak and strong scaling of the linear stacks on the nested levels of the demo mesh.

Every case is the paper's coupled indenter scene (configs/full.yaml) on mesh G1 (the
demo mesh) at ``mesh.refine`` level k, run over its first ``T_END`` seconds in steps of
0.5 s (the shock of the 90 °C patch at t = 0 and the step after), as its own
``mpirun -n RANKS`` job through the benchmark worker of :mod:`.bench`.  Two stacks:

* ``fs-direct``, the default below the crossover: ϑ-then-u block Gauss-Seidel under GMRES,
  MUMPS factors of both blocks, kept by the cost rule;
* ``fs-mg``: the same block Gauss-Seidel with BoomerAMG on ϑ and geometric multigrid on u
  (:mod:`skin_fenicsx.solve.multigrid`), also kept by the cost rule.

The report gives, per case, wall time per step and its parts (assembly, preconditioner
set-up, the rest of the solve), Newton and linear iterations, the peak memory per rank;
the fitted growth exponents of time and memory against dofs; the crossover size; 1
against 2 ranks; and a projection to 64 and 1,024 ranks.  ``scripts/scaling.py`` is the
command line; it writes docs/scaling.md and docs/scaling.png.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import bench
from .bench import Case
from .report import fmt, stack_line, table

__all__ = ["T_END", "SIZES", "DIRECT_SIZES", "cases", "run_all", "summarise", "fit_exponent",
           "crossover", "render"]

T_END = 1.0
DT = 0.5
#: Nested levels of the demo mesh: 6,000 / 41,876 / 312,132 / 2,410,436 dofs.
SIZES = ("G1L0", "G1L1", "G1L2", "G1L3")
#: The direct stack's sizes: at level 3 the block factors would need about
#: (memory per dof at level 2) x (growth) beyond the machine's 24 GB (see the report).
DIRECT_SIZES = ("G1L0", "G1L1", "G1L2", "PL0")
#: The paper's mesh (92,500 dofs; multigrid coarsens it twice, to 6 x 6 x 9 cells), on 2
#: ranks only: where configs/full.yaml sits against the crossover.
PAPER = "PL0"
STACKS = ("fs-direct", "fs-mg")
TARGETS = dict(iterations=1.5, time_exponent=1.15, memory_ratio=2.0)
#: The whole paper scene (configs/full.yaml, 0-50 s) with each stack on 2 ranks, stored
#: under OUT/whole/: set-up weighs less over 100 steps than over the first two.
WHOLE = tuple(Case("P", 0.5, stack, 2, 50.0) for stack in STACKS)


def cases(ranks=(1, 2), sizes=SIZES + (PAPER,), stacks=STACKS) -> list[Case]:
    """The cases: every size × stack × rank count (direct only up to its largest size,
    the paper's mesh on 2 ranks only)."""
    out = []
    for size in sizes:
        for stack in stacks:
            if stack == "fs-direct" and size not in DIRECT_SIZES:
                continue
            for n in ranks:
                if size != PAPER or n == 2:
                    out.append(Case(size, DT, stack, n, T_END))
    return out


def run_all(out: Path, case_list, force: bool = False) -> list:
    """Run (or reuse) every case; [(case, result)] in order."""
    return [(c, bench.run_case(out, c, force=force)) for c in case_list]


def summarise(result: dict) -> dict | None:
    """Per-step figures of one result (None if it did not complete)."""
    recs = result.get("records") or []
    if not recs or not str(result.get("status", "")).startswith("completed"):
        return None
    n = len(recs)
    newton = sum(r["newton"] for r in recs)
    setup = sum(r.get("setup", 0.0) for r in recs)
    solve = sum(r["solve"] for r in recs)
    mem = result.get("peak_rss_mb") or [float("nan")]
    dofs = result.get("dofs") or 0
    return dict(dofs=dofs, steps=n, newton=newton / n,
                linear=sum(r["linear"] for r in recs) / max(newton, 1),
                step=sum(r["wall"] for r in recs) / n,
                assemble=sum(r["assemble"] for r in recs) / n, setup=setup / n,
                solve=(solve - setup) / n, mem_rank=max(mem),
                kb_per_dof=1024.0 * sum(mem) / max(dofs, 1), ranks=result.get("ranks"),
                load=(result.get("load_start"), result.get("load_end")),
                revision=result.get("revision"))


def fit_exponent(x, y) -> float | None:
    """The least-squares slope of log y against log x (None with fewer than 2 points)."""
    pts = [(a, b) for a, b in zip(x, y) if a and b and a > 0 and b > 0]
    if len(pts) < 2:
        return None
    lx, ly = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(lx, ly, 1)[0])


def crossover(direct: dict, mg: dict) -> float | None:
    """The dofs where the time per step of the two stacks is equal (log-log interpolation
    between the two sizes that bracket it; None where mg never wins or always does)."""
    common = sorted(set(direct) & set(mg))
    prev = None
    for d in common:
        r = mg[d] / direct[d]
        if prev is not None and prev[1] >= 1.0 > r:
            (d0, r0) = prev
            s = math.log(r0) / (math.log(r0) - math.log(r))
            return float(math.exp(math.log(d0) + s * (math.log(d) - math.log(d0))))
        prev = (d, r)
    return None


def _rows(results) -> dict:
    """{(stack, ranks): {size: summary}} of the completed cases."""
    out: dict = {}
    for case, res in results:
        s = summarise(res)
        if s is not None:
            out.setdefault((case.stack, case.ranks), {})[case.mesh] = s
    return out


def _case_table(rows: dict) -> str:
    head = ["stack", "ranks", "level", "dofs", "steps", "Newton / step", "linear / Newton",
            "wall s / step", "assembly s / step", "set-up s / step", "solve s / step",
            "peak MB / rank", "kB / dof (all ranks)", "load start-end"]
    body = []
    for (stack, ranks), by_size in sorted(rows.items()):
        for size, s in sorted(by_size.items(), key=lambda kv: kv[1]["dofs"]):
            body.append([stack, ranks, size, s["dofs"], s["steps"], s["newton"], s["linear"],
                         s["step"], s["assemble"], s["setup"], s["solve"], s["mem_rank"],
                         s["kb_per_dof"], f"{fmt(s['load'][0], 2)}-{fmt(s['load'][1], 2)}"])
    return table(head, body)


def _growth(rows: dict, ranks: int) -> tuple[list, dict]:
    """Growth lines and figures {stack: {exponent_time, exponent_memory, its_ratio}}."""
    lines, figs = [], {}
    for stack in STACKS:
        by = {s["dofs"]: s for k, s in rows.get((stack, ranks), {}).items() if k in SIZES}
        big = {d: s for d, s in by.items() if d >= 1e4}
        if len(big) < 2:
            continue
        d = sorted(big)
        et = fit_exponent(d, [big[x]["step"] for x in d])
        em = fit_exponent(d, [big[x]["kb_per_dof"] * x for x in d])
        lin = [big[x]["linear"] for x in d]
        kb = [big[x]["kb_per_dof"] for x in d]
        net = _net_kb_per_dof(by, d)
        figs[stack] = dict(time=et, memory=em, its_ratio=max(lin) / max(min(lin), 1e-12),
                           mem_ratio=max(kb) / min(kb), dofs=(d[0], d[-1]),
                           net_ratio=max(net) / min(net) if net else None)
        lines.append(f"- `{stack}`, {ranks} rank(s), {d[0]:,} to {d[-1]:,} dofs: time per "
                     f"step grows as dofs^{fmt(et, 3)}, memory as dofs^{fmt(em, 3)}; linear "
                     f"iterations per Newton step from {fmt(min(lin), 3)} to "
                     f"{fmt(max(lin), 3)} (ratio {fmt(max(lin) / min(lin), 3)}); memory per "
                     f"dof from {fmt(min(kb), 3)} to {fmt(max(kb), 3)} kB"
                     + (f", net of the smallest run's footprint from {fmt(min(net), 3)} to "
                        f"{fmt(max(net), 3)} kB." if net else "."))
    return lines, figs


def _net_kb_per_dof(by: dict, sizes: list) -> list:
    """Memory per dof above the footprint of the smallest run (libraries, the Python
    interpreter, form kernels: about 200 MB per process whatever the size), in kB."""
    if not by or min(by) in sizes:
        return []
    d0 = min(by)
    m0 = by[d0]["kb_per_dof"] * d0
    return [(by[x]["kb_per_dof"] * x - m0) / (x - d0) for x in sizes]


def _targets(figs: dict) -> list[str]:
    f = figs.get("fs-mg")
    if f is None:
        return ["- The multigrid stack has fewer than two sizes above 10⁴ dofs: no fit."]
    t = TARGETS
    checks = [("linear iterations per Newton step within a factor of "
               f"{t['iterations']:g}", f["its_ratio"], f["its_ratio"] <= t["iterations"]),
              (f"time per step growing no faster than dofs^{t['time_exponent']:g}", f["time"],
               f["time"] is not None and f["time"] <= t["time_exponent"]),
              (f"memory per dof constant within a factor of {t['memory_ratio']:g}",
               f["mem_ratio"], f["mem_ratio"] <= t["memory_ratio"])]
    if f.get("net_ratio") is not None:
        checks.append(("the same, net of the smallest run's footprint per process",
                       f["net_ratio"], f["net_ratio"] <= t["memory_ratio"]))
    return [f"- {what}: measured {fmt(val, 3)}, {'met' if ok else 'NOT met'}."
            for what, val, ok in checks]


def _strong(rows: dict) -> list[str]:
    lines = []
    for stack in STACKS:
        one, two = rows.get((stack, 1), {}), rows.get((stack, 2), {})
        if not one:
            continue
        for size in sorted(set(one) & set(two), key=lambda k: one[k]["dofs"]):
            a, b = one[size], two[size]
            lines.append(f"- `{stack}` {size} ({a['dofs']:,} dofs): {fmt(a['step'], 3)} s per "
                         f"step on 1 rank, {fmt(b['step'], 3)} s on 2: speed-up "
                         f"{fmt(a['step'] / b['step'], 3)}; linear iterations per Newton step "
                         f"{fmt(a['linear'], 3)} and {fmt(b['linear'], 3)}.")
    return lines


def _projection(rows: dict, figs: dict) -> list[str]:
    """64 and 1,024 ranks on paper, from the measured per-rank costs."""
    two = rows.get(("fs-mg", 2), {})
    if not two:
        return ["No multigrid run on 2 ranks: no projection."]
    big = max(two.values(), key=lambda s: s["dofs"])
    per_rank = big["dofs"] / 2
    nodes = per_rank / 4
    halo = 6 * nodes ** (2 / 3) / nodes  # ghost share of a cube-shaped part
    its = big["linear"]
    lines = [
        f"The largest multigrid run holds {per_rank:,.0f} dofs per rank "
        f"({big['step']:.3g} s per step, {big['newton']:.3g} Newton and {its:.3g} linear "
        "iterations per Newton step, "
        f"{big['mem_rank']:.0f} MB per rank).  Weak scaling keeps that load per rank: "
        f"64 ranks hold {64 * per_rank / 1e6:.3g} million dofs (mesh.refine one level "
        f"up is ×8 dofs for ×8 ranks), 1,024 ranks {1024 * per_rank / 1e6:.3g} million.",
        "",
        "What stays constant per rank, if the iteration counts stay as measured: the "
        "assembly and the smoother work (local to the cells and columns of a rank), the "
        "matrix-vector products and the Galerkin products Pᵀ A P (nearest-neighbour "
        f"communication; the ghost layer of a cube-shaped part of this size is about "
        f"{100 * halo:.2g} % of its nodes).  Published weak scaling of the same components: "
        "geometric and smoothed-aggregation multigrid for elasticity in PETSc kept its "
        "iteration counts and about 60-80 % parallel efficiency from 1 to several thousand "
        "processors (M. Adams et al., Ultrascalable implicit finite element analyses in solid "
        "mechanics with over a half a billion degrees of freedom, SC 2004); BoomerAMG, the "
        "temperature block here, was scaled to 10⁵ cores (A. Baker, R. Falgout, T. Kolev, "
        "U. Yang, Scaling hypre's multigrid solvers to 100,000 cores, 2012).",
        "",
        "Where this projection breaks:",
        "",
        "- The coarse level does not grow with the fine one here: every level of G1 coarsens "
        "to level 0 (4,500 displacement dofs), factorised by MUMPS over all ranks.  On 1,024 "
        "ranks a 4,500-dof factorisation is latency-bound (a few dofs per rank); it would "
        "have to be gathered on a subset of ranks (PCTELESCOPE) or coarsened further with "
        "AMG.  The coarsest level is also where the layers are least resolved: level 0 has "
        "one cell through the stratum corneum.",
        "- The column smoother uses each rank's part of a column.  The mesh partitioner "
        "cuts columns; every cut makes shorter blocks, and the iterations grow: "
        + _column_effect(rows) + "  At 1,024 ranks most columns are cut several times "
        "unless the partition is made by columns (a 2D partition of the top surface, "
        "extruded), which dolfinx allows through a custom partitioner but this code does "
        "not do.",
        "- The lattice tables that number the coarse dofs are gathered on every rank "
        "(8 bytes per coarse dof): 0.1 GB per rank at 10⁸ dofs, too much beyond that.  A "
        "distributed numbering would remove this.",
        "- dolfinx 0.5.2 (Debian 12) collapses the displacement and temperature sub-spaces "
        "serially per rank in a time that grows faster than linearly; this is set-up, "
        "outside the time per step, but it is part of the wall time of a large run.",
        "- The direct stack does not scale at all: its memory grows as reported above, and "
        "MUMPS's factorisation does not weak-scale (fill of 3D nested dissection grows as "
        "n^(4/3), work as n²).",
    ]
    return lines


def _direct_limit(rows: dict) -> str:
    """Why the direct stack stops below the largest size: its memory, extrapolated."""
    by = {k: v for k, v in rows.get(("fs-direct", 2), {}).items() if k in SIZES}
    top = SIZES[-1]
    if len(by) < 2 or top in by:
        return ""
    d = sorted(s["dofs"] for s in by.values())
    mem = {s["dofs"]: s["mem_rank"] for s in by.values()}
    e = fit_exponent(d[-2:], [mem[x] for x in d[-2:]])
    mg_top = rows.get(("fs-mg", 2), {}).get(top)
    if e is None or mg_top is None:
        return ""
    need = mem[d[-1]] * (mg_top["dofs"] / d[-1]) ** e
    return (f"`fs-direct` did not run at {top}: its peak memory per rank on 2 ranks grew as "
            f"dofs^{fmt(e, 3)} between the two largest sizes it ran, which extrapolates to "
            f"{need / 1024:.0f} GB per rank at {mg_top['dofs']:,} dofs, against 24 GB for the "
            "whole machine (and sparse direct fill grows faster than that asymptotically).")


def _whole_scene(out: Path) -> list[str]:
    """The crossover check on a whole run: configs/full.yaml to 50 s with both stacks."""
    got = [(c, bench._load(Path(out) / "whole", c)) for c in WHOLE]
    got = [(c, r) for c, r in got if r is not None]
    if not got:
        return ["The whole paper scene was not run with both stacks (scripts/scaling.py "
                "--whole)."]
    lines = ["The paper's scene to 50 s (configs/full.yaml, 92,500 dofs, 100 steps, 2 "
             "ranks), where the preconditioner set-up is spread over more steps than in the "
             "two-step cases above:", ""]
    for c, r in got:
        ps = bench.per_step(r)
        mem = max(r.get("peak_rss_mb") or [float("nan")])
        lines.append(f"- `{c.stack}`: {r['status'][:60]}; {fmt(r['wall_s'], 4)} s in all, "
                     f"{ps['steps']} steps, {fmt(ps['newton'], 3)} Newton and "
                     f"{fmt(ps['linear'] / max(ps['newton'], 1e-12), 3)} linear iterations "
                     f"per Newton step, {r.get('pc_setups', '?')} preconditioner set-ups, "
                     f"peak {mem:.0f} MB per rank (load {fmt(r.get('load_start'), 2)}-"
                     f"{fmt(r.get('load_end'), 2)}).")
    return lines


def _column_effect(rows: dict) -> str:
    one, two = rows.get(("fs-mg", 1), {}), rows.get(("fs-mg", 2), {})
    both = sorted(set(one) & set(two), key=lambda k: one[k]["dofs"])
    if not both:
        return "no size ran on both 1 and 2 ranks."
    parts = [f"{k} {fmt(one[k]['linear'], 3)} → {fmt(two[k]['linear'], 3)}" for k in both]
    return ("linear iterations per Newton step on 1 → 2 ranks: " + ", ".join(parts) + ".")


def plot(rows: dict, png: Path) -> Path:
    """Time per step, linear iterations per Newton step and memory per dof against dofs."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.0))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    for k, ((stack, ranks), by) in enumerate(sorted(rows.items())):
        pts = sorted((s for name, s in by.items() if name in SIZES), key=lambda s: s["dofs"])
        d = [s["dofs"] for s in pts]
        style = dict(marker="o" if stack == "fs-mg" else "s", color=f"C{k}",
                     ls="-" if ranks == 2 else "--", label=f"{stack}, {ranks} rank(s)")
        paper = by.get(PAPER)
        for ax, key in zip(axes, ("step", "linear", "kb_per_dof")):
            ax.plot(d, [s[key] for s in pts], **style)
            if paper is not None:
                ax.plot([paper["dofs"]], [paper[key]], marker="*", ms=12, color=f"C{k}",
                        ls="none", label=f"{stack}, paper mesh P")
    if rows:
        lo = min(s["dofs"] for by in rows.values() for s in by.values())
        hi = max(s["dofs"] for by in rows.values() for s in by.values())
        ref = [lo, hi]
        mg2 = rows.get(("fs-mg", 2), {})
        if mg2:
            s0 = min(mg2.values(), key=lambda s: s["dofs"])
            axes[0].plot(ref, [s0["step"] * (x / s0["dofs"]) ** 1.15 for x in ref], c="gray",
                         ls=":", label="dofs^1.15 (target)")
    for ax, lab in zip(axes, ("wall time per step (s)", "linear iterations per Newton step",
                              "peak memory per dof, all ranks (kB)")):
        ax.set_xscale("log")
        ax.set_xlabel("dofs")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_yscale("log")
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Indenter scene, first {T_END:g} s: direct blocks against geometric "
                 "multigrid on the nested levels of the demo mesh")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    return png


def render(out: Path, results, doc: Path, png: Path) -> Path:
    """docs/scaling.md and its plot from the results."""
    rows = _rows(results)
    lines2, figs = _growth(rows, 2)
    lines1, _ = _growth(rows, 1)
    direct = {s["dofs"]: s["step"] for s in rows.get(("fs-direct", 2), {}).values()}
    mg = {s["dofs"]: s["step"] for s in rows.get(("fs-mg", 2), {}).values()}
    x = crossover(direct, mg)
    failed = [f"- {c.name}: {r.get('status')}" for c, r in results
              if not str(r.get("status", "")).startswith("completed")]
    revs = sorted({r.get("revision") or "?" for _, r in results})
    text = [
        "# Scaling of the linear stacks", "",
        "Written by `scripts/scaling.py` from the runs stored under "
        f"`{Path(out).name}/`; do not edit by hand.  Code revision of the runs: "
        f"{', '.join(revs)}.  Software: {stack_line()}.  Each case is the paper's coupled "
        f"indenter scene (configs/full.yaml) on the demo mesh G1 at `mesh.refine` level k "
        f"(G1Lk), over its first {T_END:g} s in steps of {DT:g} s, as its own `mpirun` job "
        "with one BLAS thread.  Timings on a 2-core machine: compare them as ratios between "
        "rows of similar load.", "",
        "Stacks: `fs-direct` (the default below the crossover: ϑ-then-u block Gauss-Seidel "
        "under GMRES, MUMPS factors of each block) and `fs-mg` (`solver.blocks: mg`: the same "
        "block Gauss-Seidel, BoomerAMG on ϑ, geometric multigrid on u over the nested levels "
        "with Galerkin coarse operators, block-Jacobi smoothing by vertical node columns "
        "under Chebyshev, MUMPS on level 0).  Both keep their preconditioner across Newton "
        "iterations and steps by the cost rule; Newton stops at the same per-field "
        "tolerances, so both give the same answer (tests/test_solvers.py).  Wall time per "
        "step = assembly + preconditioner set-up + the rest of the solve (Krylov "
        "iterations).  Why this smoother: GAMG, BoomerAMG and geometric multigrid with "
        "point smoothers on the same displacement block, in "
        "[ublock_candidates.md](ublock_candidates.md).", "",
        "## Cases", "", _case_table(rows), "",
        "Level 0 of G1 has an odd number of intervals in-plane (9), so `mg` has no coarser "
        "level there and is MUMPS on the u block (with BoomerAMG on ϑ).  "
        + _direct_limit(rows), "",
        "## Growth with size", "", *lines2, *lines1, "",
        "Targets (multigrid, 2 ranks, sizes from 10⁴ dofs up):", "", *_targets(figs), "",
        "## Crossover", "",
        (f"On 2 ranks the multigrid stack is faster per step above about {x:,.0f} dofs "
         "(log-log interpolation between the bracketing sizes); `solver.blocks: auto` takes "
         "it above `MG_CROSSOVER_DOFS` in skin_fenicsx/config.py." if x else
         "No crossover between the measured sizes on 2 ranks."), "",
        *_whole_scene(out), "",
        "## One against two ranks", "", *_strong(rows), "",
        "## Beyond one machine (a projection, not a measurement)", "",
        *_projection(rows, figs), "",
    ]
    if failed:
        text += ["## Cases that did not complete", "", *failed, ""]
    text += ["## Reproduce", "", "    scripts/scaling.py                 # every case not "
             "stored under scaling_out/, then the report",
             "    scripts/scaling.py --report-only   # the report from the stored runs", ""]
    doc.write_text("\n".join(text))
    plot(rows, png)
    return doc
