"""Burn thresholds of a hot flat contact: contact time to each burn degree against the
contact temperature, for the published damage models (``scripts/burn_thresholds.py``).

The scene is ``configs/contact_burn.yaml``: the whole skin surface held at T for the
contact time t_c, then lifted (Newton cooling), on a column of the paper's four layers
(rigid conductor, perfusion and metabolism on).  Each run goes on for
:attr:`Plan.cooldown` seconds after the lift, so that the damage done by the heat stored
in the skin counts; the run reports whether the judged points had fallen below the
damage threshold by then (the integral is then complete).

Ω is integrated for every model at once from the same temperature history: at the
basal layer (first and second degree) and at the dermis-fat interface (third degree),
both nodes of the mesh, by :func:`skin_fenicsx.model.damage.step_integral` over every accepted
step, exactly as :class:`skin_fenicsx.model.damage_state.DamageState` does at every node.  The
threshold contact time of a level is found on a geometric grid of t_c by interpolating
log Ω_final linearly in log t_c between the two grid points that bracket the level.
"""

from __future__ import annotations

import copy
import math
import time as _time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np
from mpi4py import MPI

from ..config import KELVIN, config_from_dict, load_yaml
from ..model.damage import MODELS, model_from_config, rate, step_integral
from ..output.injury import interface_depths
from ..output.observers import Observer, RunStatistics
from ..output.points import PointEvaluator
from ..output.rundir import read_table
from .report import ROOT

__all__ = ["Plan", "burn_config", "run_contact", "sweep", "thresholds", "crossing", "duration",
           "depth_ladder", "damage_costs", "erfc_burn_check", "erfc_reference_time", "LEVELS"]

#: (degree, where, Ω level): the issue's defaults, and the depth-resolved convention of
#: a third degree as Ω = 1 at the dermis base.
LEVELS = (("first", "basal", 0.53), ("second", "basal", 1.0), ("third", "dermis_base", 1e4),
          ("third (Ω = 1 at the dermis base)", "dermis_base", 1.0))


@dataclass(frozen=True)
class Plan:
    """The sweep: contact temperatures (°C), contact times (s), settings of the runs."""
    temperatures: tuple = (45.0, 47.0, 50.0, 55.0, 60.0, 65.0, 70.0, 80.0, 90.0)
    contact_times: tuple = tuple(float(v) for v in np.geomspace(0.1, 3600.0, 19))
    cooldown: float = 600.0  # s after the lift
    tol_T: float = 0.05  # K, the local error tolerance of the runs
    refine: int = 0  # mesh.refine of the runs
    models: tuple = tuple(MODELS)

    @staticmethod
    def quick() -> "Plan":
        return Plan(temperatures=(60.0, 90.0), contact_times=(0.3, 1.0, 3.0, 10.0),
                    cooldown=30.0)


def burn_config(T_C: float, t_c: float, plan: Plan, layer_cells=None):
    """``configs/contact_burn.yaml`` at T_C (°C) for t_c (s), then ``plan.cooldown`` s
    (``layer_cells``: cells through each layer instead of the file's)."""
    tree = copy.deepcopy(load_yaml(ROOT / "configs" / "contact_burn.yaml"))
    if layer_cells is not None:
        for layer, n in zip(tree["layers"], layer_cells):
            layer["cells"] = int(n)
    t_end = t_c + plan.cooldown
    tree["indenter"].update(T_press=T_C, t_press=t_c, t_release=t_end)
    tree["time"].update(t_end=t_end, tol_T=plan.tol_T, dt_max=30.0)
    tree["mesh"]["refine"] = plan.refine
    tree["output"] = {"fields_at": [t_end], "checkpoint_every": 0}
    return config_from_dict(tree, source=f"contact_burn.yaml at {T_C:g} °C for {t_c:g} s")


