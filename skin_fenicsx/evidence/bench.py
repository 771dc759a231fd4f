"""Work-precision benchmark of the indenter scene: meshes × time steps × solver stacks.

The cases (:data:`MESHES`, :data:`STACKS`, :data:`PLANS`), the worker that runs one case
inside ``mpirun`` (``python -m skin_fenicsx.evidence.bench CASE.json``), the driver that
runs the stages of a plan and reuses the results stored under its output directory, the
error measures against the converged reference of the scene (``docs/reference/``,
:func:`reference_errors`), and the renderer of the generated block of
``docs/performance.md`` and its plot.  ``scripts/bench.py`` is the command line.

Stages of a plan:

* ``reference``: the plan's base case (historically its reference; the errors of every
  case, this one included, are against the converged reference of docs/accuracy.md);
* ``matrix``: mesh levels × time steps × stacks (the largest |ϑ − ϑ_ref| over the probe
  curves, K; the larger relative error of the reference's stress measures);
* ``paper``: on the plan's paper mesh, over the first ``window`` seconds, fresh LU every
  Newton iteration and the kept coupled LU against the default stack on ``ranks``
  ranks, and the default on 1 rank; the whole scene with the default beside them;
* ``report``: the tables and the plot.

Every case runs once, as its own ``mpirun -n RANKS`` job, in ``OUT/<plan>/<case>/``
(``case.json``, ``log.txt``, ``result.json``, the run directory ``run/``); a later
invocation reuses ``result.json`` unless told to ``force``.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

from .. import logs
from ..output.rundir import ProbeCurves, RunDirectory
from . import report
from .report import ROOT, revision, stack_line, table

__all__ = ["MESHES", "STACKS", "TUNED", "PLANS", "Case", "Plan", "case_tree", "worker",
           "run_case", "run_stages", "probe_error", "stress_error", "case_errors", "per_step",
           "render_report", "log_to_stdout", "launcher_free_env", "mpi_env"]

log = logs.get_logger("bench")

LAYERS = ("stratum_corneum", "viable_epidermis", "dermis", "subcutaneous_fat")

#: Mesh levels: in-plane cells across the patch / outside it, growth of the outer cells
#: away from the patch, cells through each layer (top to bottom).  G1 is the demo mesh
#: (configs/demo.yaml), P the paper's resolution (configs/full.yaml).
MESHES = {
    "G1": dict(patch_cells=2, outer_cells=7, outer_progression=1.3, layers=(1, 2, 5, 6)),
    "G2": dict(patch_cells=2, outer_cells=10, outer_progression=1.25, layers=(2, 3, 7, 8)),
    "G3": dict(patch_cells=2, outer_cells=14, outer_progression=1.15, layers=(2, 4, 8, 10)),
    "P": dict(patch_cells=2, outer_cells=22, outer_progression=1.0, layers=(2, 4, 10, 20)),
}

#: Solver stacks (the `solver:` section of a case's config; every other key takes the
#: library default, e.g. Newton rtol 1e-8 and `refresh: cost`).
STACKS = {
    "mumps": dict(linear="mumps", reuse=False),  # fresh LU every Newton iteration (naive)
    # the coupled MUMPS LU kept across Newton iterations and steps, GMRES corrects it
    "mumps-reuse": dict(linear="mumps", reuse=True, ksp_rtol=1e-6),
    "mumps-reuse-ew": dict(linear="mumps", reuse=True, ew=True),
    "mumps-reuse-blr": dict(linear="mumps", reuse=True, ksp_rtol=1e-6, mumps_blr=1e-5),
    "mumps-mn": dict(linear="mumps", reuse=True, lag_jacobian=True, lag_rate=0.5),
    "fieldsplit": dict(linear="fieldsplit", blocks="amg", reuse=False, ksp_rtol=1e-6,
                       ksp_max_it=100),
    # the default below the crossover of solver.blocks: auto (50,000 dofs): ϑ-then-u block
    # Gauss-Seidel, MUMPS factors of both blocks kept and rebuilt by the cost rule, Newton
    # at a per-field residual 1e-7
    "fs-direct": dict(linear="fieldsplit", blocks="direct", reuse=True, refresh="cost",
                      ksp_rtol=1e-6, rtol=1e-7),
}
# the same block Gauss-Seidel with geometric multigrid on u and BoomerAMG on ϑ
STACKS["fs-mg"] = dict(STACKS["fs-direct"], blocks="mg")
TUNED = "fs-direct"

#: Set-ups of the paper stage: role -> (stack, label).
PAPER_ROLES = {
    "naive": ("mumps", "MUMPS, fresh LU every Newton iteration, Newton rtol 1e-8"),
    "previous": ("mumps-reuse", "coupled MUMPS LU kept, GMRES, cost rule, Newton rtol 1e-8"),
    "one rank": (TUNED, f"`{TUNED}` (direct blocks)"),
    "whole": (TUNED, f"`{TUNED}` (direct blocks)"),
}


@dataclass(frozen=True)
class Case:
    """One benchmark run: mesh level, time step (s), stack, ranks, end time (s)."""
    mesh: str
    dt: float
    stack: str
    ranks: int
    t_end: float = 50.0

    @property
    def name(self) -> str:
        """The folder name of the case (``_to<t_end>`` unless the whole 50 s scene)."""
        w = "" if self.t_end == 50.0 else f"_to{self.t_end:g}"
        return f"{self.mesh}_dt{self.dt:g}_{self.stack}_n{self.ranks}{w}"

    def key(self) -> dict:
        """The case as a JSON-serialisable dict."""
        return dict(mesh=self.mesh, dt=self.dt, stack=self.stack, t_end=self.t_end)


@dataclass(frozen=True)
class Plan:
    """A reference (mesh, dt, stack), a matrix of such triples, and the paper stage's mesh
    (None: no paper stage), all run to ``t_end``."""
    name: str
    reference: tuple
    matrix: tuple
    t_end: float = 50.0
    paper_mesh: str | None = None
    paper_dt: float = 0.5
    window: float = 2.0
    target_s: float | None = None
    command: str = "scripts/bench.py"

    @property
    def stress_time(self) -> float:
        """When the peak ‖σ‖ is compared: the end of pressing, or t_end before it."""
        return min(25.0, self.t_end)

    def reference_case(self, ranks: int) -> Case:
        """The reference as a :class:`Case`.

        Parameters
        ----------
        ranks
            The ranks it runs on.

        Returns
        -------
        Case
        """
        return Case(*self.reference, ranks, self.t_end)

    def matrix_cases(self, ranks: int) -> list[Case]:
        """The matrix as :class:`Case` objects.

        Parameters
        ----------
        ranks
            The ranks they run on.

        Returns
        -------
        list of Case
        """
        return [Case(m, dt, s, ranks, self.t_end) for m, dt, s in self.matrix]

    def paper_cases(self, ranks: int, window: float) -> dict[str, Case]:
        """The cases of the paper stage, run in this order.

        Parameters
        ----------
        ranks
            The ranks of all but the one-rank case.
        window
            The end time (s) of the short runs.

        Returns
        -------
        dict
            {role: case}: ``naive``, ``previous``, ``one rank``, ``whole``; {} without a
            paper stage.
        """
        if self.paper_mesh is None:
            return {}
        m, dt = self.paper_mesh, self.paper_dt
        return {"naive": Case(m, dt, "mumps", ranks, window),
                "previous": Case(m, dt, "mumps-reuse", ranks, window),
                "one rank": Case(m, dt, TUNED, 1, window),
                "whole": Case(m, dt, TUNED, ranks, self.t_end)}


PLANS = {
    "full": Plan("full", reference=("P", 0.5, TUNED),
                 matrix=tuple((m, dt, TUNED) for m in ("G1", "G2", "G3") for dt in (0.5, 1.0))
                 + (("P", 1.0, TUNED), ("G1", 0.5, "mumps"), ("G1", 0.5, "mumps-reuse")),
                 paper_mesh="P", target_s=600.0),
    "quick": Plan("quick", reference=("G2", 0.5, "mumps-reuse"),
                  matrix=(("G1", 0.5, "mumps"), ("G1", 0.5, "mumps-reuse"),
                          ("G1", 1.0, "mumps-reuse"), ("G1", 0.5, "mumps-reuse-ew"),
                          ("G1", 0.5, "mumps-mn")),
                  command="scripts/bench.py --plan quick"),
    # the smoke test of every stage: demo mesh, 3 s, a reference at half the time step
    "smoke": Plan("smoke", reference=("G1", 0.25, TUNED),
                  matrix=(("G1", 0.5, TUNED), ("G1", 0.5, "mumps")), t_end=3.0,
                  paper_mesh="G1", window=1.0, command="scripts/bench.py --quick"),
}


def log_to_stdout() -> None:
    """Progress lines of the driver to stdout (the driver itself does not start MPI)."""
    logs.configure(quiet=False, comm=SimpleNamespace(rank=0))


# ------------------------------------------------------------------------ the cases
def base_config() -> dict:
    """The full scene (configs/full.yaml) as a YAML tree.

    Returns
    -------
    dict
        The tree; every case replaces its mesh, time, solver and output sections.
    """
    import yaml

    return yaml.safe_load((ROOT / "configs" / "full.yaml").read_text())


def case_tree(case: Case) -> dict:
    """The config tree of one case.

    Parameters
    ----------
    case
        The case.

    Returns
    -------
    dict
        full.yaml with the case's mesh (a name of :data:`MESHES`, with ``L<k>`` appended
        for ``mesh.refine`` k), time step, end time and stack.
    """
    d = base_config()
    name, _, level = case.mesh.partition("L")  # "G1L2": mesh G1 at mesh.refine 2
    m = dict(MESHES[name], refine=int(level or 0))
    layers = m.pop("layers")
    d["layers"] = [dict(name=n, cells=c) for n, c in zip(LAYERS, layers)]
    d["mesh"] = dict(d.get("mesh") or {}, cell_type="hexahedron", **m)
    d["time"] = dict(d.get("time") or {}, t_end=case.t_end, dt_max=case.dt, dt_initial=case.dt)
    d["solver"] = dict(STACKS[case.stack])
    fields_at = [t for t in (25.0, 50.0) if t <= case.t_end] or [case.t_end]
    d["output"] = dict(d.get("output") or {}, fields_at=fields_at, xdmf_every=0)
    d["name"] = f"bench_{case.name}"
    return d


# ------------------------------------------------------------------------ the worker
def _run(spec: dict, spec_file: Path, comm, recorder) -> tuple[str, dict]:
    """Run the scene of a case; (status, summary), also for a run that failed."""
    import skin_fenicsx.app.scene as scene
    from skin_fenicsx.config import config_from_dict

    cfg = config_from_dict(spec["config"], source=str(spec_file))
    run = Path(spec["outdir"]) / "run"
    try:
        summary = scene.run_scene(cfg, run, overwrite=True, comm=comm, quiet=True,
                                  observers=[recorder])
        return "completed", summary
    except scene.SceneFailed as exc:
        return f"failed: {exc}", RunDirectory(run).summary()


def worker(spec_file: Path) -> int:
    """One case inside mpirun: run the scene, record steps, iterations, memory, load.

    Parameters
    ----------
    spec_file
        The ``case.json`` the driver wrote (config tree, output folder, case key).

    Returns
    -------
    int
        0; the result goes to ``result.json`` next to ``spec_file`` (rank 0).
    """
    from mpi4py import MPI

    from skin_fenicsx.output.observers import StepRecorder

    spec = json.loads(Path(spec_file).read_text())
    comm = MPI.COMM_WORLD
    recorder = StepRecorder()
    start = dict(load_start=os.getloadavg()[0], started=time.strftime("%Y-%m-%d %H:%M"),
                 revision=revision() if comm.rank == 0 else None)  # of the code that runs
    t0 = time.perf_counter()
    status, summary = _run(spec, Path(spec_file), comm, recorder)
    wall = time.perf_counter() - t0
    records = [dict(t=r.t, dt=r.dt, newton=r.newton, linear=r.linear, cutbacks=r.cutbacks,
                    wall=r.wall, assemble=r.assemble, solve=r.solve, setup=r.setup)
               for r in recorder.records]
    mem = comm.gather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, root=0)
    if comm.rank == 0:
        result = dict(spec=spec["key"], status=status, ranks=comm.size, wall_s=wall,
                      stepping_s=sum(r["wall"] for r in records), records=records,
                      dofs=summary.get("dofs"), cells=summary.get("cells"),
                      snapshots=summary.get("snapshots", {}), peak_rss_mb=mem,
                      pc_setups=sum(r.pc_setups for r in recorder.results),
                      retries=sum(int(r.retried) for r in recorder.results),
                      load_end=os.getloadavg()[0], cpus=os.cpu_count(), host=platform.node(),
                      command=spec.get("command"), **start)
        (Path(spec["outdir"]) / "result.json").write_text(json.dumps(result, indent=1))
    return 0


# ------------------------------------------------------------------------ the driver
#: Variables an Open MPI launcher (or a singleton MPI_Init) puts into the environment of
#: its processes; a child ``mpirun`` that inherits them takes itself for part of that job.
_LAUNCHER_VARS = ("PMIX_", "ORTE_", "OMPI_MCA_ess", "OMPI_MCA_orte_", "OMPI_MCA_pmix",
                  "OMPI_APP_CTX", "OMPI_COMM_WORLD", "OMPI_UNIVERSE", "OMPI_FIRST_RANKS",
                  "OMPI_NUM_APP_CTX", "OMPI_ARGV", "OMPI_FILE_LOCATION", "OMPI_COMMAND")


def launcher_free_env(**extra) -> dict:
    """The environment of this process without the variables of an MPI launcher.

    Parameters
    ----------
    extra
        Variables to set.

    Returns
    -------
    dict
        For ``subprocess.run(env=...)`` of a command that starts MPI itself.
    """
    env = {k: v for k, v in os.environ.items() if not k.startswith(_LAUNCHER_VARS)}
    return dict(env, **extra)


def mpi_env() -> dict:
    """The environment of a child ``mpirun``: launcher-free, as root, one BLAS thread."""
    return launcher_free_env(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                             OMPI_MCA_rmaps_base_oversubscribe="1", OPENBLAS_NUM_THREADS="1",
                             OMP_NUM_THREADS="1")


def run_case(out: Path, case: Case, force: bool = False) -> dict:
    """Run one case as its own ``mpirun -n ranks`` job, or reuse its stored result.

    Parameters
    ----------
    out
        The plan's folder; the case goes to ``out/<case name>/``.
    case
        The case.
    force
        Run it again even if ``result.json`` exists.

    Returns
    -------
    dict
        The result (``status`` starts with ``crashed`` if the job died).
    """
    d = Path(out) / case.name
    res = d / "result.json"
    if res.is_file() and not force:
        return json.loads(res.read_text())
    d.mkdir(parents=True, exist_ok=True)
    spec = d / "case.json"
    cmd = ["mpirun", "-n", str(case.ranks), sys.executable, "-m", "skin_fenicsx.evidence.bench",
           str(spec)]
    spec.write_text(json.dumps(dict(config=case_tree(case), outdir=str(d), key=case.key(),
                                    command=" ".join(cmd)), indent=1))
    res.unlink(missing_ok=True)
    log.info(f"[bench] {case.name}: mpirun -n {case.ranks} ... ({case.key()})")
    t0 = time.perf_counter()
    with open(d / "log.txt", "w") as fh:
        rc = subprocess.run(cmd, env=mpi_env(), cwd=ROOT, stdout=fh,
                            stderr=subprocess.STDOUT).returncode
    if rc != 0 or not res.is_file():
        result = dict(spec=case.key(), status=f"crashed (exit {rc}), see {d / 'log.txt'}",
                      ranks=case.ranks, wall_s=time.perf_counter() - t0, records=[],
                      snapshots={})
        res.write_text(json.dumps(result, indent=1))
        return result
    result = json.loads(res.read_text())
    log.info(f"[bench]   {result['status'][:60]} in {result['wall_s']:.1f} s")
    return result


def run_stages(plan: Plan, base: Path, ranks: int, stages, window: float | None = None,
               force: bool = False) -> Path:
    """Run the stages ``reference``, ``matrix`` and ``paper`` of a plan (those asked for).

    Parameters
    ----------
    plan
        The plan.
    base
        The output folder; the plan's cases go to ``base/<plan name>/``.
    ranks
        MPI ranks of every case (the paper stage's one-rank case excepted).
    stages
        The names of the stages to run; others (``report``) are ignored here.
    window
        Seconds of the paper stage's short runs (None: the plan's).
    force
        Rerun cases already stored.

    Returns
    -------
    Path
        The plan's folder.
    """
    out = Path(base) / plan.name
    out.mkdir(parents=True, exist_ok=True)
    cases = []
    if "reference" in stages:
        cases.append(plan.reference_case(ranks))
    if "matrix" in stages:
        cases += plan.matrix_cases(ranks)
    if "paper" in stages:
        cases += plan.paper_cases(ranks, window or plan.window).values()
    for case in cases:
        run_case(out, case, force)
    return out


# ------------------------------------------------------------------------ the errors
def probe_error(case: ProbeCurves, ref: ProbeCurves) -> float:
    """The largest |Δϑ| over the probes at the times both runs have (K).

    A run that cut back has extra times; interpolating the other run across the drop of
    the patch temperature at the end of pressing would count as error, so only common
    times (to 1e-9 s) are compared.

    Parameters
    ----------
    case, ref
        The probe curves of the case and of the reference (the same labels).

    Returns
    -------
    float
        max |Δϑ|; NaN if the runs share no time or no probe label.
    """
    import numpy as np

    if case.labels != ref.labels or not case.t.size or not ref.t.size:
        return float("nan")
    ia, ib = np.nonzero(np.abs(case.t[:, None] - ref.t[None, :]) <= 1e-9)
    if not ia.size:
        return float("nan")
    return float(np.max(np.abs(case.values[ia] - ref.values[ib])))


def stress_error(result: dict, ref: dict, t: float) -> float | None:
    """Relative error of the peak ‖σ‖ at snapshot time ``t`` against the reference.

    Parameters
    ----------
    result, ref
        ``result.json`` of the case and of the reference.
    t
        The snapshot time (s).

    Returns
    -------
    float or None
        |σ − σ_ref| / |σ_ref|; None if either peak is missing or the reference's is 0.
    """
    key = "max_cauchy_stress_norm"
    s = result.get("snapshots", {}).get(f"{t:g}", {}).get(key)
    s_ref = ref.get("snapshots", {}).get(f"{t:g}", {}).get(key)
    return abs(s - s_ref) / abs(s_ref) if s is not None and s_ref else None


def case_errors(case_dir: Path, ref_dir: Path, result: dict, ref: dict, t: float):
    """(probe error in K, relative peak ‖σ‖ error at ``t``) of a case, or (None, None).

    Parameters
    ----------
    case_dir, ref_dir
        The case folders (their run directories are ``run/``).
    result, ref
        Their ``result.json``.
    t
        The snapshot time of the stress comparison (s).

    Returns
    -------
    tuple
        (:func:`probe_error`, :func:`stress_error`); (None, None) if the case did not
        complete or a run has no probe curves.
    """
    a, b = RunDirectory(Path(case_dir) / "run"), RunDirectory(Path(ref_dir) / "run")
    completed = result.get("status", "").startswith("completed")
    if not (completed and a.has_probes() and b.has_probes()):
        return None, None
    return probe_error(a.probes(), b.probes()), stress_error(result, ref, t)


def reference_errors(case_dir: Path, result: dict) -> tuple:
    """(probe error in K, stress error) of a case against the converged reference of the
    scene ``full`` (``docs/reference/``, made by ``scripts/convergence.py``, in
    docs/accuracy.md): :func:`~skin_fenicsx.evidence.convergence.case_error`'s largest
    probe error and its larger relative error of the reference's stress measures; (None,
    None) if the case did not complete or the reference is not stored."""
    from .convergence import case_error, load_reference

    if not result.get("status", "").startswith("completed"):
        return None, None
    try:
        ref = load_reference("full")
    except OSError:
        return None, None
    e = case_error(Path(case_dir) / "run", ref)
    return e["probe_max"], e["stress_max"]


def per_step(result: dict, window: float | None = None) -> dict:
    """Steps, mean Newton and linear iterations and wall time per step, total timings.

    Parameters
    ----------
    result
        A ``result.json``.
    window
        Only the steps ending at t <= window (None: all).

    Returns
    -------
    dict
        steps, newton, linear, step_wall (per step); assemble, solve, cutbacks (totals).
    """
    recs = [r for r in result.get("records") or []
            if window is None or r["t"] <= window + 1e-9]
    n = max(1, len(recs))
    return dict(steps=len(recs), newton=sum(r["newton"] for r in recs) / n,
                linear=sum(r["linear"] for r in recs) / n,
                assemble=sum(r["assemble"] for r in recs), solve=sum(r["solve"] for r in recs),
                step_wall=sum(r["wall"] for r in recs) / n,
                cutbacks=sum(r["cutbacks"] for r in recs))


# ------------------------------------------------------------------------ the report
BEGIN = "<!-- BEGIN GENERATED by scripts/bench.py -->"
END = "<!-- END GENERATED by scripts/bench.py -->"


def _load(out: Path, case: Case) -> dict | None:
    f = Path(out) / case.name / "result.json"
    return json.loads(f.read_text()) if f.is_file() else None


def _load_cell(r: dict) -> str:
    """The 1-minute load average at the start and end of a case."""
    if r.get("load_start") is None:
        return "–"
    return f"{r['load_start']:.1f} / {r['load_end']:.1f}"


def _mem(r: dict) -> str:
    return f"{max(r.get('peak_rss_mb') or [0]):.0f}"


def plan_rows(out: Path, plan: Plan, ranks: int) -> tuple[dict, list]:
    """The stored reference and the rows (case, result, errors, per-step costs).

    Parameters
    ----------
    out
        The plan's folder.
    plan
        The plan.
    ranks
        The ranks the cases ran on.

    Returns
    -------
    tuple
        (base case result or {}, [(case, result, probe error, stress error, per_step)]),
        the plan's base case first; no rows without it.  The errors are against the
        converged reference (:func:`reference_errors`), for the base case too.
    """
    ref_case = plan.reference_case(ranks)
    ref = _load(out, ref_case)
    if ref is None:
        return {}, []
    rows = [(ref_case, ref, *reference_errors(out / ref_case.name, ref), per_step(ref))]
    for case in plan.matrix_cases(ranks):
        r = _load(out, case)
        if r is None:
            continue
        eT, es = reference_errors(out / case.name, r)
        rows.append((case, r, eT, es, per_step(r)))
    return ref, rows


def _matrix_row(case: Case, r: dict, eT, es, ps: dict) -> list[str]:
    st = r["status"] if r["status"] == "completed" else r["status"][:60] + "…"
    return [case.name, str(r.get("dofs", "?")), st, f"{r['wall_s']:.0f}",
            f"{r.get('stepping_s', 0):.0f}", f"{ps['assemble']:.0f}", f"{ps['solve']:.0f}",
            str(ps["steps"]), f"{ps['newton']:.2f}", f"{ps['linear']:.1f}",
            str(r.get("pc_setups", "?")), _mem(r), "" if eT is None else f"{eT:.3f}",
            "" if es is None else f"{100 * es:.1f} %", _load_cell(r)]


def matrix_section(base: Path, plan: Plan, ranks: int, ref: dict, rows: list) -> list[str]:
    """The work-precision table of one plan.

    Parameters
    ----------
    base
        The output folder (holding ``<plan name>/``).
    plan, ranks
        The plan and its ranks.
    ref, rows
        From :func:`plan_rows`.

    Returns
    -------
    list of str
        Markdown lines.
    """
    rc = plan.reference_case(ranks)
    header = ["case", "dofs", "status", "wall s", "stepping s", "assemble s", "solve s",
              "steps", "Newton/step", "linear/step", "factorisations", "max rss/rank MB",
              "probe err K", "stress err", "load start / end"]
    return ["", f"## Work-precision, plan `{plan.name}` ({ranks} ranks, 0-{plan.t_end:g} s)",
            "", f"Base case: mesh {rc.mesh}, Δt = {rc.dt:g} s, stack `{rc.stack}`, "
            f"{ref.get('dofs', '?')} dofs, stored in `{Path(base).name}/{plan.name}/{rc.name}/`."
            f"  Command: `{plan.command} --stage reference matrix report`.", "",
            table(header, [_matrix_row(*row) for row in rows])]


def _paper_row(role: str, case: Case, r: dict, window: float) -> list[str]:
    ps = per_step(r, window)
    return [PAPER_ROLES[role][1], str(case.ranks), f"{case.t_end:g} s", str(ps["steps"]),
            f"{ps['newton']:.2f}", f"{ps['linear']:.1f}", str(r.get("pc_setups", "?")),
            f"{ps['step_wall']:.2f}", f"{ps['assemble']:.1f}", f"{ps['solve']:.1f}", _mem(r),
            f"{r['wall_s']:.0f}", _load_cell(r)]


def _whole_scene_line(plan: Plan, case: Case, r: dict) -> str:
    ps = per_step(r)
    target = f"; target {plan.target_s / 60:g} min" if plan.target_s else ""
    return (f"**Whole scene, 0-{plan.t_end:g} s, `{TUNED}` on {case.ranks} ranks: "
            f"{r['wall_s']:.0f} s wall ({r['wall_s'] / 60:.1f} min{target})** at 1-minute load "
            f"{_load_cell(r)} on {r.get('cpus', '?')} cores, revision "
            f"{r.get('revision') or '?'}, status "
            f"{r['status']}, {ps['steps']} steps, {ps['newton']:.2f} Newton and "
            f"{ps['linear']:.1f} GMRES iterations per step, {r.get('pc_setups', '?')} "
            f"factorisations, {r.get('retries', 0)} retries, assembly {ps['assemble']:.0f} s "
            f"and solves {ps['solve']:.0f} s of {r.get('stepping_s', 0):.0f} s of stepping.")


def _ratio_lines(out: Path, runs: dict, window: float, ranks: int) -> list[str]:
    """Naive/tuned, previous/tuned, ranks-over-1 ratios and the same-answer check."""
    per = {role: w for role, (_, r) in runs.items() if (w := per_step(r, window)["step_wall"])}
    lines = []
    if "naive" in per and "whole" in per:
        lines.append(f"Naive / tuned time per step (first {window:g} s, {ranks} ranks): "
                     f"**{per['naive'] / per['whole']:.1f}×**.")
    if "previous" in per and "whole" in per:
        lines.append(f"Coupled kept LU (rtol 1e-8) / tuned: "
                     f"**{per['previous'] / per['whole']:.1f}×**.")
    if "one rank" in per and "whole" in per:
        pair = [runs["one rank"][1], runs["whole"][1]]
        loads = [x for r in pair for x in (r.get("load_start"), r.get("load_end"))
                 if x is not None]
        cores = min(r.get("cpus") or 0 for r in pair)
        if loads and cores and max(loads) <= cores:
            lines.append(f"Speedup of {ranks} ranks over 1 (tuned, same window, load at most "
                         f"{max(loads):.1f} on {cores} cores): "
                         f"**{per['one rank'] / per['whole']:.2f}×**.")
        else:
            lines.append(f"Speedup of {ranks} ranks over 1: not given; the 1-minute load "
                         f"reached {max(loads or [float('nan')]):.1f} on {cores or '?'} cores "
                         "during these runs, so the ranks of one run waited for each other "
                         "(docs/scaling.md measures it on 1 and 2 ranks).")
    if "naive" in runs and "whole" in runs:
        a, b = (RunDirectory(out / runs[k][0].name / "run") for k in ("naive", "whole"))
        if a.has_probes() and b.has_probes():
            lines.append(f"Same answer: over the first {window:g} s the probe curves of "
                         f"`{TUNED}` and of fresh LU differ by at most "
                         f"{probe_error(a.probes(), b.probes()):.1e} K.")
    return lines


def paper_section(out: Path, plan: Plan, ranks: int, window: float) -> list[str]:
    """Table and ratios of the paper stage.

    Parameters
    ----------
    out
        The plan's folder.
    plan, ranks
        The plan and its ranks.
    window
        Seconds of the short runs.

    Returns
    -------
    list of str
        Markdown lines ([] if no paper case is stored).
    """
    runs = {role: (case, r) for role, case in plan.paper_cases(ranks, window).items()
            if (r := _load(out, case)) is not None}
    if not runs:
        return []
    dofs = next(iter(runs.values()))[1].get("dofs") or 0
    what = "Paper resolution" if plan.paper_mesh == "P" else "Paper stage"
    header = ["set-up", "ranks", "run to", "steps in window", "Newton/step", "linear/step",
              "factorisations", "s/step", "assemble s", "solve s", "max rss/rank MB",
              "wall s", "load start / end"]
    whole = plan.paper_cases(ranks, window)["whole"]
    same = " (the plan's reference, run once)" if whole == plan.reference_case(ranks) else \
        " (a matrix case, run once)" if whole in plan.matrix_cases(ranks) else ""
    lines = ["", f"## {what} (mesh {plan.paper_mesh}, {dofs:,} dofs, Δt = {plan.paper_dt:g} s)",
             "", f"Command: `{plan.command} --stage paper report --window {window:g}`.  The "
             f"whole-scene row is the case `{whole.name}`{same}.  Per-step costs over the "
             f"first {window:g} s (the whole scene's run restricted to those steps for its "
             "row), so every row carries its first factorisation.", "",
             table(header, [_paper_row(role, c, r, window) for role, (c, r) in runs.items()])]
    if "whole" in runs:
        lines += ["", _whole_scene_line(plan, *runs["whole"])]
    return lines + [""] + _ratio_lines(out, runs, window, ranks)


def header_lines(base: Path, results: list[dict]) -> list[str]:
    """What the block was made from: machine, software, revisions, load, errors, meshes.

    Parameters
    ----------
    base
        The output folder the runs are stored in.
    results
        Every ``result.json`` rendered.

    Returns
    -------
    list of str
        Markdown lines.
    """
    revs = sorted({r.get("revision") or "?" for r in results})
    hosts = sorted({f"{r.get('host', '?')}, {r.get('cpus', '?')} cores" for r in results})
    lines = [f"Written by `scripts/bench.py` from the runs stored under `{Path(base).name}/`; "
             "do not edit this block by hand.  Machine: " + "; ".join(hosts) + ".  Software: "
             f"{stack_line()}.  Code revision of the runs: {'; '.join(revs)}.  Each case ran "
             "as its own `mpirun -n RANKS` job with `OPENBLAS_NUM_THREADS=1`.  The `load` "
             "column is the 1-minute load average of the machine when the case started and "
             "ended; a load above the number of cores means other jobs shared them, so compare "
             "wall times as ratios between rows of similar load.  Linear-solver details at the "
             "paper resolution: [performance_linear.md](performance_linear.md) "
             "(`scripts/bench_linear.py`).", "",
             "Errors against the converged reference of [accuracy.md](accuracy.md) "
             "(`docs/reference/full_probes.csv` and `full_stress.csv`, the scene `full`), as in "
             "the work-precision block below: the largest |ϑ − ϑ_ref| at the four probes of "
             "line A-B (layer centres) over the times both have, and the larger relative error "
             "of the punch force and the mean ‖σ‖ over the dermis under the patch at 12.5 and "
             "25 s (– where a run has no snapshot there).  Targets: 0.1 K and 2 %.", "",
             "Mesh levels (hexahedra; in-plane cells across patch / outside, outer growth, "
             "cells through SC/VE/dermis/fat):", ""]
    for k, m in MESHES.items():
        lines.append(f"- {k}: {m['patch_cells']} / {m['outer_cells']}, "
                     f"{m['outer_progression']}, {'/'.join(map(str, m['layers']))}")
    return lines


def plot(rows: list, png: Path, ranks: int) -> Path:
    """Probe and stress error against wall time, one point per matrix case.

    Parameters
    ----------
    rows
        [(plan, case, result, probe error, stress error)], the plans' base cases included.
    png
        The figure file.
    ranks
        For the axis label.

    Returns
    -------
    Path
        ``png``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    marks = {"mumps": "o", "mumps-reuse": "s", "mumps-reuse-ew": "^", "mumps-mn": "D",
             "fieldsplit": "x"}
    first = rows[0][0].name if rows else None
    for plan, case, r, eT, es in rows:
        colour = f"C{list(STACKS).index(case.stack)}"
        for ax, e in zip(axes, (eT, None if es is None else 100 * es)):
            if e is None:
                continue
            ax.scatter(r["wall_s"], max(e, 1e-4), marker=marks.get(case.stack, "o"),
                       color=colour if plan.name == first else "none", edgecolors=colour,
                       label=f"{case.stack} ({plan.name})")
            ax.annotate(f"{case.mesh} Δt={case.dt:g}", (r["wall_s"], max(e, 1e-4)), fontsize=7)
    _axes(axes, ranks, rows[0][0].t_end if rows else 50.0)
    fig.suptitle("Indenter scene: work against precision")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    return png


