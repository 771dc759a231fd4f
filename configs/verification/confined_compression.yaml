# Verification 3b: homogeneous confined compression of one layer (dermis, Table 1 of
# McBride et al. 2016) to 70 % of its height at a uniform 57 °C.  The whole top face
# moves down by 0.3 mm (indenter data on boundary.top: whole), the sides are confined,
# the bottom is fixed; every face but the top is insulated and the top is held at
# T_press = T_initial, with no sources and no thermoelastic heating, so ϑ stays uniform
# and F = diag(1, 1, 0.7).  Temperatures in °C.
name: verify-confined-compression
T_core: 37.0
T_initial: 57.0
layers:
  - {name: dermis, thickness: 1.0, cells: 2}
mesh: {cell_type: hexahedron, length: 1.0, width: 1.0, patch_cells: 1, outer_cells: 1}
indenter: {half_width: 0.5, depth: 0.3, t_press: 1.0, t_release: 2.0, T_press: 57.0}
boundary: {top: whole, lateral: confined, bottom: fixed, bottom_temperature: insulated,
           cooling: false}
physics: {thermoelastic_heating: false, perfusion: false, metabolism: false}
time: {t_end: 1.0, dt_max: 0.25}
solver: {rtol: 1.0e-12, atol_u: 1.0e-11, atol_T: 1.0e-12}
output: {fields_at: [1.0]}
