"""The config key reference (``docs/config.md``), generated from the declarations in
:mod:`skin_fenicsx.config`: the dataclass fields' metadata and the rules between keys.

``scripts/config_reference.py`` writes the file; a test keeps it up to date.
"""

from __future__ import annotations

import inspect
from dataclasses import MISSING, Field, is_dataclass

from ..config import (CELSIUS, KELVIN, OTHER_LAYER_CELLS, PAPER_CELLS, PAPER_LAYERS, RULES,
                      Config, Layer, config_keys, key_kind)

__all__ = ["reference_markdown"]

_KINDS = {float: "number", int: "integer", bool: "true/false", str: "string",
          "floats": "list of numbers", "strings": "list of names", tuple: "list of layers"}

_INTRO = """\
# Config keys

Generated from the declarations in `skin_fenicsx/config.py` by
`scripts/config_reference.py`; do not edit by hand.

A scene is a YAML mapping of the top-level keys and sections below.  Units: lengths mm,
time s, force N, temperatures °C in the file (held in kelvin once read).  Every key is
optional, except a layer's `name`, and its material keys if that is not a paper name.
Unknown keys and invalid values are errors naming the file, the key path and the value.
A default written as a rule (e.g. "`indenter.t_release`") is resolved from other keys
after every key has been read; so are the checks between keys listed at the end.
"""


def _number(value: float) -> str:
    return f"{value:.12g}"


def _value(value, unit: str) -> str:
    """A default as it would be written in the YAML file."""
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, (int, float)):
        return f"`{_number(round(value - KELVIN, 9) if unit == CELSIUS else value)}`"
    if isinstance(value, tuple):
        return "`[" + ", ".join(_number(v) for v in value) + "]`"
    return f"`{value}`"


def _default(f: Field) -> str:
    meta = f.metadata
    if meta.get("resolves"):
        return (f"`{f.default}`: " if isinstance(f.default, str) else "") + meta["resolves"]
    if f.default is MISSING:
        return "required"
    return _value(f.default, meta["unit"])


def _allowed(f: Field) -> str:
    meta, out = f.metadata, []
    if meta["unit"] == CELSIUS:
        out.append("above -273.15 °C")
    if meta["choices"]:
        out.append("one of " + ", ".join(f"`{c}`" for c in meta["choices"]))
    if meta["check"] is not None:
        out.append(meta["check"].why)
    return "; ".join(out)


def _kind(cls, f: Field) -> str:
    kind = key_kind(cls, f.name)
    return "mapping" if is_dataclass(kind) else _KINDS[kind]


def _table(cls, keys: list[Field]) -> list[str]:
    """One row per key: name, type, unit, default, allowed values, meaning."""
    rows = ["| key | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
    for f in keys:
        cells = (f"`{f.name}`", _kind(cls, f), f.metadata["unit"], _default(f), _allowed(f),
                 f.metadata["help"])
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return rows + [""]


def _top_level() -> list[str]:
    keys = config_keys(Config)
    values = [f for f in keys if f.name != "layers" and not is_dataclass(key_kind(Config, f.name))]
    rows = ["## Top level", "", *_table(Config, values), "Sections:", ""]
    rows += [f"* `{f.name}`: {f.metadata['help']}" for f in keys if f not in values]
    return rows + [""]


def _paper_layers() -> list[str]:
    """Table 1 of the paper: the values a layer named like the paper's takes."""
    keys = [f for f in config_keys(Layer)
            if f.name not in ("name", "material")
            and not f.name.startswith("damage_")]  # not in Table 1
    heads = [f"{f.name} ({f.metadata['unit']})" if f.metadata["unit"] else f.name for f in keys]
    rows = ["| name | " + " | ".join(heads) + " |", "|---" * (len(keys) + 1) + "|"]
    for name, values in PAPER_LAYERS.items():
        row = dict(values, cells=PAPER_CELLS[name])
        rows.append(f"| `{name}` | " + " | ".join(_number(row[f.name]) for f in keys) + " |")
    return rows + [""]


def _layers() -> list[str]:
    rows = ["## `layers`", "",
            "A list of mappings, one per layer, top to bottom (default: the paper's four "
            "layers).  Layer names must differ.  A layer named like one of the paper's takes "
            f"the values below for the keys it omits; any other name needs every material "
            f"key, and has {OTHER_LAYER_CELLS} cells by default.", ""]
    return rows + _table(Layer, config_keys(Layer)) + _paper_layers()


def _sections() -> list[str]:
    rows = []
    for f in config_keys(Config):
        cls = key_kind(Config, f.name)
        if is_dataclass(cls):
            rows += [f"## `{f.name}`: {f.metadata['help']}", "",
                     inspect.getdoc(cls).splitlines()[0], "", *_table(cls, config_keys(cls))]
    return rows


def _rules() -> list[str]:
    rows = ["## Rules between keys", "",
            "Applied in this order once every key has been read; a violation is an error "
            "naming the key and its value.", ""]
    for rule in RULES:
        rows.append("* " + " ".join(inspect.getdoc(rule).split()))
    return rows + [""]


def reference_markdown() -> str:
    """The config key reference, as Markdown.

    Returns
    -------
    str
        The text of ``docs/config.md``: every top-level key, layer key and section key
        with its type, unit, default, allowed values and meaning, the paper's layer
        values, and the rules between keys.
    """
    lines = [_INTRO, *_top_level(), *_layers(), *_sections(), *_rules()]
    return "\n".join(lines).rstrip("\n") + "\n"
