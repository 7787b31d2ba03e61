"""The supervisor: its priorities, its ablations, a caller's requests and its own state."""

import pytest

from cropnav_gym.stack.supervisor import Mode, Supervisor, SupervisorConfig


def test_supervisor_holds_in_row_through_a_short_loss_when_asked():
    paper = Supervisor()
    hold = Supervisor(SupervisorConfig(inrow_hold=1.0))
    for sup in (paper, hold):
        assert sup.update(False, True, False, 0.1) is Mode.IN_ROW
    assert paper.update(False, False, False, 0.1) is Mode.OUT_ROW  # the paper: at once
    verdicts = [hold.update(False, False, False, 0.1) for _ in range(12)]
    # held for 1 s of out-of-row verdicts (0.1 … 0.9 s), then out of the row
    assert verdicts[:9] == [Mode.IN_ROW] * 9 and verdicts[10:] == [Mode.OUT_ROW] * 2
    # a hold does not start from out-row: entering still needs the classifier
    assert hold.update(False, False, False, 0.1) is Mode.OUT_ROW


def test_supervisor_priorities_and_ablations():
    sup = Supervisor(SupervisorConfig(grace=2.5))
    assert sup.update(False, True, False, 0.1) is Mode.IN_ROW
    assert sup.update(False, False, False, 0.1) is Mode.OUT_ROW
    assert sup.update(True, True, False, 0.1) is Mode.RECOVERY  # failure first
    assert sup.recoveries == 1
    assert sup.update(False, True, False, 0.1) is Mode.RECOVERY  # until the path is done
    assert sup.update(False, True, True, 0.1) is Mode.IN_ROW
    # within the grace period a lingering low μ̂ does not start another recovery
    assert sup.update(True, True, False, 0.1) is Mode.IN_ROW
    for _ in range(30):
        sup.update(False, True, False, 0.1)
    assert sup.update(True, True, False, 0.1) is Mode.RECOVERY

    no_recovery = Supervisor(SupervisorConfig(recovery=False))
    assert no_recovery.update(True, True, False, 0.1) is Mode.IN_ROW
    gnss_only = Supervisor(SupervisorConfig(row_following=False))
    assert gnss_only.update(False, True, False, 0.1) is Mode.OUT_ROW
    assert gnss_only.update(True, True, False, 0.1) is Mode.RECOVERY


def test_recovery_times_out():
    sup = Supervisor(SupervisorConfig(recovery_timeout=1.0))
    sup.update(True, False, False, 0.1)
    for _ in range(9):
        assert sup.update(False, False, False, 0.1) is Mode.RECOVERY
    assert sup.update(False, False, False, 0.1) is Mode.OUT_ROW


def test_a_requested_recovery_runs_until_its_path_is_done_then_the_verdict_picks():
    sup = Supervisor()
    assert sup.update(False, True, False, 0.1, requested=Mode.RECOVERY) is Mode.RECOVERY
    assert sup.recoveries == 1 and sup.time_in_mode == 0.0
    # requested again: the same recovery runs on, whatever the verdicts say
    assert sup.update(True, True, False, 0.1, requested=Mode.RECOVERY) is Mode.RECOVERY
    assert sup.recoveries == 1 and sup.time_in_mode == pytest.approx(0.1)
    # its path driven back: the in-row verdict picks the mode while RECOVERY is still asked
    assert sup.update(False, True, True, 0.1, requested=Mode.RECOVERY) is Mode.IN_ROW
    assert sup.update(False, False, False, 0.1, requested=Mode.RECOVERY) is Mode.OUT_ROW
    assert sup.recoveries == 1
    # asked anew after another mode, it is a new recovery
    assert sup.update(False, False, False, 0.1, requested=Mode.OUT_ROW) is Mode.OUT_ROW
    assert sup.update(False, False, False, 0.1, requested=Mode.RECOVERY) is Mode.RECOVERY
    assert sup.recoveries == 2
    # another mode abandons it at once
    assert sup.update(False, False, False, 0.1, requested=Mode.IN_ROW) is Mode.IN_ROW


def test_a_requested_recovery_times_out_and_a_restart_forgets_the_request():
    sup = Supervisor(SupervisorConfig(recovery_timeout=1.0))
    modes = [sup.update(False, False, False, 0.1, requested=Mode.RECOVERY) for _ in range(12)]
    assert modes[:10] == [Mode.RECOVERY] * 10 and modes[10:] == [Mode.OUT_ROW] * 2
    sup.restart()
    assert sup.mode is Mode.OUT_ROW and sup.recoveries == 1  # kept across a restart
    assert sup.update(False, False, False, 0.1, requested=Mode.RECOVERY) is Mode.RECOVERY
    assert sup.recoveries == 2  # a new recovery, not the one asked for before the restart
    sup.reset()
    assert sup.recoveries == 0 and sup.mode is Mode.OUT_ROW


def test_requests_are_not_restricted_by_the_ablations():
    gnss_only = Supervisor(SupervisorConfig(row_following=False, recovery=False))
    assert gnss_only.update(False, False, False, 0.1, requested=Mode.IN_ROW) is Mode.IN_ROW
    assert gnss_only.update(False, False, False, 0.1, requested=Mode.RECOVERY) is Mode.RECOVERY
    # its end goes to the nominal mode, which for GNSS-only is out-row
    assert gnss_only.update(False, True, True, 0.1, requested=Mode.RECOVERY) is Mode.OUT_ROW


def test_the_supervisor_owns_its_state():
    sup = Supervisor()
    for name, value in (("mode", Mode.RECOVERY), ("time_in_mode", 3.0), ("recoveries", 5)):
        with pytest.raises(AttributeError):
            setattr(sup, name, value)
    with pytest.raises(ValueError, match="mode"):
        sup.update(False, False, False, 0.1, requested="recovery")
    # back to its own rules: a request left nothing behind
    sup.update(False, True, False, 0.1, requested=Mode.OUT_ROW)
    assert sup.update(False, True, False, 0.1) is Mode.IN_ROW


def test_the_supervisor_config_names_a_bad_value():
    with pytest.raises(ValueError, match="recovery_timeout"):
        SupervisorConfig(recovery_timeout=0.0)
