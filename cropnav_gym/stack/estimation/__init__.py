"""State estimation (paper §II.A): the MHE of Eq. (2) and the EKF that runs between its outputs."""

from cropnav_gym.stack.estimation.ekf import Ekf, EkfConfig
from cropnav_gym.stack.estimation.mhe import Mhe, MheConfig, MheEstimate

__all__ = ["Ekf", "EkfConfig", "Mhe", "MheConfig", "MheEstimate"]
