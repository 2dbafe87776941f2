"""
Adaptation that never swings a load the plain law would not: the safeguards D16-D19.

The drift is reproduced on the drifting crane of docs/derivation.md (the estimator leaves theta for
the edge of the paper's projection box and the load swings past 45 deg) and prevented there by the
crane defaults (config/crane.yaml); each safeguard is shown on its own: the data sheet's box
and the consistency gate on a synthetic regression whose residual W is known, the hand-over to
the frozen law and the return in the library and in the controller node over ROS, and the
refusal of inconsistent data-sheet bounds.
"""

from dataclasses import fields
import math
from pathlib import Path

from crane_adaptive.core.config import AdaptationParameters, ConfigError, CraneConfig, load_config
from crane_adaptive.core.control import AdaptiveController, SAFEGUARD_CODES
from crane_adaptive.core.estimator import consistent, IvDremEstimator
from crane_adaptive.core.loop import RUNAWAY
from crane_adaptive.core.scenarios import scenario
from crane_adaptive.core.simulator import MODE_CODES, simulate
from crane_adaptive.nodes.bringup import Bringup
from node_helpers import Listener
import numpy as np
import pytest
from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[1]
CRANE_YAML = ROOT / 'config' / 'crane.yaml'
# Its data sheet: the trolley mass 3 % off, the rated load twice the payload.
RUNAWAY_DATASHEET = {'datasheet_trolley_mass': 1.03 * 3088.29, 'rated_load': 2.0 * 537.63}
THETA = (4660.0, 800.0)
DATASHEET_BOX = ((4194.0, 0.0), (5126.0, 1000.0))  # 4660 kg +/- 10 %, rated load 1000 kg


def _crane_defaults(config: CraneConfig, **adaptation) -> CraneConfig:
    """``config`` with the adaptation section of config/crane.yaml (and ``adaptation``)."""
    defaults = load_config(CRANE_YAML).adaptation
    values = {spec.name: getattr(defaults, spec.name) for spec in fields(AdaptationParameters)}
    return config.with_parameters(adaptation={**values, **adaptation})


def _max_swing_deg(result) -> float:
    return float(np.degrees(np.abs(result['q2']).max()))


# -- the measured runaway ---------------------------------------------------------------------

@pytest.fixture(scope='module')
def runaway():
    """Return the drifting crane (before D16): the paper's estimator swings it to 64 deg."""
    return scenario('drifting_crane').config(CraneConfig())


def test_the_drift_is_reproduced_and_prevented_on_the_measured_crane(runaway):
    # the drift itself, without the runaway detector (D23), which stops it late (below)
    paper = simulate(runaway.with_parameters(safety={'runaway_periods': 0}), duration=150.0)
    frozen = simulate(runaway, duration=150.0, controller_kind='frozen')
    guarded = simulate(_crane_defaults(runaway, **RUNAWAY_DATASHEET), duration=150.0)
    # The paper's estimator: M_hat to the 100 kg floor of the box, the load past 45 deg.
    assert paper.theta_hat[:, 0].min() == 100.0
    assert _max_swing_deg(paper) > 45.0
    # The detector alone: the safe command latched before the swing fault, the load below 45
    stopped = simulate(runaway, duration=150.0)
    assert np.any(stopped['mode'] == MODE_CODES[RUNAWAY]) and not np.any(stopped['mode'] == 1)
    assert _max_swing_deg(stopped) < 45.0
    assert _max_swing_deg(frozen) < 6.0
    # The crane defaults: theta_hat within the data sheet's box, the swing the frozen law's.
    lower, upper = _crane_defaults(runaway, **RUNAWAY_DATASHEET).adaptation.bounds(
        runaway.safety)
    assert np.all(guarded.theta_hat[1:] >= lower) and np.all(guarded.theta_hat[1:] <= upper)
    assert _max_swing_deg(guarded) <= max(10.0, 1.5 * _max_swing_deg(frozen))
    assert not np.any(guarded['mode'] == 1)  # no swing fault


