"""Scene configuration: YAML read once into frozen, validated dataclasses.

Units are those of the model specification: mm, s, N, and temperatures in °C in the
YAML file.  Every temperature is converted to kelvin here, at the boundary; the
dataclasses hold kelvin only (fields named ``T_*``).

Each key is declared once, as a dataclass field made by :func:`param`: its default,
unit, allowed values, check and meaning live in the field's metadata.  One generic
reader walks those fields; defaults that depend on other keys are sentinels (``None``,
``"auto"``) resolved, with the checks between keys, by the rules in :data:`RULES`.
``docs/config.md`` is generated from the same metadata (:mod:`skin_fenicsx.app.config_doc`).

Errors are :class:`ConfigError` with one message naming the file, the key path and the
offending value.  Unknown keys are errors, with a close-match suggestion.
"""

from __future__ import annotations

import difflib
import math
import types
import typing
from dataclasses import MISSING, Field, dataclass, field, fields, is_dataclass, replace
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Mapping, NamedTuple

import yaml

__all__ = [
    "ConfigError", "Layer", "Blood", "Surface", "Boundary", "MeshSpec", "Indenter", "Physics",
    "TimeSpec", "SolverSpec", "Damage", "Sensitivity", "SENSITIVITY_LAYER_KEYS",
    "SENSITIVITY_GLOBAL", "OutputSpec", "Config", "load_config", "config_from_dict",
    "KELVIN", "PAPER_LAYERS", "PAPER_CELLS", "OTHER_LAYER_CELLS", "Check", "param",
    "temperature", "config_keys", "key_kind", "RULES", "CELSIUS", "load_yaml", "known_risks",
    "DEFAULT_MATERIAL", "unit_warnings",
]

KELVIN = 273.15

#: Table 1 of McBride et al. (2016), with the thicknesses of the model specification.
#: Units: thickness mm, E N/mm², rho kg/mm³, k0 N/(s K), c N mm/(kg K), omega_b 1/s,
#: q_met N/(mm² s), alpha 1/K.
PAPER_LAYERS: dict[str, dict[str, float]] = {
    "stratum_corneum": dict(thickness=0.02, E=1998.0, nu=0.48, rho=1500e-9, k0=0.235,
                            c=3600e3, omega_b=0.0, q_met=368.1e-6, alpha=1e-4),
    "viable_epidermis": dict(thickness=0.08, E=102.0, nu=0.48, rho=1190e-9, k0=0.235,
                             c=3600e3, omega_b=0.0, q_met=368.1e-6, alpha=1e-4),
    "dermis": dict(thickness=1.5, E=10.2, nu=0.48, rho=1116e-9, k0=0.445, c=3300e3,
                   omega_b=0.00125, q_met=368.1e-6, alpha=1e-4),
    "subcutaneous_fat": dict(thickness=4.4, E=0.0102, nu=0.48, rho=971e-9, k0=0.185,
                             c=2700e3, omega_b=0.00125, q_met=368.1e-6, alpha=1e-4),
}
#: Default ``cells`` (elements through the thickness) of the paper's layers ...
PAPER_CELLS: dict[str, int] = dict(stratum_corneum=2, viable_epidermis=4, dermis=10,
                                   subcutaneous_fat=20)
#: ... and of a layer with any other name.
OTHER_LAYER_CELLS = 4


class ConfigError(ValueError):
    """A configuration that cannot be run; the message names file, key and value."""


# ------------------------------------------------------------------ declaring keys
class Check(NamedTuple):
    """A test a value must pass, and the error text when it fails."""
    test: Callable[[Any], bool]
    why: str


POSITIVE = Check(lambda v: v > 0, "must be positive")
POSITIVE_COUNT = Check(lambda v: v > 0, "must be a positive integer")
NON_NEGATIVE = Check(lambda v: v >= 0, "must not be negative")
CELSIUS = "°C"  # the unit of a temperature key; its field holds kelvin (+ KELVIN)


def param(default: Any = MISSING, *, unit: str = "", help: str = "",
          check: Check | None = None, choices: tuple[str, ...] | None = None,
          resolves: str | None = None) -> Any:
    """A record field that is a config key, declared once.

    Parameters
    ----------
    default
        The value when the key is absent (omitted: the key has no plain default).
        For a temperature (``unit="°C"``) this is in kelvin, as the field stores it.
    unit
        The unit of the value in the YAML file.
    help
        What the key means (one line of the generated reference).
    check
        A test the given value must pass, with its error text.
    choices
        The allowed values of a string key.
    resolves
        What an absent key resolves to when that depends on other values: for a
        sentinel default (``None``, ``"auto"``) by a rule of :data:`RULES`, for a layer
        key by the layer's name.

    Returns
    -------
    dataclasses.Field
        The field, with everything above in its ``metadata``.
    """
    meta = dict(unit=unit, help=help, check=check, choices=choices, resolves=resolves)
    return field(default=default, metadata=meta)


def temperature(default_C: float | None, help: str, resolves: str | None = None) -> Any:
    """A temperature key: °C in the file, kelvin in the record; not at or below 0 K.

    Parameters
    ----------
    default_C
        The default in °C, or ``None`` for a sentinel resolved by a rule.
    help
        What the temperature is.
    resolves
        For ``default_C=None``: what it resolves to.

    Returns
    -------
    dataclasses.Field
        A :func:`param` field with unit ``"°C"`` and the default in kelvin.
    """
    default = None if default_C is None else default_C + KELVIN
    return param(default, unit=CELSIUS, help=help, resolves=resolves)


def _internal(**kw) -> Any:
    """A record field that is not a config key."""
    return field(metadata=dict(internal=True), **kw)


# --------------------------------------------------------------------------- records
_TABLE_1 = "Table 1 by name (below); required for other names"
#: The material law of a layer that names none (skin_fenicsx/model/materials).
DEFAULT_MATERIAL = "neo_hookean"


@dataclass(frozen=True)
class Layer:
    """One tissue layer: a cell tag and a material record (top to bottom order)."""
    name: str = param(help="layer name; the paper's names (see below) take Table 1's values")
    thickness: float = param(unit="mm", check=POSITIVE, help="thickness", resolves=_TABLE_1)
    cells: int = param(check=POSITIVE_COUNT, help="elements through the thickness",
                       resolves=f"by name (below); {OTHER_LAYER_CELLS} for other names")
    E: float = param(unit="N/mm²", check=POSITIVE, help="Young's modulus", resolves=_TABLE_1)
    nu: float = param(check=Check(lambda v: -1.0 < v < 0.5,
                                  "Poisson's ratio must lie in (-1, 0.5)"),
                      help="Poisson's ratio", resolves=_TABLE_1)
    rho: float = param(unit="kg/mm³", check=POSITIVE, help="mass density", resolves=_TABLE_1)
    k0: float = param(unit="N/(s K)", check=POSITIVE,
                      help="referential conductivity", resolves=_TABLE_1)
    c: float = param(unit="N mm/(kg K)", check=POSITIVE,
                     help="specific heat capacity", resolves=_TABLE_1)
    omega_b: float = param(unit="1/s", check=NON_NEGATIVE,
                           help="volumetric blood perfusion rate", resolves=_TABLE_1)
    q_met: float = param(unit="N/(mm² s)", check=NON_NEGATIVE,
                         help="metabolic supply per current volume", resolves=_TABLE_1)
    alpha: float = param(unit="1/K", check=NON_NEGATIVE,
                         help="thermal expansion coefficient", resolves=_TABLE_1)
    material: str = param(DEFAULT_MATERIAL, help="material law: a name registered in "
                          "skin_fenicsx/model/materials (neo_hookean: eq. 7); a layer of "
                          "another law may carry the keys that law reads")
    damage_A: float | None = param(None, unit="1/s", check=POSITIVE,
                                   resolves="none; required with `damage.model: custom`",
                                   help="frequency factor A of the custom damage model")
    damage_Ea: float | None = param(None, unit="J/mol", check=POSITIVE,
                                    resolves="none; required with `damage.model: custom`",
                                    help="activation energy E_a of the custom damage model")
    #: the keys of a layer whose ``material`` is not the default law that are not fields
    #: here, as given (raw YAML values): checked by that law (model/materials)
    material_keys: Mapping[str, Any] = _internal(default_factory=dict, repr=False)


