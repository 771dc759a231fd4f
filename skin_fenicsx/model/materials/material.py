"""The material of a scene: its laws, where each acts, and the law-independent tissue
fields (perfusion, metabolism, blood), as UFL."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import ufl

from .base import MaterialLaw, Parameters

__all__ = ["LawPart", "Material", "piecewise"]


@dataclass(frozen=True)
class LawPart:
    """One material law of a scene and the cells it acts on.

    ``params``: its :class:`Parameters` (with ``theta0``); ``cells``: the cell tags of the
    cell measure's subdomain data where it acts (None: every cell); ``indicator``: a
    piecewise-constant field that is 1 on those cells and 0 elsewhere (None with
    ``cells``), for the output expressions of a scene with several laws.
    """
    law: MaterialLaw
    params: Parameters
    cells: tuple[int, ...] | None = None
    indicator: Any = None

    def measure(self, dx):
        """``dx`` restricted to the part's cells (``dx`` itself for every cell)."""
        return dx if self.cells is None else dx(self.cells)


def piecewise(parts, values):
    """One expression equal to ``values[i]`` on the cells of ``parts[i]`` (the value
    itself for one part): for output expressions, not for the forms."""
    out = values[-1]
    for part, value in zip(parts[-2::-1], values[-2::-1]):
        out = ufl.conditional(ufl.gt(part.indicator, 0.5), value, out)
    return out


@dataclass(frozen=True)
class Material:
    """The laws of a scene and the tissue fields as UFL expressions (piecewise-constant
    functions or constants).

    ``fields``: every law parameter field by name, also read as an attribute
    (``mat.E``); ``c_F`` is the laws' heat capacity per reference volume.
    """
    laws: tuple[LawPart, ...]
    omega_b: Any
    q_met: Any
    rho_b: Any
    c_b: Any
    theta_art: Any
    theta0: Any  # reference temperature ϑ0 = ϑ_core, K
    fields: Mapping[str, Any] = field(default_factory=dict)

    def __getattr__(self, name):
        if name != "fields" and name in self.fields:
            return self.fields[name]
        raise AttributeError(f"{type(self).__name__} has no attribute or field {name!r}")

    @property
    def c_F(self):
        return piecewise(self.laws, [p.law.capacity(p.params) for p in self.laws])

    def thermal_volume_change(self, theta):
        """J_ϑ of the laws at ϑ (an output expression with several laws)."""
        return piecewise(self.laws, [p.law.thermal_volume_change(theta, p.params)
                                     for p in self.laws])

    @classmethod
    def single(cls, law: MaterialLaw, values: Mapping[str, Any], **tissue):
        """The material of one law everywhere: ``values`` its parameters (UFL), ``tissue``
        the other fields (omega_b, q_met, rho_b, c_b, theta_art, theta0)."""
        params = Parameters(dict(values, theta0=tissue["theta0"]))
        return cls(laws=(LawPart(law, params),), fields=dict(values), **tissue)
