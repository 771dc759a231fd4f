"""Bad input: one clear message naming file, key path and value; no traceback, no output."""

import subprocess
import sys
from dataclasses import is_dataclass

import pytest
import yaml

from conftest import CONFIGS, ROOT
from skin_fenicsx.config import (PAPER_CELLS, PAPER_LAYERS, Config, ConfigError, SolverSpec,
                                 config_from_dict, config_keys, key_kind, load_config)
from skin_fenicsx.app.config_doc import reference_markdown

GOOD = (CONFIGS / "demo.yaml").read_text()

# (yaml text, words that must all appear in the message)
CASES = {
    "unknown top key with suggestion": ("name: x\nphysiks: {mechanics: true}\n",
                                        ["physiks", "did you mean 'physics'"]),
    "unknown nested key": ("time: {dt_mx: 0.5}\n", ["time.dt_mx", "did you mean 'dt_max'"]),
    "unknown layer key": ("layers: [{name: dermis, thicknes: 1.0}]\n",
                          ["layers[0].thicknes", "did you mean 'thickness'"]),
    "nu at 0.5": ("layers: [{name: dermis, nu: 0.5}]\n", ["layers[0].nu", "0.5"]),
    "nu below -1": ("layers: [{name: dermis, nu: -1.0}]\n", ["layers[0].nu", "-1.0"]),
    "negative thickness": ("layers: [{name: dermis, thickness: -1.5}]\n",
                           ["layers[0].thickness", "-1.5", "positive"]),
    "zero modulus": ("layers: [{name: dermis, E: 0}]\n", ["layers[0].E", "0.0", "positive"]),
    "negative conductivity": ("layers: [{name: fat, thickness: 1, E: 1, nu: 0.3, rho: 1e-6, "
                              "k0: -0.2, c: 3e6, omega_b: 0, q_met: 0, alpha: 0}]\n",
                              ["layers[0].k0", "-0.2"]),
    "zero heat capacity": ("layers: [{name: dermis, c: 0.0}]\n", ["layers[0].c", "0.0"]),
    "zero time step": ("time: {dt_max: 0}\n", ["time.dt_max", "0.0", "positive"]),
    "negative time step": ("time: {dt_initial: -0.1}\n", ["time.dt_initial", "-0.1"]),
    "temperature below 0 K": ("surface: {T_ext: -300}\n",
                              ["surface.T_ext", "-300", "absolute zero"]),
    "core temperature below 0 K": ("T_core: -274\n", ["T_core", "-274", "absolute zero"]),
    "patch larger than block": ("indenter: {half_width: 13.0}\n",
                                ["indenter.half_width", "13.0", "does not fit"]),
    "stages out of order": ("indenter: {t_press: 30.0, t_release: 20.0}\n",
                            ["indenter.t_release", "20.0", "after stage I"]),
    "wrong type string for number": ("time: {dt_max: fast}\n", ["time.dt_max", "'fast'", "number"]),
    "wrong type bool": ("physics: {mechanics: 'yes'}\n",
                        ["physics.mechanics", "'yes'", "true or false"]),
    "wrong type integer": ("mesh: {patch_cells: 2.5}\n", ["mesh.patch_cells", "2.5", "integer"]),
    "section not a mapping": ("time: 5\n", ["time", "5", "mapping"]),
    "layers not a list": ("layers: dermis\n", ["layers", "'dermis'", "list"]),
    "missing required key of a new layer": ("layers: [{name: muscle, thickness: 2.0}]\n",
                                            ["layers[0].", "required key is missing"]),
    "missing layer name": ("layers: [{thickness: 2.0}]\n", ["layers[0].name", "required"]),
    "bad choice": ("mesh: {cell_type: prism}\n", ["mesh.cell_type", "'prism'", "hexahedron"]),
    "bad area ratio": ("physics: {area_ratio: exact}\n", ["physics.area_ratio", "'exact'"]),
    "missing mesh file": ("mesh: {file: no_such_mesh.msh}\n",
                          ["mesh.file", "no_such_mesh.msh", "does not exist"]),
    "no field solved": ("physics: {mechanics: false, temperature: false}\n",
                        ["physics", "at least one"]),
    "probe outside block": ("output: {probe_depths: [0.01, 7.0]}\n",
                            ["output.probe_depths", "7.0"]),
    "indentation through the block": ("indenter: {depth: 6.0}\n",
                                      ["indenter.depth", "6.0", "block thickness (6 mm"]),
    "indentation through a thin layer": ("layers: [{name: dermis, thickness: 1.0}]\n"
                                         "indenter: {depth: 1.5}\n",
                                         ["indenter.depth", "1.5", "thickness (1 mm"]),
    "snapshot after the end": ("time: {t_end: 10.0}\noutput: {fields_at: [5.0, 25.0]}\n",
                               ["output.fields_at", "25.0", "[0, 10]"]),
    "snapshot before the start": ("output: {fields_at: [-1.0, 50.0]}\n",
                                  ["output.fields_at", "-1.0", "[0, 50]"]),
    "vertex rule in an unknown layer": ("physics: {vertex_layers: [stratum_corneum, epidermis]}\n",
                                        ["physics.vertex_layers[1]", "'epidermis'",
                                         "not a layer", "viable_epidermis"]),
    "vertex rule in some layers and in all": ("physics: {heat_quadrature: vertex, "
                                              "vertex_layers: [dermis]}\n",
                                              ["physics.vertex_layers", "['dermis']",
                                               "every layer"]),
    "malformed yaml": ("time: {dt_max: 0.5\nname: x\n", ["malformed YAML", "line"]),
    "top level not a mapping": ("- a\n- b\n", ["top level", "mapping"]),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_config_is_named_in_one_message(tmp_path, name):
    text, words = CASES[name]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)), msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    assert "\n" not in msg


