# Verification 3d: transient conduction into a single layer (dermis, Table 1 of McBride
# et al. 2016) as a rigid conductor without sources, after a sudden change of the top
# temperature from 37 °C to 90 °C at t = 0 (boundary.top: whole).  Up to t = 1 s the
# heat has penetrated 2 sqrt(κ t) ≈ 0.7 mm of the 2 mm layer, so the semi-infinite erfc
# solution holds (the bottom, held at 37 °C, would change it by about 1e-4 K).
# Temperatures in °C.
name: verify-erfc-transient
layers:
  - {name: dermis, thickness: 2.0, cells: 40}
mesh: {cell_type: hexahedron, length: 0.2, width: 0.2, patch_cells: 1, outer_cells: 1}
indenter: {half_width: 0.1, depth: 0.0, t_press: 100.0, t_release: 200.0, T_press: 90.0}
physics: {mechanics: false, perfusion: false, metabolism: false}
boundary: {top: whole, bottom_temperature: core, cooling: false}
time: {t_end: 1.0, dt_max: 0.01, dt_initial: 0.01}
solver: {rtol: 1.0e-10, atol_T: 1.0e-11}
output:
  fields_at: [0.25, 0.5, 1.0]
  probe_depths: [0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7]
