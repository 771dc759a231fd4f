"""The verification ladder: its cases, pass criteria, runners and report.

Rungs: (1) manufactured solutions of the fully coupled problem on hexahedra and
tetrahedra, in space and in time, and the patch test; (2) the Taylor test of the tangent
and Newton's convergence; (3) analytic solutions through ``configs/verification/*.yaml``
and the run path; (4) the energy balance of a rigid-conductor run.

Every pass criterion is written once, in a ``*_checks`` function that turns measured
numbers into :class:`Check` records against the thresholds of this module.
``tests/test_verification.py`` and ``tests/test_analytic.py`` assert on those records,
:func:`write_report` tabulates them in ``docs/verification.md`` (``scripts/verify.py``).
The engines are :mod:`skin_fenicsx.evidence.verification` and :mod:`skin_fenicsx.evidence.analytic`.
"""

from __future__ import annotations

import datetime
import functools
import math
import operator
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import analytic as A
from . import verification as V
from ..config import load_config
from ..logs import get_logger
from .report import ROOT, fmt, revision, stack_line, table

__all__ = ["Check", "Plan", "FULL", "QUICK", "VCONF", "FIELDS", "failed", "config",
           "mms_space_checks", "mms_time_checks", "patch_errors", "patch_checks",
           "tangent", "taylor_checks", "newton_checks",
           "free_expansion_via_cli", "free_expansion_checks", "compression",
           "compression_checks", "pennes_reference_checks", "pennes", "pennes_checks",
           "erfc", "erfc_checks", "energy", "energy_checks",
           "Rung", "run_ladder", "render", "plot", "write_report"]

log = get_logger("verify")

VCONF = ROOT / "configs" / "verification"
FIELDS = ("u_L2", "u_H1", "T_L2", "T_H1")

# ------------------------------------------------------------------ thresholds
#: observed orders: within RATE_TOL of the theory over the last two refinements
RATE_TOL = 0.1
SPACE_ORDER = {"u_L2": 2.0, "u_H1": 1.0, "T_L2": 2.0, "T_H1": 1.0}
TIME_ORDER = 1.0
#: the smooth exact solution really deforms and heats the cube (finest mesh, t = 1 s)
EXACT_SIZE = {"grad_u_rms": (0.15, 0.3), "theta_range": (15.0, 25.0)}
#: patch test: errors of the affine solution (mm, K)
PATCH_TOL = {"u_L2": 1e-10, "u_H1": 1e-9, "T_L2": 1e-8, "T_H1": 1e-7}
TAYLOR_MIN_ORDER = 1.9
#: R is affine in ϑ: along a pure-ϑ direction r1 is round-off against r0
AFFINE_REMAINDER = 1e-9
NEWTON_MIN_ORDER = 1.8
NEWTON_FINAL = 1e-12
#: homogeneous states (3a, 3b): relative error of every compared quantity
EXACT_REL = 1e-9
#: 3a: the nonlinear stretch differs from the linear estimate 1 + αΔϑ by more than this
LINEAR_GAP = 1e-3
PENNES_MAX_ERROR = 1e-3  # K
PENNES_ORDER = 2.0
#: the Pennes closed form: boundary values, continuity of ϑ (K), of k ϑ' (relative), ODE
PENNES_REFERENCE = {"boundary": 1e-10, "jump": 1e-8, "flux_jump": 1e-9, "ode": 1e-6}
ERFC_MAX_ERROR = 0.01  # of the surface step Δϑ
ERFC_ORDER = 2.0  # per halving of h with Δt / 4
#: erfc at the bottom of the layer at the last time (semi-infinite solid)
SEMI_INFINITE = 1e-4
ENERGY_REL = 1e-6


# ------------------------------------------------------------------- criteria
_RELATIONS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
              "in": lambda m, t: t[0] < m < t[1], "is": lambda m, t: bool(m) is bool(t)}


@dataclass(frozen=True)
class Check:
    """One pass criterion: ``measured`` stands in ``relation`` to ``threshold``.

    ``relation`` is one of ``<``, ``<=``, ``>``, ``>=``, ``in`` (open interval
    ``threshold = (lo, hi)``) and ``is`` (a yes/no fact); NaN never passes.
    """
    rung: str
    name: str
    measured: float | bool
    relation: str
    threshold: float | tuple | bool
    detail: str = ""

    @property
    def passed(self) -> bool:
        """Whether the measured value meets the threshold."""
        try:
            return bool(_RELATIONS[self.relation](self.measured, self.threshold))
        except TypeError:
            return False

    def required(self) -> str:
        """The threshold in words, for the report."""
        if self.relation == "in":
            return f"in ({self.threshold[0]:g}, {self.threshold[1]:g})"
        if self.relation == "is":
            return "yes" if self.threshold else "no"
        return f"{self.relation} {self.threshold:g}"

    def row(self) -> list:
        """[rung, criterion, measured, required, result] for the summary table."""
        what = f"{self.name} ({self.detail})" if self.detail else self.name
        return [self.rung, what, self.measured, self.required(),
                "pass" if self.passed else "**FAIL**"]

    def __str__(self) -> str:
        return (f"{self.rung}: {self.name}: measured {fmt(self.measured)}, required "
                f"{self.required()}{' (' + self.detail + ')' if self.detail else ''}")


def failed(checks) -> list[str]:
    """The failed checks in words (empty if all pass): ``assert not failed(checks)``."""
    return [str(c) for c in checks if not c.passed]


def _rates(x, e) -> np.ndarray:
    return V.observed_rates(x, e)


def _order_check(rung: str, name: str, rates, order: float, last: int = 2) -> Check:
    """max |rate − order| over the last ``last`` rates < RATE_TOL."""
    r = np.asarray(rates, dtype=float)[-last:]
    dev = float(np.max(np.abs(r - order))) if r.size else float("nan")
    return Check(rung, f"{name}: max abs(rate − {order:g})", dev, "<", RATE_TOL,
                 "rates " + ", ".join(f"{v:.3f}" for v in r))


def _rel(pair) -> float:
    got, want = pair
    return abs(got - want) / abs(want)


def config(name: str):
    """The config ``configs/verification/<name>.yaml``."""
    return load_config(VCONF / f"{name}.yaml")


# ----------------------------------------------------------- 1. manufactured
def mms_space_checks(cell: str, rows: list[dict]) -> list[Check]:
    """Spatial MMS study on one cell type: the size of the exact solution and the
    L2/H1 orders of u and ϑ.

    Parameters
    ----------
    cell
        ``hexahedron`` or ``tetrahedron`` (a label).
    rows
        :func:`skin_fenicsx.evidence.verification.spatial_study` rows, coarse to fine (≥ 3).

    Returns
    -------
    list[Check]
    """
    rung, fine = "1 MMS space", rows[-1]
    out = [Check(rung, f"{cell}: RMS ‖Grad u‖ of the exact solution", fine["grad_u_rms"],
                 "in", EXACT_SIZE["grad_u_rms"]),
           Check(rung, f"{cell}: range of the exact ϑ (K)", fine["theta_range"], "in",
                 EXACT_SIZE["theta_range"])]
    h = [r["h"] for r in rows]
    out += [_order_check(rung, f"{cell} {k}", _rates(h, [r[k] for r in rows]),
                         SPACE_ORDER[k]) for k in FIELDS]
    return out


