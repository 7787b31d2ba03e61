"""Path tracking: the unified MPC of the paper's Eq. (3)."""