class _InterfaceDamage(Observer):
    """Ω of every model at the judged points, from ϑ there after every accepted step."""

    def __init__(self, problem, cfg, names):
        depths = {k: v for k, v in interface_depths(cfg).items() if v is not None}
        self.where = list(depths)
        pts = np.array([[0.0, 0.0, cfg.thickness - d] for d in depths.values()])
        self.evaluate = PointEvaluator(problem.mesh, pts, "judged points")
        self.problem = problem
        thr = cfg.damage.threshold
        self.models = {n: model_from_config(n, thr) for n in names}
        self.omega = {n: np.zeros(len(pts)) for n in names}
        self.theta = None

    def _temperature(self):
        return self.evaluate(self.problem.temperature())[:, 0]

    def start(self, t, step):
        self.theta = self._temperature()

    def on_step(self, rec):
        theta = self._temperature()
        for n, m in self.models.items():
            self.omega[n] += step_integral(m, self.theta, theta, rec.dt)
        self.theta = theta


def run_contact(T_C: float, t_c: float, plan: Plan, comm=MPI.COMM_SELF) -> dict:
    """One contact run (no files): Ω_final per model and judged point, and costs."""
    from ..app.scene import build_problem, build_solvers

    cfg = burn_config(T_C, t_c, plan)
    problem = build_problem(cfg, comm)
    newton, stepper = build_solvers(problem, cfg, comm)
    stats, dmg = RunStatistics(), _InterfaceDamage(problem, cfg, plan.models)
    wall0 = _time.perf_counter()
    try:
        stepper.run(0.0, cfg.time.dt_initial, observers=[stats, dmg])
    finally:
        newton.destroy()
    return dict(T_C=T_C, t_c=t_c, wall=_time.perf_counter() - wall0,
                steps=stats.stats["steps"], dofs=problem.num_dofs(),
                end_C={w: float(v) - KELVIN for w, v in zip(dmg.where, dmg.theta)},
                omega={n: dict(zip(dmg.where, map(float, v))) for n, v in dmg.omega.items()})


def _run_one(args):
    return run_contact(*args)


def sweep(plan: Plan, jobs: int = 1, log=print) -> list[dict]:
    """Every (T, t_c) of the plan; ``jobs`` processes (spawned, one core each)."""
    tasks = [(T, tc, plan) for T in plan.temperatures for tc in plan.contact_times]
    out = []
    if jobs <= 1:
        for k, task in enumerate(tasks, 1):
            out.append(run_contact(*task))
            log(f"[burns] {k}/{len(tasks)}: {task[0]:g} °C for {task[1]:.3g} s "
                f"({out[-1]['wall']:.1f} s)")
        return out
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
        for k, res in enumerate(pool.map(_run_one, tasks), 1):
            out.append(res)
            log(f"[burns] {k}/{len(tasks)}: {res['T_C']:g} °C for {res['t_c']:.3g} s "
                f"({res['wall']:.1f} s)")
    return out


def depth_ladder(workdir, T_C: float = 70.0, t_c: float = 4.0, cooldown: float = 4.0,
                 comm=MPI.COMM_SELF) -> dict:
    """Final depth (mm) of the Ω = 1 contour of a contact on nested meshes in depth (the
    cells through every layer 1, 2, 4 times a coarse base of 1, 2, 15, 5: the column's
    problem is one-dimensional, so its in-plane cells stay one) at tol_T = 1e-4 K, and at
    tolerances 0.1, 0.01, 0.001 K on the middle mesh; with the cost of each run
    (configs/contact_burn.yaml through run_scene)."""
    from pathlib import Path

    from ..app.scene import run_scene

    base = np.array([1, 2, 15, 5])
    cases = dict(space=[(base * 2 ** k, 1e-4) for k in range(3)],
                 time=[(base * 2, tol) for tol in (0.1, 0.01, 0.001)])
    out: dict = {}
    for key, settings in cases.items():
        out[key] = []
        for k, (cells, tol) in enumerate(settings):
            cfg = burn_config(T_C, t_c, Plan(cooldown=cooldown, tol_T=tol), cells)
            s = run_scene(cfg, Path(workdir) / f"{key}{k}", overwrite=True, comm=comm,
                          quiet=True)
            out[key].append(dict(cells=cells.tolist(), tol_T=tol, wall=s["wall_time_s"],
                                 depth=s["damage"]["final_depth_mm"]["omega_1"],
                                 dofs=s["dofs"], steps=s["steps"]["steps"]))
    return out


