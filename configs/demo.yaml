# Demo: the paper's full indenter scene (McBride et al. 2016, section 6.1) on a coarse,
# graded mesh that finishes in a few minutes on 2 cores.  Temperatures in °C.
name: demo
# layers: omitted -> the paper's four layers (Table 1), with these cells through each:
layers:
  - {name: stratum_corneum, cells: 1}
  - {name: viable_epidermis, cells: 2}
  - {name: dermis, cells: 5}
  - {name: subcutaneous_fat, cells: 6}
mesh:
  cell_type: hexahedron
  patch_cells: 2
  outer_cells: 7
  outer_progression: 1.3
indenter: {half_width: 1.0, depth: 3.0, t_press: 25.0, t_release: 50.0,
           T_press: 90.0, T_release: 37.0}
physics: {area_ratio: none}   # as the paper computed
time: {t_end: 50.0, dt_max: 0.5}
output: {fields_at: [25.0, 50.0]}
