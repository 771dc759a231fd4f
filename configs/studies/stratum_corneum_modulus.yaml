# Does the paper's 2 GPa stratum corneum decide the stress state?  McBride et al. (2016)
# take E = 1998 N/mm² for the stratum corneum (Table 1), the top of the 370 MPa - 2 GPa
# range of the literature they cite.  The full indenter scene on the demo mesh, with the
# stratum corneum modulus across that range.
#   skin-fenicsx sweep configs/studies/stratum_corneum_modulus.yaml --jobs 2
name: stratum_corneum_modulus
base: ../demo.yaml
vary:
  layers.stratum_corneum.E: [370, 700, 1000, 1500, 1998]
report:
  times: [25, 50]
  plot: [max_cauchy_stress_norm_stratum_corneum@25s, max_cauchy_stress_norm_viable_epidermis@25s,
         max_cauchy_stress_norm_dermis@25s, max_cauchy_stress_norm_subcutaneous_fat@25s,
         max_green_strain_norm@25s, punch_force_N@25s, dT_viable_epidermis_K@25s,
         dT_dermis_K@25s]
