"""Sensitivities of the damage Ω and of the burn depth (with ``damage.model`` and
``sensitivity.parameters``), carried by :class:`skin_fenicsx.solve.sensitivity.SensitivityOutput`.

Ω at a node grows by I(ϑ_a, ϑ_b; A, E_a) over each accepted step, ϑ linear from the
last accepted state a to the new one b (:func:`skin_fenicsx.model.damage.step_integral`).
Its sensitivity to a parameter p follows the same steps,

    p dΩ/dp += ∂I/∂ϑ_a · p s_ϑ,a + ∂I/∂ϑ_b · p s_ϑ,b (+ p ∂I/∂p for A and E_a),

with s_ϑ the temperature part of the forward sensitivity.  The partial derivatives of I
are central differences of the exact step integral (δϑ = 1e-4 K, relative 1e-6 for E_a;
their truncation error is below 1e-8 relative, far under that of the solution).
``damage.A`` and ``damage.Ea`` scale A and E_a of every range and layer together;
A ∂I/∂A = I.  The burn depth of each level on the line A-B is the contour of the nodal
Ω; its derivative is that of the interpolation that finds it
(:func:`skin_fenicsx.output.injury.contour_depth_derivative`), with the depth's own change by
the displacement sensitivity.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from dolfinx import fem

from ..model.damage import ArrheniusModel, step_integral
from ..output.injury import axis_points, contour_depth_derivative, node_groups
from ..output.points import PointEvaluator

__all__ = ["DAMAGE_PARAMETERS", "OmegaSensitivity"]

#: The damage model's own sensitivity parameters.
DAMAGE_PARAMETERS = ("damage.A", "damage.Ea")

_DT = 1e-4  # K, the temperature step of the differences of I
_DE = 1e-6  # relative step of E_a


def _scaled_Ea(model: ArrheniusModel, factor: float) -> ArrheniusModel:
    return replace(model, ranges=tuple(replace(r, Ea=None, Ea_over_R=r.a * factor)
                                       for r in model.ranges))


class OmegaSensitivity:
    """p dΩ/dp at every ϑ node; p d(depth)/dp of each burn level on the line A-B."""

    def __init__(self, problem, cfg, names: list[str]):
        self.problem, self.cfg = problem, cfg
        self.names = list(names)
        self.groups = node_groups(problem)
        n = len(problem.omega.x.array)
        self.d_omega = {name: np.zeros(n) for name in self.names}
        self.theta = None
        self.s_theta = {name: np.zeros(n) for name in self.names}
        self.levels = cfg.damage.levels
        pts = axis_points(problem.mesh)
        self.axis = PointEvaluator(problem.mesh, pts, "points of the line A-B")
        self.axis_depth = cfg.thickness - pts[:, 2]
        self._f = fem.Function(problem.omega.function_space)

    def start(self) -> None:
        self.theta = self.problem.temperature().x.array.copy()

    def step(self, dt: float, s_theta_new: dict) -> None:
        """Add the accepted step (ϑ now in the problem; ``s_theta_new``: name -> p s_ϑ)."""
        theta = self.problem.temperature().x.array.copy()
        for model, dofs in self.groups:
            a, b = self.theta[dofs], theta[dofs]

            def I(x, y, m=model):  # noqa: E743 - the step integral
                return step_integral(m, x, y, dt)

            dIa = (I(a + _DT, b) - I(a - _DT, b)) / (2 * _DT)
            dIb = (I(a, b + _DT) - I(a, b - _DT)) / (2 * _DT)
            for name in self.names:
                inc = dIa * self.s_theta[name][dofs]
                if name in s_theta_new:
                    inc += dIb * s_theta_new[name][dofs]
                if name == "damage.A":
                    inc += I(a, b)
                elif name == "damage.Ea":
                    hi, lo = _scaled_Ea(model, 1 + _DE), _scaled_Ea(model, 1 - _DE)
                    inc += (step_integral(hi, a, b, dt) - step_integral(lo, a, b, dt)) / \
                        (2 * _DE)
                self.d_omega[name][dofs] += inc
        self.theta = theta
        for name in self.names:
            self.s_theta[name] = s_theta_new.get(name, np.zeros_like(theta)).copy()

    def at(self, evaluate, name: str) -> np.ndarray:
        """p dΩ/dp at the points of ``evaluate`` (a PointEvaluator)."""
        self._f.x.array[:] = self.d_omega[name]
        return evaluate(self._f)[:, 0]

    def depth_derivatives(self, name: str, s_values) -> list[float]:
        """p d(depth)/dp of each level's contour on A-B (mm); ``s_values``: the state's
        sensitivity to the parameter (an array of the state space), or None."""
        p = self.problem
        omega = self.axis(p.omega)[:, 0]
        d_omega = self.at(self.axis, name)
        depth = self.axis_depth
        d_depth = np.zeros_like(depth)
        u = p.displacement()
        if u is not None:
            uz = self.axis(u)[:, 2]  # evaluated before the copy is reused for s_u
            depth = depth + (uz[0] - uz)
            if s_values is not None:
                duz = self.axis(p._extract("u", s_values))[:, 2]
                d_depth = duz[0] - duz
        return [contour_depth_derivative(depth, omega, d_depth, d_omega, lv)
                for lv in self.levels]

    # the checkpoint: dΩ/dp and the s_ϑ of the last accepted state, per parameter
    def fields(self) -> dict:
        if getattr(self, "_fields", None) is None:
            V = self.problem.omega.function_space
            self._fields = {f"{kind}_{name}": fem.Function(V) for name in self.names
                            for kind in ("sensitivity_omega", "sensitivity_theta")}
        return self._fields

    def before_save(self) -> None:
        for name in self.names:
            self.fields()[f"sensitivity_omega_{name}"].x.array[:] = self.d_omega[name]
            self.fields()[f"sensitivity_theta_{name}"].x.array[:] = self.s_theta[name]

    def after_load(self) -> None:
        for name in self.names:
            self.d_omega[name] = self.fields()[f"sensitivity_omega_{name}"].x.array.copy()
            self.s_theta[name] = self.fields()[f"sensitivity_theta_{name}"].x.array.copy()
