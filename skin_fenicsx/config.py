"""Scene configuration: YAML read once into frozen, validated dataclasses.

Units are those of the model specification: mm, s, N, and temperatures in °C in the
YAML file.  Every temperature is converted to kelvin here, at the boundary; the
dataclasses hold kelvin only (fields named ``T_*``).

Errors are :class:`ConfigError` with one message naming the file, the key path and the
offending value.  Unknown keys are errors, with a close-match suggestion.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

__all__ = [
    "ConfigError", "Layer", "Blood", "Surface", "Boundary", "MeshSpec", "Indenter", "Physics",
    "TimeSpec", "SolverSpec", "OutputSpec", "Config", "load_config", "config_from_dict",
    "KELVIN", "PAPER_LAYERS",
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


class ConfigError(ValueError):
    """A configuration that cannot be run; the message names file, key and value."""


# --------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Layer:
    """One tissue layer: a cell tag and a material record (top to bottom order)."""
    name: str
    thickness: float  # mm
    cells: int  # elements through the thickness
    E: float  # N/mm²
    nu: float
    rho: float  # kg/mm³
    k0: float  # N/(s K), referential conductivity
    c: float  # N mm/(kg K)
    omega_b: float  # 1/s, volumetric blood perfusion rate
    q_met: float  # N/(mm² s), metabolic supply per current volume
    alpha: float  # 1/K, thermal expansion


@dataclass(frozen=True)
class Blood:
    rho: float = 1060e-9  # kg/mm³
    c: float = 3770e3  # N mm/(kg K)
    T_art: float = 37.0 + KELVIN  # K


@dataclass(frozen=True)
class Surface:
    h: float = 0.008  # N/(mm s K)
    T_ext: float = 25.0 + KELVIN  # K


@dataclass(frozen=True)
class MeshSpec:
    """The layered quarter block and how it is meshed (see geometry.py)."""
    cell_type: str = "hexahedron"  # or "tetrahedron"
    length: float = 12.0  # mm, x extent of the quarter
    width: float = 12.0  # mm, y extent
    patch_cells: int = 2  # cells across the indenter patch (each direction)
    outer_cells: int = 22  # cells from the patch edge to the lateral face
    outer_progression: float = 1.0  # geometric growth of outer cells away from the patch
    file: str | None = None  # read this .msh instead of building one


@dataclass(frozen=True)
class Indenter:
    """The hot rigid flat indenter (quarter: a square patch at the origin corner)."""
    half_width: float = 1.0  # mm
    depth: float = 3.0  # mm, maximal indentation
    t_press: float = 25.0  # s, end of stage I
    t_release: float = 50.0  # s, end of stage II
    T_press: float = 90.0 + KELVIN  # K, patch temperature in stage I
    T_release: float = 37.0 + KELVIN  # K, patch temperature in stage II


@dataclass(frozen=True)
class Boundary:
    """Which boundary conditions act (defaults: the paper's indenter scene).

    top: where the indenter's prescribed u_z and ϑ act: ``patch`` (the indenter),
         ``whole`` (the entire top face, for 1D checks) or ``none`` (top is free).
    lateral: ``confined`` (u_x = u_y = 0 on x = L and y = W, the paper) or ``free``.
    bottom: ``fixed`` (u = 0) or ``sliding`` (u_z = 0 only).
    bottom_temperature: ``core`` (ϑ = ϑ_core) or ``insulated``.
    cooling: Newton cooling on the free part of the top face.
    """
    top: str = "patch"
    lateral: str = "confined"
    bottom: str = "fixed"
    bottom_temperature: str = "core"
    cooling: bool = True


@dataclass(frozen=True)
class Physics:
    """Which terms of the model a scene uses; defaults are the full model."""
    mechanics: bool = True
    temperature: bool = True
    thermoelastic_heating: bool = True
    duhamel_pullback: bool = True
    perfusion: bool = True
    metabolism: bool = True
    area_ratio: str = "nanson"  # or "none"
    # "standard": P1/Q1 displacement, Ψ(F); "fbar": Ψ(F̄), F̄ = (J̄/J)^(1/3) F with J̄ an
    # average of J (an extra field: cell mean on hexahedra, nodal average on tetrahedra),
    # against volumetric locking as ν -> 0.5 (see skin_fenicsx/weakform.py)
    volumetric: str = "standard"
    lumped_capacity: bool = False  # capacity term c_F ϑ̇ by the vertex rule (diagonal)


@dataclass(frozen=True)
class TimeSpec:
    t_end: float = 50.0
    dt_max: float = 0.5
    dt_initial: float = 0.5
    dt_min: float = 1e-4
    max_cutbacks: int = 10  # consecutive cutbacks before the run stops
    growth: float = 1.5  # dt growth after an easy step
    easy_newton: int = 4  # a step with at most this many Newton iterations is easy
    predictor: bool = True  # linear extrapolation of the state as Newton's initial guess


@dataclass(frozen=True)
class SolverSpec:
    """Newton and linear solver settings (stacks: see skin_fenicsx/linsolve.py)."""
    # "mumps" or "fieldsplit"; a config file's default is "auto", resolved when it is read:
    # fieldsplit (direct blocks) for coupled u-ϑ problems, mumps otherwise (see
    # docs/performance.md: the fastest stack at the paper's resolution)
    linear: str = "mumps"
    quadrature_degree: int = 2
    rtol: float = 1e-8  # Newton: per field, relative to the first residual
    atol_u: float = 1e-8  # N
    atol_T: float = 1e-11  # N mm/s
    max_it: int = 15
    linesearch: str = "basic"  # petsc SNES line search: basic, bt, l2
    ksp_rtol: float = 1e-6  # Krylov stacks: relative, true residual
    monitor: bool = False
    # keep LU factors / AMG set-up across Newton iterations and steps (the default: the
    # fastest stack measured at the paper's resolution, see docs/performance.md)
    reuse: bool = True
    # when to rebuild the kept preconditioner: "cost" (a linear solve took longer than the
    # mean cost per solve since the last rebuild, that rebuild included) or "its" (a solve
    # needed more than refresh_its iterations)
    refresh: str = "cost"
    # fieldsplit stack: "amg" (GAMG on u, BoomerAMG on ϑ) or "direct" (MUMPS on each
    # block: LDLᵀ of the symmetric u block, LU of the ϑ block; ϑ first)
    blocks: str = "direct"
    refresh_its: int = 10  # rebuild the kept preconditioner after a solve needing more
    lag_jacobian: bool = False  # with reuse: keep the Jacobian too (modified Newton)
    lag_rate: float = 0.5  # ... refreshed when a residual falls by less than this factor
    ew: bool = False  # Eisenstat-Walker forcing terms (Krylov stacks only)
    ksp_max_it: int = 200
    mumps_ordering: str = "auto"  # auto, amd, scotch, pord, metis, ptscotch, parmetis
    mumps_blr: float = 0.0  # > 0: block low-rank MUMPS factors at this accuracy (with reuse)


@dataclass(frozen=True)
class OutputSpec:
    fields_at: tuple[float, ...] = (25.0, 50.0)  # s, XDMF snapshots
    xdmf_every: int = 0  # also every N steps (0: never)
    probe_depths: tuple[float, ...] | None = None  # mm below the top; None: layer centres
    checkpoint_every: int = 10


@dataclass(frozen=True)
class Config:
    name: str
    layers: tuple[Layer, ...]
    blood: Blood
    surface: Surface
    mesh: MeshSpec
    indenter: Indenter
    physics: Physics
    time: TimeSpec
    solver: SolverSpec
    output: OutputSpec
    boundary: Boundary = Boundary()
    T_core: float = 37.0 + KELVIN  # K, core temperature = reference ϑ0
    T_initial: float = 37.0 + KELVIN  # K, initial temperature (default: T_core)
    source: str = "<dict>"
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def thickness(self) -> float:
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
        """A copy with whole sections or top-level values replaced."""
        return replace(self, **sections)


# ------------------------------------------------------------------------ validation
class _Reader:
    """Reads one mapping of the YAML tree, naming file and key path in every error."""

    def __init__(self, source: str, path: str, data: Any):
        self.source, self.path = source, path
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            self.fail(path, data, "expected a mapping")
        self.data = dict(data)
        self.used: set[str] = set()

    def fail(self, key: str, value: Any, why: str):
        raise ConfigError(f"{self.source}: {key} = {value!r}: {why}")

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def get(self, name, kind, default=None, required=False, check=None, why=""):
        self.used.add(name)
        if name not in self.data:
            if required:
                self.fail(self.key(name), None, "required key is missing")
            return default
        value = self.data[name]
        value = _coerce(self, self.key(name), value, kind)
        if check is not None and not check(value):
            self.fail(self.key(name), value, why)
        return value

    def finish(self, allowed=None):
        known = set(allowed) if allowed is not None else self.used
        for k in self.data:
            if k not in known:
                hint = difflib.get_close_matches(str(k), sorted(known), n=1)
                extra = f"; did you mean '{hint[0]}'?" if hint else \
                    f"; known keys: {', '.join(sorted(known))}"
                self.fail(self.key(str(k)), self.data[k], "unknown key" + extra)


def _coerce(r: _Reader, key: str, value: Any, kind):
    if kind is float:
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
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            r.fail(key, value, "expected an integer")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            r.fail(key, value, "expected true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            r.fail(key, value, "expected a string")
        return value
    if kind == "floats":
        if not isinstance(value, (list, tuple)):
            r.fail(key, value, "expected a list of numbers")
        return tuple(_coerce(r, f"{key}[{i}]", v, float) for i, v in enumerate(value))
    raise TypeError(kind)


def _positive(x):
    return x > 0


_MUMPS_ORDERINGS = ("auto", "amd", "scotch", "pord", "metis", "ptscotch", "parmetis")


def _temperature(r: _Reader, name: str, default_c: float) -> float:
    """A temperature given in °C; returned in K, refused below absolute zero."""
    value = r.get(name, float, default_c)
    if value <= -KELVIN:
        r.fail(r.key(name), value, "temperature in °C is at or below absolute zero (-273.15)")
    return value + KELVIN


def _read_layers(source: str, data: Any) -> tuple[Layer, ...]:
    if data is None:
        data = [dict(name=n) for n in PAPER_LAYERS]
    if not isinstance(data, list) or not data:
        raise ConfigError(f"{source}: layers = {data!r}: expected a non-empty list of layers")
    default_cells = dict(stratum_corneum=2, viable_epidermis=4, dermis=10, subcutaneous_fat=20)
    layers, names = [], set()
    for i, item in enumerate(data):
        r = _Reader(source, f"layers[{i}]", item)
        name = r.get("name", str, required=True)
        if name in names:
            r.fail(r.key("name"), name, "duplicate layer name")
        names.add(name)
        base = PAPER_LAYERS.get(name, {})
        req = not base

        def num(key, check=_positive, why="must be positive"):
            return r.get(key, float, base.get(key), required=req, check=check, why=why)

        layer = Layer(
            name=name,
            thickness=num("thickness"),
            cells=r.get("cells", int, default_cells.get(name, 4), check=_positive,
                        why="must be a positive integer"),
            E=num("E"),
            nu=r.get("nu", float, base.get("nu"), required=req,
                     check=lambda v: -1.0 < v < 0.5, why="Poisson's ratio must lie in (-1, 0.5)"),
            rho=num("rho"),
            k0=num("k0"),
            c=num("c"),
            omega_b=num("omega_b", lambda v: v >= 0, "must not be negative"),
            q_met=num("q_met", lambda v: v >= 0, "must not be negative"),
            alpha=num("alpha", lambda v: v >= 0, "must not be negative"),
        )
        r.finish()
        layers.append(layer)
    return tuple(layers)


def config_from_dict(data: Any, source: str = "<dict>") -> Config:
    """Validate a parsed YAML tree and build the :class:`Config`."""
    top = _Reader(source, "", data)
    name = top.get("name", str, Path(source).stem if source != "<dict>" else "scene")
    T_core = _temperature(top, "T_core", 37.0)
    T_initial = _temperature(top, "T_initial", T_core - KELVIN)
    top.used.add("layers")
    layers = _read_layers(source, top.data.get("layers"))

    r = _Reader(source, "blood", top.data.get("blood"))
    blood = Blood(rho=r.get("rho", float, Blood.rho, check=_positive, why="must be positive"),
                  c=r.get("c", float, Blood.c, check=_positive, why="must be positive"),
                  T_art=_temperature(r, "T_art", 37.0))
    r.finish()

    r = _Reader(source, "surface", top.data.get("surface"))
    surface = Surface(h=r.get("h", float, Surface.h, check=lambda v: v >= 0,
                              why="must not be negative"),
                      T_ext=_temperature(r, "T_ext", 25.0))
    r.finish()

    r = _Reader(source, "mesh", top.data.get("mesh"))
    d = MeshSpec()
    mesh = MeshSpec(
        cell_type=r.get("cell_type", str, d.cell_type,
                        check=lambda v: v in ("hexahedron", "tetrahedron"),
                        why="must be 'hexahedron' or 'tetrahedron'"),
        length=r.get("length", float, d.length, check=_positive, why="must be positive"),
        width=r.get("width", float, d.width, check=_positive, why="must be positive"),
        patch_cells=r.get("patch_cells", int, d.patch_cells, check=_positive,
                          why="must be a positive integer"),
        outer_cells=r.get("outer_cells", int, d.outer_cells, check=_positive,
                          why="must be a positive integer"),
        outer_progression=r.get("outer_progression", float, d.outer_progression,
                                check=lambda v: 0.5 <= v <= 2.0, why="must lie in [0.5, 2]"),
        file=r.get("file", str, None),
    )
    if mesh.file is not None:
        mfile = Path(mesh.file)
        if not mfile.is_absolute() and source != "<dict>":
            mfile = Path(source).parent / mfile
        if not mfile.is_file():
            r.fail("mesh.file", mesh.file, f"mesh file does not exist ({mfile})")
        mesh = replace(mesh, file=str(mfile))
    r.finish()

    r = _Reader(source, "indenter", top.data.get("indenter"))
    d = Indenter()
    ind = Indenter(
        half_width=r.get("half_width", float, d.half_width, check=_positive,
                         why="must be positive"),
        depth=r.get("depth", float, d.depth, check=lambda v: v >= 0, why="must not be negative"),
        t_press=r.get("t_press", float, d.t_press, check=_positive, why="must be positive"),
        t_release=r.get("t_release", float, d.t_release),
        T_press=_temperature(r, "T_press", 90.0),
        T_release=_temperature(r, "T_release", 37.0),
    )
    if ind.t_release <= ind.t_press:
        r.fail("indenter.t_release", ind.t_release,
               f"stage II must end after stage I (t_press = {ind.t_press})")
    if ind.half_width >= min(mesh.length, mesh.width):
        r.fail("indenter.half_width", ind.half_width,
               f"patch does not fit in the {mesh.length} x {mesh.width} mm quarter block")
    r.finish()

    r = _Reader(source, "boundary", top.data.get("boundary"))
    d = Boundary()

    def choice(key, options):
        return r.get(key, str, getattr(d, key), check=lambda v: v in options,
                     why="must be one of " + ", ".join(options))

    boundary = Boundary(top=choice("top", ("patch", "whole", "none")),
                        lateral=choice("lateral", ("confined", "free")),
                        bottom=choice("bottom", ("fixed", "sliding")),
                        bottom_temperature=choice("bottom_temperature", ("core", "insulated")),
                        cooling=r.get("cooling", bool, d.cooling))
    r.finish()

    r = _Reader(source, "physics", top.data.get("physics"))
    d = Physics()
    phys = Physics(**{f.name: r.get(f.name, bool, getattr(d, f.name))
                      for f in fields(Physics) if f.type in ("bool", bool)},
                   area_ratio=r.get("area_ratio", str, d.area_ratio,
                                    check=lambda v: v in ("none", "nanson"),
                                    why="must be 'none' or 'nanson'"),
                   volumetric=r.get("volumetric", str, d.volumetric,
                                    check=lambda v: v in ("standard", "fbar"),
                                    why="must be 'standard' or 'fbar'"))
    if not (phys.mechanics or phys.temperature):
        r.fail("physics", dict(r.data), "at least one of mechanics and temperature must be on")
    if phys.volumetric == "fbar" and not phys.mechanics:
        r.fail("physics.volumetric", phys.volumetric, "F-bar needs physics.mechanics: true")
    if phys.lumped_capacity and not phys.temperature:
        r.fail("physics.lumped_capacity", True, "needs physics.temperature: true")
    r.finish()

    r = _Reader(source, "time", top.data.get("time"))
    d = TimeSpec()
    pos = dict(check=_positive, why="must be positive")
    time = TimeSpec(
        t_end=r.get("t_end", float, ind.t_release, **pos),
        dt_max=r.get("dt_max", float, d.dt_max, **pos),
        dt_initial=r.get("dt_initial", float, None, **pos),
        dt_min=r.get("dt_min", float, d.dt_min, **pos),
        max_cutbacks=r.get("max_cutbacks", int, d.max_cutbacks, check=lambda v: v >= 0,
                           why="must not be negative"),
        growth=r.get("growth", float, d.growth, check=lambda v: v >= 1.0, why="must be >= 1"),
        easy_newton=r.get("easy_newton", int, d.easy_newton, **pos),
        predictor=r.get("predictor", bool, d.predictor),
    )
    if time.dt_initial is None:
        time = replace(time, dt_initial=time.dt_max)
    if time.dt_min > time.dt_max:
        r.fail("time.dt_min", time.dt_min, f"exceeds time.dt_max = {time.dt_max}")
    r.finish()

    r = _Reader(source, "solver", top.data.get("solver"))
    d = SolverSpec()
    solver = SolverSpec(
        linear=r.get("linear", str, "auto", check=lambda v: v in ("auto", "mumps", "fieldsplit"),
                     why="must be 'auto', 'mumps' or 'fieldsplit'"),
        quadrature_degree=r.get("quadrature_degree", int, d.quadrature_degree,
                                check=lambda v: 1 <= v <= 8, why="must lie in 1..8"),
        rtol=r.get("rtol", float, d.rtol, **pos),
        atol_u=r.get("atol_u", float, d.atol_u, **pos),
        atol_T=r.get("atol_T", float, d.atol_T, **pos),
        max_it=r.get("max_it", int, d.max_it, **pos),
        linesearch=r.get("linesearch", str, d.linesearch,
                         check=lambda v: v in ("basic", "bt", "l2", "cp"),
                         why="must be one of basic, bt, l2, cp"),
        ksp_rtol=r.get("ksp_rtol", float, d.ksp_rtol, **pos),
        monitor=r.get("monitor", bool, d.monitor),
        reuse=r.get("reuse", bool, d.reuse),
        refresh=r.get("refresh", str, d.refresh, check=lambda v: v in ("cost", "its"),
                      why="must be one of cost, its"),
        refresh_its=r.get("refresh_its", int, d.refresh_its, **pos),
        blocks=r.get("blocks", str, d.blocks, check=lambda v: v in ("amg", "direct"),
                     why="must be one of amg, direct"),
        lag_jacobian=r.get("lag_jacobian", bool, d.lag_jacobian),
        lag_rate=r.get("lag_rate", float, d.lag_rate, check=lambda v: 0 < v < 1,
                       why="must lie in (0, 1)"),
        ew=r.get("ew", bool, d.ew),
        ksp_max_it=r.get("ksp_max_it", int, d.ksp_max_it, **pos),
        mumps_ordering=r.get("mumps_ordering", str, d.mumps_ordering,
                             check=lambda v: v in _MUMPS_ORDERINGS,
                             why="must be one of " + ", ".join(_MUMPS_ORDERINGS)),
        mumps_blr=r.get("mumps_blr", float, d.mumps_blr, check=lambda v: 0 <= v < 1,
                        why="must lie in [0, 1)"),
    )
    if solver.linear == "auto":  # u-ϑ fieldsplit with direct blocks, where it applies
        two_fields = phys.mechanics and phys.temperature and phys.volumetric != "fbar"
        plain = solver.mumps_blr == 0 and not solver.lag_jacobian
        solver = replace(solver, linear="fieldsplit" if two_fields and plain else "mumps")
    if solver.mumps_blr > 0 and not solver.reuse:
        r.fail("solver.mumps_blr", solver.mumps_blr,
               "approximate (BLR) factors need solver.reuse: true, whose GMRES corrects them")
    if phys.volumetric == "fbar" and solver.linear != "mumps":
        r.fail("solver.linear", solver.linear, "physics.volumetric: fbar needs the 'mumps' "
               "stack (the fieldsplit stack knows only the u and ϑ blocks)")
    if solver.lag_jacobian and not (solver.reuse and solver.linear == "mumps"):
        r.fail("solver.lag_jacobian", solver.lag_jacobian,
               "modified Newton needs solver.linear: mumps with solver.reuse: true")
    if solver.lag_jacobian and (solver.ew or solver.mumps_blr > 0):
        r.fail("solver.lag_jacobian", solver.lag_jacobian,
               "modified Newton solves exactly with the kept factors: no ew, no mumps_blr")
    if solver.ew and solver.linear == "mumps" and not solver.reuse:
        r.fail("solver.ew", solver.ew, "Eisenstat-Walker needs a Krylov stack "
               "(solver.linear: fieldsplit, or mumps with solver.reuse: true)")
    r.finish()

    r = _Reader(source, "output", top.data.get("output"))
    d = OutputSpec()
    depths = r.get("probe_depths", "floats", None)
    total = sum(layer.thickness for layer in layers)
    if depths is not None and any(not 0 <= z <= total for z in depths):
        r.fail("output.probe_depths", list(depths), f"depths must lie in [0, {total}] mm")
    out = OutputSpec(
        fields_at=r.get("fields_at", "floats", (ind.t_press, time.t_end)),
        xdmf_every=r.get("xdmf_every", int, d.xdmf_every, check=lambda v: v >= 0,
                         why="must not be negative"),
        probe_depths=depths,
        checkpoint_every=r.get("checkpoint_every", int, d.checkpoint_every,
                               check=lambda v: v >= 0, why="must not be negative"),
    )
    r.finish()

    top.used.update(["blood", "surface", "mesh", "indenter", "boundary", "physics", "time",
                     "solver", "output"])
    top.finish()
    return Config(name=name, layers=layers, blood=blood, surface=surface, mesh=mesh,
                  indenter=ind, physics=phys, time=time, solver=solver, output=out,
                  boundary=boundary, T_core=T_core, T_initial=T_initial, source=source, raw=dict(data or {}))


def load_config(path: str | Path) -> Config:
    """Read and validate one YAML scene file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file does not exist")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{path}: malformed YAML{where}: "
                          f"{getattr(exc, 'problem', None) or exc}") from None
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: top level = {data!r}: expected a mapping of sections")
    return config_from_dict(data, source=str(path))
