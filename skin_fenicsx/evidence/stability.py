"""Stability in hard cases: the scenes, the monitor, the runners and the criteria.

The evidence behind ``docs/stability.md`` (rendered by
:mod:`skin_fenicsx.evidence.stability_report`, run by ``scripts/stress_cases.py``):

* ``cases``: the scene of ``configs/demo.yaml`` pushed to extremes (:data:`CASES`):
  ν → 0.5 with the standard and the F-bar formulation, deep indentation, one step per
  stage, the 90 °C shock with consistent and lumped capacity, a stiffness contrast of
  1e6, the patch dropping to 37 °C.  Per case (:func:`run_case`): converged or where it
  stopped, cutbacks, min J, the ϑ extremes against the data bounds widened by the
  heating allowance (:func:`temperature_bounds`, :class:`Monitor`, :func:`violation`),
  and the distance of the probe curves from a run with Δt/4 (:func:`probe_distance`).
* ``locking``: the punch force (:func:`punch_force`) of the standard, F-bar and mixed
  formulations at mesh levels k against a fine mixed reference (:func:`punch_force_error`),
  whose own error is its distance from fine runs of F-bar (:func:`reference_spread`).
* ``shock``: the undershoot of the 90 °C shock below 37 °C on hexahedra and on
  extruded and Kuhn tetrahedra, with consistent and lumped capacity and with every heat
  term by the vertex rule, and the sign structure of its Newton matrix
  (:func:`mmatrix_check`).

The tests (``tests/test_stability.py``) use the same scenes and criteria.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import dolfinx.fem.petsc as fem_petsc
import numpy as np
import yaml
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from .. import compat
from ..config import KELVIN, config_from_dict
from ..logs import get_logger
from ..output.observers import Observer, RunStatistics, probe_labels, probe_points
from ..output.points import PointEvaluator
from ..app.scene import build_problem, build_solvers
from ..solve.newton import NewtonSolver
from ..solve.stepping import ConvergenceFailure, TimeStepper
from .verification import dirichlet_reaction
from .report import ROOT, revision

__all__ = ["Case", "CASES", "Plan", "FULL", "QUICK", "SECTIONS", "base_scene", "with_sections",
           "all_layers", "one_layer", "case_scene", "reference_scene", "temperature_bounds",
           "violation", "temperature_summary", "probe_distance", "punch_force_error",
           "coupling_number", "Monitor", "run_observed", "run_case", "run_cases", "punch_scene",
           "punch_force", "run_locking", "check_runs", "reference_spread", "SHOCK_MESHES",
           "SHOCK_SCHEMES", "SHOCK_COUPLED", "SHOCK_CONFIG_MESHES", "merge_shock", "shock_scene",
           "mmatrix_check", "run_shock",
           "LoadSampler", "run_sections", "check_request", "command_line", "LOCK_NU", "SHOCK_DT"]

log = get_logger("stability")

DEMO = ROOT / "configs" / "demo.yaml"
SECTIONS = ("cases", "locking", "shock")


# ------------------------------------------------------------------ the scenes
def base_scene(coarse: bool = False, time_scale: float = 1.0) -> dict:
    """The demo scene as a plain dict (°C).

    Parameters
    ----------
    coarse
        350 hexahedra (``mesh.outer_cells = 3``) instead of the demo's 1134.
    time_scale
        Factor on the stage times (``t_press``, ``t_release``, ``t_end``, snapshots).

    Returns
    -------
    dict
        A config dict for :func:`skin_fenicsx.config.config_from_dict`.
    """
    data = yaml.safe_load(DEMO.read_text())
    data["output"] = {"fields_at": [25.0 * time_scale, 50.0 * time_scale]}
    if coarse:
        data["mesh"]["outer_cells"] = 3
    if time_scale != 1.0:
        ind, t = data["indenter"], data["time"]
        ind["t_press"], ind["t_release"] = ind["t_press"] * time_scale, \
            ind["t_release"] * time_scale
        t["t_end"] = t["t_end"] * time_scale
    return data


def with_sections(data: dict, **sections) -> dict:
    """A copy of ``data`` with the keys of each section updated (a non-dict replaces it).

    Parameters
    ----------
    data
        A config dict.
    **sections
        ``section={key: value}`` to merge, or ``section=value`` to replace.

    Returns
    -------
    dict
        The changed copy.
    """
    out = copy.deepcopy(data)
    for sec, changes in sections.items():
        if isinstance(changes, dict):
            out[sec] = {**(out.get(sec) or {}), **changes}
        else:
            out[sec] = changes
    return out


def all_layers(data: dict, **changes) -> dict:
    """A copy of ``data`` with ``changes`` applied to every layer.

    Parameters
    ----------
    data
        A config dict with a ``layers`` list.
    **changes
        Layer keys and values.

    Returns
    -------
    dict
        The changed copy.
    """
    out = copy.deepcopy(data)
    out["layers"] = [{**layer, **changes} for layer in out["layers"]]
    return out


def one_layer(data: dict, name: str, **changes) -> dict:
    """A copy of ``data`` with ``changes`` applied to the layer ``name``.

    Parameters
    ----------
    data
        A config dict with a ``layers`` list.
    name
        The layer's name.
    **changes
        Layer keys and values.

    Returns
    -------
    dict
        The changed copy.
    """
    out = copy.deepcopy(data)
    out["layers"] = [{**layer, **changes} if layer["name"] == name else layer
                     for layer in out["layers"]]
    return out


class Case(NamedTuple):
    """One hard case: key, title, the change of the base scene, fast enough for tests."""
    key: str
    title: str
    make: Callable[[dict], dict]
    fast: bool


_FBAR = {"volumetric": "fbar"}
_MIXED = {"volumetric": "mixed"}
_SHOCK_TIME = {"dt_max": 2.5, "dt_initial": 2.5}
_DROP = dict(indenter={"depth": 0.0}, surface={"T_ext": 37.0})

CASES: tuple[Case, ...] = (
    Case("nu0.48", "ν = 0.48 (the paper's value)", lambda d: d, False),
    Case("nu0.49", "ν = 0.49", lambda d: all_layers(d, nu=0.49), False),
    Case("nu0.499", "ν = 0.499", lambda d: all_layers(d, nu=0.499), False),
    Case("nu0.4999", "ν = 0.4999", lambda d: all_layers(d, nu=0.4999), False),
    Case("nu0.4999-fbar", "ν = 0.4999, F-bar",
         lambda d: with_sections(all_layers(d, nu=0.4999), physics=_FBAR), False),
    Case("nu0.48-fbar", "ν = 0.48, F-bar", lambda d: with_sections(d, physics=_FBAR), False),
    Case("depth4", "indentation 4 mm", lambda d: with_sections(d, indenter={"depth": 4.0}),
         False),
    Case("depth5", "indentation 5 mm", lambda d: with_sections(d, indenter={"depth": 5.0}),
         False),
    Case("depth5-fbar", "indentation 5 mm, F-bar",
         lambda d: with_sections(d, indenter={"depth": 5.0}, physics=_FBAR), False),
    Case("nu0.48-mixed", "ν = 0.48, mixed", lambda d: with_sections(d, physics=_MIXED), False),
    Case("nu0.49-mixed", "ν = 0.49, mixed",
         lambda d: with_sections(all_layers(d, nu=0.49), physics=_MIXED), False),
    Case("nu0.499-mixed", "ν = 0.499, mixed",
         lambda d: with_sections(all_layers(d, nu=0.499), physics=_MIXED), False),
    Case("nu0.4999-mixed", "ν = 0.4999, mixed",
         lambda d: with_sections(all_layers(d, nu=0.4999), physics=_MIXED), False),
    Case("depth4-mixed", "indentation 4 mm, mixed",
         lambda d: with_sections(d, indenter={"depth": 4.0}, physics=_MIXED), False),
    Case("depth5-mixed", "indentation 5 mm, mixed",
         lambda d: with_sections(d, indenter={"depth": 5.0}, physics=_MIXED), False),
    Case("depth5-mixed-fat12", "indentation 5 mm, mixed, 12 fat cells",
         lambda d: with_sections(one_layer(d, "subcutaneous_fat", cells=12),
                                 indenter={"depth": 5.0}, physics=_MIXED), False),
    Case("dt25", "one 25 s step per stage",
         lambda d: with_sections(d, time={"dt_max": 25.0, "dt_initial": 25.0}), True),
    Case("shock-dt2.5", "90 °C shock on the 0.02 mm SC, Δt = 2.5 s",
         lambda d: with_sections(d, time=_SHOCK_TIME), True),
    Case("shock-dt2.5-lumped", "90 °C shock, Δt = 2.5 s, lumped capacity",
         lambda d: with_sections(d, time=_SHOCK_TIME, physics={"lumped_capacity": True}), True),
    Case("contrast1e6", "stiffness contrast 1e6 (fat E = SC E / 1e6)",
         lambda d: one_layer(d, "subcutaneous_fat", E=1998.0 / 1e6), False),
    Case("drop37", "patch drops 90 -> 37 °C at 25 s, no indentation, ϑ_ext = 37 °C",
         lambda d: with_sections(d, **_DROP), False),
    Case("drop37-lumped", "as drop37, lumped capacity",
         lambda d: with_sections(d, **_DROP, physics={"lumped_capacity": True}), False),
    Case("drop37-vertex", "as drop37, vertex-rule heat terms",
         lambda d: with_sections(d, **_DROP, physics={"heat_quadrature": "vertex"}), False),
)

#: The cases whose runs cut back, once more without the domain guard of Newton
#: (``solver.domain_fraction: 0``): what the guard saves.
_UNGUARDED = ("nu0.4999", "nu0.4999-fbar", "depth5", "depth5-fbar", "dt25")
CASES += tuple(Case(f"{c.key}-unguarded", f"{c.title}, no domain guard",
                    lambda d, make=c.make: with_sections(make(d), solver={"domain_fraction": 0}),
                    False)
               for c in CASES if c.key in _UNGUARDED)


def case_scene(key: str, coarse: bool = False, time_scale: float = 1.0) -> dict:
    """The scene dict of the hard case ``key`` (see :func:`base_scene` for the options).

    Parameters
    ----------
    key
        A key of :data:`CASES`.
    coarse, time_scale
        As for :func:`base_scene`.

    Returns
    -------
    dict
        The config dict; KeyError for an unknown key.
    """
    for case in CASES:
        if case.key == key:
            return case.make(base_scene(coarse, time_scale))
    raise KeyError(key)


def reference_scene(data: dict, factor: int = 4) -> dict:
    """The same scene with ``factor`` times smaller time steps (and no larger than 0.5 s).

    Parameters
    ----------
    data
        A config dict.
    factor
        Δt of the reference: min(dt_max, 0.5 s) / factor.

    Returns
    -------
    dict
        The changed copy.
    """
    t = dict(data.get("time") or {})
    dt = min(float(t.get("dt_max", 0.5)), 0.5) / factor
    return with_sections(data, time={"dt_max": dt, "dt_initial": dt})


LOCK_NU = (0.3, 0.49, 0.4999)
#: The locking study's criterion (issue 14): the punch force within 3 % of the reference
#: at level k = 4
LOCK_TARGET = 0.03
SHOCK_DT = (0.05, 0.5, 2.5)
#: A mesh of its own config instead of the demo block's (its mesh section, changed by
#: the given keys, and the cells of its layers; heat only, on GMRES/AMG):
#: label -> (config file, mesh keys).
_ACCURATE = ROOT / "configs" / "accurate"
SHOCK_CONFIG_MESHES = {
    "hexahedron, paper mesh": (ROOT / "configs" / "rigid_conductor.yaml", {}),
    "hexahedron, accurate rigid-conductor mesh": (_ACCURATE / "rigid_conductor.yaml", {}),
    "hexahedron, accurate full mesh": (_ACCURATE / "full.yaml", {}),
    # the same with a first outer cell as wide as a patch cell: 14 outer cells at growth
    # 1.25, the first 0.127 mm wide (the config's first outer cell is 0.063 mm)
    "hexahedron, accurate full mesh, wide first outer cell":
        (_ACCURATE / "full.yaml", {"outer_cells": 14, "outer_progression": 1.25}),
    "tetrahedron, accurate full mesh": (_ACCURATE / "full.yaml",
                                        {"cell_type": "tetrahedron", "tetrahedra": "extruded"})}


@dataclass(frozen=True)
class Plan:
    """The extent of a run of the sections: meshes, case list, levels, time steps."""
    #: the 350-cell demo mesh for the cases and the shock (else the demo's)
    coarse: bool = False
    #: factor on the stage times of the cases
    time_scale: float = 1.0
    #: the cases run when none are named
    cases: tuple[str, ...] = tuple(c.key for c in CASES)
    #: locking study: mesh levels k per cell type, reference (cell, volumetric, k)
    lock_levels: dict = field(default_factory=lambda: {"hexahedron": (1, 2, 4),
                                                       "tetrahedron": (1, 2, 3, 4)})
    lock_reference: tuple = ("hexahedron", "mixed", 6)
    #: locking study: fine runs of another formulation (cell, volumetric, k) whose
    #: distance from the reference is its error estimate (:func:`reference_spread`)
    lock_checks: tuple = (("hexahedron", "fbar", 8), ("hexahedron", "fbar", 10))
    #: each case also run with Δt/4 for its probe error (``--no-reference``: not)
    references: bool = True
    #: locking study: the formulations compared
    lock_volumetric: tuple[str, ...] = ("standard", "fbar", "mixed")
    #: shock study: constant time steps (s) and the end time (s)
    shock_dt: tuple[float, ...] = SHOCK_DT
    shock_t_end: float = 5.0
    #: shock study: the meshes of other configs (keys of SHOCK_CONFIG_MESHES), heat only
    shock_config_meshes: tuple[str, ...] = ()
    #: shock study: the heat terms run (keys of SHOCK_SCHEMES; empty: all).  A run of
    #: some of them keeps the stored rows of the others.
    shock_schemes: tuple[str, ...] = ()

    def scene(self, key: str) -> dict:
        """The scene dict of the hard case ``key`` under this plan.

        Parameters
        ----------
        key
            A key of :data:`CASES`.

        Returns
        -------
        dict
            The config dict (:func:`case_scene` with this plan's mesh and time scale).
        """
        return case_scene(key, self.coarse, self.time_scale)


#: the report's plan
FULL = Plan(shock_config_meshes=tuple(SHOCK_CONFIG_MESHES))
#: the plumbing check of ``--quick`` (well under a minute): coarse mesh, stages of
#: 2.5 s, one fast case, locking levels 1-2 (hexahedra) and 1 (tetrahedra) against
#: level 2, the shock in one step of Δt = 2.5 s
QUICK = Plan(coarse=True, time_scale=0.1, cases=("shock-dt2.5-lumped",),
             lock_levels={"hexahedron": (1, 2), "tetrahedron": (1,)},
             lock_reference=("hexahedron", "fbar", 2), lock_checks=(),
             shock_dt=(2.5,), shock_t_end=2.5)


# -------------------------------------------------------------- the criteria
def temperature_bounds(cfg) -> tuple[float, float]:
    """(coldest, hottest) value of the temperature data of ``cfg`` (K).

    Initial value, Dirichlet values (bottom ϑ_core, the patch temperatures of the stages
    that occur), the arterial temperature of perfusion and the ambient temperature of
    Newton cooling.  Conduction, perfusion and cooling only average between these; only
    the heating terms (:class:`Monitor`) can carry ϑ outside the range.

    Parameters
    ----------
    cfg
        A :class:`skin_fenicsx.config.Config`.

    Returns
    -------
    tuple of float
        (cold, hot) in K.
    """
    vals = [cfg.T_initial]
    b, ph, ind = cfg.boundary, cfg.physics, cfg.indenter
    if b.bottom_temperature == "core":
        vals.append(cfg.T_core)
    if b.top != "none":
        vals.append(ind.T_press)
        if cfg.time.t_end > ind.t_press:
            vals.append(ind.T_release)
    if ph.perfusion:
        vals.append(cfg.blood.T_art)
    if b.cooling and b.top != "whole":
        vals.append(cfg.surface.T_ext)
    return min(vals), max(vals)


def violation(t_min, t_max, cold: float, hot: float, allow_cold, allow_hot) -> tuple[float, float]:
    """The largest excess of ϑ beyond the data widened by the heating allowance (K).

    Parameters
    ----------
    t_min, t_max
        ϑ min and max (K) at each output time.
    cold, hot
        The data bounds of :func:`temperature_bounds` (K).
    allow_cold, allow_hot
        The allowance accumulated up to each output time (K, see :class:`Monitor`).

    Returns
    -------
    tuple of float
        (below, above), each >= 0: how far ϑ went below ``cold − allow_cold`` and above
        ``hot + allow_hot`` at the worst time; 0 when the bounds hold.
    """
    below = (cold - np.asarray(allow_cold)) - np.asarray(t_min)
    above = np.asarray(t_max) - (hot + np.asarray(allow_hot))
    return float(max(0.0, below.max())), float(max(0.0, above.max()))


def temperature_summary(rows: np.ndarray, cold: float, hot: float, t_press: float) -> dict:
    """ϑ extremes (°C), allowances, excess beyond the data and violations of a run.

    Parameters
    ----------
    rows
        :attr:`Monitor.rows` as an array (t, dt, ϑ min, ϑ max, allow cold, allow hot, ...).
    cold, hot
        The data bounds (K).
    t_press
        End of stage I (s): the ``_II`` entries cover the times after it, if any.

    Returns
    -------
    dict
        ``T_min_C``, ``t_T_min``, ``T_max_C``, ``t_T_max``, ``allow_cold_K``,
        ``allow_hot_K``, ``below_data_K``, ``above_data_K``, ``violation_cold_K``,
        ``violation_hot_K`` (and ``T_min_II_C``, ``t_T_min_II``, ``T_max_II_C``);
        {} without temperature columns.
    """
    if rows.ndim != 2 or rows.shape[1] <= 2 or not len(rows):
        return {}
    t, tmin, tmax, a_cold, a_hot = (rows[:, j] for j in (0, 2, 3, 4, 5))
    i_min, i_max = int(np.argmin(tmin)), int(np.argmax(tmax))
    out = {}
    late = t > t_press + 1e-9  # stage II: after the patch temperature drop
    if late.any():
        out.update(T_min_II_C=float(tmin[late].min() - KELVIN),
                   t_T_min_II=float(t[late][int(np.argmin(tmin[late]))]),
                   T_max_II_C=float(tmax[late].max() - KELVIN))
    v_cold, v_hot = violation(tmin, tmax, cold, hot, a_cold, a_hot)
    out.update(T_min_C=float(tmin[i_min] - KELVIN), t_T_min=float(t[i_min]),
               T_max_C=float(tmax[i_max] - KELVIN), t_T_max=float(t[i_max]),
               allow_cold_K=float(a_cold[-1]), allow_hot_K=float(a_hot[-1]),
               below_data_K=float(max(0.0, cold - tmin.min())),
               above_data_K=float(max(0.0, tmax.max() - hot)),
               violation_cold_K=v_cold, violation_hot_K=v_hot)
    return out


def probe_distance(case: dict, ref: dict) -> dict | None:
    """Largest |Δ(ϑ − ϑ_core)| of the probe curves against the reference, K.

    At each output time of the case the reference curve is taken at the same time
    (linear interpolation between its steps; the times coincide where the case did not
    cut back).  Only the time window both reached is compared.

    Parameters
    ----------
    case, ref
        Results of :func:`run_case` (with their ``rows``).

    Returns
    -------
    dict or None
        ``max_K``, ``probe`` (label), ``at_t``, ``t_compared``, ``ref_peak_K``; None
        without probe columns.
    """
    a, b = np.array(case["rows"]), np.array(ref["rows"])
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] <= 6 or len(a) == 0 or len(b) == 0:
        return None
    t_end = min(a[-1, 0], b[-1, 0])
    sel = a[:, 0] <= t_end + 1e-9
    worst, where = 0.0, (None, None)
    for j in range(a.shape[1] - 6):
        d = np.abs(a[sel, 6 + j] - np.interp(a[sel, 0], b[:, 0], b[:, 6 + j]))
        if d.size and d.max() > worst:
            worst, where = float(d.max()), (j, float(a[sel, 0][int(np.argmax(d))]))
    peak = float(np.max(np.abs(b[:, 6:]))) if b.size else 0.0
    return dict(max_K=worst, probe=None if where[0] is None else case["probe_labels"][where[0]],
                at_t=where[1], t_compared=float(t_end), ref_peak_K=peak)


def force_limit(levels: dict) -> tuple[float, float] | None:
    """(limit, order p) of F(k) = F∞ + C k^−p through the three finest levels k.

    Parameters
    ----------
    levels
        {mesh level k: force}; at least three levels.

    Returns
    -------
    tuple or None
        None where the three forces are not monotone in k or no order in [0.05, 8] fits
        them (they are then not in the asymptotic range).
    """
    if len(levels) < 3:
        return None
    (k1, f1), (k2, f2), (k3, f3) = sorted(levels.items())[-3:]
    d12, d23 = f1 - f2, f2 - f3
    if d12 == 0 or d23 == 0 or (d12 > 0) != (d23 > 0):
        return None
    want = d12 / d23

    def g(p):
        return (k1 ** -p - k2 ** -p) / (k2 ** -p - k3 ** -p) - want

    lo, hi = 0.05, 8.0
    if g(lo) * g(hi) > 0:
        return None
    for _ in range(80):  # bisection: g rises with p
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(lo) * g(mid) > 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    C = d12 / (k1 ** -p - k2 ** -p)
    return f3 - C * k3 ** -p, p


def punch_force_error(force: float, reference: float) -> float:
    """Relative error of a punch force against a reference force.

    Parameters
    ----------
    force, reference
        Forces (N).

    Returns
    -------
    float
        ``force / reference − 1``.
    """
    return force / reference - 1.0


def check_runs(lock: dict) -> set:
    """The (cell, volumetric, k) of the locking study's check runs (none in results
    written before the check runs existed)."""
    return {tuple(c) for c in lock["reference"].get("checks", ())}


def reference_spread(lock: dict) -> dict:
    """The error estimate of the locking study's reference, per ν.

    The relative distance of the finest check run (:attr:`Plan.lock_checks`) from the
    reference force: two formulations that converge to the same limit bound the error
    of either by their distance.

    Parameters
    ----------
    lock
        The ``locking`` results of :func:`run_locking`.

    Returns
    -------
    dict
        {ν (str): (relative distance, (cell, volumetric, k) of the check)}; empty
        without check runs.
    """
    checks = check_runs(lock)
    out = {}
    for nu, ref in lock["reference"]["force"].items():
        rows = [r for r in lock["rows"] if r["nu"] == float(nu)
                and (r["cell"], r["volumetric"], r["k"]) in checks]
        if rows:
            r = max(rows, key=lambda r: r["k"])
            out[nu] = (punch_force_error(r["force"], ref), (r["cell"], r["volumetric"], r["k"]))
    return out


def coupling_number(layer: dict, nu: float, T: float = 90.0 + KELVIN) -> float:
    """ϑ (3ακ)² / (c_F κ): the thermoelastic coupling of a layer.

    The adiabatic ΔT per unit of the heating it opposes; ≪ 1 for the paper's data, not
    as ν -> 1/2.

    Parameters
    ----------
    layer
        ``E`` (N/mm²), ``alpha`` (1/K), ``rho``, ``c`` (as in the config).
    nu
        Poisson's ratio.
    T
        Temperature (K).

    Returns
    -------
    float
        The dimensionless coupling number.
    """
    E, a = layer["E"], layer["alpha"]
    kappa = E / (3 * (1 - 2 * nu))
    return T * 9 * a * a * kappa / (layer["rho"] * layer["c"])


# ------------------------------------------------------------- the monitor
class Monitor(Observer):
    """Per accepted step: ϑ extremes, probes, and what the heating terms allow.

    The energy balance c_F ϑ̇ = −Div Q + Q_src − H_e has, besides conduction, perfusion
    and cooling (which only pull ϑ towards data values), the source
    s = J q_met − H_e (per reference volume).  By the comparison principle
    ϑ ≤ ϑ_hot + ∫ max_x (s⁺/c_F) dt and ϑ ≥ ϑ_cold − ∫ max_x (s⁻/c_F) dt, with the maxima
    over the quadrature points of the mesh: these are the bounds the data imply.
    :meth:`after_solve` evaluates the rates at each converged Newton iterate, before the
    step is committed (Ḟ needs the previous state); :meth:`on_step` accumulates the rates
    of the accepted attempt and records the step.

    Parameters
    ----------
    problem
        A :class:`skin_fenicsx.model.problem.SkinProblem`.
    cfg
        Its config.
    """

    def __init__(self, problem, cfg):
        mesh = problem.mesh
        self.problem, self.cfg, self.comm = problem, cfg, mesh.comm
        self.n_cells = mesh.topology.index_map(mesh.topology.dim).size_local
        self.cold, self.hot = temperature_bounds(cfg)
        self.expr = self._rate_expression()
        self.pending = (0.0, 0.0)
        self.allow_hot = self.allow_cold = 0.0
        self.probes = PointEvaluator(mesh, probe_points(cfg), "probe points") \
            if cfg.physics.temperature else None
        self.rows: list[list[float]] = []  # t, dt, Tmin, Tmax, allow_cold, allow_hot, probes
        self.coldest = (math.inf, None)  # (ϑ, reference point (x, y, depth)) over the run
        self._x = None

    def _rate_expression(self):
        terms = self.problem.diagnostics.get("heating", {})
        if not (terms and self.cfg.physics.temperature):
            return None
        pts = compat.quadrature_points(compat.cell_name(self.problem.mesh),
                                       self.cfg.solver.quadrature_degree)
        return fem.Expression(sum(terms.values()) / self.problem.material.c_F, pts)

    def rates(self) -> tuple[float, float]:
        """The heating rates of the current iterate (collective).

        Returns
        -------
        tuple of float
            max over the quadrature points of s⁺/c_F and of s⁻/c_F (K/s, both >= 0).
        """
        if self.expr is None:
            return 0.0, 0.0
        vals = compat.expression_eval(self.expr, self.problem.mesh,
                                      np.arange(self.n_cells, dtype=np.int32))
        hi = float(np.max(vals)) if vals.size else 0.0
        lo = float(np.min(vals)) if vals.size else 0.0
        hi = self.comm.allreduce(max(hi, 0.0), op=MPI.MAX)
        lo = self.comm.allreduce(max(-lo, 0.0), op=MPI.MAX)
        return hi, lo

    def start(self, t, step):
        if not self.rows:
            self.record(t, 0.0)  # the initial state

    def after_solve(self, result):
        if result.converged:
            self.pending = self.rates()

    def on_step(self, record):
        hi, lo = self.pending
        self.allow_hot += record.dt * hi
        self.allow_cold += record.dt * lo
        self.record(record.t, record.dt)

    def record(self, t: float, dt: float) -> None:
        """Append the row of the current state to :attr:`rows` (collective).

        Parameters
        ----------
        t
            Its time (s).
        dt
            The step that led to it (s; 0 for the initial state).
        """
        T = self.problem.temperature()
        if T is None:
            self.rows.append([t, dt])
            return
        n = T.function_space.dofmap.index_map.size_local
        arr = T.x.array[:n]
        tmin = self.comm.allreduce(float(arr.min()) if n else math.inf, op=MPI.MIN)
        if tmin < self.coldest[0]:
            self._locate_coldest(T, arr, n)
        tmax = self.comm.allreduce(float(arr.max()) if n else -math.inf, op=MPI.MAX)
        probes = self.probes(T)[:, 0] - self.cfg.T_core
        self.rows.append([t, dt, tmin, tmax, self.allow_cold, self.allow_hot,
                          *map(float, probes)])

    def _locate_coldest(self, T, arr, n):
        if self._x is None:
            self._x = T.function_space.tabulate_dof_coordinates()[:n]
        i = int(np.argmin(arr)) if n else -1
        mine = (float(arr[i]), self._x[i].tolist()) if n else (math.inf, None)
        val, x = min(self.comm.allgather(mine), key=lambda v: v[0])
        self.coldest = (val, [x[0], x[1], self.cfg.thickness - x[2]])


# ------------------------------------------------------------- the runners
def run_observed(cfg, make_observers, comm=MPI.COMM_WORLD) -> dict:
    """Build a scene's problem and solvers, step it to the end with the observers that
    ``make_observers(problem)`` returns; never raises on non-convergence.

    Returns
    -------
    dict
        ``problem``, ``observers``, ``status`` (converged/failed), ``message``,
        ``last_cutbacks`` (of the step that ended a failed run) and ``wall`` (s).
    """
    wall0 = time.perf_counter()
    problem = build_problem(cfg, comm)
    newton, stepper = build_solvers(problem, cfg, comm)
    observers = list(make_observers(problem))
    status, message, last_cutbacks = "converged", "", 0
    try:
        stepper.run(0.0, cfg.time.dt_initial, observers=observers)
    except ConvergenceFailure as exc:
        status, message, last_cutbacks = "failed", str(exc), exc.cutbacks or 0
    finally:
        newton.destroy()
    return dict(problem=problem, observers=observers, status=status, message=message,
                last_cutbacks=last_cutbacks, wall=time.perf_counter() - wall0)


def run_case(data: dict, comm=MPI.COMM_WORLD) -> dict:
    """Run one scene dict through the real solver path; never raises on non-convergence.

    Parameters
    ----------
    data
        A config dict.
    comm
        The communicator.

    Returns
    -------
    dict
        ``status`` (converged/failed), ``message``, ``t_final``, ``steps``, ``newton``,
        ``cutbacks`` (rejected attempts but the one that ended a failed run), ``min_J``,
        ``dofs``, ``cells``, ``wall``, ``cold_K``, ``hot_K``, ``probe_labels``, ``rows``
        (:attr:`Monitor.rows`), the entries of :func:`temperature_summary` and
        ``T_min_at`` (x, y, depth of the coldest node, mm).
    """
    cfg = config_from_dict(data)
    run = run_observed(cfg, lambda problem: [RunStatistics(), Monitor(problem, cfg)], comm)
    problem, (stats, mon) = run["problem"], run["observers"]
    status, message, last_cutbacks = run["status"], run["message"], run["last_cutbacks"]
    s = stats.stats
    out = dict(status=status, message=message, t_final=stats.t, steps=s["steps"],
               newton=s["newton"], cutbacks=s["cutbacks"] + last_cutbacks, min_J=s["min_J"],
               dofs=problem.num_dofs(), cells=problem.geometry.num_cells(),
               wall=run["wall"], cold_K=mon.cold, hot_K=mon.hot,
               t_end=cfg.time.t_end, t_press=cfg.indenter.t_press,
               probe_labels=probe_labels(cfg), rows=mon.rows)
    summary = temperature_summary(np.array(mon.rows) if mon.rows else np.zeros((0, 2)),
                                  mon.cold, mon.hot, cfg.indenter.t_press)
    if summary:
        out.update(summary, T_min_at=mon.coldest[1])
    return out


def run_cases(keys=(), plan: Plan = FULL, on_case=None) -> dict:
    """Each hard case and its reference with Δt/4 (:func:`reference_scene`).

    Parameters
    ----------
    keys
        Case keys to run (default: ``plan.cases``).
    plan
        The meshes and times (:data:`FULL` or :data:`QUICK`).
    on_case
        Called as ``on_case(key, result)`` after each case.

    Returns
    -------
    dict
        {key: result of :func:`run_case` without its rows, with ``title``,
        ``reference`` (status, steps, t_final, message) and ``probe_error``; both None
        when the plan runs no references}.
    """
    out = {}
    for case in CASES:
        if case.key not in (keys or plan.cases):
            continue
        data = plan.scene(case.key)
        log.info(f"  case {case.key}: {case.title}")
        r = run_case(data)
        r["title"] = case.title
        r["reference"], r["probe_error"] = None, None
        if plan.references:
            ref = run_case(reference_scene(data))
            r["reference"] = dict(status=ref["status"], steps=ref["steps"],
                                  t_final=ref["t_final"], message=ref["message"])
            r["probe_error"] = probe_distance(r, ref)
        r.pop("rows")
        out[case.key] = r
        if on_case is not None:
            on_case(case.key, r)
        log.info(f"    {r['status']} {r['message']} steps={r['steps']} cut={r['cutbacks']} "
                 f"minJ={r['min_J']} T=[{r.get('T_min_C')}, {r.get('T_max_C')}] "
                 f"probe err={r['probe_error']} ({r['wall']:.0f} s)")
    return out


def punch_scene(nu: float, volumetric: str, k: int, cell: str = "hexahedron") -> dict:
    """The punch test of the locking study.

    One 1 mm layer (E = 1 N/mm²), 2 × 2 mm quarter block, a 1 × 1 mm punch pressed
    0.15 mm in two steps; confined sides, fixed bottom, mechanics only.

    Parameters
    ----------
    nu
        Poisson's ratio.
    volumetric
        ``standard``, ``fbar`` or ``mixed``.
    k
        Mesh level: 2k cells through the layer and across the punch, 3k outside it.
    cell
        ``hexahedron`` or ``tetrahedron``.

    Returns
    -------
    dict
        The config dict.
    """
    layer = dict(name="tissue", thickness=1.0, cells=2 * k, E=1.0, nu=nu, rho=1e-6, k0=0.2,
                 c=3e6, omega_b=0.0, q_met=0.0, alpha=0.0)
    return dict(name="punch", layers=[layer],
                mesh=dict(cell_type=cell, length=2.0, width=2.0, patch_cells=2 * k,
                          outer_cells=3 * k),
                indenter=dict(half_width=0.5, depth=0.15, t_press=1.0, t_release=2.0),
                boundary=dict(top="patch", lateral="confined", bottom="fixed"),
                physics=dict(temperature=False, volumetric=volumetric),
                time=dict(t_end=1.0, dt_max=0.5), output=dict(fields_at=[1.0]))


def punch_force(data: dict, comm=MPI.COMM_WORLD) -> dict:
    """Solve a :func:`punch_scene`; the force on the punch.

    Parameters
    ----------
    data
        A :func:`punch_scene` dict.
    comm
        The communicator.

    Returns
    -------
    dict
        ``force`` (N, positive = compressive), ``dofs``, ``wall`` (s).
    """
    cfg = config_from_dict(data)
    t0 = time.perf_counter()
    problem = build_problem(cfg, comm)
    newton = NewtonSolver(problem.residual, problem.jacobian, problem.w, problem.bcs,
                          problem.field_blocks(), cfg.solver, comm)
    TimeStepper(problem, newton, cfg.time, breakpoints=[cfg.time.t_end],
                quadrature_degree=cfg.solver.quadrature_degree).run(0.0, cfg.time.dt_initial)
    newton.destroy()
    dofs, sub = problem._dofs(problem.fields.u_space, 2, "patch")
    bc = fem.dirichletbc(PETSc.ScalarType(0.0), dofs, sub)
    force = -dirichlet_reaction(problem.residual, [bc], comm)
    return dict(force=force, dofs=problem.num_dofs(), wall=time.perf_counter() - t0)


def run_locking(plan: Plan = FULL, on_run=None) -> dict:
    """Punch forces at the plan's levels against the fine reference.

    Parameters
    ----------
    plan
        Levels, reference and its checks (:attr:`Plan.lock_levels`,
        :attr:`Plan.lock_reference`, :attr:`Plan.lock_checks`).
    on_run
        Called without arguments after each punch run.

    Returns
    -------
    dict
        ``reference`` (cell, volumetric, k, force per ν, dofs, checks) and ``rows``
        (cell, ν, volumetric, k, dofs, force, rel_error), the check runs among them.
    """
    ref_cell, ref_vol, ref_k = plan.lock_reference
    out = dict(reference=dict(cell=ref_cell, volumetric=ref_vol, k=ref_k,
                              checks=[list(c) for c in plan.lock_checks]), rows=[])
    refs = {}
    for nu in LOCK_NU:
        refs[nu] = r = punch_force(punch_scene(nu, ref_vol, ref_k, ref_cell))
        log.info(f"  reference nu={nu}: F = {r['force']:.6g} N ({r['dofs']} dofs, "
                 f"{r['wall']:.0f} s)")
        if on_run is not None:
            on_run()
    out["reference"]["force"] = {str(nu): refs[nu]["force"] for nu in LOCK_NU}
    out["reference"]["dofs"] = refs[LOCK_NU[0]]["dofs"]
    runs = [(cell, nu, vol, k) for cell, ks in plan.lock_levels.items() for nu in LOCK_NU
            for vol in plan.lock_volumetric for k in ks]
    runs += [(cell, nu, vol, k) for nu in LOCK_NU for cell, vol, k in plan.lock_checks]
    for cell, nu, vol, k in runs:
        r = punch_force(punch_scene(nu, vol, k, cell))
        err = punch_force_error(r["force"], refs[nu]["force"])
        out["rows"].append(dict(cell=cell, nu=nu, volumetric=vol, k=k, dofs=r["dofs"],
                                force=r["force"], rel_error=err))
        log.info(f"  {cell} nu={nu} {vol} k={k}: F = {r['force']:.6g} N, error {100 * err:+.1f} %")
        if on_run is not None:
            on_run()
    return out


#: The meshes of the shock study (the demo block's): label -> ``mesh`` section.
SHOCK_MESHES = {"hexahedron": {"cell_type": "hexahedron"},
                "tetrahedron": {"cell_type": "tetrahedron", "tetrahedra": "extruded"},
                "Kuhn tetrahedron": {"cell_type": "tetrahedron", "tetrahedra": "kuhn"}}
#: The discretisations of the heat equation's volume terms: label -> ``physics`` keys.
SHOCK_SCHEMES = {"consistent": {},
                 "lumped": {"lumped_capacity": True},
                 "vertex": {"heat_quadrature": "vertex"},
                 # the vertex rule in the two flat top layers only, with lumped capacity
                 "top-vertex": {"lumped_capacity": True,
                                "vertex_layers": ["stratum_corneum", "viable_epidermis"]},
                 # the lumped capacity and the flux-corrected heat rows (skin_fenicsx/limiter.py)
                 "afc": {"lumped_capacity": True, "heat_limiter": "afc"}}
#: The heat terms of the coupled shock runs (Δt = 0.5 s on the demo meshes).
SHOCK_COUPLED = ("consistent", "vertex", "afc")


def shock_scene(scheme: str, dt: float, cell: str = "hexahedron", coarse: bool = False,
                t_end: float = 5.0, mechanics: bool = False) -> dict:
    """The 90 °C patch on the unindented demo block, cooled towards 37 °C.

    With ϑ_ext = 37 °C every temperature datum is 37 or 90 °C; ``t_end`` within stage I.
    Heat conduction only (rigid conductor) unless ``mechanics``: then the full coupled
    model, whose thermoelastic cooling of the expanding heated layers widens the bounds.

    Parameters
    ----------
    scheme
        A key of :data:`SHOCK_SCHEMES`: ``consistent`` (Gauss quadrature), ``lumped``
        (vertex-rule capacity), ``vertex`` (every volume term of the heat equation by
        the vertex rule, ``physics.heat_quadrature: vertex``) or ``top-vertex`` (lumped
        capacity, the vertex rule in the stratum corneum and viable epidermis,
        ``physics.vertex_layers``).
    dt
        The constant time step (s).
    cell
        A key of :data:`SHOCK_MESHES`.
    coarse
        The 350-cell mesh (:func:`base_scene`).
    t_end
        End time (s).
    mechanics
        The coupled model instead of heat conduction only.

    Returns
    -------
    dict
        The config dict.
    """
    data = with_sections(base_scene(coarse), indenter={"depth": 0.0}, surface={"T_ext": 37.0},
                         physics={**SHOCK_SCHEMES[scheme], "mechanics": mechanics},
                         time={"t_end": t_end, "dt_max": dt, "dt_initial": dt, "growth": 1.0},
                         output={"fields_at": [t_end]})
    if cell in SHOCK_CONFIG_MESHES:
        path, keys = SHOCK_CONFIG_MESHES[cell]
        own = yaml.safe_load(path.read_text())
        cells = {layer["name"]: layer["cells"] for layer in own["layers"]}
        for layer in data["layers"]:
            layer["cells"] = cells[layer["name"]]
        data["mesh"] = {**own["mesh"], **keys}
        data["solver"] = {"linear": "fieldsplit", "blocks": "amg"}
    else:
        data["mesh"].update(SHOCK_MESHES[cell])
    return data


def mmatrix_check(data: dict, comm=MPI.COMM_WORLD) -> dict:
    """Sign structure of the Newton matrix of a heat-only scene (at its Δt).

    Backward Euler keeps the discrete maximum principle if this matrix is an M-matrix:
    positive diagonal, no positive off-diagonal entry (and diagonal dominance).
    Assembled without boundary conditions: a positive entry in the column of a Dirichlet
    node (the patch) is exactly what pulls its neighbour away from the data.

    Parameters
    ----------
    data
        A heat-only config dict (:func:`shock_scene`).
    comm
        The communicator.

    Returns
    -------
    dict
        ``max_ratio`` (the largest positive off-diagonal entry relative to its row's
        diagonal), ``at`` (its row's node: x, y, depth in mm), ``rows`` (how many rows
        have one above 1e-12) and ``n`` (dofs).
    """
    cfg = config_from_dict(data)
    problem = build_problem(cfg, comm)
    problem.set_time(cfg.time.dt_initial, cfg.time.dt_initial)
    A = fem_petsc.assemble_matrix(fem.form(problem.jacobian))
    A.assemble()
    indptr, cols, vals = A.getValuesCSR()
    r0 = A.getOwnershipRange()[0]
    x = problem.W.tabulate_dof_coordinates()
    worst, where, count = 0.0, None, 0
    for i in range(len(indptr) - 1):
        c, v = cols[indptr[i]:indptr[i + 1]], vals[indptr[i]:indptr[i + 1]]
        d, off = v[c == r0 + i], v[c != r0 + i]
        if not d.size or not off.size:
            continue
        ratio = float(off.max() / d[0])
        count += ratio > 1e-12
        if ratio > worst:
            worst, where = ratio, [float(x[i, 0]), float(x[i, 1]), cfg.thickness - float(x[i, 2])]
    A.destroy()
    best = max(comm.allgather((worst, where)), key=lambda t: t[0])
    return dict(max_ratio=best[0], at=best[1], rows=comm.allreduce(int(count), op=MPI.SUM),
                n=problem.num_dofs())


_SHOCK_KEYS = ("status", "T_min_at", "dofs", "T_min_C", "t_T_min", "T_max_C", "allow_cold_K",
               "allow_hot_K", "violation_cold_K", "violation_hot_K")


def run_shock(plan: Plan = FULL, on_run=None) -> dict:
    """The shock runs (heat only at each Δt, coupled at 0.5 s) and the M-matrix checks.

    Parameters
    ----------
    plan
        Mesh, time steps and end time (:attr:`Plan.shock_dt`, :attr:`Plan.shock_t_end`).
    on_run
        Called without arguments after each run.

    Returns
    -------
    dict
        ``rows`` (cell, dt, scheme, mechanics and the temperature entries of
        :func:`run_case`), ``t_end`` and ``mmatrix`` (cell, scheme and
        :func:`mmatrix_check`), over :data:`SHOCK_MESHES` and the plan's
        :attr:`Plan.shock_config_meshes` (heat only) and :data:`SHOCK_SCHEMES`.
    """
    demo, t_end = tuple(SHOCK_MESHES), plan.shock_t_end
    cells = demo + plan.shock_config_meshes
    schemes = plan.shock_schemes or tuple(SHOCK_SCHEMES)
    runs = [(cell, dt, scheme, False) for cell in cells for dt in plan.shock_dt
            for scheme in schemes]
    runs += [(cell, 0.5, scheme, True) for cell in demo for scheme in SHOCK_COUPLED
             if scheme in schemes]
    rows = []
    for cell, dt, scheme, mech in runs:
        r = run_case(shock_scene(scheme, dt, cell, plan.coarse, t_end, mech))
        rows.append(dict(cell=cell, dt=dt, scheme=scheme, mechanics=mech,
                         **{k: r.get(k) for k in _SHOCK_KEYS}))
        log.info(f"  {cell} dt={dt} {scheme} mechanics={mech}: min "
                 f"{r.get('T_min_C'):.3f} °C at t = {r.get('t_T_min')}, "
                 f"{r.get('T_min_at')}, violation {r.get('violation_cold_K'):.3g} K")
        if on_run is not None:
            on_run()
    mm = []
    for cell in cells:  # the limiter's low-order matrix is an M-matrix by construction
        for scheme in (sc for sc in schemes if "heat_limiter" not in SHOCK_SCHEMES[sc]):
            r = mmatrix_check(shock_scene(scheme, 0.5, cell, plan.coarse, t_end))
            mm.append(dict(cell=cell, scheme=scheme, **r))
            log.info(f"  M-matrix check {cell} {scheme}: {r}")
    return dict(rows=rows, t_end=t_end, mmatrix=mm)


# --------------------------------------------------------------- the driver
class LoadSampler:
    """The 1-minute load average of the machine, sampled between runs."""

    def __init__(self):
        self.samples: list[float] = []
        self.sample()

    def sample(self) -> None:
        """Record the current 1-minute load average."""
        try:
            self.samples.append(os.getloadavg()[0])
        except OSError:
            pass

    def summary(self) -> dict:
        """The samples in brief.

        Returns
        -------
        dict
            ``min``, ``mean``, ``max`` of the samples and the machine's ``cores``.
        """
        s = self.samples or [float("nan")]
        return dict(min=min(s), mean=float(np.mean(s)), max=max(s), cores=os.cpu_count())


def command_line(sections, keys=(), quick: bool = False, output=None,
                 references: bool = True, schemes=(), shock_meshes=None) -> str:
    """The ``scripts/stress_cases.py`` command that runs these sections and cases.

    Parameters
    ----------
    sections
        Section names.
    keys
        Case keys (empty: the plan's).
    quick
        ``--quick``.
    output
        The ``--output`` path, if any.
    references
        False: ``--no-reference``.
    schemes
        The shock study's heat terms (empty: all).
    shock_meshes
        The ``--shock-meshes`` argument, if any.

    Returns
    -------
    str
        The command, as run from the repository root.
    """
    cmd = ".venv/bin/python scripts/stress_cases.py"
    if tuple(sections) != SECTIONS:
        cmd += f" --sections {','.join(sections)}"
    if keys:
        cmd += f" --cases {','.join(keys)}"
    if quick:
        cmd += " --quick"
    if not references:
        cmd += " --no-reference"
    if schemes:
        cmd += f" --schemes {','.join(schemes)}"
    if shock_meshes is not None:
        cmd += f" --shock-meshes '{shock_meshes}'"
    if output is not None:
        cmd += f" --output {output}"
    return cmd


def check_request(sections, keys=(), schemes=()) -> None:
    """ValueError naming the unknown sections, case keys or shock schemes, if any.

    Parameters
    ----------
    sections
        Section names (see :data:`SECTIONS`).
    keys
        Case keys (see :data:`CASES`).
    schemes
        Heat terms of the shock study (see :data:`SHOCK_SCHEMES`).
    """
    known = [c.key for c in CASES]
    for what, given, valid in (("section", sections, SECTIONS), ("case", keys, known),
                               ("shock scheme", schemes, tuple(SHOCK_SCHEMES))):
        unknown = [s for s in given if s not in valid]
        if unknown:
            raise ValueError(f"unknown {what}(s) {', '.join(unknown)}; "
                             f"known: {', '.join(valid)}")


def run_sections(results: dict, sections, keys=(), plan: Plan = FULL, command: str = "",
                 save=None, comm=MPI.COMM_WORLD) -> dict:
    """Run ``sections`` into ``results`` (in place) and record the run.

    Sections and cases not run keep their entries; a run of the cases section without
    ``keys`` replaces all cases.  A run of every section and every case of the plan
    replaces the list of runs; any other run is appended to it.

    Parameters
    ----------
    results
        The content of ``stability.json`` so far ({} for none).
    sections
        Names from :data:`SECTIONS`.
    keys
        Case keys (empty: the plan's).
    plan
        :data:`FULL` or :data:`QUICK`.
    command
        The command line, for the record.
    save
        Called as ``save(results)`` after each case (a crash later loses nothing).
    comm
        The communicator (its size is recorded).

    Returns
    -------
    dict
        ``results``, with ``meta`` (software versions) and ``runs`` (command, sections,
        revision, date, ranks, load) updated.
    """
    check_request(sections, keys, plan.shock_schemes)
    load, rev = LoadSampler(), revision()  # the code this process runs

    def store_case(key, r):
        results.setdefault("cases", {})[key] = r
        load.sample()
        if save is not None:
            save(results)

    everything = set(sections) == set(SECTIONS) and not keys
    for sec in sections:
        log.info(f"== {sec}")
        if sec == "cases":
            if not keys:  # every case of the plan: none of another run stays
                results["cases"] = {}
            run_cases(keys, plan, on_case=store_case)
        elif sec == "locking":
            results["locking"] = run_locking(plan, on_run=load.sample)
        else:
            results["shock"] = merge_shock(results.get("shock"),
                                           run_shock(plan, on_run=load.sample))
    load.sample()
    results["meta"] = dict(versions=compat.versions())
    record = dict(command=command, sections=list(sections), cases=list(keys),
                  revision=rev, date=time.strftime("%Y-%m-%d %H:%M"),
                  ranks=comm.size, load=load.summary())
    _add_run(results, record, replace=everything)
    return results


def merge_shock(old: dict | None, new: dict) -> dict:
    """The shock results ``new`` with the rows and M-matrix checks of ``old`` that it does
    not repeat (same cell, Δt, heat terms and model; same cell and heat terms), in the
    order of :data:`SHOCK_SCHEMES`.  ``old`` of another end time is dropped."""
    if not old or old.get("t_end") != new["t_end"]:
        return new
    order = {k: i for i, k in enumerate(SHOCK_SCHEMES)}

    def merged(name, key):
        seen = {key(r) for r in new[name]}
        rows = [r for r in old.get(name, []) if key(r) not in seen] + new[name]
        cells = list(dict.fromkeys(r["cell"] for r in old.get(name, []) + new[name]))
        return sorted(rows, key=lambda r: (r.get("mechanics", False), cells.index(r["cell"]),
                                           r.get("dt", 0.0), order.get(r["scheme"], 99)))

    return dict(new, rows=merged("rows", lambda r: (r["cell"], r["dt"], r["scheme"],
                                                    r["mechanics"])),
                mmatrix=merged("mmatrix", lambda r: (r["cell"], r["scheme"])))


def _add_run(results: dict, record: dict, replace: bool) -> None:
    """Append ``record`` to ``results["runs"]`` (or make it the only one)."""
    runs = [r if isinstance(r, dict) else dict(command=r)  # plain command strings
            for r in results.pop("commands", []) + results.get("runs", [])]
    results["runs"] = [record] if replace else runs + [record]