@dataclass(frozen=True)
class Blood:
    """Arterial blood of the Pennes perfusion term."""
    rho: float = param(1060e-9, unit="kg/mm³", check=POSITIVE, help="blood density")
    c: float = param(3770e3, unit="N mm/(kg K)", check=POSITIVE,
                     help="blood specific heat capacity")
    T_art: float = temperature(37.0, "arterial blood temperature")


@dataclass(frozen=True)
class Surface:
    """Newton cooling of the free part of the top face."""
    h: float = param(0.008, unit="N/(mm s K)", check=NON_NEGATIVE,
                     help="heat transfer coefficient")
    T_ext: float = temperature(25.0, "ambient temperature")


@dataclass(frozen=True)
class MeshSpec:
    """The layered quarter block and how it is meshed (see geometry.py)."""
    cell_type: str = param("hexahedron", choices=("hexahedron", "tetrahedron"),
                           help="cell shape")
    tetrahedra: str = param("extruded", choices=("extruded", "kuhn"),
                            help="how tetrahedra are made: extruded (an unstructured top "
                                 "triangulation extruded into split prisms) or kuhn (each "
                                 "graded hexahedron split into six orthoschemes: M-matrix "
                                 "conduction)")
    length: float = param(12.0, unit="mm", check=POSITIVE, help="x extent of the quarter block")
    width: float = param(12.0, unit="mm", check=POSITIVE, help="y extent of the quarter block")
    patch_cells: int = param(2, check=POSITIVE_COUNT,
                             help="cells across the indenter patch (each direction)")
    outer_cells: int = param(22, check=POSITIVE_COUNT,
                             help="cells from the patch edge to the lateral face")
    outer_progression: float = param(1.0, check=Check(lambda v: 0.5 <= v <= 2.0,
                                                      "must lie in [0.5, 2]"),
                                     help="geometric growth of outer cells away from the patch")
    outer_max_cell: float | None = param(
        None, unit="mm", check=POSITIVE,
        resolves="none: the outer cells grow at outer_progression up to the lateral faces",
        help="largest outer cell at level 0: the growth stops at this size and the outer "
             "cells beyond are uniform, outer_cells in all (box grid; refine halves both "
             "parts, so the levels stay nested)")
    patch_progression: float = param(1.0, check=Check(lambda v: 0.2 <= v <= 1.0,
                                                      "must lie in [0.2, 1]"),
                                     help="ratio of consecutive cells across the patch, from "
                                          "its centre to its edge (below 1: cells shrink "
                                          "towards the punch edge; hexahedra)")
    refine: int = param(0, check=Check(lambda v: 0 <= v <= 6, "must lie in 0..6"),
                        help="nested refinement level k: every cell count (in-plane and "
                             "through each layer) times 2^k, graded spacings subdivided "
                             "(outer_progression^(1/2^k)), so every node of level k is a "
                             "node of level k+1 (hexahedra; tetrahedra are meshed anew)")
    degree: int = param(1, choices=(1, 2),
                        help="polynomial degree of u and ϑ: 1 (P1/Q1) or 2 (P2 on tetrahedra, "
                             "Q2 on hexahedra; volumetric standard, Gauss heat quadrature, "
                             "quadrature degree 4 or more)")
    file: str | None = param(None, resolves="none: the block is built by gmsh",
                             help="read this .msh file instead (relative to the config file)")


@dataclass(frozen=True)
class Indenter:
    """The hot rigid flat indenter (quarter: a square patch at the origin corner)."""
    half_width: float = param(1.0, unit="mm", check=POSITIVE, help="half width of the patch")
    depth: float = param(3.0, unit="mm", check=NON_NEGATIVE, help="maximal indentation")
    t_press: float = param(25.0, unit="s", check=POSITIVE,
                           help="end of stage I (pressing in, linear in time)")
    t_release: float = param(50.0, unit="s",
                             help="end of stage II (release, linear in time)")
    T_press: float = temperature(90.0, "patch temperature in stage I")
    T_release: float = temperature(37.0, "patch temperature in stage II")
    release: str = param("hold", choices=("hold", "lift"),
                         help="hold: the patch stays at `T_release` in stage II (the paper); "
                              "lift: the contact ends at `t_press`, ϑ there becomes free and "
                              "the top face cools by Newton cooling (a contact burn; needs "
                              "physics.mechanics: false)")


@dataclass(frozen=True)
class Boundary:
    """Which boundary conditions act (defaults: the paper's indenter scene)."""
    top: str = param("patch", choices=("patch", "whole", "none"),
                     help="where the indenter's u_z and ϑ act: the indenter patch, the "
                          "whole top face (1D checks), or nowhere (top free)")
    lateral: str = param("confined", choices=("confined", "free"),
                         help="confined: u_x = u_y = 0 on x = L and y = W (the paper)")
    bottom: str = param("fixed", choices=("fixed", "sliding"),
                        help="fixed: u = 0; sliding: u_z = 0 only")
    bottom_temperature: str = param("core", choices=("core", "insulated"),
                                    help="core: ϑ = ϑ_core on the bottom; insulated: no flux")
    cooling: bool = param(True, help="Newton cooling on the free part of the top face")


@dataclass(frozen=True)
class Physics:
    """Which terms of the model a scene uses; defaults are the full model."""
    mechanics: bool = param(True, help="solve for the displacement u")
    temperature: bool = param(True, help="solve for the temperature ϑ")
    thermoelastic_heating: bool = param(True, help="thermoelastic heating H_e")
    duhamel_pullback: bool = param(True, help="Duhamel heat flux pulled back with C⁻¹")
    perfusion: bool = param(True, help="Pennes perfusion supply")
    metabolism: bool = param(True, help="metabolic heat supply")
    area_ratio: str = param("nanson", choices=("none", "nanson"),
                            help="area ratio of the cooling flux on the deformed top face")
    volumetric: str = param("standard", choices=("standard", "fbar", "mixed"),
                            help="standard: Ψ(F); fbar: Ψ(F̄), F̄ = (J̄/J)^(1/3) F with J̄ an "
                                 "average of J (cell mean on hexahedra, nodal average on "
                                 "tetrahedra); mixed: three-field Hu–Washizu energy with "
                                 "P2/Q2 displacement and P1/Q1 dilatation and pressure "
                                 "(Taylor–Hood); fbar and mixed against volumetric locking "
                                 "as ν → 0.5 (docs/stability.md)")
    lumped_capacity: bool = param(False,
                                  help="capacity term c_F ϑ̇ by the vertex rule (diagonal)")
    heat_quadrature: str = param("gauss", choices=("gauss", "vertex"),
                                 help="gauss: the heat equation's volume terms by Gauss "
                                      "quadrature; vertex: capacity, conduction, perfusion, "
                                      "metabolic heat and Newton cooling by the vertex rule, "
                                      "which gives an "
                                      "M-matrix (discrete maximum principle) on box-shaped "
                                      "hexahedra and orthoscheme tetrahedra")
    vertex_layers: tuple[str, ...] = param(
        (), help="layers whose heat-equation volume terms (capacity, conduction, perfusion, "
                 "metabolic heat) take the vertex rule while the others keep Gauss "
                 "quadrature (with `physics.heat_quadrature: gauss`); Newton cooling takes "
                 "it where the top layer is named.  The flat top layers are where Gauss "
                 "quadrature breaks the maximum principle (docs/stability.md)")
    heat_limiter: str = param("none", choices=("none", "low_order", "afc"),
                              help="low_order: artificial diffusion on every pair of heat "
                                   "rows the Newton matrix couples with a positive entry, "
                                   "which makes it an M-matrix (discrete maximum principle "
                                   "on any P1/Q1 mesh, linear); afc: that diffusion taken "
                                   "back by a flux limiter wherever no new extremum "
                                   "arises (nonlinear; skin_fenicsx/limiter.py, "
                                   "docs/stability.md)")
    damage_perfusion: str = param("none", choices=("none", "stasis", "smooth"),
                                  help="perfusion falls with the damage Ω (needs `damage`): "
                                       "stasis: ω_b = 0 where Ω ≥ 1; smooth: ω_b e^(−Ω)")