def test_the_trust_region_alone_keeps_the_law_off_the_drifted_estimate(runaway):
    # D18 on the paper's box: the estimator still drifts to the floor, but the law acts on the
    # trusted theta_hat once the swing departs from the reference model's by more than 1 deg.
    trust = runaway.with_parameters(adaptation={'trust_swing_error': math.radians(1.0)})
    result = simulate(trust, duration=150.0)
    untrusted = result['safeguard'] == SAFEGUARD_CODES['untrusted']
    assert untrusted.any()
    assert _max_swing_deg(result) < 10.0  # measured 6.8 deg, against 64.4 without it
    # While untrusted, the theta_hat sent (the one the law acts on) is a held, trusted one.
    held = result.theta_hat[untrusted]
    assert np.all(held[:, 0] > 1000.0)  # not the drifted M_hat near the 100 kg floor


# -- D16: the data sheet's box ----------------------------------------------------------------

def test_the_data_sheet_gives_the_projection_box():
    adaptation = AdaptationParameters(projection='datasheet', datasheet_trolley_mass=4660.0,
                                      rated_load=1000.0)
    lower, upper = adaptation.bounds(CraneConfig().safety)
    assert lower == pytest.approx(DATASHEET_BOX[0]) and upper == pytest.approx(DATASHEET_BOX[1])
    assert AdaptationParameters().bounds(CraneConfig().safety) == ((100.0, 0.0), (1e5, 1e5))
    config = CraneConfig().with_parameters(adaptation={
        'projection': 'datasheet', 'datasheet_trolley_mass': 4660.0, 'rated_load': 1000.0})
    controller = AdaptiveController(config.crane, config.controller, config.safety,
                                    config.adaptation)
    # theta_hat(t0) = [2330, 80] is projected onto the box: M_hat(t0) = 4194 kg.
    assert controller.theta_hat == pytest.approx((4194.0, 80.0))
    assert controller.estimator.lower_bound == pytest.approx(DATASHEET_BOX[0])


@pytest.mark.parametrize('adaptation, message', [
    ({'projection': 'datasheet', 'rated_load': 1000.0},
     'adaptation.datasheet_trolley_mass = 0.0 is out of range: allowed (0, inf) with '
     'adaptation.projection = datasheet'),
    ({'projection': 'datasheet', 'datasheet_trolley_mass': 4660.0},
     'adaptation.rated_load = 0.0 is out of range'),
    ({'trolley_mass_tolerance': 1.0}, 'adaptation.trolley_mass_tolerance = 1.0 is out of range: '
                                      'allowed (0, 1)'),
    ({'datasheet_trolley_mass': -4660.0}, 'adaptation.datasheet_trolley_mass = -4660.0 is out '
                                          'of range'),
    ({'fallback_swing': 0.02}, 'adaptation.fallback_settle_swing = 0.035 must be below '
                               'adaptation.fallback_swing = 0.02'),
    ({'fallback_swing': 1.2}, 'adaptation.fallback_swing = 1.2 must be below '
                              'safety.swing_limit = 1.0'),
], ids=['no trolley mass', 'no rated load', 'tolerance 100 %', 'negative mass',
        'settle above the soft limit', 'soft limit above the hard one'])
def test_inconsistent_data_sheet_bounds_are_refused_with_a_clear_error(adaptation, message):
    with pytest.raises(ConfigError) as refused:
        CraneConfig.from_parameters({f'adaptation.{name}': value
                                     for name, value in adaptation.items()})
    assert message in str(refused.value)


# -- D16 and D17 on a regression with a known residual W -------------------------------------

