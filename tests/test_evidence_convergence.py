"""The convergence study (skin_fenicsx.evidence.convergence, accuracy_report).

On run directories written here by hand, whose curves are an exact solution plus errors
of known order in space and in time, the observed orders are those orders, the
extrapolated reference is the exact solution, and a case's error is its known offset.
``scripts/convergence.py --quick`` runs end to end.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from skin_fenicsx.evidence import accuracy_report, convergence as cv
from test_evidence_bench import write_run

T = np.linspace(0.0, 50.0, 101)


def exact(t):
    return np.column_stack([40 * (1 - np.exp(-t / (k + 2))) + 0 * t for k in range(4)])


def space_error(t):
    return np.column_stack([np.sin(t / 7 + k) + 1.5 for k in range(4)])


def time_error(t):
    return np.column_stack([np.cos(t / 5 + k) for k in range(4)])


def snap(force, sigma):
    return {"25": {"punch_force_N": force,
                   "mean_cauchy_stress_norm_under_patch_dermis": sigma}}


@pytest.fixture(params=[(2.0, 2.0), (1.0, 2.0), (2.0, 1.3)], ids=["p2q2", "p1q2", "p2q1.3"])
def synthetic(tmp_path, request):
    """A study of three levels and three steps with errors A h^p (space) and B Δt^q (time)."""
    p, q = request.param
    st = cv.Study("scene", tuple(cv.Case("G1", k, "bdf2", 0.5) for k in range(3)),
                  tuple(cv.Case("G1", 0, "bdf2", dt) for dt in (0.5, 0.25, 0.125)),
                  (cv.Case("P", 0, "be", 0.5),), stress_times=(25.0,), time_ratio=2.0,
                  formal_time=2.0)
    out = tmp_path / "scene"

    def curve(level, dt):
        return exact(T) + 0.8 * 2.0 ** (-p * level) * space_error(T) + 3.0 * dt ** q * \
            time_error(T)

    def stress(level, dt):
        return snap(1.0 + 0.2 * 2.0 ** (-p * level) + 0.4 * dt ** q,
                    0.5 - 0.1 * 2.0 ** (-p * level) + 0.2 * dt ** q)

    for c in (*st.space, *st.time):
        write_run(out / c.name, T, curve(c.level, c.dt), snapshots=stress(c.level, c.dt))
    write_run(out / st.configs[0].name, T, exact(T) + 0.05, snapshots=snap(1.01, 0.5))
    return st, tmp_path, p, q


def test_orders_and_reference_are_recovered(synthetic):
    st, base, p, q = synthetic
    a = accuracy_report.analyse(st, base)
    assert np.allclose(a.space.orders[-1], p, atol=1e-9)
    assert np.allclose(a.time.orders[-1], q, atol=1e-9)
    assert np.max(np.abs(a.ref.curves - exact(T))) < 1e-9
    assert a.ref.stress[("punch_force_N", 25.0)] == pytest.approx(1.0, abs=1e-12)
    assert a.ref.stress[("mean_cauchy_stress_norm_under_patch_dermis", 25.0)] == \
        pytest.approx(0.5, abs=1e-12)
    # the error estimate of the reference is the spread against the formal order 2
    assert (np.max(a.ref.error) < 1e-9) == (p == 2.0 and q == 2.0)
    assert a.check is None and np.all(a.ref.transfer == 0)  # no alternative ladder


def _level_dependent(tmp_path, growth):
    """A study whose space ladder's time error grows by ``growth`` per level, with an
    alternative ladder that is time-converged on levels 0 and 1; its analysis."""
    st = cv.Study("full", tuple(cv.Case("G1", k, "bdf2", 0.5) for k in range(3)),
                  tuple(cv.Case("G1", 0, "bdf2", dt) for dt in (0.5, 0.25, 0.125)),
                  (cv.Case("P", 0, "be", 0.5),),
                  alt_space=tuple(cv.Case("G1", k, "bdf2", tol_T=0.01) for k in range(2)),
                  stress_times=(25.0,), time_ratio=2.0, formal_time=2.0)
    out = tmp_path / "full"

    def curve(level, dt):
        return exact(T) + 0.8 * 4.0 ** -level * space_error(T) + \
            3.0 * dt ** 2 * (1 + growth * level) * time_error(T)

    for c in (*st.space, *st.time):
        write_run(out / c.name, T, curve(c.level, c.dt), snapshots=snap(1.0, 0.5))
    for c in st.alt_space:
        write_run(out / c.name, T, curve(c.level, 0.0), snapshots=snap(1.0, 0.5))
    return st, accuracy_report.analyse(st, base=tmp_path)


@pytest.mark.parametrize("growth", [0.0, 0.1])
def test_the_transfer_error_of_the_time_correction_covers_a_level_dependent_time_error(
        tmp_path, growth):
    """The space ladder's time error grows by ``growth`` per level: the reference, which
    carries level 0's time error to level 2 (and extrapolates in space through it), is
    off by about (2 + 1/3) · growth · τ; its transfer error, which the alternative ladder
    (time-converged on levels 0 and 1) measures, covers it within a fifth, and with errors
    that add both are zero.  The missing case is listed, not tabled."""
    _, a = _level_dependent(tmp_path, growth)
    off = np.max(np.abs(a.ref.curves - exact(T)), axis=0)
    tau = np.max(np.abs(3.0 * 0.25 * time_error(T)), axis=0)
    assert off == pytest.approx(7 / 3 * growth * tau, rel=0.2, abs=1e-9)
    assert a.ref.transfer == pytest.approx(off, rel=0.2, abs=1e-9)
    assert np.all(a.ref.error >= off - 1e-9)
    # the check from the time-converged levels alone recovers the solution within its
    # spread, and tells the reference apart where the transfer fails
    check = np.max(np.abs(a.check.curves - exact(T)), axis=0)
    assert np.all(check <= a.check.spread + 1e-9)
    assert a.check.difference == pytest.approx(off, abs=np.max(a.check.spread) + 1e-9)
    block = accuracy_report.render(a, "test", 1, "x.png")
    assert "### Check of the reference" in block
    assert "no stored run" in block and "P level 0, BE, Δt 0.5 s." in block
    assert "| P level 0" not in block


def test_check_reference_prints_the_reference_against_its_second_estimate(
        tmp_path, monkeypatch, capsys):
    """scripts/check_reference.py on stored runs and a stored reference: the difference of
    the two estimates per probe, and each stored run against both (the exact one, written
    as a further run, is off the check by nothing at order 2)."""
    import importlib.util
    st, a = _level_dependent(tmp_path, 0.1)
    write_run(tmp_path / "exact", T, exact(T))
    monkeypatch.setitem(cv.STUDIES, "full", st)
    monkeypatch.setattr(cv, "load_reference", lambda scene: a.ref)
    spec = importlib.util.spec_from_file_location("check_reference",
                                                  ROOT / "scripts" / "check_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--orders", "2", "2", "2", "2",
                     "--runs", str(tmp_path / "exact")]) == 0
    lines = capsys.readouterr().out.splitlines()
    row = next(x for x in lines if x.startswith("| exact |"))
    against_check = [float(v) for v in row.split("|")[3].split("/")]
    assert max(against_check) < 1e-9
    diff = [float(x.split("|")[4]) for x in lines[2:6]]
    assert diff == pytest.approx(np.max(np.abs(a.ref.curves - exact(T)), axis=0), rel=1e-3)


def test_case_error_is_the_offset_and_the_report_is_written(synthetic, tmp_path):
    st, base, _, _ = synthetic
    a = accuracy_report.analyse(st, base)
    row = next(r for r in a.rows if r["case"].mesh == "P")
    assert np.allclose(row["probe"], 0.05, atol=1e-9)
    assert row["stress_max"] == pytest.approx(0.01, rel=1e-9)
    doc = tmp_path / "docs" / "accuracy.md"
    accuracy_report.write_report([a], doc, "test", 1)
    text = doc.read_text()
    assert "Scene `scene`" in text and doc.with_name("accuracy_scene.png").is_file()
    ref = np.loadtxt(doc.parent / "reference" / "scene_probes.csv", delimiter=",", skiprows=2)
    assert np.max(np.abs(ref[:, 1:] - exact(T))) < 1e-5  # written with 6 decimals


def test_a_scene_rewrites_its_own_block_and_keeps_the_others(synthetic, tmp_path):
    """``--scene X`` rewrites X's block only: another scene's block and the hand-written
    text after the blocks stay as they were."""
    st, base, _, _ = synthetic
    a = accuracy_report.analyse(st, base)
    doc = tmp_path / "docs" / "accuracy.md"
    accuracy_report.write_report([a], doc, "first", 1)
    other = "<!-- BEGIN GENERATED by scripts/convergence.py: other -->\nkept\n" \
        "<!-- END GENERATED by scripts/convergence.py: other -->\n"
    doc.write_text(doc.read_text() + "\n" + other + "\n## What the numbers say\n\nprose\n")
    accuracy_report.write_report([a], doc, "second", 1)
    text = doc.read_text()
    assert text.count("Scene `scene`") == 1 and "`second`" in text and "`first`" not in text
    assert other in text and text.endswith("## What the numbers say\n\nprose\n")
    assert text.index("Scene `scene`") < text.index("kept")


def test_adaptive_curves_are_interpolated_within_each_load_stage():
    t = np.array([0.0, 0.1, 0.4, 1.0, 25.0, 25.2, 26.0, 50.0])
    v = np.column_stack([np.where(t <= 25, t, 50 - t)] * 4)
    curves = cv.ProbeCurves(t, ("a", "b", "c", "d"), v)
    got = cv.interp_curves(curves, np.array([0.5, 24.5, 25.0, 25.5, 40.0]))
    assert np.allclose(got[:, 0], [0.5, 24.5, 25.0, 24.5, 10.0])


def _quick(script: str, out) -> str:
    """Run ``scripts/<script> --quick --out out``; its report's text."""
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--quick",
                        "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return r.stdout.strip().splitlines()[-1]