@dataclass(frozen=True)
class TimeSpec:
    """Time stepping: backward Euler or BDF2, with cutbacks; with ``tol_T``/``tol_u`` the
    step size follows a local error estimate (see skin_fenicsx/timescheme.py)."""
    t_end: float | None = param(None, unit="s", check=POSITIVE, resolves="`indenter.t_release`",
                                help="end time")
    dt_max: float = param(0.5, unit="s", check=POSITIVE, help="largest time step")
    dt_initial: float | None = param(None, unit="s", check=POSITIVE, resolves="`time.dt_max`",
                                     help="first time step")
    dt_min: float | None = param(None, unit="s", check=POSITIVE,
                                 resolves="1e-4 s; 1e-8 s with error control (the steps "
                                          "after a jump of the boundary data are that short)",
                                 help="smallest time step before the run stops")
    max_cutbacks: int = param(10, check=NON_NEGATIVE,
                              help="consecutive cutbacks before the run stops")
    growth: float = param(1.5, check=Check(lambda v: v >= 1.0, "must be >= 1"),
                          help="time step growth factor after an easy step")
    easy_newton: int = param(4, check=POSITIVE,
                             help="a step with at most this many Newton iterations is easy")
    predictor: bool = param(True, help="linear extrapolation of the state as Newton's "
                                       "initial guess")
    restart_at_jumps: bool = param(True, help="start the multistep history and the error "
                                              "control afresh at `indenter.t_press`, where "
                                              "the patch temperature jumps (BDF2 through "
                                              "the jump differentiates across it)")
    scheme: str = param("be", choices=("be", "bdf2"),
                        help="backward Euler (first order) or variable-step BDF2 (second "
                             "order; its first step is backward Euler)")
    tol_T: float | None = param(None, unit="K", check=POSITIVE,
                                resolves="none: no error control of ϑ",
                                help="absolute tolerance of the local time error of ϑ at "
                                     "every node; with tol_u, the steps follow the error")
    tol_u: float | None = param(None, unit="mm", check=POSITIVE,
                                resolves="none: no error control of u",
                                help="absolute tolerance of the local time error of u")
    tol_rel: float = param(0.0, check=NON_NEGATIVE,
                           help="relative part of the tolerances: times |ϑ − ϑ_core| and |u| "
                                "at each node")
    safety: float = param(0.9, check=Check(lambda v: 0 < v <= 1, "must lie in (0, 1]"),
                          help="safety factor of the step-size controller")


@dataclass(frozen=True)
class Damage:
    """Arrhenius thermal damage Ω = ∫ A exp(−E_a/(R ϑ)) dt (skin_fenicsx/damage.py)."""
    model: str = param("none", choices=("none", "henriques", "weaver_stoll", "takata",
                                        "custom"),
                       help="parameter set (none: no damage integral, no cost); custom: "
                            "`damage_A`, `damage_Ea` of each layer")
    threshold: float = temperature(44.0, "below this temperature the damage rate is zero")
    first_degree: float = param(0.53, check=POSITIVE,
                                help="Ω at the basal layer for a first-degree burn")
    second_degree: float = param(1.0, check=POSITIVE,
                                 help="Ω at the basal layer for a second-degree burn")
    third_degree: float = param(1.0e4, check=POSITIVE,
                                help="Ω at the dermis-fat interface for a third-degree burn")

    @property
    def on(self) -> bool:
        return self.model != "none"

    @property
    def levels(self) -> tuple[float, float, float]:
        """The Ω levels of the first, second and third degree."""
        return (self.first_degree, self.second_degree, self.third_degree)


#: Parameters of forward sensitivities (``sensitivity.parameters``): per layer
#: ``<layer>.<key>``, and these global ones.
SENSITIVITY_LAYER_KEYS = ("E", "nu", "k0", "c", "rho", "alpha", "omega_b", "q_met")
SENSITIVITY_GLOBAL = ("surface.h", "surface.T_ext", "blood.T_art", "indenter.T_press",
                      "indenter.depth")


@dataclass(frozen=True)
class Sensitivity:
    """Forward sensitivities of the probe temperatures and the punch force
    (skin_fenicsx/sensitivity.py); none unless parameters are named."""
    parameters: tuple[str, ...] = param(
        (), help="`<layer>.<key>` (key one of E, nu, k0, c, rho, alpha, omega_b, q_met), "
                 "surface.h, surface.T_ext, blood.T_art, indenter.T_press, indenter.depth, "
                 "and with `damage.model` damage.A, damage.Ea (A, E_a of every range "
                 "scaled together); `all`: every one of them")

    @property
    def on(self) -> bool:
        return bool(self.parameters)


#: Above this many dofs `solver.blocks: auto` takes geometric multigrid (docs/scaling.md).
MG_CROSSOVER_DOFS = 50000
#: `solver.linear: auto` for heat-only scenes with error control (`time.tol_T`): MUMPS up to
#: this many estimated dofs, GMRES on hypre AMG (fieldsplit, `solver.blocks: amg`) above.
#: With error control AMG took 0.77 / 0.61 / 0.44 of MUMPS's time at 1,500 / 10,469 / 78,033
#: dofs; at a fixed step MUMPS's kept factors were faster at every size up to 602,000 dofs
#: (docs/heat_stacks.md).  Below this size the saving is under a second a run, and the
#: answer does not depend on a Krylov tolerance.
HEAT_AMG_CROSSOVER_DOFS = 10000
#: Heat-only scenes take `solver.ksp_rtol` = this share of `solver.rtol` unless it is
#: given.  Their problem is linear in ϑ, so Newton converges in one step when the linear
#: solve (GMRES on AMG, or on kept LU factors after the step changed) meets its
#: tolerance; at the general 1e-6 most steps took two.  GMRES on AMG, 78,033 dofs,
#: 2 ranks, one back-to-back pair of runs of 5 s: 18.5 s against 27.0 s at a fixed step,
#: 65.9 s against 77.9 s with BDF2 at tol_T 0.02 K (Newton iterations 10 / 20, 106 / 212).
HEAT_KSP_SHARE = 0.01

_MUMPS_ORDERINGS = ("auto", "amd", "scotch", "pord", "metis", "ptscotch", "parmetis")


