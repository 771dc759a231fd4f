# Mechanically driven problem (McBride et al. 2016, section 6.3): the indenter moves as in
# the full model (3 mm down over 0-25 s, back up over 25-50 s) but its temperature is
# ϑ_core = 37 °C in both stages.  Temperature stays a field (Newton cooling, perfusion,
# metabolism and thermoelastic heating still act).  Mesh and physics as configs/full.yaml.
name: mechanical_driven
layers:
  - {name: stratum_corneum, cells: 2}
  - {name: viable_epidermis, cells: 4}
  - {name: dermis, cells: 10}
  - {name: subcutaneous_fat, cells: 20}
mesh:
  cell_type: hexahedron
  patch_cells: 2
  outer_cells: 22
  outer_progression: 1.0
indenter: {half_width: 1.0, depth: 3.0, t_press: 25.0, t_release: 50.0,
           T_press: 37.0, T_release: 37.0}
physics:
  mechanics: true
  temperature: true
  thermoelastic_heating: true
  duhamel_pullback: true
  perfusion: true
  metabolism: true
  area_ratio: none      # as the paper computed
time: {t_end: 50.0, dt_max: 0.5}
output: {fields_at: [25.0, 50.0]}
