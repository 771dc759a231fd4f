# Verification 3b: homogeneous uniaxial compression of one layer (dermis, Table 1 of
# McBride et al. 2016) to 70 % of its height at a uniform 57 °C.  As
# confined_compression.yaml, but the sides are free and the bottom slides (u_z = 0), so
# F = diag(a, a, 0.7) with traction-free sides, P_xx = 0.  Temperatures in °C.
name: verify-uniaxial-compression
T_core: 37.0
T_initial: 57.0
layers:
  - {name: dermis, thickness: 1.0, cells: 2}
mesh: {cell_type: hexahedron, length: 1.0, width: 1.0, patch_cells: 1, outer_cells: 1}
indenter: {half_width: 0.5, depth: 0.3, t_press: 1.0, t_release: 2.0, T_press: 57.0}
boundary: {top: whole, lateral: free, bottom: sliding, bottom_temperature: insulated,
           cooling: false}
physics: {thermoelastic_heating: false, perfusion: false, metabolism: false}
time: {t_end: 1.0, dt_max: 0.25}
solver: {rtol: 1.0e-12, atol_u: 1.0e-11, atol_T: 1.0e-12}
output: {fields_at: [1.0]}
