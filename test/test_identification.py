"""Identification time: synthetic estimates with known answers, and real closed-loop runs."""

import math

from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.metrics import true_theta_series
from crane_adaptive.core.simulator import simulate
from crane_adaptive.study.identification import (
    identification_time, result_identification_time)
import numpy as np
import pytest

THETA = np.array([4660.0, 800.0])
# Fast settings measured to put theta_hat within 2 % / 5 % from t = 80 s on the paper's run.
FAST = {'window': 40.0, 'adaptation_gain': 1.0e5, 'averaging_power': 20.0}


def test_an_exponential_approach_is_identified_when_the_slower_bound_is_met():
    t = np.arange(0.0, 100.0, 0.01)
    tau = 10.0
    estimate = THETA * (1.0 - np.exp(-t / tau))[:, None]
    # |e_M| = exp(-t/tau) <= 2 % from tau ln 50 (39.1 s), |e_m| <= 5 % from tau ln 20 (30 s).
    expected = t[np.flatnonzero(np.exp(-t / tau) <= 0.02)[0]]
    assert identification_time(t, estimate, THETA) == pytest.approx(expected)
    assert expected == pytest.approx(tau * math.log(50.0), abs=0.011)
    # With a looser tolerance on M, the payload's 5 % decides.
    looser = identification_time(t, estimate, THETA, tolerance=(0.5, 0.05))
    assert looser == pytest.approx(tau * math.log(20.0), abs=0.011)


def test_the_time_is_the_last_entry_into_the_band():
    t = np.arange(11, dtype=float)
    estimate = np.tile(THETA, (11, 1))
    estimate[2, 0] *= 1.03  # M outside at t = 2
    estimate[6, 1] *= 0.9  # m outside at t = 6: the band is left again
    assert identification_time(t, estimate, THETA) == 7.0


def test_inside_throughout_outside_at_the_end_nan_and_the_boundary():
    t = np.linspace(5.0, 9.0, 5)
    inside = np.tile(THETA * np.array([1.02, 0.95]), (5, 1))  # exactly on the tolerance
    assert identification_time(t, inside, THETA) == 5.0
    outside_at_end = inside.copy()
    outside_at_end[-1, 1] = THETA[1] * 1.06
    assert identification_time(t, outside_at_end, THETA) == math.inf
    not_sent = inside.copy()
    not_sent[:2] = np.nan  # nothing sent yet: outside
    assert identification_time(t, not_sent, THETA) == 7.0
    with pytest.raises(ValueError):
        identification_time(t, inside[:, :1], THETA)


def test_a_time_varying_truth_counts_from_the_payload_step():
    t = np.arange(10, dtype=float)
    estimate = np.tile(THETA, (10, 1))
    truth = np.tile(THETA, (10, 1))
    truth[5:, 1] *= 1.5  # the payload steps at t = 5; the estimate follows at t = 8
    estimate[8:, 1] = truth[8:, 1]
    assert identification_time(t, estimate, truth) == 8.0


def test_the_paper_settings_identify_after_about_1400_to_2000_s(paper_run_2000s):
    result = paper_run_2000s
    found = result_identification_time(result)
    assert 1000.0 < found < 2000.0
    # The definition, sample by sample: inside from `found` on, outside just before.
    relative = np.abs(result.theta_hat - THETA) / THETA
    inside = (relative[:, 0] <= 0.02) & (relative[:, 1] <= 0.05)
    after = result['t'] >= found
    assert inside[after].all()
    assert not inside[np.flatnonzero(after)[0] - 1]


def test_fast_settings_identify_from_80_s_and_reidentify_a_payload_step():
    config = CraneConfig().with_parameters(controller=FAST)
    assert result_identification_time(simulate(config, 300.0, 100.0)) == \
        pytest.approx(80.0, abs=2.0)
    stepped = config.with_parameters(faults={'payload_step_time': 150.0,
                                             'payload_step_factor': 1.5})
    result = simulate(stepped, 400.0, 100.0)
    truth = true_theta_series(result)
    assert truth[0, 1] == 800.0 and truth[-1, 1] == 1200.0
    found = result_identification_time(result)
    assert 150.0 < found < 300.0  # identified anew after the step (measured: about 195 s)
    # Against the masses before the step it is outside at the end: the truth matters.
    assert identification_time(result['t'], result.theta_hat, THETA) == math.inf
