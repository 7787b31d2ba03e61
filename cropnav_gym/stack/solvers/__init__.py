"""What the stack's two optimisers, the MPC of Eq. (3) and the MHE of Eq. (2), share.

- :mod:`~cropnav_gym.stack.solvers.fallback`: the one solver policy, attempts tried in order
  until one's result is acceptable (:class:`~cropnav_gym.stack.solvers.fallback.FallbackNlp`).
- :mod:`~cropnav_gym.stack.solvers.casadi_call`: a casadi Function called on numpy buffers.
- :mod:`~cropnav_gym.stack.solvers.arc`: the sinc terms of Eq. (1)'s arc step and their
  derivatives, in compiled code.
- :mod:`~cropnav_gym.stack.solvers.qp`: the box-constrained QP (a primal active set).
- :mod:`~cropnav_gym.stack.solvers.newton`: one Newton step on the box and the line search's
  constants.
- :mod:`~cropnav_gym.stack.solvers.stats`: the compiled solvers' return codes and statistics.

The MPC's SQP (:mod:`~cropnav_gym.stack.control.mpc_sqp`) and the MHE's Newton method
(:mod:`~cropnav_gym.stack.estimation.mhe_newton`) build on these; nothing here imports either.
"""
