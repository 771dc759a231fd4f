"""What a scene costs before it runs: dofs, memory per rank and time per step.

The dofs are counted on the lattice of the box grid (:func:`skin_fenicsx.config.
_estimated_dofs`, exact for hexahedra).  Memory and time come from measured runs of the
benchmarks whose outputs are committed under ``docs/``: for each linear stack two runs of
one table, and a power law in the dofs per rank through both (so a size between them is
interpolated, a size beyond them extrapolated with the growth measured between them).
Memory is the peak resident set per rank, a footprint of :data:`FOOTPRINT_MB` plus the
part that grows; time is wall time per accepted step on the 2-core machine of the
benchmarks, which was shared (docs/performance.md: up to three times an idle machine).
A scene with a ``mesh.file`` has no estimate (its nodes are not counted here).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from .config import Config, ConfigError, _estimated_dofs

__all__ = ["Measured", "STACK_COSTS", "FOOTPRINT_MB", "Estimate", "stack_of", "estimate",
           "machine_memory_mb", "check_fits", "describe"]


@dataclass(frozen=True)
class Measured:
    """One measured run: its dofs, ranks, peak MB per rank and wall s per step."""
    dofs: int
    ranks: int
    mb_per_rank: float
    s_per_step: float


#: The part of the peak MB per rank that does not grow with the mesh (Python, dolfinx,
#: PETSc), a little under the smallest runs measured: 157.7 MB at 1,500 dofs on 1 rank
#: (docs/performance.md, rigid_conductor G1 level 0), 202.8 and 203.2 MB at 6,000 dofs on
#: 2 ranks (docs/scaling.md, G1L0 rows).
FOOTPRINT_MB = 150.0

#: Two measured runs per stack (the smaller first), and where they are recorded.
STACK_COSTS: dict[str, tuple[Measured, Measured, str]] = {
    # solver.linear: fieldsplit, solver.blocks: mg; rows fs-mg, 2 ranks, G1L1 and G1L3
    "fieldsplit-mg": (Measured(41876, 2, 321.7, 3.282), Measured(2408708, 2, 8025.0, 199.7),
                      "docs/scaling.md, fs-mg on 2 ranks, G1L1 and G1L3"),
    # solver.linear: fieldsplit, solver.blocks: direct; rows fs-direct, 2 ranks, G1L1, G1L2
    "fieldsplit-direct": (Measured(41876, 2, 510.4, 2.514), Measured(312132, 2, 3776.0, 47.7),
                          "docs/scaling.md, fs-direct on 2 ranks, G1L1 and G1L2"),
    # solver.linear: mumps (u and ϑ, degree 1): G1_dt0.5_mumps-reuse_n2 (43 s for 100
    # steps, plan full) and the paper mesh "coupled MUMPS LU kept" (19.02 s per step)
    "mumps": (Measured(6000, 2, 225.0, 0.43), Measured(92500, 2, 2155.0, 19.02),
              "docs/performance.md, G1_dt0.5_mumps-reuse_n2 and the paper-resolution row "
              "'coupled MUMPS LU kept'"),
    # solver.linear: mumps with a Q2/P2 field (mixed option, mesh.degree 2): MUMPS's own
    # in-core estimate of its factors (in_core_total_mb over 2 ranks, plus the footprint)
    # and one factorisation per step (factor_s), cases demo-mixed and paper-mixed
    "mumps-q2": (Measured(35907, 2, FOOTPRINT_MB + 1280 / 2, 3.522),
                 Measured(595194, 2, FOOTPRINT_MB + 56135 / 2, 408.2),
                 "docs/direct_cost.json, demo-mixed and paper-mixed (in core)"),
    # the same out of core (solver.mumps_ooc): demo-mixed's ooc_total_mb, and the run of
    # the paper-mixed scene out of core (its record "scene": peak_rss_mb, 949.5 s for 2 steps)
    "mumps-q2-ooc": (Measured(35907, 2, FOOTPRINT_MB + 664 / 2, 3.522),
                     Measured(595194, 2, 11144.2, 474.7),
                     "docs/direct_cost.json, demo-mixed (out of core) and the paper-mixed "
                     "scene run out of core"),
    # heat only (physics.mechanics: false): rigid_conductor, BE, Δt 0.5 s, 100 steps,
    # 1 rank, G1 level 1 (4.996 s) and level 2 (36.1 s)
    "heat": (Measured(10469, 1, 196.0, 0.04996), Measured(78033, 1, 728.9, 0.361),
             "docs/performance.md, rigid_conductor G1 level 1 and 2, BE, Δt 0.5 s"),
}


@dataclass(frozen=True)
class Estimate:
    """The estimated cost of one scene on ``ranks`` ranks."""
    dofs: int
    ranks: int
    stack: str
    mb_per_rank: float
    s_per_step: float
    steps: int  # the fewest steps: t_end in steps of dt_max, landing on the breakpoints
    source: str

    @property
    def run_s(self) -> float:
        """Wall time of the fewest steps (error control and cutbacks take more)."""
        return self.s_per_step * self.steps


def stack_of(cfg: Config) -> str:
    """The key of :data:`STACK_COSTS` whose measurements stand for this scene's stack."""
    s, ph = cfg.solver, cfg.physics
    if not ph.mechanics or s.blocks == "amg":
        return "heat"
    if s.linear == "fieldsplit":
        return "fieldsplit-mg" if s.blocks == "mg" else "fieldsplit-direct"
    if ph.volumetric == "mixed" or cfg.mesh.degree == 2:
        return "mumps-q2-ooc" if s.mumps_ooc else "mumps-q2"
    return "mumps"