def mms_time_checks(rows: list[dict]) -> list[Check]:
    """Backward-Euler MMS study: order 1 in Δt of every error.

    Parameters
    ----------
    rows
        :func:`skin_fenicsx.evidence.verification.temporal_study` rows, coarse to fine (≥ 3).

    Returns
    -------
    list[Check]
    """
    dt = [r["dt"] for r in rows]
    return [_order_check("1 MMS time", k, _rates(dt, [r[k] for r in rows]), TIME_ORDER)
            for k in FIELDS]


def patch_errors(cell: str) -> dict:
    """Errors of one backward-Euler step of the affine solution on 3³ cells.

    Parameters
    ----------
    cell
        ``hexahedron`` or ``tetrahedron``.

    Returns
    -------
    dict
        The L2 norms and H1 seminorms of the errors (``FIELDS``).
    """
    p = V.ManufacturedProblem(V.unit_cube(3, cell), V.affine_solution, mode="spatial", dt=0.5)
    try:
        p.step(0.5)
        return p.errors()
    finally:
        p.destroy()


def patch_checks(cell: str, errors: dict) -> list[Check]:
    """Patch test: the affine (u, ϑ) lies in P1/Q1 and is reproduced.

    Parameters
    ----------
    cell
        A label.
    errors
        :func:`patch_errors`.

    Returns
    -------
    list[Check]
    """
    return [Check("1 MMS patch", f"{cell}: {k} of the affine solution", errors[k], "<",
                  PATCH_TOL[k]) for k in FIELDS]


# ---------------------------------------------------------- 2. tangent, Newton
def tangent() -> dict:
    """:func:`skin_fenicsx.evidence.verification.tangent_check` on ``taylor.yaml``.

    Returns
    -------
    dict
        ``taylor`` (per direction and block: eps, r0, r1, order0, order1), ``newton``
        (history, iterations, reason) and ``dofs``.
    """
    return V.tangent_check(config("taylor"))


def taylor_checks(out: dict) -> list[Check]:
    """Taylor remainders: r1 of order 2 (round-off along ϑ alone, where R is affine), r0
    of order 1, per direction and field block.

    Parameters
    ----------
    out
        :func:`tangent`.

    Returns
    -------
    list[Check]
    """
    checks = []
    for direction, res in out["taylor"].items():
        for b in ("u", "T"):
            r0, r1 = np.array(res[b]["r0"]), np.array(res[b]["r1"])
            name = f"direction {direction}, block {b}"
            checks.append(Check("2 Taylor", f"{name}: min r0", float(r0.min()), ">", 0.0))
            if direction == "T":
                checks.append(Check("2 Taylor", f"{name}: max r1/r0 (R affine in ϑ)",
                                    float(np.max(r1 / r0)), "<", AFFINE_REMAINDER))
                continue
            checks.append(Check("2 Taylor", f"{name}: min order of r1",
                                float(min(res[b]["order1"])), ">=", TAYLOR_MIN_ORDER))
            checks.append(_order_check("2 Taylor", f"{name}, r0", res[b]["order0"], 1.0, 3))
    return checks


def newton_checks(out: dict) -> list[Check]:
    """Newton from w_n to the scene's data: converged, to round-off, quadratically.

    Parameters
    ----------
    out
        :func:`tangent`.

    Returns
    -------
    list[Check]
    """
    r, order = V.quadratic_tail(out["newton"]["history"])
    reason = out["newton"]["reason"]
    return [Check("2 Newton", "converged", reason.startswith("CONVERGED"), "is", True, reason),
            Check("2 Newton", "last max_f ‖R_f‖/‖R_f⁰‖", float(r[-1]), "<", NEWTON_FINAL),
            Check("2 Newton", "observed order, last three steps above 1e-14", order, ">=",
                  NEWTON_MIN_ORDER)]


# ------------------------------------------------------------------ 3. analytic
def free_expansion_via_cli(outdir: Path, comm=None) -> dict:
    """Run ``free_expansion.yaml`` through ``skin-fenicsx run`` (a subprocess, serial)
    and compare it with the closed form.

    Parameters
    ----------
    outdir
        The run directory (overwritten).
    comm
        The communicator that reads the results (default ``MPI.COMM_SELF``).

    Returns
    -------
    dict
        :func:`skin_fenicsx.evidence.analytic.check_free_expansion`.
    """
    cmd = [sys.executable, "-m", "skin_fenicsx", "run", str(VCONF / "free_expansion.yaml"),
           "--output", str(outdir), "--overwrite", "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return A.check_free_expansion(config("free_expansion"), outdir, run=False,
                                  comm=comm or MPI.COMM_SELF)


def free_expansion_checks(a: dict, cfg=None) -> list[Check]:
    """3a: the stretch of P(sI, ϑ) = 0, J, ‖E‖, zero stress and a uniform temperature.

    Parameters
    ----------
    a
        :func:`skin_fenicsx.evidence.analytic.check_free_expansion`.
    cfg
        Its config (default ``free_expansion.yaml``).

    Returns
    -------
    list[Check]
    """
    cfg = cfg or config("free_expansion")
    rung = "3a free expansion"
    linear = 1 + cfg.layers[0].alpha * (cfg.T_initial - cfg.T_core)
    (tmin, tmax), want = a["temperature_C"]
    return [Check(rung, "run completed", a["status"] == "completed", "is", True, a["status"]),
            Check(rung, "abs(s − (1 + αΔϑ)): the stretch is not the linear estimate",
                  abs(a["stretch"] - linear), ">", LINEAR_GAP),
            Check(rung, "min J, relative error", _rel(a["J"]), "<", EXACT_REL),
            Check(rung, "max ‖E‖, relative error", _rel(a["green_strain_norm"]), "<",
                  EXACT_REL),
            Check(rung, "max ‖σ‖ / (3ακ|Δϑ|)",
                  a["cauchy_stress_norm"][0] / a["stress_scale"], "<", EXACT_REL),
            Check(rung, "max abs(ϑ − T_initial) (K)", max(abs(tmin - want), abs(tmax - want)),
                  "<", EXACT_REL)]


def compression(name: str, outdir: Path) -> dict:
    """:func:`~skin_fenicsx.evidence.analytic.check_compression` of ``<name>.yaml`` into
    ``outdir``."""
    return A.check_compression(config(name), outdir)


