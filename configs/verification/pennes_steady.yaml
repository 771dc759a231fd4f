# Verification 3c: steady 1D Pennes conduction through the paper's four layers (Table 1
# of McBride et al. 2016) as a rigid conductor, perfusion and metabolism on, the whole
# top face held at 25 °C (indenter temperature on boundary.top: whole, kept for all t
# since t_press > t_end), the bottom at ϑ_core.  Two backward-Euler steps of 1e12 s give
# the steady state (c_F/Δt ≈ 4e-12 N/(mm² s K) against ρ_b c_b ω_b ≈ 5e-3).  The tests
# refine the cells through every layer by 2, 4, 8.  Probes: the nodes of this coarsest
# mesh on the line x = y = 0 (nodes of every refinement, so the
# error measured is the nodal error, not interpolation between nodes).  Temperatures in °C.
name: verify-pennes-steady
layers:
  - {name: stratum_corneum, cells: 1}
  - {name: viable_epidermis, cells: 2}
  - {name: dermis, cells: 5}
  - {name: subcutaneous_fat, cells: 10}
mesh: {cell_type: hexahedron, length: 0.5, width: 0.5, patch_cells: 1, outer_cells: 1}
indenter: {half_width: 0.25, depth: 0.0, t_press: 1.0e+13, t_release: 2.0e+13,
           T_press: 25.0}
physics: {mechanics: false, perfusion: true, metabolism: true}
boundary: {top: whole, bottom_temperature: core, cooling: false}
time: {t_end: 2.0e+12, dt_max: 1.0e+12}
solver: {rtol: 1.0e-10, atol_T: 1.0e-11}
output:
  fields_at: [2.0e+12]
  probe_depths: [0.0, 0.02, 0.06, 0.1, 0.4, 0.7, 1.0, 1.3, 1.6,
                 2.04, 2.48, 2.92, 3.36, 3.8, 4.24, 4.68, 5.12, 5.56, 6.0]
