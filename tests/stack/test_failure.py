"""The failure detector: a low traction estimate held while the robot is commanded to move."""

import pytest

from cropnav_gym.stack.failure import FailureConfig, FailureDetector


def test_failure_needs_low_mu_for_the_confirm_time_while_commanded():
    detector = FailureDetector(FailureConfig(mu_failure=0.2, confirm_time=0.4))
    assert not detector.update(0.9, 0.5, 0.2)
    assert not detector.update(0.1, 0.5, 0.2)  # 0.2 s below
    assert detector.update(0.1, 0.5, 0.2)  # 0.4 s below
    assert not detector.update(0.5, 0.5, 0.2)  # recovered: the clock restarts
    assert not detector.update(0.1, 0.0, 5.0)  # standing still says nothing about μ


def test_the_papers_detector_judges_every_estimate():
    detector = FailureDetector()  # confirm_time 0: μ̂ < μ_failure is a failure at once
    assert not detector.update(0.97, 0.5, 0.1)
    assert not detector.update(0.2, 0.5, 0.1)  # the threshold itself is not below it
    assert detector.update(0.19, 0.5, 0.1)
    assert not detector.update(0.19, 0.05, 0.1)  # too slow a command to judge μ


def test_the_failure_config_names_a_bad_value():
    with pytest.raises(ValueError, match="mu_failure"):
        FailureConfig(mu_failure=1.5)
