#!/usr/bin/env python
"""Work-precision benchmark of the indenter scene: meshes x time steps x solver stacks.

Writes docs/performance.md and docs/performance.png from the results stored under the
output directory (default ``bench_out/``); each case runs once, as its own
``mpirun -n RANKS`` job, and is reused by later invocations unless ``--force``.

Stages (run in this order by default; pick some with ``--stage``):

* ``reference``: the fine reference solution (0-50 s), stored in OUT/reference/;
* ``matrix``: mesh levels x time steps x solver stacks over 0-50 s, each compared with
  the reference (max |Δ| over the four probe curves, K; relative error of the peak
  ‖σ‖ at t = 25 s);
* ``paper``: the paper's resolution (92,500 dofs) over a short window (``--window``
  seconds): the straightforward set-up (MUMPS, fresh LU every Newton iteration)
  against the tuned default, on RANKS ranks, and the tuned one on 1 rank, all in this
  one invocation, so the naive/tuned and 2-over-1 ratios are measured side by side;
* ``report``: the tables and the plot.

``--quick`` runs a small subset (two coarse meshes, a coarse reference) in minutes.

Usage:
    scripts/bench.py [--quick] [--stage reference matrix paper report] [--out DIR]
                     [--ranks 2] [--window 2.0] [--force]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

LAYERS = ("stratum_corneum", "viable_epidermis", "dermis", "subcutaneous_fat")

#: Mesh levels: in-plane cells across the patch / outside it, growth of the outer cells
#: away from the patch, cells through each layer (top to bottom).
MESHES = {
    "G1": dict(patch_cells=2, outer_cells=7, outer_progression=1.3, layers=(1, 2, 5, 6)),
    "G2": dict(patch_cells=2, outer_cells=10, outer_progression=1.25, layers=(2, 3, 7, 8)),
    "G3": dict(patch_cells=2, outer_cells=14, outer_progression=1.15, layers=(2, 4, 8, 10)),
    "P": dict(patch_cells=2, outer_cells=22, outer_progression=1.0, layers=(2, 4, 10, 20)),
}

#: Solver stacks (the `solver:` section of a config).
STACKS = {
    "mumps": dict(linear="mumps", reuse=False),  # fresh LU every Newton iteration (naive)
    # kept coupled LU; the refresh rule is the default one (the cost rule since the second
    # session; the stored `quick` rows of the first session ran "after 10 iterations")
    "mumps-reuse": dict(linear="mumps", reuse=True, refresh_its=10, ksp_rtol=1e-6),
    "mumps-reuse-ew": dict(linear="mumps", reuse=True, refresh_its=10, ew=True),
    "mumps-reuse-blr": dict(linear="mumps", reuse=True, refresh_its=10, ksp_rtol=1e-6,
                            mumps_blr=1e-5),
    "mumps-mn": dict(linear="mumps", reuse=True, lag_jacobian=True, lag_rate=0.5),
    "fieldsplit": dict(linear="fieldsplit", blocks="amg", reuse=False, ksp_rtol=1e-6,
                       ksp_max_it=100),
    # the default of configs/full.yaml: ϑ-then-u block Gauss-Seidel, MUMPS factors of both
    # blocks kept and rebuilt by the cost rule, Newton at a per-field residual 1e-7
    "fs-direct": dict(linear="fieldsplit", blocks="direct", reuse=True, refresh="cost",
                      ksp_rtol=1e-6, rtol=1e-7),
}
TUNED = "fs-direct"

FULL = dict(reference=dict(mesh="P", dt=0.5, stack=TUNED),
            matrix=[(m, dt, TUNED) for m in ("G1", "G2", "G3") for dt in (0.5, 1.0)]
            + [("P", 1.0, TUNED), ("G1", 0.5, "mumps"), ("G1", 0.5, "mumps-reuse")])
QUICK = dict(reference=dict(mesh="G2", dt=0.5, stack="mumps-reuse"),
             matrix=[("G1", 0.5, "mumps"), ("G1", 0.5, "mumps-reuse"), ("G1", 1.0, "mumps-reuse"),
                     ("G1", 0.5, "mumps-reuse-ew"), ("G1", 0.5, "mumps-mn")])


def base_config() -> dict:
    """The full scene (configs/full.yaml when present) as a YAML tree."""
    import yaml

    path = ROOT / "configs" / "full.yaml"
    if path.is_file():
        return yaml.safe_load(path.read_text())
    return dict(name="full", physics=dict(area_ratio="none"),
                indenter=dict(half_width=1.0, depth=3.0, t_press=25.0, t_release=50.0,
                              T_press=90.0, T_release=37.0),
                time=dict(t_end=50.0, dt_max=0.5), output=dict(fields_at=[25.0, 50.0]))


def case_tree(mesh: str, dt: float, stack: str, t_end: float = 50.0) -> dict:
    d = base_config()
    m = dict(MESHES[mesh])
    layers = m.pop("layers")
    d["layers"] = [dict(name=n, cells=c) for n, c in zip(LAYERS, layers)]
    d["mesh"] = dict(d.get("mesh") or {}, cell_type="hexahedron", **m)
    d["time"] = dict(d.get("time") or {}, t_end=t_end, dt_max=dt, dt_initial=dt)
    d["solver"] = dict(STACKS[stack])
    d["output"] = dict(d.get("output") or {}, fields_at=[t for t in (25.0, 50.0) if t <= t_end]
                       or [t_end], xdmf_every=0)
    d["name"] = f"bench_{mesh}_dt{dt:g}_{stack}"
    return d


# ------------------------------------------------------------------------ the worker
def worker(spec_file: Path) -> int:
    """One case inside mpirun: run the scene, record steps, iterations, memory."""
    from mpi4py import MPI

    import skin_fenicsx.scene as scene
    from skin_fenicsx.config import config_from_dict
    from skin_fenicsx.observers import StepRecorder

    spec = json.loads(spec_file.read_text())
    comm = MPI.COMM_WORLD
    recorder = StepRecorder()
    cfg = config_from_dict(spec["config"], source=str(spec_file))
    out = Path(spec["outdir"])
    t0 = time.perf_counter()
    status = "completed"
    try:
        summary = scene.run_scene(cfg, out / "run", overwrite=True, comm=comm, quiet=True,
                                  observers=[recorder])
    except scene.SceneFailed as exc:
        status = f"failed: {exc}"
        summary = json.loads((out / "run" / "summary.json").read_text()) \
            if (out / "run" / "summary.json").is_file() else {}
    wall = time.perf_counter() - t0
    records = [dict(t=r.t, dt=r.dt, newton=r.newton, linear=r.linear, cutbacks=r.cutbacks,
                    wall=r.wall, assemble=r.assemble, solve=r.solve) for r in recorder.records]
    counts = dict(pc_setups=sum(r.pc_setups for r in recorder.results),
                  retries=sum(int(r.retried) for r in recorder.results))
    mem = comm.gather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, root=0)
    if comm.rank == 0:
        result = dict(spec=spec["key"], status=status, ranks=comm.size, wall_s=wall,
                      stepping_s=sum(r["wall"] for r in records), records=records,
                      dofs=summary.get("dofs"), cells=summary.get("cells"),
                      snapshots=summary.get("snapshots", {}), peak_rss_mb=mem, **counts)
        (out / "result.json").write_text(json.dumps(result, indent=1))
    return 0


# ------------------------------------------------------------------------ the driver
def run_case(out: Path, name: str, tree: dict, key: dict, ranks: int, force: bool) -> dict:
    d = out / name
    res = d / "result.json"
    if res.is_file() and not force:
        return json.loads(res.read_text())
    d.mkdir(parents=True, exist_ok=True)
    spec = d / "case.json"
    spec.write_text(json.dumps(dict(config=tree, outdir=str(d), key=key), indent=1))
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", OPENBLAS_NUM_THREADS="1",
               OMP_NUM_THREADS="1")
    cmd = ["mpirun", "-n", str(ranks), PY, str(Path(__file__).resolve()), "--worker", str(spec)]
    print(f"[bench] {name}: {' '.join(cmd[:3])} ... ({key})", flush=True)
    t0 = time.perf_counter()
    with open(d / "log.txt", "w") as log:
        rc = subprocess.run(cmd, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode
    if rc != 0 or not res.is_file():
        result = dict(spec=key, status=f"crashed (exit {rc}), see {d / 'log.txt'}", ranks=ranks,
                      wall_s=time.perf_counter() - t0, records=[], snapshots={})
        res.write_text(json.dumps(result, indent=1))
        return result
    result = json.loads(res.read_text())
    print(f"[bench]   {result['status'][:60]} in {result['wall_s']:.1f} s", flush=True)
    return result


def paper_cases(ranks, window):
    """(stack, ranks, t_end) of the paper-resolution stage, run back to back."""
    return [("mumps", ranks, window),         # the straightforward set-up
            ("mumps-reuse", ranks, window),   # the previous default
            (TUNED, 1, window),               # the default on one process
            (TUNED, ranks, 50.0)]             # the default, the whole scene


def case_name(mesh, dt, stack, ranks, t_end=50.0):
    w = "" if t_end == 50.0 else f"_to{t_end:g}"
    return f"{mesh}_dt{dt:g}_{stack}_n{ranks}{w}"


def probes(run_dir: Path):
    import numpy as np

    f = run_dir / "probes.csv"
    if not f.is_file():
        return None
    return np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)


def errors(case_dir: Path, ref_dir: Path, result: dict, ref: dict):
    """(max |Δϑ| over the probe curves in K, relative error of peak ‖σ‖ at 25 s)."""
    import numpy as np

    a, b = probes(case_dir / "run"), probes(ref_dir / "run")
    if a is None or b is None or not result.get("status", "").startswith("completed"):
        return None, None
    # compare at the times both runs have (a cut-back run has extra ones; interpolating
    # across the drop of the patch temperature at 25 s would count as error)
    ia, ib = np.nonzero(np.isclose(a[:, 0][:, None], b[:, 0][None, :], rtol=0, atol=1e-9))
    err_T = float(np.max(np.abs(a[ia, 1:] - b[ib, 1:])))
    key = "max_cauchy_stress_norm"
    s, s_ref = (result.get("snapshots", {}).get("25", {}).get(key),
                ref.get("snapshots", {}).get("25", {}).get(key))
    err_s = abs(s - s_ref) / abs(s_ref) if s is not None and s_ref else None
    return err_T, err_s


def per_step(result):
    recs = result.get("records") or []
    n = max(1, len(recs))
    return dict(steps=len(recs), newton=sum(r["newton"] for r in recs) / n,
                linear=sum(r["linear"] for r in recs) / n,
                assemble=sum(r["assemble"] for r in recs), solve=sum(r["solve"] for r in recs),
                step_wall=sum(r["wall"] for r in recs) / n,
                cutbacks=sum(r["cutbacks"] for r in recs))


def _rows(out: Path, plan: dict, ranks: int):
    ref_key = plan["reference"]
    ref_name = case_name(ref_key["mesh"], ref_key["dt"], ref_key["stack"], ranks)
    ref_dir = out / ref_name
    ref_file = ref_dir / "result.json"
    ref = json.loads(ref_file.read_text()) if ref_file.is_file() else {}
    rows = []
    for mesh, dt, stack in [(ref_key["mesh"], ref_key["dt"], ref_key["stack"])] + plan["matrix"]:
        name = case_name(mesh, dt, stack, ranks)
        f = out / name / "result.json"
        if not f.is_file() or not ref:
            continue
        r = json.loads(f.read_text())
        eT, es = errors(out / name, ref_dir, r, ref) if name != ref_name else (0.0, 0.0)
        rows.append((name, mesh, dt, stack, r, eT, es, per_step(r)))
    return ref_key, ref_name, ref, rows


def _window(result, window):
    """``result`` restricted to its steps ending at t <= window (for per-step costs)."""
    recs = [r for r in result.get("records") or [] if r["t"] <= window + 1e-9]
    return dict(result, records=recs)


def paper_section(out: Path, ranks: int, window: float) -> list:
    """Table and ratios of the paper-resolution runs (stage ``paper``)."""
    import numpy as np

    runs = {}
    for stack, n, t_end in paper_cases(ranks, window):
        name = case_name("P", 0.5, stack, n, t_end)
        f = out / name / "result.json"
        if f.is_file():
            runs[(stack, n, t_end)] = (name, json.loads(f.read_text()))
    if not runs:
        return []
    labels = {"mumps": "MUMPS, fresh LU every Newton iteration, Newton rtol 1e-8",
              "mumps-reuse": "coupled MUMPS LU kept, GMRES, cost rule, Newton rtol 1e-8",
              TUNED: f"`{TUNED}` (the default)"}
    lines = ["", "## Paper resolution (mesh P, 92,500 dofs, Δt = 0.5 s)", "",
             f"Rows run back to back by `--stage paper`, in one invocation.  Per-step "
             f"costs over the first {window:g} s (the whole scene's run restricted to those "
             "steps for its row), so every row carries its first factorisation.", "",
             "| set-up | ranks | run to | steps in window | Newton/step | linear/step | "
             "factorisations | s/step | assemble s | solve s | max rss/rank MB | wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    per = {}
    for (stack, n, t_end), (name, r) in runs.items():
        ps = per_step(_window(r, window))
        per[(stack, n)] = ps["step_wall"]
        lines.append(f"| {labels[stack]} | {n} | {t_end:g} s | {ps['steps']} | "
                     f"{ps['newton']:.2f} | {ps['linear']:.1f} | {r.get('pc_setups', '?')} | "
                     f"{ps['step_wall']:.2f} | {ps['assemble']:.1f} | {ps['solve']:.1f} | "
                     f"{max(r.get('peak_rss_mb') or [0]):.0f} | {r['wall_s']:.0f} |")
    full = runs.get((TUNED, ranks, 50.0))
    if full:
        name, r = full
        ps = per_step(r)
        lines += ["", f"**Whole scene, 0-50 s, `{TUNED}` on {ranks} ranks: "
                  f"{r['wall_s']:.0f} s wall ({r['wall_s'] / 60:.1f} min; target 10 min)**, "
                  f"status {r['status']}, {ps['steps']} steps, {ps['newton']:.2f} Newton and "
                  f"{ps['linear']:.1f} GMRES iterations per step, {r.get('pc_setups', '?')} "
                  f"factorisations, {r.get('retries', 0)} retries, assembly "
                  f"{ps['assemble']:.0f} s and solves {ps['solve']:.0f} s of "
                  f"{r.get('stepping_s', 0):.0f} s of stepping."]
    if ("mumps", ranks) in per and (TUNED, ranks) in per:
        lines.append(f"\nNaive / tuned time per step (first {window:g} s, {ranks} ranks): "
                     f"**{per[('mumps', ranks)] / per[(TUNED, ranks)]:.1f}×**.")
    if ("mumps-reuse", ranks) in per and (TUNED, ranks) in per:
        lines.append(f"Coupled kept LU (rtol 1e-8) / tuned: "
                     f"**{per[('mumps-reuse', ranks)] / per[(TUNED, ranks)]:.1f}×**.")
    if (TUNED, 1) in per and (TUNED, ranks) in per:
        lines.append(f"Speedup of {ranks} ranks over 1 (tuned, same window): "
                     f"**{per[(TUNED, 1)] / per[(TUNED, ranks)]:.2f}×**.")
    naive = runs.get(("mumps", ranks, window))
    if naive and full:  # same answer: probe curves at the common times
        a, b = probes(out / naive[0] / "run"), probes(out / full[0] / "run")
        if a is not None and b is not None:
            ia, ib = np.nonzero(np.isclose(a[:, 0][:, None], b[:, 0][None, :], atol=1e-9))
            d = float(np.max(np.abs(a[ia, 1:] - b[ib, 1:])))
            lines.append(f"Same answer: over the first {window:g} s the probe curves of "
                         f"`{TUNED}` and of fresh LU differ by at most {d:.1e} K.")
    return lines


def report(base: Path, ranks: int, window: float, doc: Path, png: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = ["# Performance: speed against error", "",
             "Written by `scripts/bench.py` from the runs stored under "
             f"`{base.name}/`; do not edit by hand.  Machine: 2 cores.  The `quick` plan ran "
             "under a load average of about 6 (first session), the paper-resolution stage "
             "on an otherwise idle machine (second session): compare times as ratios within "
             "one table.  Linear-solver details at the paper resolution: "
             "[performance_linear.md](performance_linear.md) (`scripts/bench_linear.py`).",
             "",
             "Errors: the largest |Δϑ| between a case's probe curves (line A-B, four layer "
             "centres) and the reference curves at the times both have; and the relative "
             "error of the "
             "peak ‖σ‖ (largest cell value of the Cauchy stress norm) at t = 25 s.  Targets: "
             "0.1 K and 2 %.", "",
             "Mesh levels (hexahedra; in-plane cells across patch / outside, outer growth, "
             "cells through SC/VE/dermis/fat):", ""]
    for k, m in MESHES.items():
        lines.append(f"- {k}: {m['patch_cells']} / {m['outer_cells']}, "
                     f"{m['outer_progression']}, {'/'.join(map(str, m['layers']))}")
    all_rows = []
    for label, plan in (("full", FULL), ("quick", QUICK)):
        out = base / label
        ref_key, ref_name, ref, rows = _rows(out, plan, ranks)
        if not rows:
            continue
        all_rows += [(label, *row) for row in rows]
        lines += ["", f"## Work-precision, plan `{label}` ({ranks} ranks, 0-50 s)", "",
                  f"Reference: mesh {ref_key['mesh']}, Δt = {ref_key['dt']} s, stack "
                  f"`{ref_key['stack']}`, {ref.get('dofs', '?')} dofs, stored in "
                  f"`{base.name}/{label}/{ref_name}/`.", "",
                  "| case | dofs | status | wall s | stepping s | assemble s | solve s | "
                  "steps | Newton/step | linear/step | factorisations | max rss/rank MB | "
                  "probe err K | peak ‖σ‖ err |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, mesh, dt, stack, r, eT, es, ps in rows:
            st = r["status"] if r["status"] == "completed" else r["status"][:60] + "…"
            mem = max(r.get("peak_rss_mb") or [0])
            lines.append(
                f"| {name} | {r.get('dofs', '?')} | {st} | {r['wall_s']:.0f} | "
                f"{r.get('stepping_s', 0):.0f} | {ps['assemble']:.0f} | {ps['solve']:.0f} | "
                f"{ps['steps']} | {ps['newton']:.2f} | {ps['linear']:.1f} | "
                f"{r.get('pc_setups', '?')} | "
                f"{mem:.0f} | {'' if eT is None else f'{eT:.3f}'} | "
                f"{'' if es is None else f'{100 * es:.2f} %'} |")
    out = base / "full"

    lines += paper_section(out, ranks, window)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    marks = {"mumps": "o", "mumps-reuse": "s", "mumps-reuse-ew": "^", "mumps-mn": "D",
             "fieldsplit": "x"}
    for label, name, mesh, dt, stack, r, eT, es, ps in all_rows:
        if eT == 0.0 and es == 0.0:  # a reference
            continue
        for ax, e in zip(axes, (eT, None if es is None else 100 * es)):
            if e is not None:
                ref_mesh = (FULL if label == "full" else QUICK)["reference"]["mesh"]
                colour = f"C{list(STACKS).index(stack)}"
                ax.scatter(r["wall_s"], max(e, 1e-4), marker=marks.get(stack, "o"),
                           color=colour if label == "full" else "none", edgecolors=colour,
                           label=f"{stack} vs {ref_mesh} ({label})")
                ax.annotate(f"{mesh} Δt={dt:g}", (r["wall_s"], max(e, 1e-4)), fontsize=7)
    for ax, lab, tol in zip(axes, ("max probe error |Δϑ| (K)", "peak ‖σ‖ error (%)"),
                            (0.1, 2.0)):
        ax.axhline(tol, ls="--", c="gray")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"wall time, 0-50 s, {ranks} ranks (s)")
        ax.set_ylabel(lab)
        h, l = ax.get_legend_handles_labels()
        uniq = dict(zip(l, h))
        ax.legend(uniq.values(), uniq.keys(), fontsize=8)
    fig.suptitle("Indenter scene: work against precision")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    lines += ["", f"![work-precision]({png.name})", "", NOTES.strip(), "",
              "## Reproduce", "",
              "    scripts/bench.py --quick                  # coarse subset, minutes",
              "    scripts/bench.py --stage paper report --window 2  # paper resolution (~11 min)",
              "    mpirun -n 2 .venv/bin/python scripts/bench_linear.py  # one Jacobian, both stacks",
              "    scripts/bench.py                          # everything (hours on 2 cores)",
              "    scripts/bench.py --stage report           # tables and plot from stored runs",
              ""]
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text("\n".join(lines) + "\n")
    print(f"[bench] wrote {doc} and {png}")


NOTES = """
## What made the paper's scene fast (13 Dec 2026, second session, idle machine)