def compression_checks(name: str, b: dict) -> list[Check]:
    """3b: P in every cell, the top force, J, ‖E‖ and ‖σ‖ of a homogeneous compression;
    for free sides also the bulge and P_xx = 0 of the closed form.

    Parameters
    ----------
    name
        ``confined_compression`` or ``uniaxial_compression``.
    b
        :func:`compression`.

    Returns
    -------
    list[Check]
    """
    rung = "3b compression"
    scale = max(abs(p) for p in b["P_closed"])
    out = [Check(rung, f"{name}: run completed", b["status"] == "completed", "is", True),
           Check(rung, f"{name}: max over cells of abs(P_h − P) / max abs(P)",
                 b["P_max_abs_error"] / scale, "<", EXACT_REL)]
    out += [Check(rung, f"{name}: {label}, relative error", _rel(b[key]), "<", EXACT_REL)
            for key, label in (("top_force", "top force"), ("J", "min J"),
                               ("green_strain_norm", "max ‖E‖"),
                               ("cauchy_stress_norm", "max ‖σ‖"))]
    if name == "uniaxial_compression":
        out += [Check(rung, f"{name}: lateral stretch (free sides bulge)", b["stretches"][0],
                      ">", 1.0),
                Check(rung, f"{name}: abs(P_xx) / max abs(P) of the closed form",
                      abs(b["P_closed"][0]) / scale, "<", EXACT_REL)]
    return out


def pennes_reference_checks(cfg=None) -> list[Check]:
    """3c, the reference itself: the closed form meets its boundary values, is continuous
    with continuous k ϑ' at the interfaces and solves the ODE in every layer.

    Parameters
    ----------
    cfg
        The config (default ``pennes_steady.yaml``).

    Returns
    -------
    list[Check]
    """
    cfg = cfg or config("pennes_steady")
    th = A.pennes_steady(cfg.layers, cfg.blood, cfg.indenter.T_press, cfg.T_core)
    rung, tol = "3c Pennes", PENNES_REFERENCE
    bound = max(abs(th(0.0)[0] - cfg.indenter.T_press), abs(th(cfg.thickness)[0] - cfg.T_core))
    jump = max(abs(th(z - 1e-9)[0] - th(z + 1e-9)[0]) for z in th.interfaces)
    fjump = max(abs(th.flux(z - 1e-12)[0] / th.flux(z + 1e-12)[0] - 1) for z in th.interfaces)
    return [Check(rung, "closed form: boundary values (K)", bound, "<", tol["boundary"]),
            Check(rung, "closed form: jump of ϑ at the interfaces (K)", jump, "<", tol["jump"]),
            Check(rung, "closed form: relative jump of k ϑ' at the interfaces", fjump, "<",
                  tol["flux_jump"]),
            Check(rung, "closed form: relative ODE residual at the layer centres",
                  _pennes_ode_residual(cfg, th), "<", tol["ode"])]


def _pennes_ode_residual(cfg, th) -> float:
    """max over layers of |(k ϑ')' + ρ_b c_b ω_b (ϑ_art − ϑ) + q_met| / (sum of |terms|)."""
    worst, top = 0.0, 0.0
    for layer in cfg.layers:
        z, d = top + 0.5 * layer.thickness, 1e-3 * layer.thickness
        div_flux = (th.flux(z + d)[0] - th.flux(z - d)[0]) / (2 * d)
        perf = cfg.blood.rho * cfg.blood.c * layer.omega_b * (cfg.blood.T_art - th(z)[0])
        res = div_flux + perf + layer.q_met
        worst = max(worst, abs(res) / (abs(div_flux) + abs(perf) + layer.q_met))
        top += layer.thickness
    return worst


def pennes(outdir: Path, factors) -> dict:
    """:func:`skin_fenicsx.evidence.analytic.check_pennes` of ``pennes_steady.yaml``."""
    return A.check_pennes(config("pennes_steady"), outdir, factors=tuple(factors))


def pennes_checks(c: dict) -> list[Check]:
    """3c: the runs complete; the finest error and the order 2 of the nodal error.

    Parameters
    ----------
    c
        :func:`pennes` (≥ 3 levels, each halving h).

    Returns
    -------
    list[Check]
    """
    lv = c["levels"]
    errs = [l["max_error"] for l in lv]
    return [Check("3c Pennes", "runs completed", all(l["status"] == "completed" for l in lv),
                  "is", True),
            Check("3c Pennes", "max nodal error on the finest mesh (K)", errs[-1], "<",
                  PENNES_MAX_ERROR),
            _order_check("3c Pennes", "max nodal error", _rates([l["h_max"] for l in lv], errs),
                         PENNES_ORDER)]


def erfc(outdir: Path, levels) -> dict:
    """:func:`skin_fenicsx.evidence.analytic.check_erfc` of ``erfc_transient.yaml``."""
    return A.check_erfc(config("erfc_transient"), outdir, levels=tuple(levels))


def erfc_checks(d: dict, cfg=None) -> list[Check]:
    """3d: errors small against the step, order 2 between successive levels at every
    output time, and the semi-infinite assumption over the layer.

    Parameters
    ----------
    d
        :func:`erfc` (≥ 2 levels, each halving h and quartering Δt).
    cfg
        Its config (default ``erfc_transient.yaml``).

    Returns
    -------
    list[Check]
    """
    cfg = cfg or config("erfc_transient")
    rung = "3d erfc"
    e = np.array([l["max_error"] for l in d["levels"]])  # [level, time]
    order = np.log(e[:-1] / e[1:]) / np.log(2.0)
    tail = math.erfc(cfg.thickness / (2 * math.sqrt(d["diffusivity"] * max(d["times"]))))
    return [Check(rung, "runs completed", all(l["status"] == "completed" for l in d["levels"]),
                  "is", True),
            Check(rung, "max error / Δϑ over levels and times", float(e.max() / d["dT"]), "<",
                  ERFC_MAX_ERROR),
            _order_check(rung, "max error, each level against the previous, every time",
                         order.ravel(), ERFC_ORDER, last=order.size),
            Check(rung, "erfc(H / 2√(κ t_end)): the layer is semi-infinite", tail, "<",
                  SEMI_INFINITE)]


# -------------------------------------------------------------------- 4. energy
def energy() -> dict:
    """:func:`skin_fenicsx.evidence.verification.energy_balance` of ``energy_rigid.yaml``."""
    return V.energy_balance(config("energy_rigid"))


def energy_checks(e: dict) -> list[Check]:
    """4: every part of the balance is present; the stored heat equals the supplied heat
    over the run and in every step.

    Parameters
    ----------
    e
        :func:`energy`.

    Returns
    -------
    list[Check]
    """
    per_step = max(abs(s["stored_change"] - s["source"] - s["cooling"] - s["dirichlet"])
                   / max(abs(s["stored_change"]), abs(s["dirichlet"])) for s in e["steps"])
    return [Check("4 energy", "heat through the Dirichlet faces (mJ)", e["dirichlet"], ">", 0.0),
            Check("4 energy", "Newton cooling (mJ)", e["cooling"], "<", 0.0),
            Check("4 energy", "abs(source heat) (mJ)", abs(e["source"]), ">", 0.0),
            Check("4 energy", "relative error of the balance over the run",
                  e["relative_error"], "<", ENERGY_REL),
            Check("4 energy", "largest relative error of a step's balance", per_step, "<=",
                  ENERGY_REL)]


