"""Convergence of a scene's answers in space and time, and the reference they converge to.

The study of ``scripts/convergence.py`` (written to ``docs/accuracy.md``):

* a **space ladder**: nested levels ``mesh.refine`` = 0, 1, 2 of one base mesh (every cell
  count doubled per level, graded spacings subdivided), all with the same fixed-step
  BDF2, so that their differences are spatial only;
* a **time ladder**: fixed-step BDF2 with Δt halved three times on one level, so that
  their differences are temporal only;
* the **reference**: the finest space-ladder run, corrected by Richardson extrapolation
  in space (order observed on the ladder) and in time (the time ladder's finest run minus
  the coarsest, plus its own extrapolated remainder).  Space and time errors are assumed
  to add; the space correction is taken at the ladder's Δt and the time correction on the
  ladder's level, and the report says how large both are.  The error estimate of the
  reference is the spread between extrapolating with the observed and with the formal
  order (2 in space for Q1, 2 in time for BDF2);
* **configurations** (every ladder run, the paper's setting, adaptive runs, the shipped
  accurate configs): their error against the reference, with wall time and memory.

The measures (:data:`MEASURES`): the four probe curves, max over 0–t_end of |Δϑ| (K) at
the reference's times (a curve with other times is interpolated monotonically per load
stage, which for adaptive runs is accurate because their steps are short where the
curve bends); the punch force and the mean ‖σ‖ over the dermis under the patch at the
stress times (relative error).  The peak cell ‖σ‖ at the punch edge is singular and is
not used.

Every case is one ``mpirun -n RANKS skin-fenicsx run`` of the scene's YAML with ``--set``
overrides, in ``OUT/<scene>/<case>/``; a completed run is reused.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import logs
from ..output.rundir import ProbeCurves, RunDirectory
from .bench import LAYERS, MESHES, mpi_env
from .report import ROOT

__all__ = ["Case", "Study", "STUDIES", "run_case", "run_study", "Ladder", "ladder",
           "extrapolate", "Reference", "reference", "case_error", "stress_values",
           "STRESS_KEYS", "interp_curves", "BASES", "load_reference"]

log = logs.get_logger("bench")

#: Base meshes of the ladders: the benchmark's levels and a tiny one for smoke runs.
BASES = {**MESHES, "T": dict(patch_cells=1, outer_cells=2, outer_progression=1.0,
                             layers=(1, 1, 1, 1)),
         # G1 with the cells through the layers doubled, and with those in plane doubled
         # (nested with G1's level 1): which direction carries the spatial error
         "Gz": dict(patch_cells=2, outer_cells=7, outer_progression=1.3, layers=(2, 4, 10, 12)),
         "Gx": dict(patch_cells=4, outer_cells=14, outer_progression=1.3 ** 0.5,
                    layers=(1, 2, 5, 6)),
         # candidates of the accurate configs: in plane finer, graded towards the punch edge
         "A1": dict(patch_cells=4, patch_progression=0.7, outer_cells=10, outer_progression=1.3,
                    layers=(1, 2, 5, 6)),
         "A2": dict(patch_cells=8, patch_progression=0.7, outer_cells=14, outer_progression=1.25,
                    layers=(1, 2, 6, 8)),
         "A3": dict(patch_cells=8, patch_progression=0.5, outer_cells=16, outer_progression=1.2,
                    layers=(2, 4, 8, 10)),
         "A4": dict(patch_cells=8, outer_cells=14, outer_progression=1.25, layers=(1, 2, 6, 8)),
         "A5": dict(patch_cells=6, outer_cells=12, outer_progression=1.25, layers=(1, 2, 5, 6)),
         # A4 with its in-plane cells doubled (A6), with its cells through the layers doubled (A7)
         "A6": dict(patch_cells=16, outer_cells=28, outer_progression=1.25 ** 0.5,
                    layers=(1, 2, 6, 8)),
         "A7": dict(patch_cells=8, outer_cells=14, outer_progression=1.25,
                    layers=(2, 4, 12, 16))}

#: The stress measures: snapshot key -> short name.
STRESS_KEYS = {"punch_force_N": "punch force",
               "mean_cauchy_stress_norm_under_patch_dermis": "mean ‖σ‖ dermis under patch"}


@dataclass(frozen=True)
class Case:
    """One run of a scene: base mesh (a key of :data:`bench.MESHES` or ``config``: the
    scene file's own), nested level, scheme, fixed Δt or error tolerance (K; tol_u is
    1e-3 tol_T mm), end time."""
    mesh: str
    level: int = 0
    scheme: str = "bdf2"
    dt: float | None = 0.5
    tol_T: float | None = None
    t_end: float = 50.0
    config: str | None = None  # another YAML file instead of the scene's (shipped configs)
    lumped: bool = False  # physics.lumped_capacity
    heat: str = "gauss"  # physics.heat_quadrature
    kuhn: bool = False  # Kuhn tetrahedra of the same box grid instead of its hexahedra
    degree: int = 1  # mesh.degree: P1/Q1 or P2/Q2 u and ϑ
    amg: bool = False  # one-field scenes: GMRES on hypre AMG instead of the direct solver
    mumps: bool = False  # solver.linear: mumps, whatever `auto` would take
    vertex_layers: tuple = ()  # physics.vertex_layers: the vertex rule in these layers only
    limiter: str = "none"  # physics.heat_limiter
    sets: tuple = ()  # a shipped config's case: further ``--set`` overrides ("key=value")
    tag: str = ""  # names the ``sets`` in the case's folder

    @property
    def name(self) -> str:
        """The folder name of the case."""
        vl = ("_v" + "-".join("".join(w[0] for w in n.split("_")) for n in self.vertex_layers)
              if self.vertex_layers else "")
        end = "" if self.t_end == 50.0 else f"_to{self.t_end:g}"
        if self.config:
            return f"accurate_{Path(self.config).stem}{vl}{end}" + \
                (f"_{self.tag}" if self.tag else "")
        step = f"tol{self.tol_T:g}" if self.tol_T is not None else f"dt{self.dt:g}"
        return f"{self.mesh}L{self.level}_{self.scheme}_{step}{end}" + \
            ("_lumped" if self.lumped else "") + ("_vertex" if self.heat == "vertex" else "") + \
            ("_kuhn" if self.kuhn else "") + ("_deg2" if self.degree == 2 else "") + \
            ("_amg" if self.amg else "") + ("_mumps" if self.mumps else "") + vl + \
            ("" if self.limiter == "none" else f"_{self.limiter}")

    def _vertex_layers_override(self) -> list[str]:
        return (["physics.vertex_layers=[" + ", ".join(self.vertex_layers) + "]"]
                if self.vertex_layers else [])

    def _fields_at_override(self, stress_times) -> list[str]:
        times = [t for t in stress_times if t <= self.t_end] or [self.t_end]
        return ["output.fields_at=[" + ", ".join(f"{t:g}" for t in times) + "]"]

    def overrides(self, stress_times) -> list[str]:
        """The ``--set`` arguments of the case (a shipped config: only its vertex layers
        and ``sets``, if the case names them, and its end time if not 50 s)."""
        if self.config:
            end = ([f"time.t_end={self.t_end:g}", *self._fields_at_override(stress_times)]
                   if self.t_end != 50.0 else [])
            return self._vertex_layers_override() + list(self.sets) + end
        out = []
        if self.mesh in BASES:
            m = dict(BASES[self.mesh])
            for layer, cells in zip(LAYERS, m.pop("layers")):
                out.append(f"layers.{layer}.cells={cells}")
            out += [f"mesh.{k}={v}" for k, v in m.items()]
        out += [f"mesh.refine={self.level}", f"time.scheme={self.scheme}",
                f"time.t_end={self.t_end:g}"]
        if self.tol_T is not None:
            out += [f"time.tol_T={self.tol_T:g}", f"time.tol_u={1e-3 * self.tol_T:g}",
                    "time.dt_initial=0.01"]
        else:
            out += [f"time.dt_max={self.dt:g}", f"time.dt_initial={self.dt:g}"]
        out += ["physics.lumped_capacity=true"] if self.lumped else []
        out += [f"physics.heat_quadrature={self.heat}"] if self.heat != "gauss" else []
        out += ["mesh.cell_type=tetrahedron", "mesh.tetrahedra=kuhn"] if self.kuhn else []
        out += [f"mesh.degree={self.degree}"] if self.degree != 1 else []
        out += ["solver.linear=fieldsplit", "solver.blocks=amg"] if self.amg else []
        out += ["solver.linear=mumps"] if self.mumps else []
        out += self._vertex_layers_override()
        out += [f"physics.heat_limiter={self.limiter}"] if self.limiter != "none" else []
        return out + self._fields_at_override(stress_times)


@dataclass(frozen=True)
class Study:
    """The ladders and configurations of one scene.

    ``space``: nested levels (refinement ratio 2), coarse to fine, one time setting.
    ``time``: on the level of ``space[0]``, the time setting refined by ``time_ratio``
    per rung (error tolerances divided by 10, or Δt halved).  ``alt_space``: the same
    levels at another time setting, to check that space and time errors add.
    Curves are compared on the grid ``grid_dt`` (s)."""
    scene: str  # configs/<scene>.yaml
    space: tuple
    time: tuple
    configs: tuple = ()  # further Cases whose error is reported
    alt_space: tuple = ()
    # further Cases that end at the first stress time and are compared by their stress
    # measures only: which cells carry the stress error
    stress_cases: tuple = ()
    stress_times: tuple = (12.5, 25.0)
    time_ratio: float = 10.0
    grid_dt: float = 0.5
    formal_space: float = 2.0  # Q1
    formal_time: float = 2.0 / 3.0  # BDF2 with local error control: tol^(p/(p+1))

    @property
    def cases(self) -> list[Case]:
        """Every case, each once, ladders first."""
        seen, out = set(), []
        for c in (*self.space, *self.time, *self.alt_space, *self.configs):
            if c.name not in seen:
                seen.add(c.name)
                out.append(c)
        return out

    @property
    def grid(self) -> np.ndarray:
        """The common output times of the comparison."""
        t_end = self.space[0].t_end
        return np.linspace(0.0, t_end, int(round(t_end / self.grid_dt)) + 1)


def _configs(scene: str, search: bool = True) -> tuple:
    """The paper's setting, backward Euler and BDF2 on level 1, the shipped accurate config;
    with ``search``, the runs that chose it (which direction carries the spatial error,
    and the graded candidates)."""
    accurate = ROOT / "configs" / "accurate" / f"{scene}.yaml"
    found = (Case("Gz", 0, "bdf2", tol_T=0.01), Case("Gx", 0, "bdf2", tol_T=0.01),
             *(Case(m, 0, "bdf2", tol_T=0.02) for m in ("A1", "A2", "A3")),
             Case("G1", 0, "bdf2", tol_T=0.01, lumped=True),
             *(Case(m, 0, "bdf2", tol_T=0.02, lumped=True) for m in ("A2", "A3", "A4", "A5")),
             *(Case(m, 0, "bdf2", tol_T=0.02, lumped=True) for m in ("A6", "A7")),
             Case("A4", 1, "bdf2", tol_T=0.02, lumped=True))
    return (Case("P", 0, "be", 0.5),  # the paper's setting
            # and with the maximum-principle options (docs/stability.md): what they cost
            Case("P", 0, "be", 0.5, heat="vertex"), Case("P", 0, "be", 0.5, kuhn=True),
            Case("P", 0, "be", 0.5, heat="vertex", kuhn=True),
            Case("G1", 1, "be", 0.5),
            *((Case("G1", 1, "bdf2", tol_T=0.1),) + found if search else ()),
            *((Case("config", config=str(accurate.relative_to(ROOT))),)
              if accurate.is_file() else ()))


def _accurate_top_vertex(scene: str) -> tuple:
    """The shipped accurate config with the vertex rule in the flat top layers (the
    *top-vertex* heat terms of docs/stability.md), beside the config as shipped: what the
    maximum principle costs on its mesh."""
    return (Case("config", config=f"configs/accurate/{scene}.yaml", vertex_layers=TOP_LAYERS),)


def _stress_variants(scene: str) -> tuple:
    """The shipped accurate config to the first stress time (12.5 s), as shipped and with
    one group of its cells refined at a time: the stratum corneum (two cells through it),
    the patch edge (cells shrinking towards it at ratio 0.7), the patch (16 cells across
    it), the far field (outer cells growing at 1.15 instead of 1.25, coarser at the patch
    edge), the finer far fields of :data:`FAR_FIELD`, and the growth stopped at 0.4 mm
    (33 outer cells: 8 graded from a first cell of 0.065 mm, 25 uniform)."""
    variants = (("", ()), ("sc2", ("layers.stratum_corneum.cells=2",)),
                ("pp0.7", ("mesh.patch_progression=0.7",)),
                ("patch16", ("mesh.patch_cells=16",)),
                ("growth1.15", ("mesh.outer_progression=1.15",))) + FAR_FIELD + \
        (("cap0.4", ("mesh.outer_cells=33", "mesh.outer_max_cell=0.4")),)
    return _accurate_variants(scene, variants, t_end=12.5)


#: Finer far fields of the accurate full config: every outer cell (28 at 1.25^(1/2)),
#: and the outer growth stopped at 0.6 mm (25 outer cells: 10 graded from the same first
#: cell, 15 uniform); as stress cases and over the whole scene.
FAR_FIELD = (("outer28", ("mesh.outer_cells=28", "mesh.outer_progression=1.118")),
             ("cap0.6", ("mesh.outer_cells=25", "mesh.outer_max_cell=0.6")))


def _accurate_variants(scene: str, variants, t_end: float = 50.0) -> tuple:
    """The shipped accurate config with each (tag, ``--set`` overrides) of ``variants``,
    run to ``t_end``."""
    return tuple(Case("config", config=f"configs/accurate/{scene}.yaml", t_end=t_end, sets=s,
                      tag=tag) for tag, s in variants)


#: the flat top layers, where the Gauss rule breaks the maximum principle (docs/stability.md)
TOP_LAYERS = ("stratum_corneum", "viable_epidermis")


def _top_vertex_cases(rigid: bool) -> tuple:
    """The lumped capacity alone and with the vertex rule in the top layers
    (``physics.vertex_layers``, the *top-vertex* heat terms of docs/stability.md) on the
    demo mesh at 0.01 K, and (rigid conductor) at fixed Δt = 0.5 s and in the paper's
    setting: what the maximum-principle option costs on the shipped meshes."""
    out = (Case("G1", 0, "bdf2", tol_T=0.01, lumped=True),
           Case("G1", 0, "bdf2", tol_T=0.01, lumped=True, vertex_layers=TOP_LAYERS))
    if rigid:
        out += tuple(Case(m, 0, s, 0.5, lumped=True, vertex_layers=v)
                     for m, s in (("G1", "bdf2"), ("P", "be")) for v in ((), TOP_LAYERS))
    return out


def _tols(level, tols, base="G1", t_end=50.0):
    return tuple(Case(base, level, "bdf2", tol_T=tol, t_end=t_end) for tol in tols)


def _vertex_cases(tol_levels, dt_levels, dts=(0.5,)):
    """``physics.heat_quadrature: vertex`` on G1 levels, adaptive at 0.01 K and at fixed
    Δt, beside the Gauss runs of the same settings in the ladders: the cost of the
    maximum-principle option as the mesh is refined."""
    return tuple(Case("G1", k, "bdf2", tol_T=0.01, heat="vertex") for k in tol_levels) + \
        tuple(Case("G1", k, "bdf2", dt, heat="vertex") for dt in dts for k in dt_levels)


#: The studies of ``scripts/convergence.py``; ``smoke`` is its ``--quick`` (2 s, tiny).
STUDIES = {
    # the coupled scene: levels adaptive at 0.1 K (the finest level is the cost limit;
    # at fixed Δt = 0.5 s the time correction carried from level 0 to level 2 was not
    # transferable: the additivity check moved by 0.39 K in the viable epidermis)
    "full": Study("full", _tols(0, (0.1,)) + _tols(1, (0.1,)) + _tols(2, (0.1,)),
                  _tols(0, (0.1, 0.01, 0.001)),
                  (Case("G1", 0, "bdf2", 0.5),) + _configs("full", search=False)
                  + _vertex_cases((0,), (0, 1)) + _top_vertex_cases(False)
                  # the finer far fields over the whole scene: what the smaller
                  # punch-force error costs in time and does to the probes
                  + _accurate_top_vertex("full") + _accurate_variants("full", FAR_FIELD),
                  alt_space=_tols(0, (0.01,)) + _tols(1, (0.01,)),
                  stress_cases=_stress_variants("full")),
    # heat conduction only: levels adaptive at 0.01 K, and at fixed Δt = 0.5 s
    # (level 2 with GMRES on AMG: MUMPS took 2710 s for it on one rank)
    "rigid_conductor": Study("rigid_conductor",
                             tuple(Case("G1", k, "bdf2", tol_T=0.01, amg=k == 2)
                                   for k in (0, 1, 2)),
                             _tols(0, (0.1, 0.01, 0.001)),
                             _configs("rigid_conductor") + _vertex_cases((0, 1), (0, 1, 2))
                             + _top_vertex_cases(True),
                             alt_space=tuple(Case("G1", k, "bdf2", 0.5) for k in (0, 1, 2))),
    "smoke": Study("full", tuple(Case("T", k, "bdf2", 0.5, t_end=2.0) for k in (0, 1, 2)),
                   _tols(0, (0.3, 0.1, 0.03), "T", 2.0),
                   (Case("T", 1, "bdf2", tol_T=0.3, t_end=2.0),),
                   alt_space=_tols(0, (0.1,), "T", 2.0) + _tols(1, (0.1,), "T", 2.0),
                   stress_times=(2.0,)),
}


# ------------------------------------------------------------------------ running
def _command(study: Study, case: Case, out: Path, ranks: int) -> list[str]:
    exe = Path(sys.executable).with_name("skin-fenicsx")
    cfg = case.config or f"configs/{study.scene}.yaml"
    cmd = ["mpirun", "-n", str(ranks), str(exe), "run", cfg, "--output", str(out),
           "--overwrite", "--quiet"]
    for s in case.overrides(study.stress_times):
        cmd += ["--set", s]
    return cmd


def run_case(study: Study, case: Case, base: Path, ranks: int, force: bool = False) -> Path:
    """Run one case (unless a completed run is stored), return its run directory.

    Parameters
    ----------
    study
        The study (scene file and stress times).
    case
        The case.
    base
        The study's folder; the case goes to ``base/<case name>/``.
    ranks
        MPI ranks.
    force
        Run again even if completed.

    Returns
    -------
    Path
        The run directory (its ``summary.json`` says whether it completed).
    """
    out = Path(base) / case.name
    run = RunDirectory(out)
    if not force and run.is_run() and run.summary().get("status") == "completed":
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = _command(study, case, out, ranks)
    log.info(f"[convergence] {study.scene}/{case.name}: {' '.join(cmd[3:6])} ...")
    t0 = time.perf_counter()
    with open(out.parent / f"{case.name}.log", "w") as fh:
        fh.write(" ".join(cmd) + "\n")
        fh.flush()
        env = mpi_env()
        rc = subprocess.run(cmd, env=env, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT).returncode
    log.info(f"[convergence]   exit {rc} after {time.perf_counter() - t0:.0f} s")
    return out


def run_study(study: Study, base: Path, ranks: int, force: bool = False) -> Path:
    """Run every case of a study that is not stored; return ``base/<scene>``."""
    out = Path(base) / study.scene
    for case in (*study.cases, *study.stress_cases):
        run_case(study, case, out, ranks, force)
    return out


# ------------------------------------------------------------------------ analysis
def interp_curves(curves: ProbeCurves, t: np.ndarray, stops=(25.0,)) -> np.ndarray:
    """values[time, probe] at ``t``: monotone cubic (PCHIP) interpolation of the run's
    curves within each load stage (the stages meet at ``stops``, where every run lands);
    NaN outside the run's times."""
    from scipy.interpolate import PchipInterpolator

    out = np.full((len(t), len(curves.labels)), np.nan)
    edges = [-np.inf, *stops, np.inf]
    for lo, hi in zip(edges[:-1], edges[1:]):
        src = (curves.t >= lo - 1e-9) & (curves.t <= hi + 1e-9)
        dst = (t >= lo - 1e-9) & (t <= hi + 1e-9)
        if src.sum() >= 2 and dst.any():
            out[dst] = PchipInterpolator(curves.t[src], curves.values[src],
                                         extrapolate=False)(t[dst])
    return out


