# The CropNav stack with only the MHE on casadi (sqpmethod over qrqp, then IPOPT), the MPC on its
# own condensed solver (the default): the stack of the round before the MHE's condensed solver,
# to isolate that solver's effect on the tables (README, "The paper's experiment"):
#
#   cropnav experiment paper --only cropnav no_recovery --agent agents/cropnav_mhe_casadi.yaml
mhe:
  solver: casadi
