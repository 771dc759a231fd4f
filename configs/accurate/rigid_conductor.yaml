# Rigid conductor (configs/rigid_conductor.yaml) at the accuracy measured in
# docs/accuracy.md: heat conduction only, Pennes bioheat, the 90 °C patch in stage I and
# 37 °C in stage II.  Temperatures in °C.
#
# What sets the error here (docs/accuracy.md, scripts/convergence.py):
# * the time error is controlled (BDF2, tol_T 0.02 K; the history restarts at the jump of
#   the patch temperature at 25 s);
# * with the consistent capacity matrix a jump of the patch temperature moves every free
#   node next to the patch at once, by an amount that grows with the cell size; the
#   lumped (vertex-rule) capacity has no such jump (on mesh A2 it cuts the dermis error
#   from 0.79 to 0.26 K);
# * on A4 (8 cells across the patch, 14 outside growing by 1.25, 1/2/6/8 through the
#   layers) the dermis error is carried by the in-plane cells and the viable-epidermis
#   error (largest 1 s after the shock) by the cells through the layers: doubling only
#   the in-plane cells gives 0.13 / 0.17 K there, doubling only those through the layers
#   0.05 / 0.26 K, doubling both (mesh.refine: 1, the nested level 1 of A4) 0.05 / 0.08 K.
# Measured against the extrapolated reference: 0.007 / 0.046 / 0.078 / 0.011 K at the
# stratum corneum / viable epidermis / dermis / fat probes, 70,875 dofs.  The reference's
# own error estimate in the dermis is 0.17 K, so the dermis figure is known only to that.
# The linear solves are GMRES on hypre AMG (solver.blocks: amg), cheaper than MUMPS at
# this size (docs/accuracy.md, the level-2 run of the ladder).
# mesh.degree: 2 was measured as an alternative (docs/performance.md, work precision): at
# the same nodes it has about 0.6x the probe error of degree 1 for 1.3-2.7x the time, and
# it cannot lump the capacity.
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
  refine: 1
indenter: {half_width: 1.0, depth: 3.0, t_press: 25.0, t_release: 50.0,
           T_press: 90.0, T_release: 37.0}
physics:
  mechanics: false
  temperature: true
  perfusion: true
  metabolism: true
  lumped_capacity: true
time: {t_end: 50.0, dt_max: 0.5, dt_initial: 0.01, scheme: bdf2, tol_T: 0.02, tol_u: 2.0e-5}
solver: {linear: fieldsplit, blocks: amg}
output: {fields_at: [12.5, 25.0]}