The first session measured the coupled MUMPS stack on a machine with load average about
6 (44 s per step).  On an idle machine the same stack took about 6 s per step between
refreshes and 12-17 s with one, about 15 minutes for the scene.  Three changes, each
measured on the paper mesh on 2 ranks, brought it to the figure above:

* **Newton tolerance of the scene** (`configs/full.yaml`: `rtol: 1.0e-7`).  With the
  per-field relative test at 1e-8, every step took 3 Newton iterations, and the third
  only took the residual from about 1e-7 N to the round-off floor near 1e-10 N.  After
  3 s the state with rtol 1e-7 (2 iterations per step) equals the state with rtol 1e-10
  to 1.7e-12 mm and 1.0e-9 K.  The library default stays 1e-8.
* **Block factors instead of the coupled LU** (`solver.linear: auto`, which picks
  `fieldsplit` with `blocks: direct` for the coupled scenes).  GMRES on a block
  Gauss-Seidel preconditioner, temperature first, with MUMPS factors of each block: LU
  of the ϑ block and LDLᵀ of the symmetric u block.  Together they hold 8.4e7 entries
  against 2.4e8 for the coupled LU, factorise in 4.5-7.3 s against 15.8-16.1 s, and one
  application costs 0.11-0.13 s against 0.21-0.22 s for a coupled triangular solve
  (2 ranks, two runs of `scripts/bench_linear.py`; the latest is in
  [performance_linear.md](performance_linear.md)).  A fresh pair needs 3 GMRES
  iterations at relative 1e-6 where the coupled LU needs 1.
  Aged factors lose accuracy through the displacement block only: with the u block
  of 4 steps back and a fresh ϑ block GMRES needs 12 iterations, with a fresh u block
  and the ϑ block of 4 steps back 3, as with both fresh.