@dataclass(frozen=True)
class SolverSpec:
    """Newton and linear solver settings (stacks: see skin_fenicsx/linsolve.py)."""
    linear: str = param("auto", choices=("auto", "mumps", "fieldsplit"),
                        resolves="fieldsplit for coupled u-ϑ scenes (mechanics and "
                                 "temperature, volumetric standard, mumps_blr 0, no "
                                 "lag_jacobian) and for heat-only scenes with time.tol_T "
                                 f"of more than {HEAT_AMG_CROSSOVER_DOFS} estimated dofs "
                                 "(docs/heat_stacks.md), mumps otherwise; a record built in "
                                 "code without a scene takes mumps",
                        help="linear solver stack (docs/performance.md)")
    quadrature_degree: int = param(2, check=Check(lambda v: 1 <= v <= 8, "must lie in 1..8"),
                                   help="quadrature degree of the forms (4 when not given "
                                        "with physics.volumetric: mixed or mesh.degree: 2, "
                                        "whose Q2/P2 fields need at least 4)")
    rtol: float = param(1e-8, check=POSITIVE,
                        help="Newton: per field, relative to the first residual")
    atol_u: float = param(1e-8, unit="N", check=POSITIVE,
                          help="Newton: absolute tolerance of the displacement residual")
    atol_T: float = param(1e-11, unit="N mm/s", check=POSITIVE,
                          help="Newton: absolute tolerance of the temperature residual")
    max_it: int = param(15, check=POSITIVE, help="Newton iterations before a cutback")
    linesearch: str = param("basic", choices=("basic", "bt", "l2", "cp"),
                            help="PETSc SNES line search")
    domain_fraction: float = param(0.1, check=Check(lambda v: 0.0 <= v < 1.0,
                                                    "must lie in [0, 1)"),
                                   help="Newton steps are halved until every quadrature "
                                        "point keeps J above this fraction of the current "
                                        "iterate's smallest J (so J > 0 always); 0: no check")
    ksp_rtol: float = param(1e-6, check=POSITIVE,
                            help="Krylov stacks: relative tolerance of the true residual "
                                 f"({HEAT_KSP_SHARE:g} × solver.rtol when not given in "
                                 "heat-only scenes: their problem is linear, and one "
                                 "Newton step then suffices)")
    monitor: bool = param(False, help="print the Newton and linear iterations")
    reuse: bool = param(True, help="keep LU factors / AMG set-up across Newton iterations "
                                   "and steps")
    refresh: str = param("cost", choices=("cost", "its"),
                         help="when to rebuild the kept preconditioner: cost (a solve took "
                              "longer than the mean cost per solve since the last rebuild, "
                              "that rebuild included) or its (more than refresh_its "
                              "iterations)")
    blocks: str = param("auto", choices=("auto", "amg", "direct", "mg"),
                        resolves="mg for coupled fieldsplit scenes on a tensor-product mesh "
                                 f"of more than {MG_CROSSOVER_DOFS} dofs, amg for the heat-only "
                                 "scenes that `linear: auto` puts on fieldsplit, direct "
                                 "otherwise",
                        help="fieldsplit stack: direct (MUMPS on each block, ϑ first), mg "
                             "(geometric multigrid on u over the nested mesh levels, "
                             "BoomerAMG on ϑ; docs/scaling.md) or amg (GAMG on u, "
                             "BoomerAMG on ϑ)")
    refresh_its: int = param(10, check=POSITIVE,
                             help="with refresh: its, rebuild after a solve needing more")
    lag_jacobian: bool = param(False, help="with reuse: keep the Jacobian too "
                                           "(modified Newton)")
    lag_rate: float = param(0.5, check=Check(lambda v: 0 < v < 1, "must lie in (0, 1)"),
                            help="modified Newton: refresh when a residual falls by less "
                                 "than this factor")
    ew: bool = param(False, help="Eisenstat-Walker forcing terms (Krylov stacks only)")
    ksp_max_it: int = param(200, check=POSITIVE, help="Krylov iterations per solve")
    mumps_ordering: str = param("auto", choices=_MUMPS_ORDERINGS,
                                help="MUMPS fill-reducing ordering")
    mumps_blr: float = param(0.0, check=Check(lambda v: 0 <= v < 1, "must lie in [0, 1)"),
                             help="> 0: block low-rank MUMPS factors at this accuracy "
                                  "(with reuse)")
    mumps_ooc: bool = param(False, help="MUMPS keeps its factors on disk (out of core) in "
                                        "$MUMPS_OOC_TMPDIR, else the system's temporary "
                                        "directory: less memory than in core, and "
                                        "each triangular solve reads the factors back "
                                        "(docs/direct_cost.md)")

    def __post_init__(self):
        if self.linear == "auto":  # no scene to choose by: see the resolves text above
            object.__setattr__(self, "linear", "mumps")
        if self.blocks == "auto":
            object.__setattr__(self, "blocks", "direct")


@dataclass(frozen=True)
class OutputSpec:
    """What a run writes besides probes.csv and summary.json."""
    fields_at: tuple[float, ...] | None = param(
        None, unit="s", resolves="[`indenter.t_press`, `time.t_end`]",
        help="times of the XDMF snapshots, within [0, `time.t_end`]")
    xdmf_every: int = param(0, check=NON_NEGATIVE, help="also a snapshot every N steps "
                                                        "(0: never)")
    probe_depths: tuple[float, ...] | None = param(
        None, unit="mm", resolves="none: the centre of each layer",
        help="depths below the top of the probes on the line A-B, within the block")
    checkpoint_every: int = param(10, check=NON_NEGATIVE,
                                  help="a checkpoint every N steps (0: never)")


@dataclass(frozen=True)
class Config:
    """One scene: the top-level keys and one record per section."""
    name: str = param(resolves="the config file's name without `.yaml` (`scene` for a dict)",
                      help="scene name")
    layers: tuple[Layer, ...] = param(resolves="the paper's four layers",
                                      help="tissue layers, top to bottom")
    blood: Blood = param(help="arterial blood")
    surface: Surface = param(help="the free top face")
    mesh: MeshSpec = param(help="the block and its mesh")
    indenter: Indenter = param(help="the indenter and its two stages")
    physics: Physics = param(help="the terms of the model")
    time: TimeSpec = param(help="time stepping")
    solver: SolverSpec = param(help="Newton and linear solvers")
    output: OutputSpec = param(help="snapshots, probes and checkpoints")
    boundary: Boundary = param(Boundary(), help="boundary conditions")
    damage: Damage = param(Damage(), help="thermal damage (off unless `damage.model` is set)")
    sensitivity: Sensitivity = param(Sensitivity(), help="forward sensitivities (off unless "
                                                         "parameters are named)")
    T_core: float = temperature(37.0, "core temperature = reference temperature ϑ0")
    T_initial: float | None = temperature(None, "initial temperature", resolves="`T_core`")
    source: str = _internal(default="<dict>")
    raw: Mapping[str, Any] = _internal(default_factory=dict, compare=False, repr=False)
    #: the ``--set`` overrides applied to the file, as given (see overrides.py)
    overrides: tuple[str, ...] = _internal(default=())

    @property
    def thickness(self) -> float:
        """Block thickness: the sum of the layer thicknesses, in mm."""
        return sum(layer.thickness for layer in self.layers)

    @property
    def probe_depths(self) -> tuple[float, ...]:
        """Reference depths (mm below the top) of the line A-B probes."""
        if self.output.probe_depths is not None:
            return self.output.probe_depths
        out, top = [], 0.0
        for layer in self.layers:
            out.append(top + 0.5 * layer.thickness)
            top += layer.thickness
        return tuple(out)

    def with_changes(self, **sections) -> "Config":
        """A copy with whole sections or top-level values replaced.

        Parameters
        ----------
        **sections
            Field names of :class:`Config` and their new values.

        Returns
        -------
        Config
            The changed copy (not validated again).
        """
        return replace(self, **sections)


# ------------------------------------------------------------------ key metadata
_FLOATS = "floats"  # the kind of a list of numbers
_STRINGS = "strings"  # the kind of a list of names
_NONE = type(None)


@lru_cache(maxsize=None)
def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def config_keys(cls) -> list[Field]:
    """The fields of a record that are config keys, in declaration order.

    Parameters
    ----------
    cls
        A record class of this module (:class:`Config`, :class:`Layer`, a section).

    Returns
    -------
    list of dataclasses.Field
        Its fields, without the internal ones (``source``, ``raw``).
    """
    return [f for f in fields(cls) if not f.metadata.get("internal")]


def key_kind(cls, name: str) -> Any:
    """How a key's value is read.

    Parameters
    ----------
    cls
        The record class.
    name
        The field name.

    Returns
    -------
    type or str
        ``float``, ``int``, ``bool``, ``str`` or a record class (the field's type
        without ``None``); ``"floats"`` for a tuple of numbers, ``"strings"`` for a
        tuple of names, ``tuple`` for layers.
    """
    hint = _hints(cls)[name]
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        hint = next(a for a in typing.get_args(hint) if a is not _NONE)
    if typing.get_origin(hint) is tuple:
        first = typing.get_args(hint)[0]
        return _FLOATS if first is float else (_STRINGS if first is str else tuple)
    return hint


