"""Arrhenius thermal damage: the rate and its step integral, Ω in a run (state, outputs,
resume, rejected steps), the erfc burn time, convergence of burn depth, the perfusion
feedback's tangent, and the config rules."""

from __future__ import annotations

import json
import math
from copy import deepcopy

import numpy as np
import pytest
import ufl
import yaml
from mpi4py import MPI

from conftest import CONFIGS, run_with_problem
from skin_fenicsx.model import damage as D
from skin_fenicsx.config import ConfigError, config_from_dict
from skin_fenicsx.output.observers import Observer
from skin_fenicsx.output.rundir import read_probe_file
from skin_fenicsx.app.scene import build_problem, run_scene
from skin_fenicsx.evidence.verification import deformed_heated_state, random_direction, taylor_test

COMM = MPI.COMM_WORLD
K = 273.15
R = 8.314462618

#: The published sets, written out here independently of skin_fenicsx/damage.py:
#: (lowest °C, A 1/s, E_a/R K) per range.
PUBLISHED = {
    "henriques": [(44.0, 3.1e98, 6.28e5 / R)],
    "weaver_stoll": [(44.0, 2.185e124, 93534.9), (50.0, 1.823e51, 39109.8)],
    "takata": [(44.0, 4.322e64, 50000.0), (50.0, 9.389e104, 80000.0)],
}


def _reference_rate(name, T_C):
    ranges = PUBLISHED[name]
    if T_C < ranges[0][0]:
        return 0.0
    _, A, a = [r for r in ranges if T_C >= r[0]][-1]
    return A * math.exp(-a / (T_C + K))


# ------------------------------------------------------------------ the integral
@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_isothermal_history_gives_the_rate_times_the_time(name):
    model = D.model_from_config(name, 44.0 + K)
    temps = np.array([40.0, 43.99, 44.0, 46.0, 49.9, 50.0, 55.0, 70.0, 90.0])
    th = temps + K
    got = D.step_integral(model, th, th, 7.5)
    ref = np.array([_reference_rate(name, T) * 7.5 for T in temps])
    assert np.all(got[temps < 44.0] == 0.0)
    assert np.allclose(got, ref, rtol=1e-13, atol=0.0), (got, ref)
    # 100 steps of the same history add up to the same Ω
    steps = sum(D.step_integral(model, th, th, 0.075) for _ in range(100))
    assert np.allclose(steps, ref, rtol=1e-12, atol=0.0)


def _ramp_reference(name, T0, T1, dt, n=4000):
    """∫ rate dt for ϑ linear in t, by 8-point Gauss on n pieces split at the range edges."""
    edges = [r[0] for r in PUBLISHED[name]]
    cuts = sorted({0.0, dt, *[dt * (e - T0) / (T1 - T0) for e in edges
                              if T1 != T0 and 0 < (e - T0) / (T1 - T0) < 1]})
    x, w = np.polynomial.legendre.leggauss(8)
    total = 0.0
    for a, b in zip(cuts[:-1], cuts[1:]):
        nodes = np.linspace(a, b, n + 1)
        for lo, hi in zip(nodes[:-1], nodes[1:]):
            t = 0.5 * (hi - lo) * (x + 1) + lo
            T = T0 + (T1 - T0) * t / dt
            total += 0.5 * (hi - lo) * sum(wi * _reference_rate(name, Ti) for wi, Ti in zip(w, T))
    return total


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_linear_ramp_is_integrated_exactly(name):
    """Ramps within a range, across 50 °C, across the threshold, up and down, tiny ones."""
    model = D.model_from_config(name, 44.0 + K)
    cases = [(46.0, 48.0, 2.0), (45.0, 60.0, 1.0), (40.0, 90.0, 3.0), (90.0, 40.0, 3.0),
             (55.0, 55.0 + 1e-6, 1.0), (60.0, 30.0, 0.5)]
    for T0, T1, dt in cases:
        got = D.step_integral(model, np.array([T0 + K]), np.array([T1 + K]), dt)[0]
        ref = _ramp_reference(name, T0, T1, dt, n=400 if abs(T1 - T0) < 1 else 4000)
        assert abs(got / ref - 1) < 1e-10, (name, T0, T1, got, ref)


