"""Solving: Newton (PETSc SNES), the linear solver stacks, multigrid, the heat limiter, time
schemes, adaptive stepping and direct sensitivities."""
