"""Material laws by name, and the check of a scene's layers against them."""

from __future__ import annotations

from ...config import ConfigError, DEFAULT_MATERIAL
from .base import MaterialLaw

__all__ = ["register_law", "get_law", "law_names", "layer_laws", "DEFAULT_MATERIAL"]

_LAWS: dict[str, MaterialLaw] = {}


def register_law(law: MaterialLaw) -> MaterialLaw:
    """Make ``law`` available as ``layers[i].material: <law.name>``; returns it.

    Registering a name again replaces the law of that name.
    """
    if not isinstance(law, MaterialLaw) or not law.name:
        raise TypeError(f"{law!r} is not a named MaterialLaw")
    _LAWS[law.name] = law
    return law


def law_names() -> tuple[str, ...]:
    """The registered law names, in registration order."""
    return tuple(_LAWS)


def get_law(name: str, key: str = "material") -> MaterialLaw:
    """The law registered as ``name``; a :class:`ConfigError` naming ``key`` and the
    registered laws if there is none."""
    try:
        return _LAWS[name]
    except KeyError:
        raise ConfigError(f"{key} = {name!r}: unknown material law; registered laws: "
                          + ", ".join(_LAWS)) from None


def layer_laws(cfg) -> list[tuple[MaterialLaw, dict[str, float]]]:
    """(law, parameter values) of each layer of a config, top first.

    Raises :class:`ConfigError` (with the config's source) for an unknown law name, a key
    the layer's law does not read, or a bad value of a law-specific key.
    """
    out = []
    for i, layer in enumerate(cfg.layers):
        key = f"layers[{i}]"
        try:
            law = get_law(layer.material, f"{key}.material")
            for k in layer.material_keys:
                if k not in law.layer_keys:
                    known = ", ".join(law.layer_keys) or "none"
                    law.fail(f"{key}.{k}", layer.material_keys[k],
                             f"unknown key (material {law.name} reads: {known})")
            out.append((law, law.layer_values(layer, key)))
        except ConfigError as exc:
            raise ConfigError(f"{cfg.source}: {exc}") from None
    return out
