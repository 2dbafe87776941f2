"""
The runaway detector (core/loop.py, RunawayDetector; docs/derivation.md D23) in the library.

A swing envelope that grows period after period latches the safe command, with the reason;
a move's swing, which rises within one period and decays, does not. The detector on the
measured runaways of the plant's drive lag and on the bounded runs is in test_margins.py.
"""

from dataclasses import replace
import math
from pathlib import Path

from crane_adaptive.core.config import (
    CraneConfig, load_config, parse_params_document, read_yaml, SafetyParameters)
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.loop import (
    rigid_rope_rate, RUNAWAY, RUNAWAY_CHATTER_FRACTION, RUNAWAY_CHATTER_REVERSALS,
    RUNAWAY_RATE_SAMPLES, RunawayDetector, RUNNING, STALE)
from crane_adaptive.core.plant import SimulationDiverged
from crane_adaptive.core.simulator import MODE_CODES, simulate
from crane_adaptive.core.units import NANOSECONDS
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PERIOD = 2.0  # s, the window: one pendulum period
RATE = 100.0


def swing_trace(envelope, seconds: float):
    """(stamp ns, q2) at RATE of a swing at the pendulum frequency with ``envelope(t)``."""
    return [(int(round(k / RATE * NANOSECONDS)),
             envelope(k / RATE) * math.sin(2.0 * math.pi * k / RATE / PERIOD))
            for k in range(int(seconds * RATE))]


def first_runaway(detector: RunawayDetector, trace) -> tuple:
    """Return (the time [s] when ``detector`` calls ``trace`` a runaway, why), or (None, '')."""
    for stamp, swing in trace:
        why = detector.update(stamp, swing)
        if why:
            return stamp / NANOSECONDS, why
    return None, ''


def test_a_swing_growing_by_a_third_each_period_is_a_runaway_once_past_the_floor():
    safety = SafetyParameters()
    grown = swing_trace(lambda t: 0.02 * 1.33 ** (t / PERIOD), 60.0)
    at, why = first_runaway(RunawayDetector(safety, PERIOD), grown)
    assert at is not None and why.startswith('runaway: the peak swing grew')
    assert int(why.split('grew ')[1].split()[0]) >= safety.runaway_periods
    # the envelope at the end of the window that fired reached the floor, the one before not
    reached = 0.02 * 1.33 ** (at / PERIOD)
    assert reached >= safety.runaway_swing > 0.02 * 1.33 ** ((at - 2 * PERIOD) / PERIOD)


@pytest.mark.parametrize('name, envelope', [
    ('constant', lambda t: 0.3),
    ('a move: up in one period, then decaying', lambda t: 0.3 * min(1.0, t / PERIOD)
     * math.exp(-max(0.0, t - PERIOD) / 20.0)),
    ('growing slower than the factor', lambda t: min(0.3, 0.05 * 1.1 ** (t / PERIOD))),
    ('large, then damped within 4 periods', lambda t: 0.8 * 0.6 ** (t / PERIOD)),
    ('growing but small', lambda t: 0.001 * 1.5 ** (t / PERIOD) if t < 20.0 else 0.0),
])
def test_swings_that_do_not_keep_growing_are_left_to_the_law(name, envelope):
    assert first_runaway(RunawayDetector(SafetyParameters(), PERIOD),
                         swing_trace(envelope, 120.0)) == (None, '')


def test_periods_zero_and_no_window_switch_the_detector_off():
    grown = swing_trace(lambda t: 0.02 * 1.5 ** (t / PERIOD), 60.0)
    assert first_runaway(RunawayDetector(SafetyParameters(runaway_periods=0), PERIOD),
                         grown) == (None, '')
    assert first_runaway(RunawayDetector(SafetyParameters(), 0.0), grown) == (None, '')
    above_the_floor = swing_trace(lambda t: 0.15 * 1.2 ** (t / PERIOD), 30.0)
    more = first_runaway(RunawayDetector(SafetyParameters(runaway_periods=5), PERIOD),
                         above_the_floor)
    fewer = first_runaway(RunawayDetector(SafetyParameters(), PERIOD), above_the_floor)
    assert fewer[0] == pytest.approx(4 * PERIOD, abs=0.02)  # the first window has no before
    assert more[0] == pytest.approx(fewer[0] + 2 * PERIOD, abs=0.02)