# ------------------------------------------------------------------------ plan
@dataclass(frozen=True)
class Plan:
    """The sizes of one report run (the tests use :data:`FULL`'s)."""
    name: str
    mms_sizes: tuple = (2, 4, 8, 16)
    time_n: int = 8
    time_steps: tuple = (4, 8, 16, 32)
    studies: bool = True  # quadrature degree, sensitivity and term sizes (no criteria)
    pennes_factors: tuple = (1, 2, 4, 8)
    erfc_levels: tuple = ((1, 1), (2, 4), (4, 16))

    def describe(self) -> str:
        """The sizes in words."""
        return (f"MMS n = {', '.join(map(str, self.mms_sizes))}; backward Euler on "
                f"{self.time_n}³ hexahedra with {', '.join(map(str, self.time_steps))} "
                f"steps; Pennes cells ×{', '.join(map(str, self.pennes_factors))}; erfc "
                f"(cells ×, Δt ÷) {', '.join(f'({a}, {b})' for a, b in self.erfc_levels)}"
                + ("" if self.studies else "; no quadrature, sensitivity or term-size studies"))


FULL = Plan("full")
QUICK = Plan("quick", mms_sizes=(4, 8, 12), time_n=4, time_steps=(8, 16, 32), studies=False,
             pennes_factors=(1, 2, 4), erfc_levels=((1, 1), (2, 4)))


@dataclass
class Rung:
    """One rung of a report run: its checks, its Markdown section and its numbers."""
    key: str
    checks: list
    markdown: str
    data: dict = field(default_factory=dict)
    wall: float = 0.0


# ------------------------------------------------------------- rung 1 sections
def _rate_rows(rows, xkey):
    """Table rows (label, dofs/Newton if present, then error and rate per field)."""
    x = [r[xkey] for r in rows]
    rates = {k: np.concatenate([[np.nan], _rates(x, [r[k] for r in rows])]) for k in FIELDS}
    return [[r.get("n", r.get("steps")), *(r[c] for c in ("dofs", "newton") if c in r)]
            + sum(([r[k], rates[k][i]] for k in FIELDS), []) for i, r in enumerate(rows)]


_ERR_HEAD = ["‖e_u‖ L2", "rate", "‖∇e_u‖ L2", "rate", "‖e_ϑ‖ L2 (K)", "rate", "‖∇e_ϑ‖ L2",
             "rate"]


def _space_section(cell, sizes):
    t0 = time.perf_counter()
    rows = V.spatial_study(cell, sizes=sizes, quadrature_degree=2)
    cells = "cells" if cell == "hexahedron" else "× 6 cells"
    md = (f"### {cell}: unit cube, n³ {cells}, quadrature degree 2 "
          f"({time.perf_counter() - t0:.0f} s)\n\n"
          + table(["n", "dofs", "Newton", *_ERR_HEAD], _rate_rows(rows, "h")) + "\n")
    return rows, md


def _quadrature_section(space, sizes):
    qrows, qdiff = [], 0.0
    for cell, rows in space.items():
        for n in sizes[-2:]:
            r2 = next(r for r in rows if r["n"] == n)
            r4 = V.spatial_level(n, cell, quadrature_degree=4)
            qrows.append([f"{cell} n={n}"] + [r2[k] for k in FIELDS] + [r4[k] for k in FIELDS])
            qdiff = max([abs(r2[k] - r4[k]) / r4[k] for k in FIELDS] + [qdiff])
    md = ("### Quadrature degree 2 against 4 (same meshes)\n\n"
          + table(["mesh"] + [f"{k} q=2" for k in FIELDS] + [f"{k} q=4" for k in FIELDS],
                  qrows) + "\n")
    return qdiff, md


#: The label of the amplitude-2 sensitivity case with Newton from the exact state.
FROM_EXACT = "hexahedron, ν = 0.48, amplitude 2, from the exact state"


def _sensitivity_cases():
    """Label -> keywords of :func:`V.spatial_level`; ``extra``: sizes beyond the study's."""
    big = functools.partial(V.smooth_solution, amplitude=2.0)
    nu3 = replace(V.MMS_PARAMETERS, nu=0.3)
    return {"tetrahedron, ν = 0.3": dict(cell="tetrahedron", params=nu3),
            "hexahedron, ν = 0.48, amplitude 2": dict(cell="hexahedron", exact=big),
            FROM_EXACT: dict(cell="hexahedron", exact=big, guess="exact", extra=(32,)),
            "hexahedron, ν = 0.3, amplitude 2": dict(cell="hexahedron", params=nu3, exact=big)}


def _sensitivity_rows(label, rows):
    good = [r for r in rows if "failed" not in r]
    rates = {k: V.observed_rates([r["h"] for r in good], [r[k] for r in good])
             if len(good) > 1 else [] for k in FIELDS}
    out = []
    for r in rows:
        if "failed" in r:
            out.append([label, r["n"], "Newton failed: " + r["failed"]] + [""] * 7)
            continue
        j = good.index(r)
        rate = {k: rates[k][j - 1] if j > 0 else np.nan for k in FIELDS}
        out.append([label, r["n"], r["newton"], r["u_L2"], rate["u_L2"], r["u_H1"],
                    rate["u_H1"], r["T_L2"], rate["T_L2"], f"{r['grad_u_rms']:.2f}"])
    return out


def _sensitivity_section(sizes):
    sens, body = {}, []
    for label, kw in _sensitivity_cases().items():
        kw = dict(kw)
        cell, extra = kw.pop("cell"), kw.pop("extra", ())
        rows = []
        for n in (*sizes[1:], *extra):
            try:
                rows.append(V.spatial_level(n, cell, **kw))
            except RuntimeError as exc:
                rows.append(dict(n=n, failed=str(exc).split(": ")[-1]))
        sens[label] = rows
        body += _sensitivity_rows(label, rows)
    md = ("### Sensitivity: Poisson's ratio and amplitude (not part of the pass criteria)\n\n"
          + table(["case", "n", "Newton", "‖e_u‖ L2", "rate", "‖∇e_u‖ L2", "rate",
                   "‖e_ϑ‖ L2", "rate", "RMS ‖Grad u‖"], body) + "\n")
    return sens, md


#: Cube sizes and amplitudes of the stability study of the manufactured state.
STABILITY_SIZES = (4, 8, 16)
STABILITY_AMPLITUDES = (1.0, 1.5, 2.0)


def _amplitude_problem(n: int, amplitude: float, solver=V.MMS_SOLVER):
    return V.ManufacturedProblem(
        V.unit_cube(n, "hexahedron", MPI.COMM_SELF),
        functools.partial(V.smooth_solution, amplitude=amplitude), mode="spatial", dt=1.0,
        solver=solver)


