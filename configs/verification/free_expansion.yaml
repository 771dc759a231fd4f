# Verification 3a: free thermal expansion.  One unconstrained block (symmetry planes
# x = 0, y = 0 and a sliding bottom only), heated uniformly: T_initial = T_core + 30 K
# with every face insulated and no sources, so ϑ stays uniform, and the stretch s solves
# P(sI, ϑ) = 0 (eq. 8 of McBride et al. 2016) with zero stress.  Thermoelastic heating
# is off: it would cool the expanding block (a different closed form).  α is ten times
# the skin's value so the expansion (3 %) is well above the solver tolerance.
# Temperatures in °C.
name: verify-free-expansion
T_core: 37.0
T_initial: 67.0
layers:
  - {name: block, thickness: 1.0, cells: 2, E: 10.2, nu: 0.48, rho: 1.116e-6,
     k0: 0.445, c: 3.3e+6, omega_b: 0.0, q_met: 0.0, alpha: 1.0e-3}
mesh: {cell_type: hexahedron, length: 1.0, width: 1.0, patch_cells: 1, outer_cells: 1}
indenter: {half_width: 0.5, depth: 0.0}
boundary: {top: none, lateral: free, bottom: sliding, bottom_temperature: insulated,
           cooling: false}
physics: {thermoelastic_heating: false, perfusion: false, metabolism: false}
time: {t_end: 1.0, dt_max: 1.0}
solver: {rtol: 1.0e-12, atol_u: 1.0e-11, atol_T: 1.0e-12}
output: {fields_at: [1.0]}
