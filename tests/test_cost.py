"""The estimate of a scene's size and cost before it runs (skin_fenicsx/cost.py), the
refusal of a scene that cannot fit in memory, and the warnings on SI-looking magnitudes."""

import subprocess
import sys

import pytest

from conftest import CONFIGS
from skin_fenicsx import cost
from skin_fenicsx.app.overrides import load_config_with
from skin_fenicsx.config import ConfigError, _estimated_dofs, load_config, unit_warnings

DEMO, FULL = CONFIGS / "demo.yaml", CONFIGS / "full.yaml"


@pytest.mark.parametrize("path, sets, dofs", [
    # dofs of runs recorded in docs/scaling.md and docs/direct_cost.json
    (DEMO, [], 6000), (FULL, [], 92500), (DEMO, ["mesh.refine=2"], 312132),
    (DEMO, ["physics.volumetric=mixed"], 35907),
    (DEMO, ["physics.volumetric=mixed", "mesh.refine=1"], 265506),
    (FULL, ["physics.volumetric=mixed"], 595194),
])
def test_the_dof_estimate_is_the_count_of_the_runs(path, sets, dofs):
    assert _estimated_dofs(load_config_with(path, sets)) == dofs


def test_the_estimate_reproduces_its_measured_rows():
    """At the sizes of its measured rows the power law gives the measured values."""
    for lo, hi, _ in cost.STACK_COSTS.values():
        a, b = (lo.dofs / lo.ranks, lo.mb_per_rank), (hi.dofs / hi.ranks, hi.mb_per_rank)
        ta, tb = (a[0], lo.s_per_step), (b[0], hi.s_per_step)
        for n, mb, s in (a + ta[1:], b + tb[1:]):
            assert cost._power_law(n, a, b, cost.FOOTPRINT_MB) == pytest.approx(mb)
            assert cost._power_law(n, ta, tb) == pytest.approx(s)


def test_memory_grows_with_the_mesh_and_falls_with_ranks():
    a = cost.estimate(load_config(FULL), 1)
    b = cost.estimate(load_config(FULL), 2)
    c = cost.estimate(load_config_with(FULL, ["mesh.refine=1"]), 2)
    assert a.stack == b.stack == "fieldsplit-mg"
    assert a.mb_per_rank > b.mb_per_rank and c.mb_per_rank > 4 * b.mb_per_rank
    assert c.s_per_step > 4 * b.s_per_step and a.steps == 100


def test_demo_at_refine_6_is_refused_naming_the_key_and_the_memory():
    cfg = load_config_with(DEMO, ["mesh.refine=6"])
    with pytest.raises(ConfigError) as exc:
        cost.check_fits(cfg, 1, memory_mb=24000.0)
    msg = str(exc.value)
    assert "mesh.refine = 6" in msg and "1.19e+09 dofs" in msg and "24000 MB" in msg
    with pytest.raises(ConfigError, match="12000 MB per rank"):
        cost.check_fits(cfg, 2, memory_mb=24000.0)


@pytest.mark.parametrize("path", [DEMO, FULL])
def test_the_shipped_scenes_fit(path):
    cfg = load_config(path)
    cost.check_fits(cfg, 1, memory_mb=24000.0)  # this machine: 24 GB
    cost.check_fits(cfg, 1)
    cost.check_fits(cfg, 2)


def test_a_small_machine_refuses_what_a_large_one_runs():
    cfg = load_config(FULL)
    est = cost.estimate(cfg, 1)
    cost.check_fits(cfg, 1, memory_mb=2 * est.mb_per_rank)
    with pytest.raises(ConfigError, match="mesh.patch_cells"):
        cost.check_fits(cfg, 1, memory_mb=0.5 * est.mb_per_rank)


@pytest.mark.serial
def test_cli_validate_prints_the_estimate_and_refuses_refine_6(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "skin_fenicsx", *map(str, args)],
                              capture_output=True, text=True, cwd=tmp_path)

    ok = cli("validate", DEMO, "--ranks", "2")
    assert ok.returncode == 0, ok.stderr
    assert "estimate: 6000 dofs" in ok.stdout and "MB per rank on 2 rank(s)" in ok.stdout
    assert "s per step" in ok.stdout and "docs/scaling.md" in ok.stdout
    for command, extra in (("validate", []), ("run", ["--output", tmp_path / "r"])):
        bad = cli(command, DEMO, "--set", "mesh.refine=6", *extra)
        assert bad.returncode == 2 and "mesh.refine = 6" in bad.stderr, bad.stderr
        assert "cannot fit" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "r").exists()


# ------------------------------------------------------------------ SI magnitudes
@pytest.mark.parametrize("sets, key, value", [
    (["layers.dermis.rho=1190"], "layers.dermis.rho = 1190 kg/mm³", "1.19e-06"),
    (["layers.dermis.c=3300"], "layers.dermis.c = 3300 N mm/(kg K)", "3.3e+06"),
    (["layers.subcutaneous_fat.E=10200"], "layers.subcutaneous_fat.E = 10200 N/mm²",
     "0.0102"),
    (["blood.rho=1060"], "blood.rho = 1060 kg/mm³", "1.06e-06"),
    (["layers.dermis.k0=445"], "layers.dermis.k0 = 445 N/(s K)", "W/(m K)"),
])
def test_si_looking_magnitudes_are_warned_of(sets, key, value):
    warnings = unit_warnings(load_config_with(DEMO, sets))
    assert len(warnings) == 1 and key in warnings[0] and value in warnings[0], warnings


def test_shipped_configs_raise_no_unit_warning():
    files = [p for p in sorted(CONFIGS.rglob("*.yaml")) if "studies" not in p.parts]
    assert len(files) > 10
    for path in files:
        assert unit_warnings(load_config(path)) == [], path