def manufactured_stability(sizes=STABILITY_SIZES, amplitudes=STABILITY_AMPLITUDES) -> list:
    """The lowest eigenvalues of the displacement Hessian (over the u mass matrix) at the
    interpolated exact state of the ν = 0.48 MMS step on n³ hexahedra, t = 1 s, per
    size and amplitude (:meth:`ManufacturedProblem.displacement_spectrum`; one rank).

    Returns
    -------
    list of dict
        ``n``, ``amplitude``, ``values`` (the three lowest λ, N/mm⁴), ``top_share``.
    """
    rows = []
    for n in sizes:
        for a in amplitudes:
            prob = _amplitude_problem(n, a)
            try:
                prob.set_exact_state(1.0)
                rows.append(dict(n=n, amplitude=a, **prob.displacement_spectrum(3)))
            finally:
                prob.destroy()
    return rows


#: Starts of the amplitude-2 step in :func:`amplitude_branches`: label, Newton's initial
#: iterate and line search.
BRANCH_STARTS = (("previous state, basic line search (the MMS study)", "previous", "basic"),
                 ("previous state, l2 line search", "previous", "l2"),
                 ("exact state, basic line search", "exact", "basic"))


def amplitude_branches(n: int = 16, amplitude: float = 2.0, starts=BRANCH_STARTS) -> list:
    """The ν = 0.48 MMS step at ``amplitude`` on n³ hexahedra, with Newton started from
    the previous (exact t = 0) state or from the interpolated exact state at t = 1 s, and
    the lowest eigenvalue of the displacement Hessian where it stopped (one rank).

    Returns
    -------
    list of dict
        Per start: ``start`` (its label), ``guess``, ``search``, ``converged``,
        ``newton``, ``reason``, the errors
        ``u_L2``/``T_L2`` of the state it reached, ``lowest`` (λ there, N/mm⁴).
    """
    rows = []
    for label, guess, search in starts:
        solver = replace(V.MMS_SOLVER, reuse=False, max_it=60, linesearch=search)
        prob = _amplitude_problem(n, amplitude, solver)
        try:
            if guess == "exact":
                prob.set_exact_state(1.0)
            res = prob.solve_again(1.0)
            err = prob.errors()
            lowest = prob.displacement_spectrum(1)["values"][0] \
                if all(np.isfinite(list(err.values()))) else np.nan
            rows.append(dict(start=label, guess=guess, search=search,
                             converged=res.converged, newton=res.iterations,
                             reason=res.reason, u_L2=err["u_L2"], T_L2=err["T_L2"],
                             lowest=lowest))
        finally:
            prob.destroy()
    return rows


def _spectrum_text(spec) -> str:
    """The table and reading of :func:`manufactured_stability`'s rows."""
    sizes = sorted({r["n"] for r in spec})
    amps = sorted({r["amplitude"] for r in spec})
    body = [[m] + [f"{r['values'][0]:.4g} ({r['top_share']:.0%})"
                   for a in amps for r in spec if r["n"] == m and r["amplitude"] == a]
            for m in sizes]
    text = ("Lowest eigenvalue λ (N/mm⁴) of K_uu x = λ M x at the interpolated exact state "
            "at t = 1 s: K_uu the displacement block of the Jacobian (the Hessian of the "
            "potential energy at fixed ϑ; the loads are dead), M the mass matrix of u, both "
            "on the free dofs (`ManufacturedProblem.displacement_spectrum`, "
            "`manufactured_stability` in skin_fenicsx/evidence/verify.py).  In brackets: "
            "the share of that mode on the top face Z = 1 and the node plane below it.  "
            "The meshes are nested, so by Rayleigh-Ritz λ can only fall as n grows (up to "
            "quadrature); a negative λ on any mesh means that the exact state itself is an "
            "unstable equilibrium, and that the Jacobian of every finer mesh is singular "
            "somewhere on the path to it.\n\n"
            + table(["n"] + [f"amplitude {a:g}" for a in amps], body) + "\n\n")
    at_max = [r for r in spec if r["amplitude"] == max(amps)]  # ascending n
    if at_max[-1]["values"][0] >= 0:
        return text
    seq = ", ".join(f"{r['values'][0]:.4g}" for r in at_max)
    text += (f"At amplitude {max(amps):g}, λ = {seq} on n = "
             + ", ".join(str(r["n"]) for r in at_max) + f"; on {at_max[-1]['n']}³ its mode "
             f"has {at_max[-1]['top_share']:.0%} of its weight in the top cell layer.  "
             "The instability is a wrinkling of the "
             "loaded surface, not of the material (the J-part of the energy stays convex "
             "for J < e^(1 + μ/λ) and these temperatures, so the energy is polyconvex): "
             "a mode confined to the traction face whose λ falls as the mesh carries "
             "shorter waves is what a traction boundary that has lost its complementing "
             "condition shows, as in Biot's surface instability.")
    second = [r for r in spec if r["n"] == at_max[1]["n"]] if len(at_max) > 1 else []
    if second and 0 < second[-1]["values"][0] < 0.1 * second[0]["values"][0]:
        text += (f"  On {second[-1]['n']}³ the amplitude-{max(amps):g} λ is "
                 f"{second[-1]['values'][0] / second[0]['values'][0]:.0%} of its "
                 f"amplitude-{min(amps):g} value: a nearly singular Jacobian, which "
                 "amplifies that mesh's discretisation error (the low rate into "
                 f"n = {second[-1]['n']} of the sensitivity rows).")
    return text + "\n\n"


def _branches_text(branches, n: int, amplitude: float) -> str:
    """The table and reading of :func:`amplitude_branches`'s rows."""
    bbody = [[r["start"], "yes" if r["converged"] else f"no ({r['reason']})", r["newton"],
              r["u_L2"], r["T_L2"], r["lowest"]] for r in branches]
    text = (f"The amplitude-{amplitude:g} step on {n}³, Newton started in three ways "
            "(`amplitude_branches`; λ at the state reached):\n\n"
            + table(["start", "converged", "Newton", "‖e_u‖ L2", "‖e_ϑ‖ L2 (K)",
                     "lowest λ there"], bbody) + "\n\n")
    exact = next((r for r in branches if r["guess"] == "exact"), None)
    other = [r for r in branches if r["converged"] and exact is not None
             and exact["converged"] and r["u_L2"] > 10 * exact["u_L2"]]
    if other and exact["lowest"] < 0 < other[0]["lowest"]:
        text += (f"The discrete problem has (at least) two solutions: the manufactured one, "
                 f"unstable (λ = {exact['lowest']:.4g}), reached from the exact state in "
                 f"{exact['newton']} Newton steps, and a stable one (λ = "
                 f"{other[0]['lowest']:.4g}) {other[0]['u_L2'] / exact['u_L2']:.0f} times "
                 "farther from the exact u, reached from the previous state with the "
                 f"{other[0]['search']} line search.  A line search asks only for a lower "
                 "residual, which does not single out the manufactured solution among the "
                 "solutions; a start on the manufactured branch is the sound one for a rate "
                 "study whose solution is unstable, so the rates at this amplitude are "
                 "measured from the exact state (the sensitivity rows \"from the exact "
                 "state\").\n")
    return text


