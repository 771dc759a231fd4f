# The full model (McBride et al. 2016, section 6.1): the hot rigid flat indenter presses
# 3 mm into the four-layer quarter block over 25 s at 90 °C (stage I), then retracts over
# 25 s at 37 °C (stage II).  Every physics term is on; the Newton-cooling area ratio is
# 'none', as the paper computed ("we have not considered the geometric nonlinearity in the
# Neumann boundary condition (4)").  Temperatures in °C.
#
# Paper resolution: 24 x 24 Q1 hexahedra in plane (0.5 mm, 2 across the 1 mm quarter
# patch) and 36 through the thickness; 25*25*37 nodes x 4 = 92,500 dofs.  The paper's
# extra 72 x 72 refinement of the stratum corneum top is not reproduced (one conforming
# hexahedral block cannot refine only its top layer; see the model specification).
# Wall time of the whole scene (0-50 s), as measured: 354 s on 2 ranks with the default
# stack (multigrid on the displacement block above 50,000 dofs; `scripts/scaling.py --whole`,
# load 0.2-2.0 on 2 cores, docs/scaling.md), 857 s on 1 rank (docs/accuracy.md, row "P level
# 0, BE, Δt 0.5 s", revision e5872a3).  For quick looks use configs/demo.yaml.
name: full
layers:   # Table 1 values; cells through each layer (2 + 4 + 10 + 20 = 36)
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
  mechanics: true
  temperature: true
  thermoelastic_heating: true
  duhamel_pullback: true
  perfusion: true
  metabolism: true
  area_ratio: none      # as the paper computed
time: {t_end: 50.0, dt_max: 0.5}
output: {fields_at: [25.0, 50.0]}
# Solver: the default stack (linear: auto = GMRES on a temperature-then-displacement
# block Gauss-Seidel with MUMPS factors of each block, kept across Newton iterations and
# time steps and rebuilt by the cost rule); the fastest measured at this resolution
# (docs/performance.md).  Newton stops at a per-field residual 1e-7 of the first: two
# iterations per step instead of three, and after 3 s the state equals that of rtol
# 1e-10 to 2e-12 mm and 1e-9 K (the third iteration only reached round-off).
solver: {rtol: 1.0e-7, ksp_rtol: 1.0e-6}