def test_the_loop_latches_the_safe_command_until_resumed():
    config = CraneConfig()
    config = replace(config, crane=replace(config.crane, cable_length=9.81 / (math.pi ** 2)))
    loop = make_loop(config, 'frozen', RATE)  # the window is the model's period, here 2 s
    assert loop.runaway.window == int(PERIOD * NANOSECONDS)
    grown = swing_trace(lambda t: min(1.2, 0.02 * 1.4 ** (t / PERIOD)), 40.0)
    modes = []
    for stamp, swing in grown:
        loop.on_reference(0.0)
        output = loop.on_measurement(stamp, (0.0, 0.0, swing, 0.0))
        modes.append(loop.mode)
        if loop.mode == RUNAWAY:
            assert output.force == 0.0
    assert RUNAWAY in modes and modes[-1] == RUNAWAY and 'runaway' in loop.reason
    tripped = modes.index(RUNAWAY)
    assert all(mode == RUNNING for mode in modes[1:tripped])
    # neither a calm crane, a restart of the time source nor stale input clears it
    last = grown[-1][0]
    loop.on_measurement(last + 10_000_000, (0.0, 0.0, 0.0, 0.0))
    loop.on_measurement(last - 5 * NANOSECONDS, (0.0, 0.0, 0.0, 0.0))
    assert loop.mode == RUNAWAY and loop.restarts == 1
    assert loop.on_silence(last + 10 * NANOSECONDS).force == 0.0 and loop.mode == RUNAWAY
    assert loop.mode != STALE
    loop.resume()  # the operator: a lifecycle deactivate and activate
    loop.on_reference(0.0)
    loop.on_measurement(last + 11 * NANOSECONDS, (0.0, 0.0, 0.0, 0.0))
    assert loop.mode == RUNNING


def test_a_move_from_rest_is_not_a_runaway_though_its_swing_grows_from_nothing():
    """SMC on the paper's crane: 0.1, 0.2, 0.2, then 9.9 deg in four periods: a move (D23)."""
    from crane_adaptive.core.loop import RUNAWAY_ONSET

    safety = SafetyParameters()
    peaks = (0.1, 0.2, 0.23, 9.9, 9.9)  # deg, one per period
    trace = swing_trace(lambda t: math.radians(peaks[min(int(t / PERIOD), 4)]), 10.0)
    assert first_runaway(RunawayDetector(safety, PERIOD), trace) == (None, '')
    above_onset = [max(peak, 1.2 * math.degrees(RUNAWAY_ONSET * safety.runaway_swing))
                   * 1.3 ** index for index, peak in enumerate(peaks[:4])]
    trace = swing_trace(lambda t: math.radians(above_onset[min(int(t / PERIOD), 3)]), 8.5)
    assert first_runaway(RunawayDetector(safety, PERIOD), trace)[0] is not None


def test_a_large_swing_the_law_does_not_damp_is_a_runaway_after_two_runaway_periods():
    from crane_adaptive.core.loop import RUNAWAY_PERSISTENT

    safety = SafetyParameters()
    level = 1.05 * RUNAWAY_PERSISTENT * safety.runaway_swing
    at, why = first_runaway(RunawayDetector(safety, PERIOD), swing_trace(lambda t: level, 60.0))
    assert at == pytest.approx(2 * safety.runaway_periods * PERIOD, abs=0.02)
    assert 'not damped' in why
    below = 0.95 * RUNAWAY_PERSISTENT * safety.runaway_swing
    assert first_runaway(RunawayDetector(safety, PERIOD),
                         swing_trace(lambda t: below, 60.0)) == (None, '')


