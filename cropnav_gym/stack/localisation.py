"""The localisation: the MHE at the GNSS rate, the EKF at the IMU rate, and when to start afresh.

:class:`Localiser` owns the MHE (Eq. (2), which learns μ̂, ν̂, Δθ̂) and the EKF (which carries
the pose between its outputs), and the state machine that decides, at each fresh GNSS fix, whether
the fix is fused, held back, or taken as the place to start again from::

                 a fix with a heading
      WAITING ─────────────────────────▶ TRACKING ◀──────────────────────────────┐
    (no pose:                         fuse each fresh fix                        │
     stand still)                     (MHE, EKF correction)                      │
                                        │            ▲                           │
              relocation_detector: a fix│            │the next fix near          │
              or the compass far from   │            │the estimate               │
              the estimate              ▼            │                           │
                                      SUSPECT ───────┘                           │
                                  (the fix is held back)                         │
                                        │ relocation_epochs such epochs in a row │
                                        ▼                                        │
      TRACKING ── carried() ─────────▶ RESTART ── a fix with a heading ──────────┘
      TRACKING ── outlier lockout ───▶ (EKF and MHE from the fix and the compass)

- WAITING → TRACKING (:meth:`Localiser.start`): the first valid fix with a valid compass; the
  EKF starts at the fix with the heading ``compass + Δθ̂``.
- TRACKING: every fresh fix passes the outlier gate against the EKF's prediction
  (:meth:`~cropnav_gym.stack.gates.ReadingGate.outlier`); what is kept is fused by the MHE over
  the commands since the last fused fix, and the MHE's state corrects the EKF. Between fixes the
  EKF predicts through each IMU sample.
- TRACKING → SUSPECT (only with ``relocation_detector``): a fix farther than
  ``relocation_distance`` from the estimate, or a compass more than ``relocation_heading`` off;
  the epoch is not fused. A near fix returns to TRACKING; ``relocation_epochs`` in a row are a
  jump: RESTART.
- → RESTART: :meth:`Localiser.carried` (a person moved the robot and says so), a jump, or the
  gate's outlier lockout (a sensor has disagreed with the prediction for ``outlier_lockout``
  epochs: the prediction is what is wrong). At the next fix that comes with a heading the MHE
  and the EKF start from it, keeping μ̂, ν̂, Δθ̂; the step's :class:`StateEstimate` says
  ``restarted``, and the agent starts perception, supervision, the recovery path and the MPC
  afresh too.

What carries from one state to the next: the commands since the last fused fix (the MHE's
epoch input, emptied when an MHE update runs, so a held-back epoch is spanned by the next), the
learnt μ̂, ν̂, Δθ̂ (through every restart; :meth:`Localiser.reset` alone returns them to
``mu_init``, ``nu_init`` and 0), and the EKF's last finite state, which a non-finite prediction
falls back to.
"""

from __future__ import annotations

import math

import numpy as np

from cropnav_gym.readings import GnssField
from cropnav_gym.stack.agent_config import AgentConfig
from cropnav_gym.stack.estimation.ekf import Ekf
from cropnav_gym.stack.estimation.mhe import Mhe
from cropnav_gym.stack.gates import ReadingGate, Readings
from cropnav_gym.stack.model import wrap_angle
from cropnav_gym.stack.telemetry import StateEstimate

__all__ = ["Localiser"]