def test_good_configs_load():
    for path in sorted(CONFIGS.glob("*.yaml")):
        cfg = load_config(path)
        assert cfg.layers and cfg.time.dt_max > 0


def test_unreadable_config(tmp_path):
    path = tmp_path / "dir.yaml"
    path.mkdir()
    with pytest.raises(ConfigError, match="does not exist|cannot read"):
        load_config(path)


def test_celsius_converted_to_kelvin_at_the_boundary():
    cfg = config_from_dict({"T_core": 36.0, "surface": {"T_ext": 20.0},
                            "indenter": {"T_press": 80.0}})
    assert cfg.T_core == pytest.approx(309.15)
    assert cfg.T_initial == pytest.approx(309.15)
    assert cfg.surface.T_ext == pytest.approx(293.15)
    assert cfg.indenter.T_press == pytest.approx(353.15)


def test_every_default_is_declared_once():
    """A key without a rule between keys reads, when absent, as its dataclass default."""
    cfg = config_from_dict({})
    for f in config_keys(Config):
        kind = key_kind(Config, f.name)
        if is_dataclass(kind):
            for g in config_keys(kind):
                if not g.metadata["resolves"]:
                    assert getattr(getattr(cfg, f.name), g.name) == g.default, \
                        f"{f.name}.{g.name}"
        elif not f.metadata["resolves"]:
            assert getattr(cfg, f.name) == f.default, f.name
    for layer in cfg.layers:
        assert layer.cells == PAPER_CELLS[layer.name]
        assert {k: getattr(layer, k) for k in PAPER_LAYERS[layer.name]} == \
            PAPER_LAYERS[layer.name]


def test_sentinel_defaults_resolve_from_other_keys():
    cfg = config_from_dict({"T_core": 36.0, "indenter": {"t_press": 10.0, "t_release": 30.0},
                            "time": {"dt_max": 0.25}})
    assert cfg.name == "scene" and cfg.T_initial == cfg.T_core
    assert cfg.time.t_end == 30.0 and cfg.time.dt_initial == 0.25
    assert cfg.output.fields_at == (10.0, 30.0) and cfg.output.probe_depths is None
    assert cfg.solver.linear == "fieldsplit" and cfg.mesh.file is None
    assert SolverSpec().linear == "mumps"  # built in code, without a scene


def test_config_reference_is_up_to_date():
    """docs/config.md is generated from the declarations (scripts/config_reference.py)."""
    from skin_fenicsx.evidence.docs_registry import strip_stamps

    assert strip_stamps((ROOT / "docs" / "config.md").read_text()) == reference_markdown(), \
        "docs/config.md is stale: run scripts/config_reference.py"