def _fastest_rigid_rate(swing_limit: float, policy, seconds: float = 4.0) -> float:
    """Return max |dq2| of (2.1)'s 1 m rope from rest at -swing_limit; a = policy(q, dq)."""
    gravity, length, step = 9.81, 1.0, 1e-4
    angle, rate, fastest = -swing_limit, 0.0, 0.0

    def acceleration(q, dq):
        return -(policy(q, dq) * math.cos(q) + gravity * math.sin(q)) / length

    for _ in range(int(seconds / step)):  # RK4
        k1 = (rate, acceleration(angle, rate))
        k2 = (rate + step / 2 * k1[1], acceleration(angle + step / 2 * k1[0],
                                                    rate + step / 2 * k1[1]))
        k3 = (rate + step / 2 * k2[1], acceleration(angle + step / 2 * k2[0],
                                                    rate + step / 2 * k2[1]))
        k4 = (rate + step * k3[1], acceleration(angle + step * k3[0], rate + step * k3[1]))
        angle += step / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        rate += step / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if abs(angle) > swing_limit + 1e-9:
            return math.nan  # the policy swung the rope past the limit: not a candidate
        fastest = max(fastest, abs(rate))
        if rate < 0.0:  # the half swing is over
            break
    return fastest


@pytest.mark.parametrize('swing_limit', [0.3, 1.0])
def test_the_rope_rate_bound_holds_for_a_rigid_rope_within_the_limit(swing_limit):
    period = 2.0 * math.pi * math.sqrt(1.0 / 9.81)
    bound = rigid_rope_rate(period, swing_limit)
    # no bang-bang trolley acceleration |a| = g that keeps the rope within the limit turns it
    # faster; the fastest of them comes within 30 % of the bound (it must also stop the rope
    # before the limit, which the bound does not ask)
    fastest = 0.0
    for switch in np.linspace(-swing_limit, swing_limit, 41):
        for sign in (1.0, -1.0):
            rate = _fastest_rigid_rate(
                swing_limit, lambda q, dq: -sign * 9.81 if q < switch else sign * 9.81)
            assert math.isnan(rate) or rate <= bound * (1 + 1e-6)
            fastest = rate if rate > fastest else fastest
    assert 0.7 * bound <= fastest <= bound


def test_a_rope_turning_faster_than_a_rigid_one_can_is_a_runaway_on_the_third_sample():
    safety = SafetyParameters()
    detector = RunawayDetector(safety, PERIOD)
    limit = safety.runaway_rate * rigid_rope_rate(PERIOD, safety.swing_limit)
    assert limit == pytest.approx(2.0 * 2 * math.pi / PERIOD * math.sqrt(
        2 * (math.sin(1.0) - math.cos(1.0) + math.sqrt(2))))
    step = int(NANOSECONDS / RATE)
    window = int(PERIOD * RATE)  # samples
    spiky = [(k * step, 0.3, (1.01 if k % window in (50, 120) else 0.5) * limit)
             for k in range(3 * window)]
    # two samples above the limit in each window are spikes, not a whip
    assert all(detector.update(*sample) == '' for sample in spiky)
    answers = [detector.update(k * step, 0.3, 1.2 * limit)
               for k in range(3 * window, 3 * window + RUNAWAY_RATE_SAMPLES)]
    why = answers[-1]
    assert answers[:-1] == [''] * (RUNAWAY_RATE_SAMPLES - 1) and RUNAWAY_RATE_SAMPLES == 3
    assert why.startswith('runaway: the rope turned at') and 'high modes' in why
    off = RunawayDetector(replace(safety, runaway_rate=0.0), PERIOD)
    assert all(off.update(k * step, 0.3, 10 * limit) == '' for k in range(50))


