"""The high-level navigation supervisor (paper §II.D): which reference path the MPC tracks.

Priorities, highest first: a detected failure starts the recovery manoeuvre; otherwise the
LiDAR in-row classifier chooses the perception path (lane centre) inside the crop and the
waypoint path outside it. The two ablations of the paper's experiments switch parts off:
``recovery=False`` (CropNav without recovery) and ``row_following=False`` (GNSS-only
navigation with recovery). A caller may request a mode in place of these rules (a learned
supervisor, the row follower): the supervisor takes the request in the same update, so every
mode transition happens here.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from cropnav_gym.config import check_range


class Mode(enum.Enum):
    """Navigation modes; the value is the label telemetry and renderings show."""

    IN_ROW = "in-row"
    OUT_ROW = "out-row"
    RECOVERY = "recovery"


@dataclass(frozen=True)
class SupervisorConfig:
    """Switching rules and ablation switches."""

    recovery: bool = True  # ablation switch: False = CropNav without recovery
    row_following: bool = True  # ablation switch: False = GNSS-only navigation
    recovery_timeout: float = 15.0  # [s] a recovery that has not finished by then is abandoned
    # Not in the paper (0 there); AgentConfig.engineered() sets 2.5 s. After a recovery no
    # failure is judged for this long: the MHE window still holds the samples from when the
    # robot was stuck.
    grace: float = 0.0  # [s]
    # Not in the paper (0 there): the "hold" baseline of the learned supervisor. Once in-row,
    # the classifier's out-of-row verdict must last this long before the mode leaves the row,
    # so a leaf on the window or a gap does not hand the robot to the canopy-biased GNSS path.
    inrow_hold: float = 0.0  # [s]

    def __post_init__(self) -> None:
        check_range("recovery_timeout", self.recovery_timeout, 0.5, 600.0)
        check_range("grace", self.grace, 0.0, 60.0)
        check_range("inrow_hold", self.inrow_hold, 0.0, 60.0)


class Supervisor:
    """A small state machine over :class:`Mode`; it owns every mode transition.

    Each control period :meth:`update` takes the verdicts and, optionally, a mode requested by
    the caller (a learned supervisor, the row follower): the mode, the time in it and the
    recovery count change only there, and are read-only outside.
    """

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.config = config or SupervisorConfig()
        self.reset()

    @property
    def mode(self) -> Mode:
        """The mode of the current control period."""
        return self._mode

    @property
    def time_in_mode(self) -> float:
        """[s] Time since the mode was entered."""
        return self._time_in_mode

    @property
    def recoveries(self) -> int:
        """[-] Recoveries started since :meth:`reset`, the supervisor's own and requested."""
        return self._recoveries

    def reset(self) -> None:
        self._recoveries = 0
        self.restart()

    def restart(self) -> None:
        """Back to OUT_ROW with no recovery pending; the recovery count is kept."""
        self._mode = Mode.OUT_ROW
        self._time_in_mode = 0.0  # [s]
        self._since_recovery = float("inf")  # [s]
        self._out_of_row = 0.0  # [s] since the classifier last said in-row
        self._requested: Mode | None = None  # the caller's request in the last update

    def update(
        self,
        failure: bool,
        in_row: bool,
        recovery_finished: bool,
        dt: float,
        requested: Mode | None = None,
    ) -> Mode:
        """The mode for the next control period.

        Args:
            failure: the failure detector's verdict this step.
            in_row: the in-row verdict this step.
            recovery_finished: the recovery path reports it has been driven to its end.
            dt: time since the last update [s].
            requested: the caller's mode in place of the supervisor's choice; None lets the
                rules of §II.D choose. Requesting RECOVERY starts a recovery, as a detected
                failure does; requested again on the following updates it lets that recovery
                run until its path is driven back or ``recovery_timeout`` passes, then the
                in-row verdict picks the mode until RECOVERY is requested anew. Requesting
                IN_ROW or OUT_ROW abandons a running recovery. The ablation switches, the
                grace period and the in-row hold do not restrict a request.

        Raises:
            ValueError: If ``requested`` is neither a Mode nor None.
        """
        if requested is not None:
            return self._take_request(requested, in_row, recovery_finished, dt)
        self._requested = None
        cfg = self.config
        self._time_in_mode += dt
        self._since_recovery += dt
        self._out_of_row = 0.0 if in_row else self._out_of_row + dt
        if self._mode is Mode.IN_ROW and self._out_of_row < cfg.inrow_hold - 1e-9:
            in_row = True  # held through a short loss of row points
        if self._mode is Mode.RECOVERY:
            if recovery_finished or self._recovery_timed_out():
                self._since_recovery = 0.0
                self._enter(self._nominal(in_row))
            return self._mode
        if failure and cfg.recovery and self._since_recovery >= cfg.grace - 1e-9:
            self._recoveries += 1
            self._enter(Mode.RECOVERY)
            return self._mode
        nominal = self._nominal(in_row)
        if nominal is not self._mode:
            self._enter(nominal)
        return self._mode

    def _take_request(
        self, requested: Mode, in_row: bool, recovery_finished: bool, dt: float
    ) -> Mode:
        """The requested mode (see :meth:`update`); the supervisor's own clocks of the in-row
        hold and the grace period stand still meanwhile."""
        if not isinstance(requested, Mode):
            raise ValueError(f"mode: expected a Mode or None, got {requested!r}")
        held = requested is Mode.RECOVERY and self._requested is Mode.RECOVERY
        self._requested = requested
        self._time_in_mode += dt
        if held:
            ended = recovery_finished or self._recovery_timed_out()
            if self._mode is Mode.RECOVERY and not ended:
                return self._mode
            # the recovery asked for is over: the in-row verdict picks the mode, as after the
            # supervisor's own recoveries
            requested = self._nominal(in_row)
        elif requested is Mode.RECOVERY and self._mode is not Mode.RECOVERY:
            self._recoveries += 1
        if requested is not self._mode:
            self._enter(requested)
        return requested

    def _recovery_timed_out(self) -> bool:
        return self._time_in_mode >= self.config.recovery_timeout - 1e-9

    def _nominal(self, in_row: bool) -> Mode:
        return Mode.IN_ROW if in_row and self.config.row_following else Mode.OUT_ROW

    def _enter(self, mode: Mode) -> None:
        self._mode = mode
        self._time_in_mode = 0.0
