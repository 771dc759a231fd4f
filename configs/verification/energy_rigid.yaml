# Verification: energy balance of a rigid-conductor run (physics.mechanics: false).
# The paper's four layers and heat sources (Table 1), the hot patch at 90 °C in stage I
# and 37 °C in stage II, Newton cooling on the free top face, ϑ_core at the bottom.
# Used by tests/test_verification.py and scripts/verify.py.  Temperatures in °C.
name: verify-energy-rigid
layers:
  - {name: stratum_corneum, cells: 1}
  - {name: viable_epidermis, cells: 2}
  - {name: dermis, cells: 4}
  - {name: subcutaneous_fat, cells: 4}
mesh: {cell_type: hexahedron, length: 3.0, width: 3.0, patch_cells: 2, outer_cells: 3}
indenter: {half_width: 1.0, depth: 0.0, t_press: 1.0, t_release: 2.0,
           T_press: 90.0, T_release: 37.0}
physics: {mechanics: false, perfusion: true, metabolism: true}
boundary: {top: patch, bottom_temperature: core, cooling: true}
surface: {h: 0.008, T_ext: 25.0}
time: {t_end: 2.0, dt_max: 0.25}
solver: {rtol: 1.0e-10, atol_T: 1.0e-11}