def test_a_command_chattering_at_the_drives_limit_is_a_runaway():
    safety = SafetyParameters()
    limit = safety.max_effort
    step = int(NANOSECONDS / RATE)
    window = int(PERIOD * RATE)  # samples

    def commands(half_cycle: int, level: float, samples: int) -> list:
        """+-level, reversed every half_cycle samples."""
        return [level * (1.0 if (k // half_cycle) % 2 == 0 else -1.0) for k in range(samples)]

    # bang-bang at the limit, reversed twice a period: a law damping a large swing
    damping = RunawayDetector(safety, PERIOD)
    assert all(damping.update(k * step, 0.05, 0.0, command) == ''
               for k, command in enumerate(commands(window // 2, limit, 5 * window)))
    # reversed 8 times a period just below the limit: not at the limit
    below = RunawayDetector(safety, PERIOD)
    assert all(below.update(k * step, 0.05, 0.0, command) == ''
               for k, command in enumerate(commands(window // 8, 0.99 * limit, 5 * window)))
    # reversed 8 times a period at the limit: a runaway at the sixth reversal, the window by
    # then at the limit for more than RUNAWAY_CHATTER_FRACTION of its length
    chatter = RunawayDetector(safety, PERIOD)
    half_cycle = window // 8
    answers = [chatter.update(k * step, 0.05, 0.0, command)
               for k, command in enumerate(commands(half_cycle, limit, 2 * window))]
    first = next(k for k, answer in enumerate(answers) if answer)
    assert first == RUNAWAY_CHATTER_REVERSALS * half_cycle > RUNAWAY_CHATTER_FRACTION * window
    assert answers[first].startswith('runaway: the command chattered')
    assert f'{RUNAWAY_CHATTER_REVERSALS} reversals' in answers[first]
    # ... and at the half window, if the reversals came sooner
    quick = RunawayDetector(safety, PERIOD)
    answers = [quick.update(k * step, 0.05, 0.0, command)
               for k, command in enumerate(commands(window // 20, limit, 2 * window))]
    first = next(k for k, answer in enumerate(answers) if answer)
    assert first == pytest.approx(RUNAWAY_CHATTER_FRACTION * window, abs=1)


def container_crane(**overrides) -> CraneConfig:
    """Return config/container_crane.yaml on top of config/crane.yaml, with ``overrides``."""
    parameters = load_config(ROOT / 'config' / 'crane.yaml').to_parameters()
    path = ROOT / 'config' / 'container_crane.yaml'
    parameters.update(parse_params_document(read_yaml(path), str(path)))
    return CraneConfig.from_parameters({**parameters, **overrides})


def test_the_detector_stops_the_container_crane_whipping_before_the_payload_passes_20_deg():
    """The adaptive law loses the heavy container crane (D24); the detector sees it first (D23)."""
    lost = container_crane(**{'safety.runaway_periods': 0})
    with pytest.raises(SimulationDiverged, match='swung past'):  # at 24.6 s, rope whipping
        simulate(lost, duration=40.0, verdict=False)
    for law in ('adaptive', 'zvd'):
        guarded = simulate(container_crane(), duration=40.0, controller_kind=law)
        mode = guarded['mode']
        stopped = np.flatnonzero(mode == MODE_CODES[RUNAWAY])
        assert stopped.size and np.all(mode[stopped[0]:] == MODE_CODES[RUNAWAY]), law
        assert np.all(guarded['force'][stopped[0]:] == 0.0)
        swing = np.degrees(np.abs(guarded.payload_swing))
        assert swing[:stopped[0] + 1].max() < 20.0, law  # 16.9 and 5.8 deg at 6.0 and 4.2 s
        assert swing.max() < 20.0, law  # and after, the trolley left to itself: 19.9, 8.8 deg
    holding = simulate(container_crane(), duration=40.0, controller_kind='energy')
    assert not np.any(holding['mode'] == MODE_CODES[RUNAWAY])  # 6.4 deg at most: it holds