def _axes(axes, ranks: int, t_end: float) -> None:
    for ax, lab, tol in zip(axes, ("max probe error |ϑ − ϑ_ref| (K)", "stress error (%)"),
                            (0.1, 2.0)):
        ax.axhline(tol, ls="--", c="gray")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"wall time, 0-{t_end:g} s, {ranks} ranks (s)")
        ax.set_ylabel(lab)
        h, lab_ = ax.get_legend_handles_labels()
        uniq = dict(zip(lab_, h))
        if uniq:
            ax.legend(uniq.values(), uniq.keys(), fontsize=8)


REPRODUCE = """## Reproduce

    scripts/bench.py --quick             # every stage, demo mesh, 3 s, temporary folder
    scripts/bench.py --plan quick        # the coarse subset against a G2 reference
    scripts/bench.py --stage paper report --window 2   # the paper stage
    mpirun -n 2 .venv/bin/python scripts/bench_linear.py  # one Jacobian, both stacks
    scripts/bench.py                     # plan full, every stage
    scripts/bench.py --stage report      # tables and plot from the stored runs"""


def render_report(base: Path, plans, ranks: int, window: float | None, doc: Path,
                  png: Path) -> Path:
    """The generated block of the performance report and its plot, from stored runs.

    Parameters
    ----------
    base
        The output folder (``base/<plan name>/`` per plan).
    plans
        The plans to render, in order (those with no stored reference are left out).
    ranks
        The ranks the cases ran on.
    window
        Seconds of the paper stage's short runs (None: each plan's).
    doc, png
        The Markdown file (its text outside the generated block is kept) and the plot.

    Returns
    -------
    Path
        ``doc``.
    """
    base = Path(base)
    body, points, results = [], [], []
    for plan in plans:
        ref, rows = plan_rows(base / plan.name, plan, ranks)
        paper = paper_section(base / plan.name, plan, ranks, window or plan.window)
        results += [r for _, r, *_ in rows] + [r for c in plan.paper_cases(
            ranks, window or plan.window).values() if (r := _load(base / plan.name, c))]
        if rows:
            body += matrix_section(base, plan, ranks, ref, rows)
            points += [(plan, c, r, eT, es) for c, r, eT, es, _ in rows]
        body += paper
    plot(points, png, ranks)
    lines = [*header_lines(base, results), *body, "", f"![work-precision]({png.name})", "",
             REPRODUCE]
    block = "\n".join([BEGIN, *lines, END])
    report.splice(doc, block, BEGIN, END, f"# Performance: speed against error\n\n{block}\n")
    log.info(f"[bench] wrote {doc} and {png}")
    return doc


if __name__ == "__main__":
    sys.exit(worker(Path(sys.argv[1])))