def _stability_section(sizes=STABILITY_SIZES, n: int = 16, amplitude: float = 2.0):
    t0 = time.perf_counter()
    spec = manufactured_stability(sizes)
    branches = amplitude_branches(n, amplitude)
    return (f"### Stability of the manufactured state: ν = 0.48, hexahedra "
            f"({time.perf_counter() - t0:.0f} s)\n\n"
            + _spectrum_text(spec) + _branches_text(branches, n, amplitude))


def _u_rates(rows):
    good = [r for r in rows if "failed" not in r]
    if len(good) < 2:
        return "no rate"
    rates = _rates([r["h"] for r in good], [r["u_L2"] for r in good])
    fails = [f"n = {r['n']}: Newton failed ({r['failed']})" for r in rows if "failed" in r]
    return "u L2 rates " + ", ".join(f"{v:.2f}" for v in rates) + "".join(
        "; " + f for f in fails)


def _notes(tet_rows, sens, qdiff):
    """The observations of the sensitivity runs, in words, from their numbers."""
    r48 = _rates([r["h"] for r in tet_rows], [r["u_L2"] for r in tet_rows])[-1]
    r30 = _u_rates(sens["tetrahedron, ν = 0.3"])
    a48 = _u_rates(sens["hexahedron, ν = 0.48, amplitude 2"])
    a48x = _u_rates(sens[FROM_EXACT])
    a30 = _u_rates(sens["hexahedron, ν = 0.3, amplitude 2"])
    return (f"**Notes.**  Quadrature degree 4 changes the errors of the two finest meshes by "
            f"at most {qdiff:.1e} (relative): degree 2 keeps the rates.  With the skin's "
            f"ν = 0.48 the last tetrahedral L2 rate of u is {r48:.3f}; at ν = 0.3 the same "
            f"study gives {r30}: the difference is the mild volumetric locking of P1 at "
            f"λ/μ = 24.  At twice the amplitude (RMS ‖Grad u‖ ≈ 0.44, J up to 1.3): ν = 0.48 "
            f"gives {a48} with Newton from the previous state and {a48x} from the exact "
            f"state; ν = 0.3 gives {a30}.  The stability study below shows why the start "
            "matters at ν = 0.48 and amplitude 2.\n")


def _terms_section():
    prob = V.ManufacturedProblem(V.unit_cube(8, "hexahedron"), V.smooth_solution)
    sizes = prob.term_sizes()
    prob.destroy()
    return ("### Size of each term of the exact solution's balance (RMS, n = 8 mesh)\n\n"
            + table(["term", "RMS"], [[k, v] for k, v in sizes.items()]) + "\n")


def _time_section(n, steps):
    t0 = time.perf_counter()
    rows = V.temporal_study(n=n, steps=steps, t_end=1.0)
    wall = time.perf_counter() - t0
    body = _rate_rows(rows, "dt")
    for r, row in zip(rows, body):
        row[0] = f"{r['steps']} (Δt = {r['dt']:g} s)"
    md = (f"### Backward Euler: {n}³ hexahedra, errors at t = 1 s ({wall:.0f} s)\n\n"
          + table(["steps", *_ERR_HEAD], body) + "\n")
    return rows, md


def _patch_section():
    errors = {cell: patch_errors(cell) for cell in ("hexahedron", "tetrahedron")}
    md = ("### Patch test: the affine solution on 3³ cells, one step\n\n"
          + table(["cell", *FIELDS], [[c] + [e[k] for k in FIELDS] for c, e in errors.items()])
          + "\n")
    return errors, md


def rung_mms(plan: Plan) -> Rung:
    """Rung 1: spatial studies on both cell types, backward Euler, patch test (and, in the
    full plan, the quadrature, sensitivity and term-size studies)."""
    space, md, checks = {}, [], []
    for cell in ("hexahedron", "tetrahedron"):
        space[cell], text = _space_section(cell, plan.mms_sizes)
        md.append(text)
        checks += mms_space_checks(cell, space[cell])
    fine = space["hexahedron"][-1]
    md.insert(0, f"Size of the exact solution at t = 1 s: RMS of ‖Grad u‖ = "
                 f"{fine['grad_u_rms']:.3f}, range of ϑ = {fine['theta_range']:.1f} K.\n")
    if plan.studies:
        qdiff, text = _quadrature_section(space, plan.mms_sizes)
        sens, text2 = _sensitivity_section(plan.mms_sizes)
        md += [text, text2, _notes(space["tetrahedron"], sens, qdiff), _stability_section(),
               _terms_section()]
    trows, text = _time_section(plan.time_n, plan.time_steps)
    md.append(text)
    checks += mms_time_checks(trows)
    errors, text = _patch_section()
    md.append(text)
    for cell, e in errors.items():
        checks += patch_checks(cell, e)
    return Rung("1 MMS", checks, "\n".join(md), dict(space=space, time=trows))


# ------------------------------------------------------------- rung 2 sections
_DIRECTIONS = {"u": "random dof values of u, up to 1e-3 mm; ϑ unchanged",
               "T": "random dof values of ϑ, up to 0.1 K; u unchanged",
               "u+T": "random dof values of both, up to 1e-3 mm and 0.1 K"}


def _taylor_table(res) -> str:
    rows = [[e] + sum(([res[b]["r0"][i], res[b]["r1"][i],
                        res[b]["order1"][i - 1] if i else np.nan] for b in ("u", "T")), [])
            for i, e in enumerate(res["eps"])]
    return table(["ε", "r0 u", "r1 u", "order", "r0 ϑ", "r1 ϑ", "order"], rows)


def rung_tangent(plan: Plan) -> Rung:
    """Rung 2: Taylor test of a scene's assembled Jacobian, then Newton from that state."""
    out = tangent()
    md = [f"Config `configs/verification/taylor.yaml` ({out['dofs']} dofs), state "
          "`deformed_heated_state` (w_n at 0.8 of it, Δt = 0.5 s).\n"]
    for direction, res in out["taylor"].items():
        md += [f"**Direction {direction}** ({_DIRECTIONS[direction]})\n", _taylor_table(res), ""]
    hist = out["newton"]["history"]
    r, order = V.quadratic_tail(hist)
    md.append("**Newton** from w_n to the scene's data at t = 0.5 s (indenter 0.1 mm, patch "
              "60 °C), full steps:\n")
    md.append(table(["iteration", "‖R_u‖ (N)", "‖R_ϑ‖ (N mm/s)", "max_f ‖R_f‖/‖R_f⁰‖"],
                    [[k, h["u"], h["T"], rk] for k, (h, rk) in enumerate(zip(hist, r))]))
    md.append(f"\nObserved order (slope of log r_k+1 against log r_k, last three steps above "
              f"1e-14): **{order:.3f}**\n")
    return Rung("2 tangent", taylor_checks(out) + newton_checks(out), "\n".join(md), out)


