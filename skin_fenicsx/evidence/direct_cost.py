"""What the coupled direct solver costs: MUMPS's own estimates and measured factorisations.

F-bar and the mixed formulation (``physics.volumetric``) are solved by MUMPS on the whole
coupled system (``solver.linear: mumps``).  This study asks what that costs as the mesh
grows, and where it stops fitting in memory.  Each case is a shipped config with
``--set`` changes; its Newton matrix is assembled at the initial state (``build_problem``),
and then:

* :func:`analyse` runs MUMPS's analysis only.  A working-memory cap of 1 MB per process
  (ICNTL(23)) makes MUMPS refuse the numerical factorisation before it allocates
  anything, so the estimates come for the price of the ordering: factor entries
  (INFOG(3)), flops (RINFOG(1)), memory per process in core (INFOG(16), largest over the
  processes) and out of core (INFOG(26)), and the ordering used (INFOG(7)).
* :func:`factorise` factorises for real, in core or out of core (ICNTL(22), the
  ``solver.mumps_ooc`` option), and times the factorisation and two triangular solves;
  the memory is what MUMPS says it used (INFOG(18), largest over the processes), which
  does not depend on what else the process holds.

Both use the solver's own MUMPS settings (``solver.mumps_ordering: auto``, the workspace
headroom of :func:`skin_fenicsx.solve.linsolve.mumps_headroom`; the analysis at the in-core
one).  ``scripts/direct_cost.py`` is the command line; it writes docs/direct_cost.md.
"""

from __future__ import annotations

import gc
import itertools
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

__all__ = ["DirectCase", "CASES", "assemble_jacobian", "analyse", "factorise",
           "first_steps", "machine_memory_mb", "measure", "render"]

#: MUMPS reports integers above 2³¹ as minus the value in millions (INFOG(3) and others)
_MILLION = 1e6
_counter = itertools.count()
#: ordering names of INFOG(7)
ORDERINGS = {0: "AMD", 2: "AMF", 3: "SCOTCH", 4: "PORD", 5: "METIS", 6: "QAMD"}


@dataclass(frozen=True)
class DirectCase:
    """A shipped config with ``--set`` changes; ``factor``: factorise it for real
    (``in core``, ``out of core``), or only estimate (``None``)."""
    key: str
    title: str
    config: str
    sets: tuple[str, ...] = ()
    factor: str | None = "in core"


CASES = (
    DirectCase("demo", "demo mesh, standard", "configs/demo.yaml"),
    DirectCase("demo-mixed", "demo mesh, mixed", "configs/demo.yaml",
               ("physics.volumetric=mixed",)),
    DirectCase("demo-mixed-1", "demo mesh level 1, mixed", "configs/demo.yaml",
               ("physics.volumetric=mixed", "mesh.refine=1"), "out of core"),
    DirectCase("paper", "paper's mesh, standard", "configs/full.yaml"),
    DirectCase("paper-mixed", "paper's mesh, mixed", "configs/full.yaml",
               ("physics.volumetric=mixed",), "out of core"),
)


def machine_memory_mb() -> float:
    """The physical memory of this machine, MB."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 20


def _count(value) -> float:
    """A MUMPS count: negative values are millions."""
    return -value * _MILLION if value < 0 else float(value)


def _load(config: str, sets):
    """A config (relative paths: to the repository) with ``--set`` changes."""
    from ..app.overrides import load_config_with
    from .report import ROOT

    path = Path(config)
    return load_config_with(path if path.is_absolute() else ROOT / path, sets)


def assemble_jacobian(config: str, sets=(), comm=MPI.COMM_WORLD):
    """(Newton matrix at the initial state, the problem) of a config with ``--set``
    changes.  Keep the problem while the matrix is in use: with dolfinx 0.9 the matrix's
    communicator is the mesh's and dies with it."""
    from dolfinx import fem
    from dolfinx.fem import petsc as fem_petsc

    from ..app.scene import build_problem

    problem = build_problem(_load(config, sets), comm)
    A = fem_petsc.assemble_matrix(fem.form(problem.jacobian), bcs=problem.bcs)
    A.assemble()
    return A, problem