* **Cost rule for rebuilding kept factors** (`solver.refresh: cost`, the default).  A
  rebuild follows a linear solve that took longer than the mean cost per solve since the
  last rebuild (the rebuild included).  With GMRES iterations growing by about one per
  Newton iteration as the factors age, this settles on a rebuild every few steps
  without a machine-specific iteration limit.

Found on the way: the fieldsplit stack scaled the system by its diagonal in place
(`ksp_diagonal_scale`), which changes the preconditioning matrix and so forced a fresh
factorisation at every linear solve, invisibly (11-13 s per step instead of 3-4 s).
With direct blocks it is off; `tests/test_solvers.py` checks that the block factors'
PETSc states do not change over Newton iterations and steps.

The tolerance comparison, the aging of the blocks and the trials below were one-off
exploratory runs (their scripts are not kept); the tables above are reproducible.

Tried and dropped (paper mesh, 2 ranks, first 10 s):

* extrapolating the factorised matrix (1.5 J_now − 0.5 J_previous rebuild), to centre
  the aging of the factors: more GMRES iterations than factors of J_now (153 s against
  142 s for 10 s of the scene);
* GCR recycling the last 20 search directions across Newton systems: 11-14 iterations
  per first Newton solve of a step where GMRES needed 7-9; the recycled space, dominated
  by the mechanical rows, did not help the thermal ones;
