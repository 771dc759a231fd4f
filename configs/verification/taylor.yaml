# Verification: consistency of the tangent (Taylor test) and Newton's convergence on a
# deformed, heated state of the full model: the paper's four layers (Table 1), every
# physics term on, Newton cooling with the Nanson area ratio on the free top face.
# Used by tests/test_verification.py and scripts/verify.py.  Temperatures in °C.
name: verify-taylor
layers:
  - {name: stratum_corneum, cells: 1}
  - {name: viable_epidermis, cells: 1}
  - {name: dermis, cells: 3}
  - {name: subcutaneous_fat, cells: 3}
mesh: {cell_type: hexahedron, length: 2.0, width: 2.0, patch_cells: 2, outer_cells: 2}
indenter: {half_width: 0.5, depth: 0.2, t_press: 1.0, t_release: 2.0, T_press: 60.0}
physics: {mechanics: true, temperature: true, thermoelastic_heating: true,
          duhamel_pullback: true, perfusion: true, metabolism: true, area_ratio: nanson}
boundary: {top: patch, cooling: true}
time: {t_end: 1.0, dt_max: 0.5}