def _factor_ksp(A, spec, ooc: bool, cap_mb: int = 0):
    """A preonly-LU KSP on ``A`` with the coupled stack's own MUMPS options
    (:func:`skin_fenicsx.solve.linsolve.mumps_options`), in core or out of core, and MUMPS's
    working memory capped at ``cap_mb`` MB per process if given; (ksp, factor matrix)."""
    from ..solve.linsolve import mumps_options

    opts = PETSc.Options()
    prefix = f"direct_cost{next(_counter)}_"
    mine = {}
    mumps_options(mine, prefix, replace(spec, mumps_ooc=ooc))
    for key, value in mine.items():  # read by MUMPS at the factorisation (PCSetUp)
        opts[key] = value
    ksp = PETSc.KSP().create(A.getComm())
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.setFromOptions()
    pc = ksp.getPC()
    pc.setFactorSetUpSolverType()
    F = pc.getFactorMatrix()
    if cap_mb:
        F.setMumpsIcntl(23, cap_mb)
    return ksp, F, list(mine)


def _clear(keys) -> None:
    """Drop a KSP's options from the database (PETSc 3.18 holds at most 512)."""
    opts = PETSc.Options()
    for key in keys:
        opts.delValue(key)


def analyse(A, spec) -> dict:
    """MUMPS's estimates for factorising ``A`` (the analysis only).

    Returns
    -------
    dict
        ``entries`` (factor entries), ``flops``, ``in_core_mb`` and ``ooc_mb`` (largest
        per process), their sums over the processes ``*_total_mb``, ``ordering``, and
        ``refused`` (MUMPS's INFOG(1); -19 when the cap stopped the factorisation).
    """
    ksp, F, keys = _factor_ksp(A, spec, ooc=False, cap_mb=1)
    try:
        ksp.getPC().setUp()
    except PETSc.Error:  # the refused factorisation: the analysis's estimates are set
        pass
    _clear(keys)
    out = dict(entries=_count(F.getMumpsInfog(3)), flops=F.getMumpsRinfog(1),
               in_core_mb=F.getMumpsInfog(16), in_core_total_mb=F.getMumpsInfog(17),
               ooc_mb=F.getMumpsInfog(26), ooc_total_mb=F.getMumpsInfog(27),
               ordering=ORDERINGS.get(F.getMumpsInfog(7), str(F.getMumpsInfog(7))),
               refused=F.getMumpsInfog(1))
    ksp.destroy()
    return out


def factorise(A, spec, ooc: bool) -> dict:
    """Factorise ``A`` (in core, or with the factors on disk) and solve twice.

    Returns
    -------
    dict
        ``mode``, ``factor_s``, ``solve_s`` (the slower of two triangular solves),
        ``used_mb`` and ``used_total_mb`` (MUMPS's memory, largest per process and the
        sum), ``ok`` (INFOG(1) >= 0) and ``x`` (the solution of A x = 1, a PETSc Vec).
    """
    ksp, F, keys = _factor_ksp(A, spec, ooc=ooc)
    comm = A.getComm().tompi4py()
    comm.Barrier()
    t0 = time.perf_counter()
    ksp.getPC().setUp()
    comm.Barrier()
    t1 = time.perf_counter()
    _clear(keys)
    b = A.createVecLeft()
    b.set(1.0)
    x = A.createVecRight()
    solves = []
    for _ in range(2):
        s0 = time.perf_counter()
        ksp.solve(b, x)
        comm.Barrier()
        solves.append(time.perf_counter() - s0)
    out = dict(mode="out of core" if ooc else "in core", factor_s=t1 - t0,
               solve_s=max(solves), used_mb=F.getMumpsInfog(18),
               used_total_mb=F.getMumpsInfog(19), ok=F.getMumpsInfog(1) >= 0, x=x)
    ksp.destroy()
    b.destroy()
    return out