def erfc_reference_time(T_s: float, T_0: float, kappa: float, depth: float, model) -> float:
    """Time (s) for Ω to reach 1 at ``depth`` (mm) under the semi-infinite body's
    ϑ = T_0 + (T_s − T_0) erfc(z / 2√(κt)) (K, mm²/s), by the trapezoidal rule on 3e5
    steps over 30 s."""
    t = np.linspace(0.0, 30.0, 300001)[1:]
    z = depth / (2.0 * np.sqrt(kappa * t))
    T = T_0 + (T_s - T_0) * np.array([math.erfc(v) for v in z])
    k = rate(model, T)
    omega = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(t))])
    i = int(np.argmax(omega >= 1.0))
    if omega[i] < 1.0:
        raise ValueError("the erfc reference never reaches Ω = 1 within 30 s")
    return float(np.interp(1.0, omega[i - 1:i + 1], t[i - 1:i + 1]))


def erfc_burn_check(workdir, comm=MPI.COMM_SELF) -> dict:
    """The integral on a verification case: a semi-infinite body (one material, the
    dermis's; no sources, no cooling; 6 mm deep, so the bottom stays at ϑ_core) with its
    top held at 60 °C from t = 0; the time at which Ω (Henriques) at 0.08 mm reaches 1,
    from the run's probe and from the erfc temperature.  Returns {run_s, erfc_s, ...}."""
    from pathlib import Path

    from ..app.scene import run_scene

    dermis = dict(E=10.2, nu=0.48, rho=1116e-9, k0=0.445, c=3300e3, omega_b=0.0,
                  q_met=0.0, alpha=1e-4)
    tree = dict(
        name="burn-erfc",
        layers=[dict(name="top", thickness=0.4, cells=80, **dermis),
                dict(name="deep", thickness=5.6, cells=28, **dermis)],
        mesh=dict(cell_type="hexahedron", length=0.2, width=0.2, patch_cells=1,
                  outer_cells=1),
        indenter=dict(half_width=0.1, depth=0.0, t_press=100.0, t_release=200.0,
                      T_press=60.0),
        physics=dict(mechanics=False, perfusion=False, metabolism=False,
                     lumped_capacity=True),
        boundary=dict(top="whole", bottom_temperature="core", cooling=False),
        time=dict(t_end=12.0, scheme="bdf2", tol_T=0.002, dt_initial=1e-4, dt_max=0.05),
        damage=dict(model="henriques"),
        output=dict(fields_at=[12.0], probe_depths=[0.08], checkpoint_every=0))
    cfg = config_from_dict(tree, source="semi-infinite body at 60 °C")
    s = run_scene(cfg, Path(workdir) / "erfc", overwrite=True, comm=comm, quiet=True)
    kappa = dermis["k0"] / (dermis["rho"] * dermis["c"])
    ref = erfc_reference_time(cfg.indenter.T_press, cfg.T_core, kappa, 0.08,
                              model_from_config("henriques", cfg.damage.threshold))
    head, rows = read_table(Path(workdir) / "erfc" / "probes.csv")
    t, om = rows[:, 0], rows[:, head.index("omega_z0.08mm")]
    i = int(np.argmax(om >= 1.0))
    run = float(np.interp(1.0, om[i - 1:i + 1], t[i - 1:i + 1])) if om[i] >= 1.0 else None
    return dict(run_s=run, erfc_s=ref, dofs=s["dofs"], steps=s["steps"]["steps"],
                wall=s["wall_time_s"])


#: The demo scene's damage variants of :func:`damage_costs`: (label, --set overrides).
DAMAGE_VARIANTS = (("no damage", {}), ("henriques", {"model": "henriques"}),
                   ("henriques + stasis", {"model": "henriques", "feedback": "stasis"}),
                   ("henriques + smooth", {"model": "henriques", "feedback": "smooth"}))