def _defaults(cls) -> dict[str, Any]:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


# ------------------------------------------------------------------------- reading
def _fail(source: str, key: str, value: Any, why: str):
    raise ConfigError(f"{source}: {key} = {value!r}: {why}")


class _Reader:
    """One mapping of the YAML tree, naming file and key path in every error."""

    def __init__(self, source: str, path: str, data: Any):
        self.source, self.path = source, path
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            self.fail(path, data, "expected a mapping")
        self.data = dict(data)

    def fail(self, key: str, value: Any, why: str):
        _fail(self.source, key, value, why)

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def finish(self, known):
        """Refuse the keys not in ``known``, suggesting the closest known one."""
        for k in self.data:
            if k not in known:
                hint = difflib.get_close_matches(str(k), sorted(known), n=1)
                extra = f"; did you mean '{hint[0]}'?" if hint else \
                    f"; known keys: {', '.join(sorted(known))}"
                self.fail(self.key(str(k)), self.data[k], "unknown key" + extra)


def _as_float(r: _Reader, key: str, value: Any) -> float:
    if isinstance(value, str):  # YAML 1.1 reads 1e-6 (no dot) as a string
        try:
            value = float(value)
        except ValueError:
            r.fail(key, value, "expected a number")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        r.fail(key, value, "expected a number")
    value = float(value)
    if not math.isfinite(value):
        r.fail(key, value, "expected a finite number")
    return value


def _as_int(r: _Reader, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        r.fail(key, value, "expected an integer")
    return value


def _as_bool(r: _Reader, key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        r.fail(key, value, "expected true or false")
    return value


def _as_str(r: _Reader, key: str, value: Any) -> str:
    if not isinstance(value, str):
        r.fail(key, value, "expected a string")
    return value


def _as_floats(r: _Reader, key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)):
        r.fail(key, value, "expected a list of numbers")
    return tuple(_as_float(r, f"{key}[{i}]", v) for i, v in enumerate(value))


def _as_strings(r: _Reader, key: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)):
        r.fail(key, value, "expected a list of names")
    return tuple(_as_str(r, f"{key}[{i}]", v) for i, v in enumerate(value))


_COERCE = {float: _as_float, int: _as_int, bool: _as_bool, str: _as_str, _FLOATS: _as_floats,
           _STRINGS: _as_strings}


def _check(r: _Reader, key: str, value: Any, meta: Mapping[str, Any]):
    """Refuse a given value that its field's metadata does not allow."""
    if meta["unit"] == CELSIUS and value <= -KELVIN:
        r.fail(key, value, "temperature in °C is at or below absolute zero (-273.15)")
    if meta["choices"] and value not in meta["choices"]:
        r.fail(key, value, "must be one of " + ", ".join(map(str, meta["choices"])))
    if meta["check"] is not None and not meta["check"].test(value):
        r.fail(key, value, meta["check"].why)


def _read_value(r: _Reader, cls, f: Field, default: Any) -> Any:
    """Key ``f`` of mapping ``r``: coerced, checked, °C -> K; ``default`` if absent."""
    if f.name not in r.data:
        if default is MISSING:
            r.fail(r.key(f.name), None, "required key is missing")
        return default
    key = r.key(f.name)
    value = _COERCE[key_kind(cls, f.name)](r, key, r.data[f.name])
    _check(r, key, value, f.metadata)
    return value + KELVIN if f.metadata["unit"] == CELSIUS else value