def measure(case: DirectCase, comm=MPI.COMM_WORLD, log=print) -> dict:
    """Estimate, and factorise where the case asks for it; a JSON-ready record."""
    A, problem = assemble_jacobian(case.config, case.sets, comm)
    dofs, spec = problem.num_dofs(), problem.cfg.solver
    row = dict(key=case.key, title=case.title, config=case.config, sets=list(case.sets),
               dofs=dofs, ranks=comm.size, estimate=analyse(A, spec))
    log(f"[direct_cost] {case.key}: {dofs} dofs, estimate {row['estimate']}")
    if case.factor is not None:
        got = factorise(A, spec, ooc=case.factor == "out of core")
        got.pop("x").destroy()
        row["factor"] = got
        log(f"[direct_cost] {case.key}: {got}")
    A.destroy()
    del problem
    gc.collect()  # the problem's forms and spaces, before the next case builds its own
    return row


def first_steps(case: DirectCase, t_end: float, out, comm=MPI.COMM_WORLD) -> dict:
    """Run the scene of ``case`` with its factors out of core to ``t_end`` (s), through
    :func:`skin_fenicsx.app.scene.run_scene` into ``out``; a JSON-ready record."""
    from ..app.scene import run_scene

    sets = (*case.sets, "solver.mumps_ooc=true", f"time.t_end={t_end:g}",
            f"output.fields_at=[{t_end:g}]")
    summary = run_scene(_load(case.config, sets), out, overwrite=True, comm=comm,
                        quiet=True)
    return dict(key=case.key, sets=list(sets), ranks=comm.size,
                command=f"skin-fenicsx run {case.config} "
                        + " ".join(f"--set {s}" for s in sets),
                status=summary["status"],
                t_final=summary["t_final"], wall_s=summary["wall_time_s"],
                stats=summary["steps"], peak_rss_mb=summary["peak_rss_mb_per_rank"],
                dofs=summary["dofs"], out=str(out))


def _gb(mb) -> str:
    return f"{mb / 1024:.1f}"


def _mem(mb) -> str:
    """MB below 1 GB, GB above."""
    return f"{mb:.0f} MB" if mb < 1024 else f"{mb / 1024:.1f} GB"


def _pair(largest, total) -> str:
    return f"{_mem(largest)} / {_mem(total)}"


def render(results: dict) -> str:
    """docs/direct_cost.md from the ``results`` of ``scripts/direct_cost.py``."""
    from .report import table

    meta = results.get("_meta", {})
    rows = [results[c.key] for c in CASES if c.key in results]
    memory = meta.get("memory_mb", machine_memory_mb())
    est = [[r["title"], f"{r['dofs']:,}", r["estimate"]["ordering"],
            f"{r['estimate']['entries']:.3g}", f"{r['estimate']['flops']:.3g}",
            _pair(r["estimate"]["in_core_mb"], r["estimate"]["in_core_total_mb"]),
            _pair(r["estimate"]["ooc_mb"], r["estimate"]["ooc_total_mb"])]
           for r in rows]
    got = [[r["title"], r["factor"]["mode"], f"{r['factor']['factor_s']:.1f}",
            f"{r['factor']['solve_s']:.2f}",
            _pair(r["factor"]["used_mb"], r["factor"]["used_total_mb"]),
            f"{r['estimate']['flops'] / r['factor']['factor_s'] / 1e9:.0f}"]
           for r in rows if "factor" in r]
    ranks = meta.get("ranks", "?")
    commands = list(dict.fromkeys([r["command"] for r in rows if "command" in r]
                                  + [meta.get("command", "scripts/direct_cost.py")]))
    lines = [
        "# What the coupled direct solver costs",
        "",
        "F-bar and the mixed formulation (`physics.volumetric: fbar | mixed`) are solved by "
        "MUMPS on the whole coupled system. Each case below assembles the Newton matrix of a "
        "shipped config at its initial state and gives it to MUMPS with the solver's own "
        "settings (`solver.mumps_ordering: auto`; workspace headroom 80 % of MUMPS's "
        "estimate in core, 30 % out of core). "
        "`skin_fenicsx/evidence/direct_cost.py`, run by "
        + ", ".join(f"`mpirun -n {ranks} .venv/bin/python {c}`" for c in commands)
        + f"; revision {meta.get('revision', '?')}, {meta.get('stack', '')}. "
        f"This machine has {_gb(memory)} GB.",
        "",
        "## MUMPS's estimates (analysis only)",
        "",
        "Memory: largest per process / sum over the processes, both with the in-core "
        "headroom of 80 %. A working-memory cap "
        "(ICNTL(23) = 1 MB) makes MUMPS stop after the analysis, so these cost no "
        "factorisation.",
        "",
        table(["case", "dofs", "ordering", "factor entries", "flops", "in core",
               "out of core"], est),
        "",
        "## Measured factorisations",
        "",
        "One factorisation and two triangular solves of the same matrix (the slower solve "
        "shown). Memory is what MUMPS reports it used (INFOG(18), INFOG(19)); "
        "out of core, the factors go to `$MUMPS_OOC_TMPDIR` (`solver.mumps_ooc: true`) and "
        "every triangular solve reads them back. The wall times are from one run; load "
        f"average {meta.get('load', '?')} (before / after the run).",
        "",
        table(["case", "factors", "factorisation s", "triangular solve s", "used",
               "Gflop/s"], got),
        "",
    ]
    lines += _scene_section(results.get("scene"))
    lines += ["## Findings", "", *findings(results, memory), ""]
    return "\n".join(lines)