# ------------------------------------------------------------- rung 3 sections
def _free_expansion_section(work: Path):
    a = free_expansion_via_cli(work / "free_expansion")
    cfg = config("free_expansion")
    alpha, dT = cfg.layers[0].alpha, cfg.T_initial - cfg.T_core
    md = ["### a. Free thermal expansion (`skin-fenicsx run "
          "configs/verification/free_expansion.yaml`)\n",
          f"Uniform ϑ − ϑ0 = {dT:g} K, α = {alpha:g}/K: the stretch solving P(sI, ϑ) = 0 is "
          f"s = {a['stretch']:.12f} (the linear estimate 1 + αΔϑ would be "
          f"{1 + alpha * dT:g}).\n",
          table(["quantity", "run (summary.json)", "closed form", "relative error"], [
              ["min J", a["J"][0], a["J"][1], _rel(a["J"])],
              ["max ‖E‖", a["green_strain_norm"][0], a["green_strain_norm"][1],
               _rel(a["green_strain_norm"])],
              ["max ‖σ‖ (N/mm²)", a["cauchy_stress_norm"][0], 0.0,
               a["cauchy_stress_norm"][0] / a["stress_scale"]]]),
          f"\n(‖σ‖ relative to the confined thermal stress 3ακ|Δϑ| = {a['stress_scale']:.3g} "
          "N/mm².)\n"]
    return free_expansion_checks(a, cfg), "\n".join(md)


def _compression_section(work: Path):
    rows, checks = [], []
    for name in ("confined_compression", "uniaxial_compression"):
        b = compression(name, work / name)
        rows.append([name, ", ".join(f"{s:.6f}" for s in b["stretches"]),
                     f"{b['P_closed'][0]:.6g}", f"{b['P_closed'][2]:.6g}",
                     b["P_max_abs_error"], b["top_force"][0], _rel(b["top_force"]),
                     _rel(b["cauchy_stress_norm"])])
        checks += compression_checks(name, b)
    md = ("### b. Homogeneous compression of the dermis to 70 % at 57 °C\n\n"
          + table(["config", "stretches", "P_xx (N/mm²)", "P_zz (N/mm²)",
                   "max over cells of abs(P_h − P)", "top force (N)", "rel. error",
                   "‖σ‖ rel. error"], rows) + "\n")
    return checks, md


def _pennes_section(work: Path, factors):
    c = pennes(work / "pennes", factors)
    errs = [l["max_error"] for l in c["levels"]]
    rates = np.concatenate([[np.nan], _rates([l["h_max"] for l in c["levels"]], errs)])
    flux = "; ".join(f"{l:.9f}/{r:.9f}" for l, r in c["interface_flux"])
    md = ("### c. Steady Pennes through the four layers (`pennes_steady.yaml`)\n\n"
          "Top 25 °C, bottom 37 °C, perfusion and metabolism of Table 1; maximum nodal "
          "error on the line x = y = 0 against the piecewise closed form (exponentials in "
          "the perfused dermis and fat, parabolas in the epidermis).  Closed-form flux at "
          f"the interfaces (left/right): {flux} N/mm².\n\n"
          + table(["cells through the stack", "largest h (mm)", "max error (K)", "rate"],
                  [[l["cells"], l["h_max"], l["max_error"], rt]
                   for l, rt in zip(c["levels"], rates)]) + "\n")
    return pennes_reference_checks() + pennes_checks(c), md, c


def _erfc_section(work: Path, levels):
    d = erfc(work / "erfc", levels)
    rows, prev = [], None
    for l in d["levels"]:
        e = np.array(l["max_error"])
        order = np.log(prev / e) / np.log(2) if prev is not None else [np.nan] * len(e)
        rows.append([f"h = {l['h']:g} mm, Δt = {l['dt']:g} s"]
                    + sum(([ei, oi] for ei, oi in zip(e, order)), []))
        prev = e
    head = ["level"] + sum(([f"error t={t:g} s (K)", "order"] for t in d["times"]), [])
    md = ("### d. Sudden surface heating of one layer against erfc (`erfc_transient.yaml`)\n\n"
          f"37 → 90 °C at t = 0, diffusivity κ = k0/(ρc) = {d['diffusivity']:.5f} mm²/s; "
          "maximum error over the probes (depth 0.05–0.7 mm).  Each level halves h and "
          "quarters Δt.\n\n" + table(head, rows) + "\n")
    return erfc_checks(d), md, d


def rung_analytic(plan: Plan, work: Path) -> Rung:
    """Rung 3: the analytic cases through configs and the run path, runs in ``work``."""
    checks_a, md_a = _free_expansion_section(work)
    checks_b, md_b = _compression_section(work)
    checks_c, md_c, c = _pennes_section(work, plan.pennes_factors)
    checks_d, md_d, d = _erfc_section(work, plan.erfc_levels)
    return Rung("3 analytic", checks_a + checks_b + checks_c + checks_d,
                "\n".join([md_a, md_b, md_c, md_d]), dict(pennes=c, erfc=d))


# ------------------------------------------------------------- rung 4 section
def rung_energy(plan: Plan) -> Rung:
    """Rung 4: the energy balance of ``energy_rigid.yaml``."""
    e = energy()
    rows = [[s["t"], s["stored_change"], s["dirichlet"], s["cooling"], s["source"],
             s["stored_change"] - s["dirichlet"] - s["cooling"] - s["source"]]
            for s in e["steps"]]
    md = ("Config `configs/verification/energy_rigid.yaml`: rigid conductor, the paper's four "
          "layers, patch at 90 °C then 37 °C, Newton cooling, perfusion and metabolism on.\n\n"
          + table(["t (s)", "Δ stored (mJ)", "Dirichlet faces", "Newton cooling", "sources",
                   "stored − supplied"], rows)
          + f"\n\nOver the run: stored {e['stored_change']:.10g} mJ, supplied "
          f"{e['supplied']:.10g} mJ (Dirichlet {e['dirichlet']:.6g}, cooling "
          f"{e['cooling']:.6g}, sources {e['source']:.6g}); relative error "
          f"**{e['relative_error']:.2e}**.\n")
    return Rung("4 energy", energy_checks(e), md, e)


# ------------------------------------------------------------------- the ladder
def run_ladder(plan: Plan, work: Path) -> list[Rung]:
    """Run the four rungs (serially) with the sizes of ``plan``; run folders in ``work``.

    Parameters
    ----------
    plan
        :data:`FULL` or :data:`QUICK` (or another :class:`Plan`).
    work
        A folder for the scene runs of rung 3.

    Returns
    -------
    list[Rung]
        In ladder order, each with its wall time.
    """
    rungs = []
    for fn, args in ((rung_mms, ()), (rung_tangent, ()), (rung_analytic, (work,)),
                     (rung_energy, ())):
        t0 = time.perf_counter()
        rung = fn(plan, *args)
        rung.wall = time.perf_counter() - t0
        bad = sum(not c.passed for c in rung.checks)
        log.info(f"[verify] {rung.key}: {rung.wall:.0f} s, {len(rung.checks)} checks, "
                 f"{bad} failed")
        rungs.append(rung)
    return rungs


def _load() -> str:
    try:
        return ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "unknown"


