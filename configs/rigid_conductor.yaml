# Rigid conductor: heat conduction only (the rigid variant of Xu & Lu 2011, cited by
# McBride et al. 2016, section 6).  No mechanics: a scalar Pennes bioheat problem on the
# reference mesh, F = I, no displacement field.  Thermal loading of the full model (90 °C
# patch in stage I, 37 °C in stage II); Newton cooling on the free top, perfusion and
# metabolism on.  The indenter motion (depth) has nothing to act on.  Same mesh as
# configs/full.yaml.  Temperatures in °C.
name: rigid_conductor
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
           T_press: 90.0, T_release: 37.0}
physics:
  mechanics: false      # F = I: Fourier conduction with k0, no H_e, a = 1, J = 1
  temperature: true
  perfusion: true
  metabolism: true
time: {t_end: 50.0, dt_max: 0.5}
output: {fields_at: [25.0, 50.0]}