def _scene_section(scene: dict | None) -> list[str]:
    """The first steps of the mixed paper-mesh scene out of core (none if not run)."""
    if not scene:
        return []
    st = scene["stats"]
    per_step = scene["wall_s"] / max(st["steps"], 1)
    return [
        "## The scene, out of core",
        "",
        f"`mpirun -n {scene.get('ranks', '?')} .venv/bin/{scene['command']}` (quiet, from "
        f"`scripts/direct_cost.py`): {scene['dofs']:,} dofs, {scene['status']} at "
        f"t = {scene['t_final']:g} s after {st['steps']} steps, {st['newton']} Newton and "
        f"{st['linear']} GMRES iterations, {st['cutbacks']} cutbacks, min J "
        f"{st['min_J']:.3g}; {scene['wall_s']:.0f} s wall time ({per_step:.0f} s per step: "
        f"assembly {st['assemble']:.0f} s and linear solves {st['solve']:.0f} s in all, "
        f"of which factorisations {st['setup']:.0f} s), peak memory "
        f"{_mem(scene['peak_rss_mb'])} in the larger process.",
        "",
    ]


#: The paper's scene takes at least this many steps (50 s at dt_max 0.5 s)
SCENE_STEPS = 100


def findings(results: dict, memory_mb: float) -> list[str]:
    """The conclusions the tables support, as Markdown list items."""
    out = []
    for c in CASES:
        r = results.get(c.key)
        if r is None:
            continue
        need = r["estimate"]["in_core_total_mb"]
        if need > memory_mb:
            ooc = r["estimate"]["ooc_total_mb"]
            fits = "fits" if ooc < memory_mb else "does not fit either"
            out.append(f"- {c.title} ({r['dofs']:,} dofs): the in-core factorisation needs "
                       f"{_gb(need)} GB, {need / memory_mb:.1f} times this machine's "
                       f"memory; out of core MUMPS estimates {_gb(ooc)} GB, which {fits}.")
    scene = results.get("scene")
    if scene and scene["stats"]["steps"]:
        per_step = scene["wall_s"] / scene["stats"]["steps"]
        out.append(f"- At {per_step:.0f} s per step, the paper's scene on this mesh (at least "
                   f"{SCENE_STEPS} steps of 0.5 s) takes at least "
                   f"{SCENE_STEPS * per_step / 3600:.0f} hours on {scene.get('ranks', '?')} "
                   "processes; the steps measured are the first, before the indentation "
                   "is deep.")
    return out