@pytest.mark.serial
@pytest.mark.parametrize("command", ["run", "validate"])
def test_cli_reports_bad_config_without_traceback_or_output(tmp_path, command):
    path = tmp_path / "bad.yaml"
    path.write_text(GOOD.replace("time: {t_end: 50.0, dt_max: 0.5}", "time: {dt_max: -1}"))
    out = tmp_path / "out"
    args = [sys.executable, "-m", "skin_fenicsx", command, str(path)]
    if command == "run":
        args += ["--output", str(out)]
    proc = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "time.dt_max" in err[0] and "-1" in err[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists() and not (tmp_path / "results").exists()


@pytest.mark.serial
def test_cli_validate_accepts_a_good_config(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "skin_fenicsx", "validate",
                           str(CONFIGS / "demo.yaml")], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "valid scene 'demo'" in proc.stdout


@pytest.mark.parametrize("change, expect", [
    ({"physics": {"volumetric": "fbar"}, "nu": 0.4999}, "collapsing"),
    ({"physics": {"volumetric": "fbar"}, "indenter": {"depth": 5.0}}, "5 mm indentation"),
    ({"nu": 0.499}, "lock"),
    ({}, None),
    ({"physics": {"volumetric": "mixed"}, "nu": 0.4999}, None),
    ({"physics": {"volumetric": "mixed"}, "indenter": {"depth": 5.0}}, "crushed onto"),
    ({"physics": {"volumetric": "mixed"}, "indenter": {"depth": 4.5}}, "(subcutaneous_fat, 4.4"),
    ({"physics": {"volumetric": "mixed"}, "indenter": {"depth": 4.0}}, None),
    ({"physics": {"volumetric": "fbar", "mechanics": True}, "indenter": {"depth": 0.0},
      "nu": 0.4999}, None),  # nothing pressed: no load reversal
])
def test_known_risks_warn_of_the_recorded_failures(change, expect):
    """`validate` (and `run`) warn where docs/stability.md records a failure; the shipped
    scenes raise no warning."""
    from skin_fenicsx.config import known_risks

    data = yaml.safe_load((CONFIGS / "demo.yaml").read_text())
    change = dict(change)
    nu = change.pop("nu", None)
    for sec, vals in change.items():
        data.setdefault(sec, {}).update(vals)
    if nu is not None:
        for layer in data["layers"]:
            layer["nu"] = nu
    risks = known_risks(config_from_dict(data))
    if expect is None:
        assert risks == []
    else:
        assert len(risks) == 1 and expect in risks[0], risks


def test_shipped_configs_carry_no_known_risk():
    from skin_fenicsx.config import known_risks

    for path in sorted(CONFIGS.glob("*.yaml")):
        assert known_risks(load_config(path)) == [], path


# ------------------------------------------------------------------ duplicate keys
@pytest.mark.parametrize("text, key, lines", [
    ("name: x\nindenter: {depth: 3}\ntime: {dt_max: 1}\nindenter: {depth: 4}\n",
     "indenter", (2, 4)),
    ("indenter:\n  depth: 3\n  t_press: 10\n  depth: 4\n", "indenter.depth", (2, 4)),
    ("layers:\n  - {name: dermis}\n  - name: subcutaneous_fat\n    cells: 2\n"
     "    cells: 3\n", "layers[1].cells", (4, 5)),
    ("time: {dt_max: 1, dt_max: 2}\n", "time.dt_max", (1, 1)),
])
def test_a_key_given_twice_names_the_key_and_both_lines(tmp_path, text, key, lines):
    path = tmp_path / "twice.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: {key} is given twice"), msg
    assert f"at line {lines[0]} and at line {lines[1]}" in msg, msg


def test_the_same_name_in_different_mappings_is_no_duplicate(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("layers:\n  - {name: dermis, cells: 2}\n  - {name: subcutaneous_fat, "
                    "cells: 3}\nblood: {rho: 1.06e-6, c: 3.77e6}\nsurface: {h: 0.008}\n")
    cfg = load_config(path)
    assert [la.cells for la in cfg.layers] == [2, 3]


def test_shipped_configs_and_studies_have_no_duplicate_key():
    from skin_fenicsx.config import load_yaml

    files = sorted(CONFIGS.rglob("*.yaml"))
    assert len(files) > 10
    for path in files:
        assert isinstance(load_yaml(path), dict), path


# ------------------------------------------------------------------- defaults once
def _config_key_names() -> set:
    import skin_fenicsx.config as C

    return {f.name for cls in vars(C).values()
            if isinstance(cls, type) and is_dataclass(cls) and cls.__module__ == C.__name__
            for f in config_keys(cls)}


def _fallbacks(path, names: set, root=ROOT) -> list:
    """getattr(x, "<config key>", default) anywhere in ``path``, and .get("<config key>",
    default) in the modules that only see config records (model/, solve/)."""
    import ast

    records = path.parent.name in ("model", "solve")
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call):
            continue
        f, args = node.func, node.args
        key = None
        if isinstance(f, ast.Name) and f.id == "getattr" and len(args) == 3:
            key = args[1]
        elif records and isinstance(f, ast.Attribute) and f.attr == "get" and len(args) == 2:
            key = args[0]
        if isinstance(key, ast.Constant) and key.value in names:
            out.append(f"{path.relative_to(root)}:{node.lineno} {key.value}")
    return out


def test_no_config_default_is_stated_outside_the_declarations():
    """A config value is read from its record, which always has it: no fallback default
    outside skin_fenicsx/config.py (where the one default is declared)."""
    names = _config_key_names()
    assert {"domain_fraction", "heat_quadrature", "tol_T", "mumps_ooc"} <= names
    found = [hit for path in sorted((ROOT / "skin_fenicsx").rglob("*.py"))
             if path.name != "config.py" for hit in _fallbacks(path, names)]
    assert not found, "fallback defaults of config keys: " + "; ".join(found)


def test_the_fallback_check_sees_one(tmp_path):
    f = tmp_path / "solve" / "m.py"
    f.parent.mkdir()
    f.write_text("def f(s, d):\n    return getattr(s, 'domain_fraction', 0.0), "
                 "d.get('tol_T', None)\n")
    hits = [h.split()[-1] for h in _fallbacks(f, _config_key_names(), tmp_path)]
    assert hits == ["domain_fraction", "tol_T"]