def stress_values(run: RunDirectory, times) -> dict:
    """{(key, t): value} of the stress measures at the snapshot times (missing: absent)."""
    snaps = run.summary().get("snapshots", {})
    out = {}
    for t in times:
        snap = snaps.get(f"{t:g}", {})
        for key in STRESS_KEYS:
            if snap.get(key) is not None:
                out[(key, t)] = float(snap[key])
    return out


@dataclass
class Ladder:
    """Differences along a ladder of runs at common times: per probe, max over time of
    |c_{k+1} − c_k| (K) and the observed orders (log base ``ratio`` of their ratios); the
    same for the stress measures."""
    names: list
    t: np.ndarray
    curves: list  # values[time, probe] per rung
    labels: tuple
    diffs: np.ndarray  # [rung pair, probe]
    orders: np.ndarray  # [rung triple, probe]
    stress: list  # {(key, t): value} per rung
    ratio: float = 2.0
    stress_orders: dict = field(default_factory=dict)  # (key, t) -> [orders]


def _orders(d: np.ndarray, ratio: float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(d[:-1] / d[1:]) / np.log(ratio)


def ladder(dirs: list[Path], stress_times, t: np.ndarray, ratio: float = 2.0) -> Ladder:
    """The :class:`Ladder` of run directories, coarse to fine, refined by ``ratio`` per
    rung, at the times ``t``, with the stress measures at ``stress_times``."""
    dirs = [Path(d) for d in dirs]
    runs = [RunDirectory(d) for d in dirs]
    probes = [r.probes() for r in runs]
    curves = [interp_curves(p, t) for p in probes]
    diffs = np.array([np.nanmax(np.abs(b - a), axis=0) for a, b in zip(curves, curves[1:])])
    n = len(probes[0].labels)
    stress = [stress_values(r, stress_times) for r in runs]
    s_orders = {}
    for key in (stress[0] if stress else {}):
        d = np.abs(np.diff([s.get(key, np.nan) for s in stress]))
        s_orders[key] = list(_orders(d, ratio)) if len(d) > 1 else []
    return Ladder([d.name for d in dirs], t, curves, probes[0].labels,
                  diffs.reshape(-1, n), _orders(diffs, ratio) if len(diffs) > 1
                  else np.zeros((0, n)), stress, ratio, s_orders)


def extrapolate(fine, coarse, p: float, ratio: float = 2.0):
    """Richardson: the limit from two rungs at refinement ``ratio`` and order ``p``."""
    return fine + (fine - coarse) / (ratio ** p - 1.0)


def _usable(p: float, formal: float) -> float:
    """The order used to extrapolate: the observed one, unless it is not a number or
    outside [formal/4, 4 formal] (then the formal order; the report shows both)."""
    return p if np.isfinite(p) and formal / 4 <= p <= 4 * formal else formal


@dataclass
class Reference:
    """The extrapolated reference: curves at ``t`` (K), its error estimate per probe (K),
    the stress measures and their relative error estimates, and the orders used."""
    t: np.ndarray
    labels: tuple
    curves: np.ndarray
    error: np.ndarray
    space_correction: np.ndarray  # max over time, per probe (K)
    time_correction: np.ndarray
    p_space: np.ndarray
    p_time: np.ndarray
    stress: dict  # (key, t) -> value
    stress_error: dict  # (key, t) -> relative
    stress_p: dict
    transfer: np.ndarray | None = None  # per probe (K): part of ``error``, see _transfer


def _correction(fine, coarse, p_obs, ratio: float, formal: float):
    """(Richardson correction of ``fine``, its error estimate, the order used).

    The error estimate is the spread between extrapolating with the observed and with the
    formal order; where the observed order is not usable (the rungs do not converge
    monotonically at a plausible rate), it is the whole last difference |fine − coarse|."""
    p_obs = np.asarray(p_obs, dtype=float)
    p = np.vectorize(lambda x: _usable(x, formal))(p_obs)
    corr = extrapolate(fine, coarse, p, ratio) - fine
    spread = np.abs(corr - (extrapolate(fine, coarse, formal, ratio) - fine))
    usable = np.isfinite(p_obs) & (p_obs >= formal / 4) & (p_obs <= 4 * formal)
    spread = np.where(usable, spread, np.abs(np.asarray(fine) - np.asarray(coarse)))
    return corr, spread, p


def _last_orders(lad: Ladder, formal: float, key=None):
    if key is not None:
        o = lad.stress_orders.get(key) or []
        return o[-1] if o else formal
    return lad.orders[-1] if len(lad.orders) else np.full(len(lad.labels), formal)


def _peak(x):
    """Max over time of |x| (per probe for curves, the value itself for a stress scalar)."""
    return np.nanmax(np.abs(x), axis=0) if np.ndim(x) > 1 else np.abs(x)


def _transfer(space_vals, alt_vals, ct, p, ratio: float):
    """The error of taking the base level's time error for the finest level's.

    The alternative ladder runs the first levels at another time setting; between its
    level n and level 0 the difference of the two settings' curves changes by
    D = (S_n − S_0) − (A_n − A_0), a fraction ρ = max|D| / max|A_0 − S_0| (at most 1) of
    that difference at level 0.  The time error of the space ladder's setting is taken to
    change by the same fraction per n levels, linearly in the level, δ = ρ · max|ct| / n
    per level (ct: the time correction).  The reference, level m plus its Richardson
    correction at order ``p``, then carries δ · (m + 1 / (ratio^p − 1)).  Zero without an
    alternative ladder."""
    if alt_vals is None or len(alt_vals) < 2:
        return np.zeros_like(_peak(ct))
    n, m = min(len(alt_vals), len(space_vals)) - 1, len(space_vals) - 1
    d = _peak((space_vals[n] - space_vals[0]) - (alt_vals[n] - alt_vals[0]))
    g = _peak(alt_vals[0] - space_vals[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(g > 0, np.minimum(1.0, d / g), np.where(d > 0, 1.0, 0.0))
    return rho * _peak(ct) / n * (m + 1.0 / (ratio ** np.asarray(p, dtype=float) - 1.0))


def _combine(space_vals, time_vals, alt_vals, orders, ratios, formals):
    """Finest level + space correction + (time-converged base level − base level); the
    error estimate: the two Richardson spreads plus the transfer error of the time
    correction (:func:`_transfer`)."""
    (ps, pt), (rs, rt), (fs, ft) = orders, ratios, formals
    cs, es, ps = _correction(space_vals[-1], space_vals[-2], ps, rs, fs)
    ctf, et, pt = _correction(time_vals[-1], time_vals[-2], pt, rt, ft)
    ct = time_vals[-1] + ctf - space_vals[0]
    tr = _transfer(space_vals, alt_vals, ct, ps, rs)
    return space_vals[-1] + cs + ct, cs, ct, es + et + tr, ps, pt, tr


def reference(study: Study, space: Ladder, tim: Ladder, alt: Ladder | None = None) -> Reference:
    """The reference of a study from its space and time ladders (same output times).

    The time ladder runs on the space ladder's coarsest level: the time error of that
    level's run is the time ladder's extrapolated limit minus it, and it is taken to be
    the time error of every level (errors that add).  ``alt``, the first levels at
    another time setting (``study.alt_space``), measures how far that holds: its transfer
    error (:func:`_transfer`) is part of the reference's error estimate.

    Returns
    -------
    Reference
    """
    fs, ft, rs, rt = study.formal_space, study.formal_time, space.ratio, tim.ratio
    curves, cs, ct, err, ps, pt, tr = _combine(
        space.curves, tim.curves, alt.curves if alt is not None else None,
        (_last_orders(space, fs), _last_orders(tim, ft)), (rs, rt), (fs, ft))
    sv, se, sp = {}, {}, {}
    for key in space.stress[-1]:
        v = np.array([x.get(key, np.nan) for x in space.stress])
        w = np.array([x.get(key, np.nan) for x in tim.stress])
        a = np.array([x.get(key, np.nan) for x in alt.stress]) if alt is not None else None
        val, _, _, e, o_s, o_t, _ = _combine(
            v, w, a, (_last_orders(space, fs, key), _last_orders(tim, ft, key)),
            (rs, rt), (fs, ft))
        sv[key], sp[key] = float(val), (float(o_s), float(o_t))
        se[key] = float(e / abs(val)) if val else math.nan
    return Reference(space.t, space.labels, curves, np.nanmax(err, axis=0),
                     np.nanmax(np.abs(cs), axis=0), np.nanmax(np.abs(ct), axis=0), ps, pt,
                     sv, se, sp, tr)


@dataclass
class CrossCheck:
    """A second estimate of the reference from the alternative ladder alone (the levels
    at the finer time setting): its curves, their spread between the orders used and the
    formal one (K, per probe), and max over time of |reference − it| per probe."""
    curves: np.ndarray
    spread: np.ndarray
    difference: np.ndarray
    names: list


def cross_check(study: Study, space: Ladder, tim: Ladder, alt: Ladder | None,
                ref: Reference, p_space=None) -> CrossCheck | None:
    """The reference again, from ``alt`` (``study.alt_space``) where its time setting is
    the finer one: its last level plus its Richardson correction at the space orders of
    the reference (``p_space``, default ``ref.p_space``; the formal order where those are
    not usable, with the whole last difference as the spread) plus the time error of its
    base level (the time ladder's extrapolated limit minus that run).  It has fewer
    levels but a time correction of its own: where it and the reference differ by more
    than their error estimates, the transfer of the reference's time correction is what
    fails.  None when the alternative ladder's base
    run is not closer to the time ladder's limit than the space ladder's."""
    if alt is None or len(alt.curves) < 2:
        return None
    fs = study.formal_space
    ctf, _, _ = _correction(tim.curves[-1], tim.curves[-2], _last_orders(tim, study.formal_time),
                            tim.ratio, study.formal_time)
    limit = tim.curves[-1] + ctf
    base = alt.curves[0]
    if np.nanmax(_peak(limit - base)) >= np.nanmax(_peak(limit - space.curves[0])):
        return None
    p = np.asarray(ref.p_space if p_space is None else p_space, dtype=float)
    corr, spread, _ = _correction(alt.curves[-1], alt.curves[-2], p, alt.ratio, fs)
    curves = alt.curves[-1] + corr + (limit - base)
    return CrossCheck(curves, _peak(spread), _peak(ref.curves - curves), list(alt.names))


def load_reference(scene: str, folder: Path | None = None) -> Reference:
    """The reference of ``scene`` as :mod:`~skin_fenicsx.evidence.accuracy_report` stores
    it (``docs/reference/<scene>_probes.csv`` and ``_stress.csv``): curves, their error
    estimate, the stress measures and theirs (corrections and orders are not stored: NaN).
    """
    folder = Path(folder) if folder is not None else ROOT / "docs" / "reference"
    path = folder / f"{scene}_probes.csv"
    lines = path.read_text().splitlines()
    errors = dict(item.rsplit(" ", 1) for item in lines[0].split(": ", 1)[1].split(", "))
    labels = tuple(h[len("dT_"):-len("_K")] for h in lines[1].split(",")[1:])
    data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
    stress, stress_error = {}, {}
    spath = folder / f"{scene}_stress.csv"
    for row in spath.read_text().splitlines()[1:] if spath.is_file() else []:
        key, t, value, rel = row.split(",")
        stress[(key, float(t))], stress_error[(key, float(t))] = float(value), float(rel)
    nan = np.full(len(labels), np.nan)
    error = np.array([float(errors[k]) for k in labels])
    return Reference(data[:, 0], labels, data[:, 1:], error, nan, nan, nan, nan, stress,
                     stress_error, {k: (np.nan, np.nan) for k in stress})


def case_error(run_dir: Path, ref: Reference) -> dict:
    """The errors of one run against the reference: ``probe`` (per probe, K), ``probe_max``,
    ``stress`` ({(key, t): relative}), ``stress_max``; None values if it did not complete."""
    run = RunDirectory(run_dir)
    if not run.is_run() or run.summary().get("status") != "completed":
        return dict(probe=None, probe_max=None, stress={}, stress_max=None)
    vals = interp_curves(run.probes(), ref.t)
    per = np.nanmax(np.abs(vals - ref.curves), axis=0)
    stress = {k: abs(v - ref.stress[k]) / abs(ref.stress[k])
              for k, v in stress_values(run, sorted({k[1] for k in ref.stress})).items()
              if k in ref.stress and ref.stress[k]}
    return dict(probe=per, probe_max=float(np.max(per)), stress=stress,
                stress_max=max(stress.values()) if stress else None)
