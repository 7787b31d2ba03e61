# The CropNav stack with every optimiser on casadi, as in releases before the condensed solvers
# (docs/stack.md, "The MPC's solver" and "The MHE's solver"): the MPC in multiple shooting,
# sqpmethod over qrqp, then IPOPT capped in iterations and wall time; the MHE's sqpmethod over
# qrqp, then IPOPT. Each pair solves the same problem (Eq. (3), Eq. (2)) and agrees to its
# tolerance (MPC 2e-6 m/s, MHE 1e-5); the episodes part after ≈ 100–150 control steps, as two
# runs of a chaotic closed loop do. Figures measured with it say so and name this file:
#
#   cropnav experiment learned --only 'random/cropnav' --agent agents/cropnav_casadi.yaml
mpc:
  solver: casadi
mhe:
  solver: casadi