class Localiser:
    """The stack's localisation: the pose and μ̂, ν̂, Δθ̂ from the gated readings.

    Args:
        config: The stack's config (``mhe``, ``ekf``, ``mu_init``, ``nu_init``, the relocation
            detector's switch and thresholds, ``control_period``, ``imu_period``).
        gate: The validity gate whose outlier tests and lockout the fixes and the compass pass
            (the agent's, which counts every drop).

    Attributes:
        mhe: The moving-horizon estimator (GNSS rate).
        ekf: The extended Kalman filter (IMU rate), whose state is the pose.
    """

    # the commands since the last fused fix: their sums [m/s, rad/s] and their count
    _command_sum: tuple[float, float]
    _command_count: int

    def __init__(self, config: AgentConfig, gate: ReadingGate) -> None:
        self.config = config
        self.gate = gate
        self.mhe = Mhe(config.mhe)
        self.ekf = Ekf(config.ekf)
        self.reset()

    def reset(self) -> None:
        """Starts an episode: WAITING, with μ̂, ν̂, Δθ̂ at their initial values."""
        cfg = self.config
        self.mhe.reset()
        self._started = False
        self._forget_commands()
        self._mu = cfg.mu_init
        self._nu = cfg.nu_init
        self._offset = 0.0
        self._carried = False  # told it was carried: restart at the next fresh fix
        self._far_fixes = 0  # consecutive fixes beyond relocation_distance
        self._restarted = False  # a restart in the current step
        self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())

    @property
    def started(self) -> bool:
        """Whether a pose has been started from a fix and a heading (not WAITING)."""
        return self._started

    @property
    def pose(self) -> tuple[float, float, float]:
        """The EKF's pose ``(p_x [m], p_y [m], θ [rad])``."""
        x, y, theta = self.ekf.state.tolist()
        return x, y, theta

    @property
    def mu(self) -> float:
        """[-] μ̂, the MHE's latest (``mu_init`` before it has spoken)."""
        return self._mu

    @property
    def nu(self) -> float:
        """[-] ν̂, the MHE's latest (``nu_init`` before it has spoken)."""
        return self._nu

    @property
    def heading_offset(self) -> float:
        """[rad] Δθ̂, the compass's learnt offset."""
        return self._offset

    def start(self, fix: np.ndarray, compass: float) -> None:
        """WAITING → TRACKING: the EKF at the fix, heading the compass plus Δθ̂.

        Args:
            fix: A valid fix, indexed by :class:`~cropnav_gym.readings.GnssField`.
            compass: [rad] A valid compass heading.
        """
        heading = wrap_angle(compass + self._offset)
        self.ekf.reset(np.array([float(fix[GnssField.EAST]), float(fix[GnssField.NORTH]), heading]))
        self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())
        self._started = True

    def carried(self) -> None:
        """A person carried the robot: restart at the next fresh fix that has a heading."""
        self._carried = True

    def estimate(self, readings: Readings, command: tuple[float, float]) -> StateEstimate:
        """The estimation stage: on a fresh fix the MHE and the EKF's correction (GNSS rate),
        then the EKF's prediction through the step's IMU samples (IMU rate).

        Args:
            readings: The step's gated readings.
            command: The ``(v, ω)`` of Eq. (1) commanded over the last step.

        Returns:
            The pose and parameters this step is planned from.
        """
        cfg = self.config
        self._restarted = False
        # the commands since the last fused fix, summed in order from 0.0 as np.mean sums them
        v_sum, w_sum = self._command_sum
        self._command_sum = (v_sum + command[0], w_sum + command[1])
        self._command_count += 1
        mhe_solver, mhe_time = self._fuse_fix(readings) if readings.fresh else ("", 0.0)
        self.ekf.predict_imu(command[0], readings.yaw_rates, self._mu, cfg.imu_period)
        if self.ekf.finite:
            # no copies: the EKF replaces its arrays at every step and never writes into them
            self._last_good = (self.ekf.state, self.ekf.covariance)
        else:  # a guard behind the gate: the estimate never leaves the last finite one
            self.ekf.reset(*self._last_good)
        x, y, theta = self.ekf.state.tolist()
        return StateEstimate(
            pose=(x, y, theta),
            mu=self._mu,
            nu=self._nu,
            heading_offset=self._offset,
            mhe_solver=mhe_solver,
            mhe_time=mhe_time,
            restarted=self._restarted,
        )

    def _fuse_fix(self, readings: Readings) -> tuple[str, float]:
        """The GNSS-rate estimation (MHE, then the EKF's correction) on a fresh fix, after the
        carry and relocation logic and the outlier gate; returns the MHE's solver and time."""
        cfg = self.config
        fix, compass = readings.fix, readings.compass
        if fix is None:  # `fresh` implies a fix; this tells the type checker so
            raise ValueError("_fuse_fix needs a reading with a fix")
        gnss_ok = True
        jumped = cfg.relocation_detector and self._relocated(fix, compass)
        if self._carried or jumped:
            if compass is None:
                return "", 0.0  # restart at the next fix that comes with a heading
            self._restart(fix, compass)
        elif self._far_fixes:
            return "", 0.0  # an outlier until the next fix confirms the jump: not fused
        else:
            gnss_ok, compass = self._outliers(fix, compass)
            if self.gate.locked_out("gnss") or self.gate.locked_out("compass"):
                # the readings have disagreed with the estimate for too long: the estimate is
                # what is wrong, as after a carry nobody told the stack about
                if compass is None:
                    return "", 0.0
                self._restart(fix, compass)
                gnss_ok = True
        if not gnss_ok and compass is None:
            return "", 0.0  # nothing left to fuse: the next epoch spans this one
        count = self._command_count
        u_mean = (self._command_sum[0] / count, self._command_sum[1] / count)
        span = cfg.control_period * count
        estimate = self.mhe.update(
            (float(fix[GnssField.EAST]), float(fix[GnssField.NORTH])) if gnss_ok else None,
            float(fix[GnssField.STD]),
            compass,
            u_mean,
            span,
            gnss_fix=int(fix[GnssField.FIX]) if gnss_ok else 0,
        )
        self._forget_commands()
        if estimate.success:
            self._mu, self._nu = float(estimate.mu), float(estimate.nu)
            self._offset = float(estimate.heading_offset)
            self.ekf.correct(np.asarray(estimate.state, dtype=float))
        return estimate.solver, estimate.solve_time

    def _forget_commands(self) -> None:
        """Starts the MHE's next epoch input: no commands since the last fused fix."""
        self._command_sum = (0.0, 0.0)
        self._command_count = 0

    def _outliers(self, fix: np.ndarray, compass: float | None) -> tuple[bool, float | None]:
        """The outlier gate on a fresh fix and the compass against the EKF's prediction:
        whether the fix is kept, and the compass reading if kept."""
        x, y, theta = self.ekf.state.tolist()
        covariance = self.ekf.covariance
        variance = max(float(covariance[0, 0]), float(covariance[1, 1]))
        innovation = (float(fix[GnssField.EAST]) - x, float(fix[GnssField.NORTH]) - y)
        gnss_ok = not self.gate.outlier(
            "gnss", self.gate.gnss_distance(innovation, float(fix[GnssField.STD]), variance)
        )
        if compass is not None:
            turned = wrap_angle(compass + self._offset - theta)
            heading = self.gate.compass_distance(turned, float(covariance[2, 2]))
            if self.gate.outlier("compass", heading):
                compass = None
        return gnss_ok, compass

    def _relocated(self, fix: np.ndarray, compass: float | None) -> bool:
        """Whether fresh fixes or the compass have jumped away from the estimate at
        ``relocation_epochs`` consecutive epochs."""
        cfg = self.config
        x, y, theta = self.ekf.state.tolist()
        moved = (
            math.hypot(float(fix[GnssField.EAST]) - x, float(fix[GnssField.NORTH]) - y)
            > cfg.relocation_distance
        )
        turned = compass is not None and (
            abs(wrap_angle(compass + self._offset - theta)) > cfg.relocation_heading
        )
        self._far_fixes = self._far_fixes + 1 if moved or turned else 0
        return self._far_fixes >= cfg.relocation_epochs

    def _restart(self, fix: np.ndarray, compass: float) -> None:
        """RESTART → TRACKING: the MHE and the EKF afresh where the fix and compass say the
        robot is, keeping μ̂, ν̂, Δθ̂."""
        pose = (
            float(fix[GnssField.EAST]),
            float(fix[GnssField.NORTH]),
            wrap_angle(compass + self._offset),
        )
        self.mhe.reset(pose, parameters=(self._mu, self._nu, self._offset))
        self.ekf.reset(np.array(pose))
        self._last_good = (self.ekf.state.copy(), self.ekf.covariance.copy())
        self.gate.clear("gnss")
        self.gate.clear("compass")
        self._far_fixes = 0
        self._carried = False
        self._restarted = True