def _demo_damage_run(args) -> dict:
    """One run of configs/demo.yaml (one process) with a damage variant; its costs and
    burn figures at t_press and at the end."""
    import tempfile
    from pathlib import Path

    from ..app.scene import run_scene

    label, variant = args
    tree = copy.deepcopy(load_yaml(ROOT / "configs" / "demo.yaml"))
    if "model" in variant:
        tree["damage"] = {"model": variant["model"]}
    if "feedback" in variant:
        tree.setdefault("physics", {})["damage_perfusion"] = variant["feedback"]
    tree.setdefault("output", {})["checkpoint_every"] = 0
    cfg = config_from_dict(tree, source=f"configs/demo.yaml ({label})")
    with tempfile.TemporaryDirectory(prefix="demo-damage-") as work:
        s = run_scene(cfg, Path(work) / "run", comm=MPI.COMM_SELF, quiet=True)
        rows = None
        if (Path(work) / "run" / "damage.csv").is_file():
            head, data = read_table(Path(work) / "run" / "damage.csv")
            i = int(np.argmin(np.abs(data[:, 0] - cfg.indenter.t_press)))
            rows = {f"{h}@{t}": float(data[k, j]) for j, h in enumerate(head)
                    for t, k in (("t_press", i), ("end", -1)) if h.startswith(("depth", "omega"))}
    return dict(label=label, wall=s["wall_time_s"], newton=s["steps"]["newton"],
                steps=s["steps"]["steps"], dofs=s["dofs"], damage=rows,
                damage_wall=(s.get("damage") or {}).get("wall_time_s"))


def damage_costs(jobs: int = 1) -> list[dict]:
    """The demo scene without damage, with it, and with each perfusion feedback; one
    process per run (``jobs`` at a time), so the wall times compare under one load."""
    tasks = list(DAMAGE_VARIANTS)
    if jobs <= 1:
        return [_demo_damage_run(t) for t in tasks]
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn")) as pool:
        return list(pool.map(_demo_damage_run, tasks))


@dataclass
class Threshold:
    """The contact time (s) to a level: a value, or a bound (``below``/``above`` the grid)."""
    value: float | None
    bound: str = ""  # "", "<" (reached at the shortest contact), ">" (never reached)
    grid: list = field(default_factory=list)

    def text(self) -> str:
        if self.bound == "<":
            return f"< {self.value:.3g} s"
        if self.bound == ">":
            return f"> {duration(self.value)}"
        return duration(self.value)


def duration(s: float) -> str:
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 60:
        return f"{s / 60:.3g} min"
    return f"{s:.3g} s"


def crossing(times, omegas, level) -> Threshold:
    """Contact time at which Ω_final reaches ``level`` (log-log interpolation)."""
    t = np.asarray(times, dtype=float)
    om = np.asarray(omegas, dtype=float)
    above = np.flatnonzero(om >= level)
    if above.size == 0:
        return Threshold(float(t[-1]), ">")
    i = int(above[0])
    if i == 0:
        return Threshold(float(t[0]), "<")
    o0, o1 = om[i - 1], om[i]
    if o0 <= 0:  # no damage at the contact before: the level lies between the two
        return Threshold(float(t[i]), "")
    w = (math.log(level) - math.log(o0)) / (math.log(o1) - math.log(o0))
    return Threshold(float(math.exp(math.log(t[i - 1]) + w * math.log(t[i] / t[i - 1]))))


def thresholds(results: list[dict], plan: Plan) -> dict:
    """{model: {T: {degree label: Threshold}}} from the sweep's results."""
    out: dict = {}
    for name in plan.models:
        out[name] = {}
        for T in plan.temperatures:
            rows = sorted((r for r in results if r["T_C"] == T), key=lambda r: r["t_c"])
            times = [r["t_c"] for r in rows]
            out[name][T] = {label: crossing(times, [r["omega"][name].get(where, 0.0)
                                                    for r in rows], level)
                            for label, where, level in LEVELS}
    return out
