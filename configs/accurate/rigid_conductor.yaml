# Rigid conductor (configs/rigid_conductor.yaml) at the accuracy measured in
# docs/accuracy.md: heat conduction only, Pennes bioheat on the reference mesh, the 90 °C
# patch in stage I and 37 °C in stage II.  Temperatures in °C.
#
# What sets the error here (docs/accuracy.md, scripts/convergence.py):
# * the time error is controlled (BDF2, tol_T 0.02 K; the history restarts at the jump of
#   the patch temperature at 25 s);
# * the spatial error of the probe curves is carried by the in-plane cells (doubling
#   them halves the dermis error; doubling the cells through the layers does not);
# * with the consistent capacity matrix a jump of the patch temperature moves every free
#   node next to the patch at once, by an amount that grows with the cell size; the
#   lumped (vertex-rule) capacity has no such jump and cuts the dermis error of this mesh
#   from 0.79 to 0.22 K.
# Measured against the extrapolated reference: 0.02 / 0.14 / 0.22 / 0.03 K at the stratum
# corneum / viable epidermis / dermis / fat probes (the reference's own error estimate
# is 0.17 K in the dermis), 9,522 dofs.
# mesh.degree: 2 was measured as an alternative (docs/performance.md, work precision): at
# the same nodes it has 0.6-0.75x the probe error of degree 1 for 1.1-1.8x the time, and
# it cannot lump the capacity; the lumped degree-1 setting here reaches the same dermis
# error more cheaply.
name: rigid_conductor_accurate
layers:
  - {name: stratum_corneum, cells: 1}
  - {name: viable_epidermis, cells: 2}
  - {name: dermis, cells: 6}
  - {name: subcutaneous_fat, cells: 8}
mesh:
  cell_type: hexahedron
  patch_cells: 8
  outer_cells: 14
  outer_progression: 1.25
indenter: {half_width: 1.0, depth: 3.0, t_press: 25.0, t_release: 50.0,
           T_press: 90.0, T_release: 37.0}
physics:
  mechanics: false
  temperature: true
  perfusion: true
  metabolism: true
  lumped_capacity: true
time: {t_end: 50.0, dt_max: 0.5, dt_initial: 0.01, scheme: bdf2, tol_T: 0.02, tol_u: 2.0e-5}
output: {fields_at: [12.5, 25.0]}
