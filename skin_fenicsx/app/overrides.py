"""Overrides of single config keys, ``--set KEY.PATH=VALUE``, applied to the YAML tree.

A key path names a top-level key (``T_core``), a section key (``indenter.T_press``) or a
layer key by the layer's name (``layers.stratum_corneum.E``).  The value is parsed as a
YAML scalar (``370``, ``1e-6``, ``true``, ``[25, 50]``).  The overridden tree is then
read like a file: every check of :mod:`skin_fenicsx.config` applies, and an error names
the override that caused it.
"""

from __future__ import annotations

import copy
import difflib
from dataclasses import dataclass, is_dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from ..config import (KELVIN, PAPER_LAYERS, Config, ConfigError, Layer, config_from_dict,
                      config_keys, key_kind, load_yaml)

__all__ = ["Override", "parse_override", "apply_overrides", "load_config_with",
           "override_slug", "resolved_value"]


@dataclass(frozen=True)
class Override:
    """One ``KEY.PATH=VALUE``: the text as given, the key path and the parsed value."""
    text: str
    path: tuple[str, ...]
    value: Any

    @property
    def key(self) -> str:
        """The dotted key path."""
        return ".".join(self.path)


def _fail(text: str, why: str):
    raise ConfigError(f"--set {text}: {why}")


def parse_override(text: str) -> Override:
    """Parse ``KEY.PATH=VALUE`` (the value as a YAML scalar or flow list).

    Parameters
    ----------
    text
        The override as given on the command line.

    Returns
    -------
    Override

    Raises
    ------
    ConfigError
        For a missing ``=``, an empty key or a value that is not YAML.
    """
    key, sep, raw = text.partition("=")
    path = tuple(p.strip() for p in key.split("."))
    if not sep or not key.strip() or any(not p for p in path):
        _fail(text, "expected KEY.PATH=VALUE, e.g. indenter.T_press=60")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        _fail(text, f"the value is not a YAML scalar ({getattr(exc, 'problem', exc)})")
    if isinstance(value, Mapping):
        _fail(text, "the value must be a scalar or a list, not a mapping")
    return Override(text=text, path=path, value=value)


def _suggest(name: str, known: Iterable[str]) -> str:
    known = sorted(known)
    hint = difflib.get_close_matches(name, known, n=1)
    return f"did you mean '{hint[0]}'?" if hint else f"known: {', '.join(known)}"


def _layer_slot(tree: dict, o: Override) -> dict:
    """The mapping of the layer named in ``layers.<name>.<key>`` (created from the
    paper's layers when the tree has none)."""
    if len(o.path) != 3:
        _fail(o.text, "a layer key is layers.<layer name>.<key>, e.g. layers.dermis.E")
    layers = tree.get("layers")
    if layers is None:
        layers = tree["layers"] = [{"name": n} for n in PAPER_LAYERS]
    if not isinstance(layers, list):
        _fail(o.text, "the config's layers are not a list")
    names = [layer.get("name") for layer in layers if isinstance(layer, Mapping)]
    if o.path[1] not in names:
        _fail(o.text, f"no layer named '{o.path[1]}'; layers: {', '.join(map(str, names))}")
    known = [f.name for f in config_keys(Layer) if f.name != "name"]
    if o.path[2] not in known:
        _fail(o.text, f"unknown layer key '{o.path[2]}'; {_suggest(o.path[2], known)}")
    return layers[names.index(o.path[1])]


def _slot(tree: dict, o: Override) -> tuple[dict, str]:
    """(mapping, key) where the override's value goes; the key path is checked."""
    head = o.path[0]
    sections = {f.name: key_kind(Config, f.name) for f in config_keys(Config)}
    if head not in sections:
        _fail(o.text, f"unknown key '{head}'; {_suggest(head, sections)}")
    if head == "layers":
        return _layer_slot(tree, o), o.path[2]
    kind = sections[head]
    if not is_dataclass(kind):
        if len(o.path) != 1:
            _fail(o.text, f"'{head}' is a value, not a section")
        return tree, head
    known = [f.name for f in config_keys(kind)]
    if len(o.path) != 2 or o.path[1] not in known:
        name = o.path[1] if len(o.path) > 1 else ""
        _fail(o.text, f"unknown key '{'.'.join(o.path[1:])}' of section '{head}'; "
                      f"{_suggest(name, known)}")
    section = tree.get(head)
    if section is None:
        section = tree[head] = {}
    if not isinstance(section, dict):
        _fail(o.text, f"section '{head}' of the config is not a mapping")
    return section, o.path[1]


def apply_overrides(tree: Mapping | None, overrides: Iterable[Override]) -> dict:
    """A deep copy of the YAML ``tree`` with every override put in place.

    Parameters
    ----------
    tree
        The parsed YAML of a scene.
    overrides
        Applied in order (a later one wins).

    Returns
    -------
    dict
        The new tree; ``tree`` is unchanged.

    Raises
    ------
    ConfigError
        For a key path that names no key, naming the override.
    """
    out = copy.deepcopy(dict(tree or {}))
    for o in overrides:
        slot, key = _slot(out, o)
        slot[key] = o.value
    return out


def _culprit(tree: dict, overrides: list[Override], source: str) -> Override | None:
    """The first override that makes the config invalid on its own."""
    for o in overrides:
        try:
            config_from_dict(apply_overrides(tree, [o]), source=source)
        except ConfigError:
            return o
    return None


def load_config_with(path: str | Path, overrides: Iterable[str] = ()) -> Config:
    """Read a YAML scene, apply ``--set`` overrides and validate the result.

    Parameters
    ----------
    path
        The YAML file.
    overrides
        ``KEY.PATH=VALUE`` texts.

    Returns
    -------
    Config
        With ``overrides`` holding the texts, ``raw`` the overridden tree.

    Raises
    ------
    ConfigError
        The file's error, or one naming the override that is wrong.
    """
    parsed = [parse_override(text) for text in overrides]
    tree = load_yaml(path)
    if not parsed:
        return config_from_dict(tree, source=str(path))
    new = apply_overrides(tree, parsed)
    try:
        cfg = config_from_dict(new, source=str(path))
    except ConfigError as exc:
        bad = _culprit(tree, parsed, str(path))
        names = bad.text if bad is not None else " --set ".join(o.text for o in parsed)
        raise ConfigError(f"--set {names}: {exc}") from None
    return cfg.with_changes(overrides=tuple(o.text for o in parsed))


def override_slug(texts: Iterable[str]) -> str:
    """A folder name from overrides: ``stratum_corneum.E-370__T_press-60``."""
    parts = []
    for text in texts:
        o = parse_override(text)
        key = ".".join(o.path[1:]) if o.path[0] == "layers" else o.path[-1]
        value = "-".join(map(str, o.value)) if isinstance(o.value, list) else str(o.value)
        parts.append(f"{key}-{value}")
    slug = "__".join(parts) or "base"
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in slug)


def resolved_value(cfg: Config, o: Override) -> Any:
    """The value the resolved config holds at the override's key path (temperatures in
    °C, as in the file)."""
    if o.path[0] == "layers":
        value = getattr(next(la for la in cfg.layers if la.name == o.path[1]), o.path[2])
    else:
        value = cfg
        for part in o.path:
            value = getattr(value, part)
    if o.path[-1].startswith("T_") and isinstance(value, float):
        return round(value - KELVIN, 10)
    return list(value) if isinstance(value, tuple) else value