* other MUMPS orderings: METIS and SCOTCH requests fall back to PORD in Debian's MUMPS
  (INFOG(7) = 4), AMD fills 3.7e8 entries (47 s factorisation); the parallel orderings
  are not built.  SuperLU_dist (METIS) factorised in 20 s, UMFPACK ran out of memory.
* BLR factors at 1e-4 (ICNTL(35) = 2) factorise in 11 s but need 25 GMRES iterations.

Meshes and time steps (plan `full`, reference: the paper mesh P at Δt = 0.5 s, the
whole-scene run above; the matrix rows ran while the CI suite was running on the same
two cores, so their wall times are slower than idle, comparable only roughly):

* No coarser graded mesh meets 0.1 K.  G1, G2 and G3 (6,000 to 28,900 dofs) stay
  0.53, 0.54 and 0.60 K from P in the probe curves: the error does not fall from G1 to
  G3, so it is not the in-plane grading under the indenter alone; the levels also differ
  from P in the fat (6-10 cells against 20) and the outer cells, and none of them is
  nested in P.  The cheapest set-up within 0.1 K found is P itself at Δt = 0.5 s.
* Δt = 1 s adds about 2 K on every mesh (2.5-2.7 K), so Δt = 0.5 s is needed.
* The peak ‖σ‖ (largest cell value at t = 25 s) is not a mesh-convergent quantity:
  1.9 %, 53 % and 88 % away from P for G1, G2, G3.  The flat punch's edge is a stress
  singularity, so the largest cell value follows the cells at the edge; a 2 % target on
  it cannot be met by refinement.  A convergent stress measure (an average over a fixed
  region, or the punch force) would be the thing to compare.
