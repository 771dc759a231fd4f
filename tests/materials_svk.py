"""A Saint Venant–Kirchhoff law with thermal expansion and fibre conduction, for the tests.

It lives here, not in the package, to show that a material law is one module plus its
registration: nothing else in skin_fenicsx knows it.

Ψ = ½λ (tr E)² + μ E:E − 3ακ(ϑ − ϑ0) ln J + c_F[ϑ − ϑ0 − ϑ ln(ϑ/ϑ0)],  E = ½(C − I),

so S = λ tr(E) I + 2μE − 3ακ(ϑ − ϑ0) C⁻¹ and P = F S.  Conduction: J k = k0 I +
k_f (F a0)⊗(F a0), a fibre a0 convected with the body, from the layer key
``fibre_conduction: {k_f: ..., direction: [x, y, z]}``.
"""

import math

import ufl

from skin_fenicsx.model.constitutive import thermal_volume_change
from skin_fenicsx.model.materials import MaterialLaw, register_law
from skin_fenicsx.model.materials.neo_hookean import bulk_modulus, lame_parameters


def _green(F):
    return 0.5 * (F.T * F - ufl.Identity(F.ufl_shape[0]))


class SaintVenantKirchhoff(MaterialLaw):
    name = "svk_test"
    parameters = ("E", "nu", "rho", "c", "k0", "alpha", "k_f", "a_x", "a_y", "a_z")
    layer_keys = ("fibre_conduction",)

    def layer_values(self, layer, key):
        values = {n: float(getattr(layer, n)) for n in self.parameters[:6]}
        raw = layer.material_keys.get("fibre_conduction", {})
        where = f"{key}.fibre_conduction"
        if not isinstance(raw, dict):
            self.fail(where, raw, "expected a mapping with k_f and direction")
        for k in raw:
            if k not in ("k_f", "direction"):
                self.fail(f"{where}.{k}", raw[k], "unknown key (k_f, direction)")
        k_f = raw.get("k_f", 0.0)
        if isinstance(k_f, bool) or not isinstance(k_f, (int, float)) or k_f < 0:
            self.fail(f"{where}.k_f", k_f, "expected a non-negative number")
        a = raw.get("direction", [1.0, 0.0, 0.0])
        if not (isinstance(a, list) and len(a) == 3
                and all(isinstance(x, (int, float)) for x in a)) or not any(a):
            self.fail(f"{where}.direction", a, "expected three numbers, not all zero")
        norm = math.sqrt(sum(x * x for x in a))
        values.update(k_f=float(k_f), a_x=a[0] / norm, a_y=a[1] / norm, a_z=a[2] / norm)
        return values

    def example_values(self):
        return dict(k_f=0.3, a_x=0.6, a_y=0.0, a_z=0.8)

    def shear_energy(self, F, p):
        lmbda, mu = lame_parameters(p.E, p.nu)
        E = _green(F)
        return 0.5 * lmbda * ufl.tr(E) ** 2 + mu * ufl.inner(E, E)

    def volumetric_energy(self, J, theta, p):
        lmbda, mu = lame_parameters(p.E, p.nu)
        return -3 * p.alpha * bulk_modulus(lmbda, mu) * (theta - p.theta0) * ufl.ln(J)

    def conductivity(self, F, p):
        a = F * ufl.as_vector((p.a_x, p.a_y, p.a_z))
        return p.k0 * ufl.Identity(3) + p.k_f * ufl.outer(a, a)

    def thermal_volume_change(self, theta, p):
        return thermal_volume_change(theta, p.alpha, p.theta0)

    def closed_form_piola(self, F, theta, p):
        lmbda, mu = lame_parameters(p.E, p.nu)
        E = _green(F)
        I = ufl.Identity(3)
        kappa = bulk_modulus(lmbda, mu)
        S = lmbda * ufl.tr(E) * I + 2 * mu * E \
            - 3 * p.alpha * kappa * (theta - p.theta0) * ufl.inv(F.T * F)
        return F * S


SVK = register_law(SaintVenantKirchhoff())
