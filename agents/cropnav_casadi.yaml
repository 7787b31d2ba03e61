# The CropNav stack with the MPC solved by casadi (multiple shooting, sqpmethod over qrqp, then
# IPOPT capped in iterations and wall time), as in releases before the condensed solver
# (docs/stack.md, "The MPC's solver"). The two solve the same Eq. (3) and agree to 1e-5; the
# episodes part after ≈ 120 control steps, as two runs of a chaotic closed loop do. Figures in
# the docs measured before the change say so and name this file to reproduce them:
#
#   cropnav experiment sensitivity --agent agents/cropnav_casadi.yaml
mpc:
  solver: casadi