@pytest.mark.serial  # the script starts mpirun itself
@pytest.mark.slow
def test_convergence_quick_runs(tmp_path):
    assert _quick("convergence.py", tmp_path) == f"report: {tmp_path / 'accuracy.md'}"
    text = (tmp_path / "accuracy.md").read_text()
    assert "### Error of each configuration" in text and "tol_T 0.3 K" in text
    assert "### Do the space and time errors add?" in text


def test_stored_reference_loads_back(synthetic, tmp_path):
    """load_reference reads what write_report stores: curves, error estimates, stress."""
    st, base, _, _ = synthetic
    a = accuracy_report.analyse(st, base)
    doc = tmp_path / "docs" / "accuracy.md"
    accuracy_report.write_report([a], doc, "test", 1)
    ref = cv.load_reference("scene", doc.parent / "reference")
    assert ref.labels == a.ref.labels and np.allclose(ref.t, a.ref.t)
    assert np.max(np.abs(ref.curves - a.ref.curves)) < 1e-6
    assert np.allclose(ref.error, a.ref.error, rtol=2e-3, atol=1e-12)
    assert ref.stress == pytest.approx(a.ref.stress, rel=1e-7)
    row = cv.case_error(base / "scene" / st.configs[0].name, ref)
    assert np.allclose(row["probe"], 0.05, atol=1e-5)