def _regression_with_a_residual_burst(lower, upper, gate_margin: float | None) -> dict:
    """
    Run the estimator on z = varphi^T theta + W, W = c varphi_1 for 2 s from t = 60 s.

    The burst makes Ycal / Delta = theta + W / Delta leave any plausible box; without it the
    estimate converges to theta by then. Return theta_hat at 60 s, its largest error after,
    and the time the gate held theta_hat.
    """
    estimator = IvDremEstimator(window=10.0, averaging_offset=1.0, averaging_power=1.0,
                                initial_time=0.0, adaptation_gain=1e5,
                                initial_estimate=(4400.0, 500.0), lower_bound=lower,
                                upper_bound=upper, gate_margin=gate_margin)
    dt, held, worst, before = 0.01, 0.0, np.zeros(2), None
    for step in range(int(120.0 / dt)):
        t = step * dt
        varphi = (math.sin(t), math.cos(0.7 * t) + 0.2 * math.sin(3.0 * t))
        residual = -3.0e5 * varphi[0] if 60.0 <= t < 62.0 else 0.0
        z = varphi[0] * THETA[0] + varphi[1] * THETA[1] + residual
        theta_hat = estimator.update(t, dt if step else 0.0, varphi, z, varphi)
        if t < 60.0:
            before = theta_hat
        else:
            held += dt * (not estimator.gate_open)
            worst = np.maximum(worst, np.abs(np.subtract(theta_hat, THETA)) / THETA)
    return {'before': before, 'worst': worst, 'held': held,
            'gated_updates': estimator.gated_updates}


def test_the_box_and_the_gate_bound_what_a_known_residual_does_to_theta_hat():
    paper = _regression_with_a_residual_burst((100.0, 0.0), (1e5, 1e5), None)
    box = _regression_with_a_residual_burst(*DATASHEET_BOX, None)
    gated = _regression_with_a_residual_burst(*DATASHEET_BOX, 0.0)
    for run in (paper, box, gated):
        assert run['before'] == pytest.approx(THETA, rel=1e-6)  # identified before the burst
    # The paper's box: M_hat to its floor, m_hat five times m.
    assert paper['worst'][0] > 0.97 and paper['worst'][1] > 4.0
    # The data sheet's box: the errors are at most the box's (10 % and 25 %).
    assert box['worst'][0] <= 0.1 + 1e-12 and box['worst'][1] <= 0.25 + 1e-12
    # The gate holds theta_hat on the samples whose Ycal / Delta leaves the box: m_hat stays
    # within 10 % of m (measured 7.6 %), against the 25 % of the box alone. M_hat, whose
    # implied value moves out gradually through the box, still reaches the box's edge.
    assert box['held'] == 0.0 and box['gated_updates'] == 0
    assert gated['held'] > 50.0 and gated['worst'][1] < 0.1
    assert gated['gated_updates'] >= round(gated['held'] / 0.01)  # and at t0, where Delta = 0


def test_the_gate_opens_only_for_a_consistent_implied_parameter():
    lower, upper = DATASHEET_BOX
    delta = 2e-3
    assert consistent(delta, (delta * 4660.0, delta * 800.0), lower, upper, 0.0)
    assert not consistent(delta, (delta * 3000.0, delta * 800.0), lower, upper, 0.0)
    # widened by half the box on each side: M* down to 4194 - 466 = 3728 kg
    assert consistent(delta, (delta * 3800.0, delta * 800.0), lower, upper, 0.5)
    assert not consistent(delta, (delta * 3700.0, delta * 800.0), lower, upper, 0.5)
    assert not consistent(-delta, (delta * 4660.0, delta * 800.0), lower, upper, 0.5)
    assert not consistent(0.0, (0.0, 0.0), lower, upper, 0.5)  # no excitation


# -- D19: the hand-over to the frozen law and the return --------------------------------------

SWAY = {'initial_state': (0.0, 0.0, 0.3, 0.0)}  # 17 deg at t0, beyond the 10 deg soft limit


def test_the_fallback_takes_over_beyond_the_soft_limit_and_returns_once_settled():
    config = load_config(CRANE_YAML).with_parameters(simulation=SWAY)
    result = simulate(config, duration=60.0)
    safeguard, t = result['safeguard'], result['t']
    fallback = safeguard == SAFEGUARD_CODES['fallback']
    assert fallback[0]  # at once: |x3| = 0.3 rad > adaptation.fallback_swing
    handover_ends = t[np.flatnonzero(fallback)[-1]]
    # It returns once |x3| has stayed below 2 deg for 5 s, and does not come back.
    settled = np.abs(result['q2']) < config.adaptation.fallback_settle_swing
    first_settled = t[np.flatnonzero(settled)[0]]
    assert handover_ends >= first_settled + config.adaptation.fallback_settle_time - 0.01
    assert not fallback[t > handover_ends].any()
    # While it holds, theta_hat is the trusted one, theta_hat(t0) on the box: adaptation waits.
    assert np.all(result.theta_hat[fallback] == result.theta_hat[0])
    assert not np.any(result['mode'] == 1)


