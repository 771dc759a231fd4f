# The full model (configs/full.yaml) at the accuracy measured in docs/accuracy.md: the hot
# rigid flat indenter presses 3 mm into the four-layer quarter block over 25 s at 90 °C,
# then retracts over 25 s at 37 °C.  Every physics term is on.  Temperatures in °C.
#
# Chosen by scripts/convergence.py on the rigid conductor and checked on this scene
# (docs/accuracy.md): time error controlled (BDF2, tol_T 0.02 K, tol_u 2e-5 mm; the
# history restarts at the jump at 25 s), in-plane cells finer (they carry the spatial
# error of the probe curves), lumped capacity (no instantaneous jump of the nodes next to
# the patch when its temperature steps), and outer cells that start at 0.063 mm at the
# patch edge (17 at growth 1.25): with them the 90 °C shock of docs/stability.md stays
# within 0.1 K of the data at every time step, where a first outer cell of 0.127 mm
# (14 cells) undershoots 37 °C by 3.2 K.  Measured against the extrapolated reference
# (docs/accuracy.md): 0.024 / 0.13 / 0.20 / 0.065 K at the stratum corneum / viable
# epidermis / dermis / fat probes and 8.6 % in the stress measures (the punch force),
# 48,672 dofs, 392 s on `mpirun -n 2` (idle cores).  That is 7-60x closer than the
# paper's setting (1.4 / 5.7 / 2.1 / 0.48 K, 11 %), but not within the 0.1 K and 2 %
# targets, which no setting measured here reaches in the coupled scene (see
# docs/accuracy.md).  The force error is made by the large outer cells far from the
# patch: `--set mesh.outer_cells=25 --set mesh.outer_max_cell=0.6` (growth stopped at
# 0.6 mm) gives 3.7 % at 12.5 s and 2.1 % at 25 s with the same probe errors, at 83,232
# dofs and about 1.7x the wall time.
# mesh.degree: 2 was measured as an alternative (docs/performance.md, work precision): at
# the same nodes it has about 0.6x the probe error of degree 1 for 1.3-2.7x the time, and
# it cannot lump the capacity; the lumped degree-1 setting here reaches the same dermis
# error more cheaply.
name: full_accurate
layers:
  - {name: stratum_corneum, cells: 1}
  - {name: viable_epidermis, cells: 2}
  - {name: dermis, cells: 6}
  - {name: subcutaneous_fat, cells: 8}
mesh:
  cell_type: hexahedron
  patch_cells: 8
  outer_cells: 17
  outer_progression: 1.25
indenter: {half_width: 1.0, depth: 3.0, t_press: 25.0, t_release: 50.0,
           T_press: 90.0, T_release: 37.0}
physics:
  mechanics: true
  temperature: true
  thermoelastic_heating: true
  duhamel_pullback: true
  perfusion: true
  metabolism: true
  area_ratio: none      # as the paper computed
  lumped_capacity: true
time: {t_end: 50.0, dt_max: 0.5, dt_initial: 0.01, scheme: bdf2, tol_T: 0.02, tol_u: 2.0e-5}
output: {fields_at: [12.5, 25.0]}
solver: {rtol: 1.0e-7, ksp_rtol: 1.0e-6}