@pytest.mark.serial  # the script starts mpirun itself
def test_work_precision_quick_runs(tmp_path):
    assert _quick("work_precision.py", tmp_path) == f"report: {tmp_path / 'performance.md'}"
    text = (tmp_path / "performance.md").read_text()
    assert "### Scene `smoke`" in text and "degree 2" in text
    rows = [line for line in text.splitlines() if line.startswith("| T level 0")]
    assert len(rows) == 3 and all(" – | – |" not in row for row in rows)
    assert (tmp_path / "work_precision.png").is_file()


def test_a_shipped_config_case_takes_only_its_vertex_layers():
    """A case of a shipped config runs the file as it is, or with the vertex rule in the
    layers it names: its own folder, label and one override, and no mesh or time keys."""
    plain = cv.Case("config", config="configs/accurate/full.yaml")
    top = cv.Case("config", config="configs/accurate/full.yaml", vertex_layers=cv.TOP_LAYERS)
    assert plain.overrides((12.5, 25.0)) == []
    assert top.overrides((12.5, 25.0)) == [
        "physics.vertex_layers=[stratum_corneum, viable_epidermis]"]
    assert (plain.name, top.name) == ("accurate_full", "accurate_full_vsc-ve")
    assert accuracy_report._case_label(top) == (
        "`configs/accurate/full.yaml`, vertex rule in stratum corneum and viable epidermis")
    assert top in cv.STUDIES["full"].configs


def test_a_shipped_config_case_with_overrides_ends_at_its_time():
    """A stress case of a shipped config runs the file with its ``sets`` and ends at
    ``t_end``, with fields there only; its folder names the end time and the tag."""
    c = cv.Case("config", config="configs/accurate/full.yaml", t_end=12.5,
                sets=("mesh.outer_cells=28", "mesh.outer_progression=1.118"), tag="outer28")
    assert c.overrides((12.5, 25.0)) == ["mesh.outer_cells=28", "mesh.outer_progression=1.118",
                                         "time.t_end=12.5", "output.fields_at=[12.5]"]
    assert c.name == "accurate_full_to12.5_outer28"
    assert accuracy_report._case_label(c) == (
        "`configs/accurate/full.yaml`, mesh.outer_cells=28, mesh.outer_progression=1.118, "
        "to 12.5 s")
    names = [s.name for s in cv.STUDIES["full"].stress_cases]
    assert "accurate_full_to12.5" in names and len(set(names)) == len(names) >= 2
    assert not set(names) & {x.name for x in cv.STUDIES["full"].cases}


def test_stress_cases_are_reported_by_their_signed_stress_errors(synthetic, tmp_path):
    """A stress case 5 % too stiff in the force and 2 % low in the mean stress is
    reported so, in its own table and not among the configurations; an unrun one is
    listed as missing."""
    import dataclasses

    st, base, _, _ = synthetic
    cases = (cv.Case("config", config="s.yaml", t_end=25.0, sets=("mesh.outer_cells=9",),
                     tag="o9"),
             cv.Case("config", config="s.yaml", t_end=25.0, tag="unrun"))
    st = dataclasses.replace(st, stress_cases=cases)
    t = T[T <= 25.0]
    write_run(base / "scene" / cases[0].name, t, exact(t), snapshots=snap(1.05, 0.49))
    a = accuracy_report.analyse(st, base)
    text = "\n".join(accuracy_report._scene_section(a))
    section = text.split("### Which cells carry the stress error", 1)[1]
    row = next(x for x in section.splitlines() if "mesh.outer_cells=9" in x).split("|")
    assert [c.strip() for c in row[6:10]] == ["1.05", "+5 %", "0.49", "-2 %"]
    assert "mesh.outer_cells=9" not in text.split("### Error of each configuration")[1] \
        .split("### Which cells")[0]
    assert "`s.yaml`, to 25 s" in text.split("no stored run")[1]