* Whether P is within 0.1 K of a finer solution is not known: a finer reference
  (about 280,000 dofs) did not fit in this session.

## Stacks and what they do here

* `mumps`: `preonly` + MUMPS LU, a fresh factorisation every Newton iteration (the
  straightforward set-up; `solver.mumps_ordering` picks the MUMPS ordering).
* `fs-direct` (the default for coupled scenes, see above).
* `mumps-reuse` (`solver: {linear: mumps, reuse: true}`): the Jacobian is assembled
  every Newton iteration, but the MUMPS factors are kept across Newton iterations and
  time steps; right-preconditioned GMRES (true residual, relative 1e-6) corrects the
  stale factors, which are rebuilt by the refresh rule (now the cost rule; the `quick`
  rows of the first session ran with `refresh: its`, after a solve needing more than
  10 iterations), and a Newton solve that fails on stale factors is repeated once with
  fresh ones.  Newton keeps its quadratic convergence.
* `mumps-reuse-ew`: the same with Eisenstat-Walker forcing terms.
* `mumps-mn` (`lag_jacobian: true`): modified Newton, neither Jacobian nor factors
  updated until a field's residual falls by less than `lag_rate` per iteration.
* `fieldsplit` (`blocks: amg`): GMRES on a multiplicative fieldsplit (u | ϑ), GAMG with
  the six rigid-body modes on u, BoomerAMG on ϑ, symmetric diagonal scaling of the system.