def render(rungs: list[Rung], plan: Plan, meta: dict) -> str:
    """The Markdown report.

    Parameters
    ----------
    rungs
        :func:`run_ladder`.
    plan
        The plan they ran with.
    meta
        ``command``, ``date``, ``load_start``, ``load_end``, ``wall``.

    Returns
    -------
    str
    """
    checks = [c for r in rungs for c in r.checks]
    ok = all(c.passed for c in checks)
    md = {r.key: r.markdown for r in rungs}
    return TEMPLATE.format(
        **meta, rev=revision(), versions=stack_line(), cpus=os.cpu_count(), plan=plan.name,
        sizes=plan.describe(), timings=", ".join(f"{r.key} {r.wall:.0f} s" for r in rungs),
        summary=table(["rung", "criterion", "measured", "required", "result"],
                      [c.row() for c in checks]),
        verdict=(f"All {len(checks)} criteria pass." if ok else
                 f"**{len(failed(checks))} of {len(checks)} criteria FAIL (see the table).**"),
        p=V.MMS_PARAMETERS, mms=md["1 MMS"], tangent=md["2 tangent"], analytic=md["3 analytic"],
        energy=md["4 energy"])


# ------------------------------------------------------------------------ plot
_STYLES = {"u_L2": ("o-", "u, L2"), "u_H1": ("s-", "u, H1"), "T_L2": ("^--", "ϑ, L2"),
           "T_H1": ("v--", "ϑ, H1")}


def _plot_rates(ax, rows, xkey, title, xlabel, slopes):
    x = np.array([r[xkey] for r in rows])
    for k, (st, lab) in _STYLES.items():
        e = np.array([r[k] for r in rows])
        ax.loglog(x, e / e[-1], st, label=lab)
    for p, st, lab in slopes:
        ax.loglog(x, (x / x[-1]) ** p, st, label=lab)
    ax.set(title=title, xlabel=xlabel)
    ax.legend(fontsize=8)


def _plot_tangent(ax_taylor, ax_newton, tangent_out):
    res = tangent_out["taylor"]["u+T"]
    eps = np.array(res["eps"])
    for b, st in (("u", "o-"), ("T", "s--")):
        ax_taylor.loglog(eps, res[b]["r0"], st, label=f"‖R(w+εδ) − R(w)‖, {b}")
        ax_taylor.loglog(eps, res[b]["r1"], st, label=f"… − ε J δ, {b}")
    ax_taylor.loglog(eps, res["u"]["r1"][0] * (eps / eps[0]) ** 2, "k:", label="ε²")
    ax_taylor.set(title="Taylor test (direction u+ϑ)", xlabel="ε")
    ax_taylor.legend(fontsize=8)
    r, _ = V.quadratic_tail(tangent_out["newton"]["history"])
    ax_newton.semilogy(range(len(r)), r, "o-")
    ax_newton.set(title="Newton: max_f ‖R_f‖/‖R_f⁰‖", xlabel="iteration")


def _plot_analytic(ax, analytic):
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


def plot(path: Path, rungs: list[Rung]) -> None:
    """The convergence figure: MMS rates (hex, tet, time), Taylor, Newton, analytic.

    Parameters
    ----------
    path
        The PNG file.
    rungs
        :func:`run_ladder`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {r.key: r.data for r in rungs}
    fig, axes = plt.subplots(2, 3, figsize=(15, 9))
    h_slopes = ((2, "k:", "h²"), (1, "k-.", "h"))
    for ax, cell in zip(axes[0, :2], ("hexahedron", "tetrahedron")):
        _plot_rates(ax, data["1 MMS"]["space"][cell], "h",
                    f"MMS, {cell} (errors / finest)", "h (mm)", h_slopes)
    _plot_rates(axes[0, 2], data["1 MMS"]["time"], "dt",
                "MMS, backward Euler (errors / finest)", "Δt (s)", ((1, "k-.", "Δt"),))
    _plot_tangent(axes[1, 0], axes[1, 1], data["2 tangent"])
    _plot_analytic(axes[1, 2], data["3 analytic"])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(plan: Plan, docs: Path, command: str, work: Path | None = None) -> bool:
    """Run the ladder and write ``verification.md`` and ``verification.png`` into ``docs``.

    Parameters
    ----------
    plan
        The sizes.
    docs
        The output folder (created).
    command
        The command line that made the report (stated in it).
    work
        The folder of the scene runs (default: a new temporary folder).

    Returns
    -------
    bool
        Whether every criterion passes.
    """
    wall0 = time.perf_counter()
    # the scene runs of rung 3 reconfigure the package logger (run_scene(quiet=True)):
    # keep this module's progress lines at the level they have now
    log.setLevel(log.getEffectiveLevel())
    meta = dict(command=command, load_start=_load(),
                date=datetime.datetime.now().strftime("%Y-%m-%d %H:%M"))
    work = Path(work or tempfile.mkdtemp(prefix="skin-verify-"))
    work.mkdir(parents=True, exist_ok=True)
    rungs = run_ladder(plan, work)
    docs = Path(docs)
    docs.mkdir(parents=True, exist_ok=True)
    plot(docs / "verification.png", rungs)
    meta.update(load_end=_load(), wall=time.perf_counter() - wall0)
    (docs / "verification.md").write_text(render(rungs, plan, meta))
    return all(c.passed for r in rungs for c in r.checks)


TEMPLATE = """# Verification of skin_fenicsx

Made by `{command}` (plan `{plan}`: {sizes}), serially, on {date}; git revision {rev};
{versions}.  Machine: {cpus} cores, load average (1, 5, 15 min) {load_start} at the start
and {load_end} at the end.  Wall time {wall:.0f} s ({timings}).  {verdict}

Every criterion below is a `*_checks` function of `skin_fenicsx/evidence/verify.py` with
its threshold stated there once; `tests/test_verification.py` and `tests/test_analytic.py`
assert the same functions on the same sizes (`make test`: serially, then on 2 ranks), and
`scripts/verify.py` exits with status 1 if one fails.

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
  hexahedral mesh.  P1/Q1 contain affine fields, so the spatial error is negligible and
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
only).  Each run goes through `skin_fenicsx.app.scene.run_scene` (3a through the `skin-fenicsx
run` command), and the values compared are read back from the run directory
(`skin_fenicsx.output.rundir.RunDirectory`: `summary.json`, `probes.csv`); 3b also solves the same
config with `build_problem` + `TimeStepper` to compare every component of P in every cell
and the reaction force on the top face (sum of the u_z residual rows there); 3c also checks
that the closed form solves its ODE with its interface and boundary conditions.

{analytic}

## 4. Energy balance

The scene's time loop runs the config with an observer (`verification.EnergyLedger`) that
books every accepted step.  Stored heat E = ∫ c_F (ϑ − ϑ0) dV.  Per step the boundary heat
is the Newton cooling −Δt ∫ h (ϑ − ϑ_ext) dA plus the heat through the Dirichlet faces (Δt
times the sum of the residual, assembled without boundary conditions, over the Dirichlet
dofs: the discrete reaction), and the source heat is Δt ∫ (q_per + q_met) dV.

{energy}
"""