def test_the_ufl_rate_is_the_numpy_rate():
    for name in PUBLISHED:
        model = D.model_from_config(name, 44.0 + K)
        for T in (43.0, 44.5, 49.0, 51.0, 75.0):
            expr = D.ufl_rate(model, ufl.as_ufl(T + K))
            value = float(expr(()))
            ref = _reference_rate(name, T)
            assert (value == 0.0 == ref) or abs(value / ref - 1) < 1e-12, (name, T, value)


# --------------------------------------------------------------------- scenes
def _burn_scene(**sections) -> dict:
    data = yaml.safe_load((CONFIGS / "contact_burn.yaml").read_text())
    for key, value in sections.items():
        if isinstance(value, dict):
            data.setdefault(key, {}).update(value)
        else:
            data[key] = value
    return data


def _short_burn(**sections):
    """70 °C for 4 s, lifted, to 8 s, on a coarser column."""
    data = _burn_scene(**sections)
    data["layers"] = [dict(layer, cells=max(2, layer["cells"] // 4)) for layer in data["layers"]]
    data["indenter"].update(t_press=4.0, t_release=8.0, T_press=70.0)
    data["time"].update(t_end=8.0, dt_max=0.5)
    data["output"] = dict(data.get("output", {}), fields_at=[4.0, 8.0])
    return data


class _Trace(Observer):
    """ϑ and Ω at every accepted step (called after the scene's own observers)."""

    def __init__(self, problem_ref):
        self.problem_ref, self.rows = problem_ref, []

    def start(self, t, step):
        p = self.problem_ref["problem"]
        self.rows.append((0.0, p.temperature().x.array.copy(), p.omega.x.array.copy()))

    def on_step(self, rec):
        p = self.problem_ref["problem"]
        self.rows.append((rec.dt, p.temperature().x.array.copy(), p.omega.x.array.copy()))


def _run_traced(cfg, outdir):
    """run_scene with a trace of (dt, ϑ, Ω) per accepted step."""
    held = {}
    trace = _Trace(held)
    summary, problem = run_with_problem(cfg, outdir, [trace], holder=held)
    return summary, trace, problem


def test_omega_is_the_sum_over_accepted_steps_only(shared_tmp):
    """Rejected attempts (tight tolerance, large first step) leave Ω as it was: at the
    hottest nodes Ω after every accepted step equals Henriques' rate (the published
    constants above) integrated by Gauss quadrature over ϑ linear between the accepted
    states, and never decreases."""
    data = _short_burn(time={"tol_T": 0.002, "dt_initial": 0.2})
    assert data["damage"]["model"] == "henriques"
    cfg = config_from_dict(data)
    summary, trace, problem = _run_traced(cfg, shared_tmp / "run")
    assert summary["steps"]["error_rejects"] + summary["steps"]["cutbacks"] > 0
    final = trace.rows[-1][2]
    nodes = np.argsort(final)[-3:]  # this rank's most damaged nodes
    omega = np.zeros(len(nodes))
    for (_, th0, om0), (dt, th1, om) in zip(trace.rows[:-1], trace.rows[1:]):
        for k, i in enumerate(nodes):
            T0, T1 = th0[i] - K, th1[i] - K
            omega[k] += _ramp_reference("henriques", T0, T1, dt,
                                        n=max(4, int(8 * abs(T1 - T0))))
        assert np.allclose(om[nodes], omega, rtol=1e-10, atol=0.0), (om[nodes], omega)
        assert np.all(om >= om0)
    # the scene burns: the check is not vacuous
    assert COMM.allreduce(float(omega.max()), op=MPI.MAX) > 1.0


def test_damage_outputs(shared_tmp):
    cfg = config_from_dict(_short_burn())
    out = shared_tmp / "run"
    summary = run_scene(cfg, out, comm=COMM, quiet=True)
    d = summary["damage"]
    assert d["model"] == "henriques" and d["burn_degree"] >= 1
    assert d["parameters"]["dermis"]["ranges"][0]["Ea_J_per_mol"] == pytest.approx(6.28e5)
    t_first = d["time_first_reached_s"]["first"]
    assert 0 < t_first <= 8.0
    if COMM.rank != 0:
        return
    head = (out / "damage.csv").read_text().splitlines()[0].split(",")
    rows = np.loadtxt(out / "damage.csv", delimiter=",", skiprows=1)
    assert head[:4] == ["t_s", "depth_omega0.53_mm", "depth_omega1_mm", "depth_omega10000_mm"]
    assert "volume_dermis_omega1_mm3" in head and "omega_basal" in head
    assert np.all(np.diff(rows, axis=0)[:, 1:] >= -1e-12)  # depths, Ω, volumes never fall
    assert rows[-1, 1] > rows[-1, 2] > 0  # the Ω = 0.53 contour lies below Ω = 1
    assert d["final_depth_mm"]["omega_1"] == pytest.approx(rows[-1, 2])
    basal = rows[:, head.index("omega_basal")]
    i = int(np.argmax(basal >= 0.53))
    assert rows[i, 0] == pytest.approx(t_first)  # first degree when Ω(basal) passes 0.53
    probes = (out / "probes.csv").read_text().splitlines()[0].split(",")
    layers = ("stratum_corneum", "viable_epidermis", "dermis", "subcutaneous_fat")
    assert probes[-4:] == [f"omega_{n}" for n in layers]
    assert read_probe_file(out / "probes.csv").labels[0] == "stratum_corneum"
    assert "log10_omega" in (out / "fields.xdmf").read_text()
    assert (out / "damage.png").is_file()
    assert "omega" in np.load(out / "section_t8.npz").files


def test_without_damage_nothing_changes(shared_tmp):
    data = _short_burn()
    data["damage"] = {"model": "none"}
    cfg = config_from_dict(data)
    problem = build_problem(cfg, COMM)
    assert problem.omega is None
    summary = run_scene(cfg, shared_tmp / "run", comm=COMM, quiet=True)
    assert "damage" not in summary
    if COMM.rank == 0:
        assert not (shared_tmp / "run" / "damage.csv").exists()
        assert "omega" not in (shared_tmp / "run" / "probes.csv").read_text().splitlines()[0]


def test_resume_continues_the_damage_integral(shared_tmp):
    """Fixed steps: a run to 5 s resumed to 8 s gives the Ω of an uninterrupted run."""
    data = _short_burn(time={"tol_T": None, "scheme": "be", "dt_max": 0.25,
                             "dt_initial": 0.25})
    data["time"].pop("tol_T")
    data["output"]["checkpoint_every"] = 1
    full = config_from_dict(data)
    run_scene(full, shared_tmp / "full", comm=COMM, quiet=True)
    part = deepcopy(data)
    part["time"]["t_end"] = 5.0
    part["output"]["fields_at"] = [4.0, 5.0]
    run_scene(config_from_dict(part), shared_tmp / "part", comm=COMM, quiet=True)
    summary = run_scene(full, shared_tmp / "part", comm=COMM, quiet=True, resume=True)
    assert summary["status"] == "completed"
    if COMM.rank == 0:
        a = np.loadtxt(shared_tmp / "full" / "damage.csv", delimiter=",", skiprows=1)
        b = np.loadtxt(shared_tmp / "part" / "damage.csv", delimiter=",", skiprows=1)
        assert a.shape == b.shape and a[-1, 4] > 0.5
        assert np.allclose(a, b, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------- the erfc burn time
def test_semi_infinite_body_burn_time_against_erfc(shared_tmp):
    """Top held at 60 °C from t = 0, one material (the dermis's), no sources or cooling:
    Ω at 0.08 mm reaches 1 within 2 % of the time from the erfc temperature."""
    from skin_fenicsx.evidence.burns import erfc_burn_check

    res = erfc_burn_check(shared_tmp, comm=COMM)
    assert res["run_s"] is not None
    assert abs(res["run_s"] / res["erfc_s"] - 1) < 0.02, res
    assert 1.0 < res["erfc_s"] < 11.0  # the burn happens inside the window


# ------------------------------------------------------------ convergence
def _final_depth(tmp, tag, **sections):
    data = _short_burn(**sections)
    summary = run_scene(config_from_dict(data), tmp / tag, comm=COMM, quiet=True)
    return summary["damage"]["final_depth_mm"]["omega_1"]


@pytest.mark.slow
def test_burn_depth_converges_in_mesh_and_time(shared_tmp):
    """Nested meshes (mesh.refine 0, 1, 2) and tolerances (0.1, 0.01, 0.001 K): the
    changes of the final Ω = 1 depth shrink."""
    space = [_final_depth(shared_tmp, f"r{k}", mesh={"refine": k}, time={"tol_T": 1e-3})
             for k in range(3)]
    time = [_final_depth(shared_tmp, f"t{i}", time={"tol_T": tol})
            for i, tol in enumerate((0.1, 0.01, 0.001))]
    for seq in (space, time):
        d1, d2 = abs(seq[1] - seq[0]), abs(seq[2] - seq[1])
        assert seq[2] > 0.05 and d2 < 0.6 * d1, seq


def test_a_split_step_advances_omega_once_and_a_rewind_leaves_it(shared_tmp):
    """Ω is model state: the midpoint of a step taken as two halves does not advance it; a
    rewind of that step leaves Ω and the history as they were; the accepted split step adds
    the step integral over the whole step, from the last accepted state."""
    problem = build_problem(config_from_dict(_short_burn()), COMM)
    T = problem._maps["T"]
    theta = [problem.temperature().x.array.copy()]
    saved = problem.saved_history()
    for f, value in ((problem.w, 335.0), (problem.w_n, 310.15)):
        f.x.array[T] = value
        f.x.scatter_forward()
    theta0 = problem.temperature(problem.w_n.x.array).x.array.copy()
    problem.set_time(0.25, 0.25)
    problem.commit(accepted=False)  # the midpoint
    assert np.all(problem.omega.x.array == 0.0)
    problem.rewind(saved)
    assert np.array_equal(problem.temperature(problem.w_n.x.array).x.array, theta[0])
    assert np.all(problem.omega.x.array == 0.0)
    # again from ϑ0: half, then the second half to 340 K; Ω over all 0.5 s, ϑ linear
    problem.w_n.x.array[T] = 310.15
    problem.commit(accepted=False)
    problem.w.x.array[T] = 340.0
    problem.w.x.scatter_forward()
    problem.commit()
    model = problem.damage_models()[0]
    want = D.step_integral(model, theta0, np.full_like(theta0, 340.0), 0.5)
    assert want.max() > 0 and np.allclose(problem.omega.x.array, want, rtol=1e-14, atol=0)


# ------------------------------------------------------------------ feedback
@pytest.mark.parametrize("rule, omegas, dt", [
    ("smooth", (0.2, 2.0), 0.05),
    # stasis switches at Ω = 1: Ω_n on either side of it everywhere and a step so short
    # (Ω grows by at most 0.3 in it) that no quadrature point reaches the switch, so the test
    # sees the factor (1 or 0) in residual and tangent, not the jump
    ("stasis", (0.2,), 1e-3),
    ("stasis", (2.0,), 1e-3),
])
def test_damage_perfusion_tangent(rule, omegas, dt):
    """Taylor test of the coupled residual with ω_b(Ω(ϑ)) at a hot, deformed state."""
    data = yaml.safe_load((CONFIGS / "demo.yaml").read_text())
    data["mesh"]["outer_cells"] = 3
    data["damage"] = {"model": "henriques"}
    data.setdefault("physics", {})["damage_perfusion"] = rule
    cfg = config_from_dict(data)
    problem = build_problem(cfg, COMM)
    rng = np.random.default_rng(3 + COMM.rank)
    T = problem._maps["T"]
    for f, s in ((problem.w, 1.0), (problem.w_n, 0.8)):
        deformed_heated_state(problem, f, s)
        f.x.array[T] += 12.0  # 49-69 °C: the damage rate is active everywhere
        f.x.scatter_forward()
    problem.omega.x.array[:] = rng.choice(omegas, len(problem.omega.x.array))
    problem.omega.x.scatter_forward()
    problem.set_time(0.5, dt)
    # displacement perturbation small: at a short step the thermoelastic heating ϑ ∂_ϑP:Ḟ
    # (∝ 1/Δt, strongly nonlinear in u on the 0.02 mm stratum corneum cells) would dominate
    dw = random_direction(problem, dict(u=1e-4, T=0.1), rng)
    eps = [2.0 ** -k for k in range(6)]
    res = taylor_test(problem.residual, problem.jacobian, problem.w, dw, eps,
                      problem.field_blocks(), COMM)
    assert min(res["T"]["order1"]) >= 1.9, res["T"]
    assert np.all(np.abs(np.array(res["T"]["order0"]) - 1) < 0.1), res["T"]


def test_damage_perfusion_changes_the_temperature_where_tissue_dies(shared_tmp):
    """Stasis stops the perfusion's cooling of burnt dermis: it ends warmer than without
    feedback, and nothing changes where Ω stays small."""
    outs = {}
    for rule in ("none", "stasis"):
        data = _short_burn(physics={"damage_perfusion": rule})
        data["indenter"]["T_press"] = 80.0
        outs[rule] = run_scene(config_from_dict(data), shared_tmp / rule, comm=COMM,
                               quiet=True)
    if COMM.rank == 0:
        a = read_probe_file(shared_tmp / "none" / "probes.csv")
        b = read_probe_file(shared_tmp / "stasis" / "probes.csv")
        j = a.labels.index("dermis")
        assert b.values[-1, j] > a.values[-1, j] + 1e-4
        k = a.labels.index("subcutaneous_fat")
        assert abs(b.values[-1, k] - a.values[-1, k]) < abs(b.values[-1, j] - a.values[-1, j])


# ------------------------------------------------------------------ config rules
@pytest.mark.parametrize("change, key", [
    (dict(damage={"model": "custom"}), "layers[0].damage_A"),
    (dict(physics={"damage_perfusion": "stasis"}, damage={"model": "none"}),
     "physics.damage_perfusion"),
    (dict(physics={"mechanics": True}, mesh={"length": 2.0, "width": 2.0}),
     "indenter.release"),
    (dict(damage={"model": "henriques", "first_degree": 2.0}), "damage.second_degree"),
    (dict(damage={"model": "arrhenius"}), "damage.model"),
])
def test_bad_damage_settings_name_the_key(change, key):
    data = _burn_scene(**change)
    with pytest.raises(ConfigError) as err:
        config_from_dict(data, source="burn.yaml")
    assert key in str(err.value)


def test_custom_model_takes_per_layer_parameters():
    data = _burn_scene(damage={"model": "custom"})
    for i, layer in enumerate(data["layers"]):
        layer.update(damage_A=3.1e98 * (1 + i), damage_Ea=6.28e5)
    problem = build_problem(config_from_dict(data), COMM)
    models = problem.damage_models()
    assert [m.ranges[0].A for m in models] == [3.1e98 * (1 + i) for i in range(4)]
    assert json.dumps(models[0].describe())  # JSON-ready