def _power_law(n: float, a: tuple[float, float], b: tuple[float, float],
               floor: float = 0.0) -> float:
    """y(n) through (n_a, y_a) and (n_b, y_b) as floor + C n^p (p from both points)."""
    (na, ya), (nb, yb) = a, b
    p = math.log((yb - floor) / (ya - floor)) / math.log(nb / na)
    return floor + (ya - floor) * (n / na) ** p


def _fewest_steps(cfg: Config) -> int:
    t = cfg.time
    stops = sorted({b for b in (cfg.indenter.t_press, cfg.indenter.t_release,
                                *cfg.output.fields_at) if 0 < b < t.t_end} | {t.t_end})
    steps, t0 = 0, 0.0
    for b in stops:
        steps += max(1, math.ceil((b - t0) / t.dt_max - 1e-9))
        t0 = b
    return steps


def estimate(cfg: Config, ranks: int = 1) -> Estimate | None:
    """The estimated dofs, memory per rank and time of a scene (None with ``mesh.file``)."""
    if cfg.mesh.file is not None:
        return None
    dofs = _estimated_dofs(cfg)
    stack = stack_of(cfg)
    lo, hi, source = STACK_COSTS[stack]
    n = dofs / ranks
    mem = _power_law(n, (lo.dofs / lo.ranks, lo.mb_per_rank), (hi.dofs / hi.ranks,
                                                               hi.mb_per_rank), FOOTPRINT_MB)
    time = _power_law(n, (lo.dofs / lo.ranks, lo.s_per_step),
                      (hi.dofs / hi.ranks, hi.s_per_step))
    return Estimate(dofs, ranks, stack, max(mem, FOOTPRINT_MB), time, _fewest_steps(cfg),
                    source)


def machine_memory_mb() -> float:
    """The physical memory of this machine (MB)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2.0 ** 20


def _mesh_keys(cfg: Config) -> str:
    m = cfg.mesh
    if m.refine > 0:
        return f"mesh.refine = {m.refine}"
    cells = "+".join(str(layer.cells) for layer in cfg.layers)
    return (f"mesh.patch_cells + mesh.outer_cells = {m.patch_cells} + {m.outer_cells}, "
            f"layers' cells = {cells}")


def check_fits(cfg: Config, ranks: int = 1, memory_mb: float | None = None) -> None:
    """Raise :class:`ConfigError` when the estimated memory per rank exceeds this
    machine's memory (``memory_mb``, default :func:`machine_memory_mb`) over ``ranks``."""
    est = estimate(cfg, ranks)
    if est is None:
        return
    total = machine_memory_mb() if memory_mb is None else memory_mb
    if est.mb_per_rank > total / ranks:
        raise ConfigError(
            f"{cfg.source}: {_mesh_keys(cfg)}: about {est.dofs:.3g} dofs need an estimated "
            f"{est.mb_per_rank:.3g} MB per rank on {ranks} rank(s) ({est.stack} stack, from "
            f"{est.source}), and this machine has {total:.0f} MB, {total / ranks:.0f} MB per "
            f"rank: the scene cannot fit; lower the mesh resolution")


def describe(est: Estimate | None) -> list[str]:
    """Lines for ``skin-fenicsx validate``."""
    if est is None:
        return ["estimate: none (mesh.file: the dofs are not counted before the mesh is read)"]
    return [f"estimate: {est.dofs} dofs, {est.mb_per_rank:.0f} MB per rank on {est.ranks} "
            f"rank(s), {est.s_per_step:.3g} s per step, {est.run_s:.3g} s for the fewest "
            f"steps ({est.steps}; error control and cutbacks take more)",
            f"  from measured runs of the {est.stack} stack: {est.source}"]