Every stack is held to the same per-field Newton test (relative 1e-8 per field in the
tests), so all give the same discrete solution; `tests/test_solvers.py` checks this against fresh-LU
MUMPS (|Δu| <= 1e-6 max|u|, |Δϑ| <= 1e-6 K), serially and on 2 ranks.

Observed while tuning on the 6000-dof demo mesh (G1), single process:

* GMRES on the stale factors: 18/18/22 Krylov iterations for 3/2/2 Newton iterations in
  the first three steps at `ksp_rtol` 1e-10, 12/11/13 at 1e-6 (same Newton counts), 8/12/21
  at 1e-4 (3/3/4 Newton).  1e-6 is the default: fewer triangular solves, no extra
  Jacobian assemblies.
* Eisenstat-Walker made it worse (3/11/7 Newton iterations): its forcing term is relative
  to the combined residual, dominated by the mechanical rows, so the thermal residual
  lags and costs extra Newton iterations, each with a Jacobian assembly.
* Modified Newton: the kept Jacobian of the previous step cuts the residual by 1e4 in
  the first iteration, then stalls near 1e-6 relative; the refresh rule then rebuilds the
  factors in every step (one factorisation per step, where `mumps-reuse` needed one for
  the first three steps together).
* Fieldsplit: on the real layers (E from 1998 to 0.0102 N/mm², a 0.02 mm stiff skin on
  soft fat, flat cells) GAMG on the displacement block did not converge (300 GMRES
  iterations, relative 1e-8 not reached) with any of the variants tried (thresholds
  0-0.1, Chebyshev/Jacobi or SOR smoothing, unsmoothed aggregation, diagonal scaling);
  BoomerAMG with nodal coarsening needed 158 iterations (20 s for 4500 unknowns),
  GMRES/ILU(0) broke down.  With one stiffness (E = 10.2 N/mm² in all layers) the same
  fieldsplit converges (about 65 iterations per Newton step at relative 1e-6) and matches
  MUMPS (tested).  AMG for a
  thin stiff layer on a soft substrate needs more than rigid-body modes; direct blocks
  with reuse are the default.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="small subset, coarse reference")
    ap.add_argument("--stage", nargs="+", default=["reference", "matrix", "paper", "report"],
                    choices=["reference", "matrix", "paper", "report"])
    ap.add_argument("--out", type=Path, default=ROOT / "bench_out")
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--window", type=float, default=2.0,
                    help="seconds of the scene run at the paper resolution (stage paper)")
    ap.add_argument("--force", action="store_true", help="rerun cases already stored")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "performance.md")
    a = ap.parse_args(argv)
    if a.worker:
        return worker(a.worker)
    plan = QUICK if a.quick else FULL
    out = a.out / ("quick" if a.quick else "full")
    out.mkdir(parents=True, exist_ok=True)
    if "reference" in a.stage:
        r = plan["reference"]
        run_case(out, case_name(r["mesh"], r["dt"], r["stack"], a.ranks),
                 case_tree(r["mesh"], r["dt"], r["stack"]), r, a.ranks, a.force)
    if "matrix" in a.stage:
        for mesh, dt, stack in plan["matrix"]:
            run_case(out, case_name(mesh, dt, stack, a.ranks), case_tree(mesh, dt, stack),
                     dict(mesh=mesh, dt=dt, stack=stack), a.ranks, a.force)
    if "paper" in a.stage and not a.quick:
        for stack, n, t_end in paper_cases(a.ranks, a.window):
            run_case(out, case_name("P", 0.5, stack, n, t_end),
                     case_tree("P", 0.5, stack, t_end=t_end),
                     dict(mesh="P", dt=0.5, stack=stack, t_end=t_end), n, a.force)
    if "report" in a.stage:
        report(a.out, a.ranks, a.window, a.doc, a.doc.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