def _read_record(r: _Reader, cls, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """Every key of record ``cls`` from mapping ``r`` (absent: ``defaults``)."""
    keys = config_keys(cls)
    values = {f.name: _read_value(r, cls, f, defaults.get(f.name, MISSING)) for f in keys}
    r.finish({f.name for f in keys})
    return values


def _read_layer(r: _Reader, names: set[str]) -> Layer:
    name = _read_value(r, Layer, fields(Layer)[0], MISSING)
    if name in names:
        r.fail(r.key("name"), name, "duplicate layer name")
    names.add(name)
    defaults = dict(_defaults(Layer), **PAPER_LAYERS.get(name, {}), name=name,
                    cells=PAPER_CELLS.get(name, OTHER_LAYER_CELLS))
    extra = {}
    if _read_value(r, Layer, _MATERIAL, DEFAULT_MATERIAL) != DEFAULT_MATERIAL:
        # keys of another law: checked by that law where the scene is built
        keys = {f.name for f in config_keys(Layer)}
        extra = {k: r.data.pop(k) for k in list(r.data) if k not in keys}
    return Layer(**_read_record(r, Layer, defaults), material_keys=extra)


_MATERIAL = next(f for f in fields(Layer) if f.name == "material")


def _read_layers(source: str, data: Any) -> tuple[Layer, ...]:
    if data is None:
        data = [dict(name=n) for n in PAPER_LAYERS]
    if not isinstance(data, list) or not data:
        raise ConfigError(f"{source}: layers = {data!r}: expected a non-empty list of layers")
    names: set[str] = set()
    return tuple(_read_layer(_Reader(source, f"layers[{i}]", item), names)
                 for i, item in enumerate(data))


def _is_value(f: Field) -> bool:
    """Whether a field of :class:`Config` is a top-level value (not layers, not a section)."""
    return f.name != "layers" and not is_dataclass(key_kind(Config, f.name))


def _read_tree(top: _Reader) -> SimpleNamespace:
    """The top-level values, then the layers and one namespace per section."""
    tree = SimpleNamespace()
    for f in sorted(config_keys(Config), key=lambda f: not _is_value(f)):
        kind = key_kind(Config, f.name)
        if f.name == "layers":
            value = _read_layers(top.source, top.data.get(f.name))
        elif is_dataclass(kind):
            section = _Reader(top.source, f.name, top.data.get(f.name))
            value = SimpleNamespace(**_read_record(section, kind, _defaults(kind)))
        else:
            value = _read_value(top, Config, f, None if f.default is MISSING else f.default)
        setattr(tree, f.name, value)
    top.finish(set(vars(tree)))
    return tree


# ------------------------------------------------------------------ cross-field rules
def _rule_fail(c: SimpleNamespace, key: str, value: Any, why: str):
    _fail(c.source, key, value, why)


def _top_defaults(c: SimpleNamespace):
    """`name` defaults to the config file's name without .yaml ('scene' for a dict);
    `T_initial` to `T_core`."""
    if c.name is None:
        c.name = Path(c.source).stem if c.source != "<dict>" else "scene"
    if c.T_initial is None:
        c.T_initial = c.T_core


def _mesh_file(c: SimpleNamespace):
    """`mesh.file` must exist; a relative path is taken relative to the config file."""
    if c.mesh.file is None:
        return
    path = Path(c.mesh.file)
    if not path.is_absolute() and c.source != "<dict>":
        path = Path(c.source).parent / path
    if not path.is_file():
        _rule_fail(c, "mesh.file", c.mesh.file, f"mesh file does not exist ({path})")
    c.mesh.file = str(path)


def _mesh_grading(c: SimpleNamespace):
    """`mesh.patch_progression` other than 1 and `mesh.outer_max_cell` need the box grid:
    hexahedra or Kuhn tetrahedra (the extruded tetrahedral mesh is sized by a distance
    field and has no graded lines); `mesh.outer_max_cell` must not be below the uniform
    outer spacing (`mesh.length` − `indenter.half_width`) / `mesh.outer_cells`."""
    m = c.mesh
    box = m.cell_type == "hexahedron" or m.tetrahedra == "kuhn"
    for key, value, off in (("patch_progression", m.patch_progression, 1.0),
                            ("outer_max_cell", m.outer_max_cell, None)):
        if value != off and not box:
            _rule_fail(c, f"mesh.{key}", value, "graded lines need mesh.cell_type: "
                       "hexahedron or mesh.tetrahedra: kuhn")
    if m.outer_max_cell is not None:
        extent = max(m.length, m.width) - c.indenter.half_width
        if m.outer_max_cell * m.outer_cells < extent * (1 - 1e-9):
            _rule_fail(c, "mesh.outer_max_cell", m.outer_max_cell,
                       f"{m.outer_cells} outer cells of at most {m.outer_max_cell:g} mm do not "
                       f"span the {extent:g} mm from the patch edge to the lateral face")


def _indenter(c: SimpleNamespace):
    """`indenter.t_release` > `indenter.t_press`; the patch fits in the quarter block;
    `indenter.release: lift` without mechanics; with mechanics and a loaded top,
    `indenter.depth` < the block thickness (the sum of the layer thicknesses)."""
    ind, mesh = c.indenter, c.mesh
    if ind.t_release <= ind.t_press:
        _rule_fail(c, "indenter.t_release", ind.t_release,
                   f"stage II must end after stage I (t_press = {ind.t_press})")
    if ind.half_width >= min(mesh.length, mesh.width):
        _rule_fail(c, "indenter.half_width", ind.half_width,
                   f"patch does not fit in the {mesh.length} x {mesh.width} mm quarter block")
    thickness = sum(layer.thickness for layer in c.layers)
    if ind.release == "lift" and c.physics.mechanics:
        _rule_fail(c, "indenter.release", ind.release, "lifting the contact needs "
                   "physics.mechanics: false (the indenter's u_z acts in stage II)")
    if c.physics.mechanics and c.boundary.top != "none" and ind.depth >= thickness:
        _rule_fail(c, "indenter.depth", ind.depth,
                   f"must be less than the block thickness ({thickness:g} mm, the sum of "
                   "the layer thicknesses)")


def _physics(c: SimpleNamespace):
    """At least one of `physics.mechanics` and `physics.temperature`; `physics.volumetric:
    fbar` or `mixed` needs mechanics; `physics.lumped_capacity` needs temperature;
    `physics.vertex_layers` names layers of the scene, needs temperature and is not given
    with `physics.heat_quadrature: vertex`; `physics.heat_limiter` needs temperature."""
    p = c.physics
    if not (p.mechanics or p.temperature):
        _rule_fail(c, "physics", dict(c.raw.get("physics") or {}),
                   "at least one of mechanics and temperature must be on")
    if p.volumetric in ("fbar", "mixed") and not p.mechanics:
        _rule_fail(c, "physics.volumetric", p.volumetric,
                   f"{p.volumetric} needs physics.mechanics: true")
    if p.lumped_capacity and not p.temperature:
        _rule_fail(c, "physics.lumped_capacity", True, "needs physics.temperature: true")
    names = [layer.name for layer in c.layers]
    for i, name in enumerate(p.vertex_layers):
        if name not in names:
            _rule_fail(c, f"physics.vertex_layers[{i}]", name,
                       "not a layer of this scene (" + ", ".join(names) + ")")
    if p.vertex_layers and p.heat_quadrature == "vertex":
        _rule_fail(c, "physics.vertex_layers", list(p.vertex_layers), "physics.heat_quadrature: "
                   "vertex already takes the vertex rule in every layer")
    if p.vertex_layers and not p.temperature:
        _rule_fail(c, "physics.vertex_layers", list(p.vertex_layers),
                   "needs physics.temperature: true")
    if p.heat_limiter != "none" and not p.temperature:
        _rule_fail(c, "physics.heat_limiter", p.heat_limiter, "needs physics.temperature: true")


def _degree(c: SimpleNamespace):
    """Q2/P2 fields (`physics.volumetric: mixed`, `mesh.degree: 2`) take
    `solver.quadrature_degree` 4 unless given, and refuse less; `mesh.degree: 2` needs
    volumetric standard, Gauss heat quadrature, consistent capacity and no heat limiter,
    and not the multigrid blocks."""
    p, degree = c.physics, c.mesh.degree
    if degree == 2:
        for key, value, ok, why in (
                ("physics.volumetric", p.volumetric, p.volumetric == "standard",
                 "mesh.degree: 2 is built for the standard formulation (F-bar's J̄ and the "
                 "mixed option's Θ, p have their own elements)"),
                ("physics.heat_quadrature", p.heat_quadrature, p.heat_quadrature == "gauss",
                 "the vertex rule needs P1/Q1 temperature (mesh.degree: 1)"),
                ("physics.vertex_layers", list(p.vertex_layers), not p.vertex_layers,
                 "the vertex rule needs P1/Q1 temperature (mesh.degree: 1)"),
                ("physics.lumped_capacity", p.lumped_capacity, not p.lumped_capacity,
                 "vertex lumping of P2/Q2 gives zero or negative masses; use mesh.degree: 1"),
                ("physics.heat_limiter", p.heat_limiter, p.heat_limiter == "none",
                 "the flux correction bounds nodal values, which bound a P1/Q1 field only; "
                 "use mesh.degree: 1"),
                ("solver.blocks", c.solver.blocks, c.solver.blocks != "mg",
                 "multigrid reads its levels off the lattice of P1/Q1 nodes; use direct")):
            if not ok:
                _rule_fail(c, key, value, why)
    if p.volumetric == "mixed" or degree == 2:
        what = "physics.volumetric: mixed" if degree == 1 else "mesh.degree: 2"
        given = (c.raw.get("solver") or {}).get("quadrature_degree")
        if given is None:
            c.solver.quadrature_degree = 4
        elif c.solver.quadrature_degree < 4:
            _rule_fail(c, "solver.quadrature_degree", given, f"{what} has a Q2/P2 field, "
                       "which needs degree 4 or more (2 leaves hourglass modes on "
                       "hexahedra)")


def _time(c: SimpleNamespace):
    """`time.t_end` defaults to `indenter.t_release`, `time.dt_initial` to `time.dt_max`,
    `time.dt_min` to 1e-4 s (1e-8 s with error control); `time.dt_min` <= `time.dt_max`;
    BDF2 not with F-bar; `time.tol_rel` needs an absolute tolerance."""
    t = c.time
    if t.t_end is None:
        t.t_end = c.indenter.t_release
    if t.dt_initial is None:
        t.dt_initial = t.dt_max
    if t.dt_min is None:
        t.dt_min = 1e-8 if (t.tol_T is not None or t.tol_u is not None) else 1e-4
    if t.dt_min > t.dt_max:
        _rule_fail(c, "time.dt_min", t.dt_min, f"exceeds time.dt_max = {t.dt_max}")
    if t.scheme == "bdf2" and c.physics.volumetric == "fbar":
        _rule_fail(c, "time.scheme", t.scheme, "BDF2 is not available with physics.volumetric:"
                   " fbar (J̄ keeps no history)")
    if t.tol_rel > 0 and t.tol_T is None and t.tol_u is None:
        _rule_fail(c, "time.tol_rel", t.tol_rel, "needs time.tol_T or time.tol_u")


def _solver_stack(c: SimpleNamespace):
    """`solver.linear: auto` becomes fieldsplit for coupled u-ϑ scenes (mechanics and
    temperature on, volumetric standard, mumps_blr 0, no lag_jacobian) and for heat-only
    scenes with error control in ϑ above `HEAT_AMG_CROSSOVER_DOFS` (with AMG), mumps
    otherwise; `solver.blocks: auto` becomes mg for coupled box-grid scenes above
    `MG_CROSSOVER_DOFS`, amg for those heat-only ones, direct otherwise.  Heat-only
    scenes take `solver.ksp_rtol` = `HEAT_KSP_SHARE` × `solver.rtol` unless it is given."""
    s, p = c.solver, c.physics
    plain = s.mumps_blr == 0 and not s.lag_jacobian
    big_heat = p.temperature and not p.mechanics and c.time.tol_T is not None \
        and c.mesh.file is None and _estimated_dofs(c) > HEAT_AMG_CROSSOVER_DOFS
    if s.linear == "auto":
        two_fields = p.mechanics and p.temperature and p.volumetric == "standard"
        s.linear = "fieldsplit" if (two_fields or big_heat) and plain else "mumps"
    if s.blocks == "auto":
        big = _estimated_dofs(c) > MG_CROSSOVER_DOFS
        s.blocks = "mg" if s.linear == "fieldsplit" and _lattice_mesh(c) and big \
            and p.mechanics and c.mesh.degree == 1 else \
            "amg" if s.linear == "fieldsplit" and big_heat else "direct"
    if p.temperature and not p.mechanics and "ksp_rtol" not in (c.raw.get("solver") or {}):
        s.ksp_rtol = min(s.ksp_rtol, HEAT_KSP_SHARE * s.rtol)


def _lattice_mesh(c: SimpleNamespace) -> bool:
    """Whether the mesh is the gmsh box grid, whose nodes form a tensor-product lattice."""
    m = c.mesh
    return m.file is None and (m.cell_type == "hexahedron" or m.tetrahedra == "kuhn")


def _estimated_dofs(c) -> int:
    """Dofs of a box-grid scene (a :class:`Config` or the tree of the rules), estimated
    from the lattice of its nodes (the y edge taken as the x edge): fields of degree d have
    a node at every 1/d of a cell; u (3 per node, of degree 2 with the mixed option), ϑ,
    the Θ and p of the mixed option (degree 1) and the J̄ of F-bar (one per hexahedron, a
    node field on tetrahedra).  Exact for hexahedra and Kuhn tetrahedra; for extruded
    tetrahedra (an unstructured top) an estimate of the same node density."""
    m, f, ph = c.mesh, 2 ** c.mesh.refine, c.physics
    plane = (m.patch_cells + m.outer_cells) * f
    depth = sum(layer.cells for layer in c.layers) * f

    def nodes(d: int) -> int:
        return (plane * d + 1) ** 2 * (depth * d + 1)

    mixed = ph.mechanics and ph.volumetric == "mixed"
    out = 3 * nodes(2 if mixed else m.degree) if ph.mechanics else 0
    out += nodes(m.degree) if ph.temperature else 0
    if mixed:
        out += 2 * nodes(1)
    elif ph.mechanics and ph.volumetric == "fbar":
        out += plane * plane * depth if m.cell_type == "hexahedron" else nodes(1)
    return out


def _solver_compatible(c: SimpleNamespace):
    """`solver.mumps_blr` > 0 needs reuse; F-bar, mixed and `solver.mumps_ooc` need the
    mumps stack; `solver.lag_jacobian` needs mumps with reuse and neither ew nor
    mumps_blr; `solver.ew` needs a Krylov stack."""
    s = c.solver
    if s.mumps_blr > 0 and not s.reuse:
        _rule_fail(c, "solver.mumps_blr", s.mumps_blr, "approximate (BLR) factors need "
                   "solver.reuse: true, whose GMRES corrects them")
    if c.physics.volumetric != "standard" and s.linear != "mumps":
        _rule_fail(c, "solver.linear", s.linear, f"physics.volumetric: {c.physics.volumetric} "
                   "needs the 'mumps' stack (the fieldsplit stack knows only the u and ϑ "
                   "blocks)")
    if s.blocks == "mg" and not _lattice_mesh(c):
        _rule_fail(c, "solver.blocks", s.blocks, "multigrid needs the gmsh box grid "
                   "(mesh.cell_type: hexahedron, or tetrahedron with mesh.tetrahedra: kuhn, "
                   "and no mesh.file): its levels are read off the lattice of nodes")
    if s.blocks == "mg" and s.linear != "fieldsplit":
        _rule_fail(c, "solver.blocks", s.blocks, "multigrid is a block of the fieldsplit "
                   "stack: set solver.linear: fieldsplit")
    if s.mumps_ooc and s.linear != "mumps":
        _rule_fail(c, "solver.mumps_ooc", s.mumps_ooc, "out-of-core factors are those of "
                   "the coupled MUMPS stack: set solver.linear: mumps")
    if s.lag_jacobian and not (s.reuse and s.linear == "mumps"):
        _rule_fail(c, "solver.lag_jacobian", s.lag_jacobian,
                   "modified Newton needs solver.linear: mumps with solver.reuse: true")
    if s.lag_jacobian and (s.ew or s.mumps_blr > 0):
        _rule_fail(c, "solver.lag_jacobian", s.lag_jacobian,
                   "modified Newton solves exactly with the kept factors: no ew, no mumps_blr")
    if s.ew and s.linear == "mumps" and not s.reuse:
        _rule_fail(c, "solver.ew", s.ew, "Eisenstat-Walker needs a Krylov stack "
                   "(solver.linear: fieldsplit, or mumps with solver.reuse: true)")


def _output(c: SimpleNamespace):
    """`output.probe_depths` within [0, block thickness]; given `output.fields_at` within
    [0, `time.t_end`], default [`indenter.t_press`, `time.t_end`]."""
    o, t_end = c.output, c.time.t_end
    total = sum(layer.thickness for layer in c.layers)
    if o.probe_depths is not None and any(not 0 <= z <= total for z in o.probe_depths):
        _rule_fail(c, "output.probe_depths", list(o.probe_depths),
                   f"depths must lie in [0, {total}] mm")
    if o.fields_at is None:
        o.fields_at = (c.indenter.t_press, t_end)
    elif any(not 0 <= t <= t_end for t in o.fields_at):
        _rule_fail(c, "output.fields_at", list(o.fields_at),
                   f"snapshot times must lie in [0, {t_end:g}] s (time.t_end)")


def _damage(c: SimpleNamespace):
    """`damage` needs `physics.temperature`; `damage.model: custom` needs `damage_A` and
    `damage_Ea` in every layer; `physics.damage_perfusion` needs `damage` and
    `physics.perfusion`; the degree levels increase."""
    d, p = c.damage, c.physics
    if d.model != "none" and not p.temperature:
        _rule_fail(c, "damage.model", d.model, "needs physics.temperature: true")
    if d.model == "custom":
        for i, layer in enumerate(c.layers):
            for key in ("damage_A", "damage_Ea"):
                if getattr(layer, key) is None:
                    _rule_fail(c, f"layers[{i}].{key}", None,
                               "required with damage.model: custom")
    if not d.first_degree <= d.second_degree <= d.third_degree:
        _rule_fail(c, "damage.second_degree", d.second_degree,
                   f"the levels must not decrease (first {d.first_degree:g}, second "
                   f"{d.second_degree:g}, third {d.third_degree:g})")
    if p.damage_perfusion != "none":
        if d.model == "none":
            _rule_fail(c, "physics.damage_perfusion", p.damage_perfusion,
                       "needs a damage model (damage.model)")
        if not p.perfusion:
            _rule_fail(c, "physics.damage_perfusion", p.damage_perfusion,
                       "needs physics.perfusion: true")


def sensitivity_names(layers, damage: bool = False) -> list[str]:
    """Every valid name of ``sensitivity.parameters`` for these layers (and, with a damage
    model, damage.A and damage.Ea)."""
    return [f"{layer.name}.{k}" for layer in layers for k in SENSITIVITY_LAYER_KEYS] \
        + list(SENSITIVITY_GLOBAL) + (["damage.A", "damage.Ea"] if damage else [])


def _sensitivity(c: SimpleNamespace):
    """`sensitivity.parameters`: valid names (`all` expands to every one), no repeats;
    not with the damage feedback (Ω's own sensitivity is not carried) nor the heat limiter."""
    names = c.sensitivity.parameters
    if not names:
        return
    valid = sensitivity_names(c.layers, c.damage.model != "none")
    if "all" in names:
        names = tuple(valid)
    for i, n in enumerate(names):
        if n not in valid:
            _rule_fail(c, f"sensitivity.parameters[{i}]", n,
                       "unknown parameter; valid: " + ", ".join(valid) + ", all")
    if len(set(names)) != len(names):
        _rule_fail(c, "sensitivity.parameters", list(names), "a parameter is named twice")
    if c.physics.damage_perfusion != "none":
        _rule_fail(c, "sensitivity.parameters", list(names),
                   "not with physics.damage_perfusion (the sensitivity of Ω is not carried)")
    if c.physics.heat_limiter != "none":
        _rule_fail(c, "sensitivity.parameters", list(names),
                   "not with physics.heat_limiter (the tangent equations differentiate the "
                   "unlimited scheme)")
    c.sensitivity.parameters = names


#: The rules between keys, applied in this order after every key has been read: they
#: resolve the sentinel defaults and check what no single key can.
RULES: tuple[Callable[[SimpleNamespace], None], ...] = (
    _top_defaults, _mesh_file, _mesh_grading, _indenter, _physics, _time, _solver_stack, _degree,
    _solver_compatible, _output, _damage, _sensitivity)


def _build(c: SimpleNamespace) -> Config:
    values = {f.name: getattr(c, f.name) for f in fields(Config) if hasattr(c, f.name)}
    for name, value in values.items():
        if isinstance(value, SimpleNamespace):
            values[name] = key_kind(Config, name)(**vars(value))
    return Config(**values)


def config_from_dict(data: Any, source: str = "<dict>") -> Config:
    """Validate a parsed YAML tree and build the :class:`Config`.

    Parameters
    ----------
    data
        The parsed YAML: a mapping of top-level keys and sections (``None``: all defaults).
    source
        The file it came from, named in every error; relative ``mesh.file`` paths are
        taken relative to it, and it is the default ``name``.

    Returns
    -------
    Config
        The validated scene, temperatures in kelvin, every default resolved.

    Raises
    ------
    ConfigError
        On the first unknown key or invalid value.
    """
    tree = _read_tree(_Reader(source, "", data))
    tree.source, tree.raw = source, dict(data or {})
    for rule in RULES:
        rule(tree)
    return _build(tree)


def _refuse_duplicate_keys(path: Path, node, where: str = "") -> None:
    """Raise :class:`ConfigError` for a key given twice in one mapping of the composed YAML
    ``node`` (at any depth), naming the key path and both lines."""
    if isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _refuse_duplicate_keys(path, item, f"{where}[{i}]")
    if not isinstance(node, yaml.MappingNode):
        return
    seen: dict = {}
    for key, value in node.value:
        name = key.value if isinstance(key, yaml.ScalarNode) else str(key.value)
        sub = f"{where}.{name}" if where else name
        line = key.start_mark.line + 1
        if (key.tag, name) in seen:
            raise ConfigError(f"{path}: {sub} is given twice, at line {seen[key.tag, name]} "
                              f"and at line {line}; give each key once")
        seen[key.tag, name] = line
        _refuse_duplicate_keys(path, value, sub)


def load_yaml(path: str | Path) -> dict:
    """The parsed YAML tree of a scene file.

    Parameters
    ----------
    path
        The YAML file.

    Returns
    -------
    dict
        Its top-level mapping.

    Raises
    ------
    ConfigError
        If the file is missing, unreadable, malformed or not a mapping, or gives a key
        twice in one mapping (at any depth: the error names the key path and both lines).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file does not exist")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from None
    try:
        _refuse_duplicate_keys(path, yaml.compose(text, Loader=yaml.SafeLoader))
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{path}: malformed YAML{where}: "
                          f"{getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: top level = {data!r}: expected a mapping of sections")
    return dict(data)


def load_config(path: str | Path) -> Config:
    """Read and validate one YAML scene file.

    Parameters
    ----------
    path
        The YAML file.

    Returns
    -------
    Config
        The validated scene (see :func:`config_from_dict`).

    Raises
    ------
    ConfigError
        If the file is missing, unreadable, malformed or invalid.
    """
    return config_from_dict(load_yaml(path), source=str(path))


#: (key, unit of the project, the test of a value that looks like another unit, that unit,
#: the factor from it to the project's unit): tissue values in SI (kg/m³, J/(kg K), Pa)
#: are 10⁹, 10⁻³ and 10⁶ times those in kg/mm³, N mm/(kg K) and N/mm².  N/(s K) is
#: W/(m K): k0 has the same number in SI, so only values no tissue has are flagged.
_MAGNITUDES = (
    ("rho", "kg/mm³", lambda v: v > 1e-3, "kg/m³", 1e-9),
    ("c", "N mm/(kg K)", lambda v: v < 1e5, "J/(kg K)", 1e3),
    ("E", "N/mm²", lambda v: v > 1e4, "Pa", 1e-6),
    ("k0", "N/(s K)", lambda v: not 0.01 <= v <= 10.0, "W/(m K)", 1.0),
)


def unit_warnings(cfg: Config) -> list[str]:
    """Warnings for material values whose magnitude looks like SI rather than the
    project's units (mm, N, s, K): ρ = 1190 instead of 1.19e-6 kg/mm³."""
    out = []
    records = [(f"layers.{layer.name}", layer) for layer in cfg.layers] + [("blood", cfg.blood)]
    for where, rec in records:
        for key, unit, odd, other, factor in _MAGNITUDES:
            if not hasattr(rec, key) or not odd(getattr(rec, key)):  # blood: rho and c only
                continue
            value = getattr(rec, key)
            out.append(f"{where}.{key} = {value:g} {unit} looks like a value in {other}; "
                       f"in {unit} that is {value * factor:.4g} (× {factor:g})"
                       if factor != 1.0 else
                       f"{where}.{key} = {value:g} {unit} lies outside 0.01-10 {unit}, where "
                       f"tissues lie; {unit} is W/(m K), so an SI value needs no conversion")
    return out


def known_risks(cfg: Config) -> list[str]:
    """Warnings: material values that look like SI units (:func:`unit_warnings`), then
    combinations that docs/stability.md records as failing or wrong.

    Valid configs all the same: these are measured limits, not rules.

    Parameters
    ----------
    cfg
        A validated scene.

    Returns
    -------
    list of str
        One sentence per risk, naming the keys (empty: none known).
    """
    p, out = cfg.physics, unit_warnings(cfg)
    nu_max = max(layer.nu for layer in cfg.layers)
    pressed = p.mechanics and cfg.indenter.depth > 0
    if pressed and p.volumetric == "fbar" and nu_max >= 0.4999:
        out.append(f"physics.volumetric = fbar with ν up to {nu_max:g}: the paper's scene "
                   "stopped between t = 0.8 s and 48.5 s from run to run, J collapsing at "
                   "a point inside a cell (docs/stability.md, docs/volume_anatomy.md); the "
                   "standard formulation runs but locks; physics.volumetric: mixed runs it")
    if pressed and p.volumetric == "fbar" and cfg.indenter.depth >= 5.0:
        out.append(f"physics.volumetric = fbar with indenter.depth = {cfg.indenter.depth:g} "
                   "mm: the 5 mm indentation stopped at t = 21.2 s in docs/stability.md")
    bottom = cfg.layers[-1]
    if pressed and p.volumetric == "mixed" and cfg.indenter.depth >= bottom.thickness \
            and cfg.boundary.bottom == "fixed":
        out.append(f"physics.volumetric = mixed with indenter.depth = {cfg.indenter.depth:g} "
                   f"mm, as deep as the bottom layer ({bottom.name}, {bottom.thickness:g} mm) "
                   "is thick: under the indenter it is crushed onto the fixed base. In the "
                   "5 mm scene the fat under the indenter centre falls below 1 % of its "
                   "thickness at t = 23.4-23.5 s (4.7 mm) with 6 and with 12 fat cells, and "
                   "the run stops there (docs/volume_anatomy.md); the standard formulation "
                   "runs on, but locks")
    if pressed and p.volumetric == "standard" and nu_max >= 0.49:
        out.append(f"ν up to {nu_max:g} with physics.volumetric = standard: P1/Q1 lock "
                   "(punch force +96 % on hexahedra at ν = 0.49, level k = 2, "
                   "docs/stability.md); physics.volumetric: mixed does not lock")
    return out