def test_the_fallback_never_fires_on_the_papers_crane(paper_config):
    result = simulate(_crane_defaults(paper_config, datasheet_trolley_mass=4660.0,
                                      rated_load=1000.0), duration=2000.0)
    assert not np.any(result['safeguard'] == SAFEGUARD_CODES['fallback'])
    final = result.theta_hat[-1]
    assert abs(final[0] / 4660.0 - 1.0) < 0.02 and abs(final[1] / 800.0 - 1.0) < 0.05


def test_with_the_safeguards_off_the_paper_run_is_bit_identical(paper_config, paper_run_200s):
    spelled_out = paper_config.with_parameters(adaptation={
        'projection': 'box', 'gate': 'off', 'trust_swing_error': 0.0, 'fallback_swing': 0.0})
    again = simulate(spelled_out, duration=200.0, rate=100.0)
    assert np.array_equal(again.log, paper_run_200s.log)
    assert not np.any(again['safeguard'])


def test_the_node_reports_the_hand_over_and_the_return_on_diagnostics(ros_context, tmp_path):
    crane = load_config(CRANE_YAML)
    parameters = [Parameter(name, value=value) for name, value in {
        **{f'adaptation.{spec.name}': getattr(crane.adaptation, spec.name)
           for spec in fields(AdaptationParameters)},
        'simulation.initial_state': list(SWAY['initial_state']),
        'simulation.duration': 30.0, 'diagnostics_period': 0.5}.items()]
    bringup = Bringup(context=ros_context, parameter_overrides=parameters)
    try:
        listener = bringup.add(Listener(ros_context))
        diagnostics = listener.diagnostics()
        log = listener.log('controller')
        assert bringup.run(wall_timeout=120.0)
    finally:
        bringup.close()
    safeguards = [status.values.get('safeguard') for status in diagnostics]
    assert 'fallback' in safeguards and safeguards[-1] in ('adapting', 'gated')
    during = next(status for status in diagnostics if status.values['safeguard'] == 'fallback')
    assert during.level == 1 and 'beyond adaptation.fallback_swing' in during.message
    assert during.values['handovers'] == '1'
    texts = [text for _, text in log]
    assert any(text.startswith('fallback: |x3| = 0.300 rad beyond') for text in texts)
    assert any(text.startswith('adapting: the swing settled') for text in texts)


def test_the_drift_analysis_shows_the_residual_outweighing_the_excitation(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / 'benchmarks'))
    import drift
    config = scenario('drifting_crane').config(CraneConfig())
    rows = {row['from']: row for row in drift.drift_rows(config, 60.0, 10.0)}
    # While theta_hat identifies (10-30 s) the residual is a fifth of Delta theta, and the
    # implied parameter is near theta (measured M* within 13 %, m* within 25 %); from 30 s on
    # the residual outweighs the excitation and theta* leaves.
    for start in (10.0, 20.0):
        assert rows[start]['w_over_delta_theta'] < 0.3
        assert rows[start]['implied'] == pytest.approx(config.crane.theta, rel=0.3)
    assert rows[30.0]['w_over_delta_theta'] > 1.0 and rows[40.0]['w_over_delta_theta'] > 1.5
    assert rows[40.0]['implied'][0] < 0.0  # a negative trolley mass
    assert rows[40.0]['theta_hat'][0] == 100.0  # theta_hat on the box's floor
    # The excitation is not lost: Delta is as large as while identifying.
    assert rows[40.0]['delta'] > 0.8 * rows[20.0]['delta']
    assert '| 40-50 |' in drift.table(list(rows.values()))
