"""The controller node's supervision, without DDS: core/supervisor.py and the loop's stop."""

from pathlib import Path

from crane_adaptive.core.config import CraneConfig, load_config
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.loop import BRAKE_STOP_LIMIT, FAULT, RUNNING, STALE, STOPPING
from crane_adaptive.core.plant import PlantSimulator
from crane_adaptive.core.supervisor import ERROR, OK, Supervisor, WARN
import pytest

PERIOD = 10_000_000  # ns
JOINTS = ('trolley_joint', 'payload_swing_joint')
CONFIG = CraneConfig()


def supervisor(safety=None, log=None) -> Supervisor:
    config = CONFIG.with_parameters(safety=safety) if safety else CONFIG
    events = [] if log is None else log
    return Supervisor(make_loop(config), JOINTS, 0.01,
                      lambda event, text: events.append((event, text)))


def sample(watch: Supervisor, step: int, q1=0.0, dq1=0.0, q2=0.0, dq2=0.0):
    return watch.on_joint_state(step * PERIOD, JOINTS, (q1, q2), (dq1, dq2))


def test_joints_are_looked_up_by_name_in_any_order_with_other_joints():
    ordered, shuffled = supervisor(), supervisor()
    ordered.on_reference(1.0)
    shuffled.on_reference(1.0)
    first = ordered.on_joint_state(0, JOINTS, (0.1, 0.02), (0.3, -0.1))
    second = shuffled.on_joint_state(0, ('hoist', 'payload_swing_joint', 'trolley_joint'),
                                     (5.0, 0.02, 0.1), (9.0, -0.1, 0.3))
    assert first.force == second.force != 0.0


@pytest.mark.parametrize('names, position, velocity, reason', [
    (('trolley_joint', 'other'), (0.0, 0.0), (0.0, 0.0), 'lacks the joints'),
    (JOINTS, (0.0,), (0.0, 0.0), 'a position per name'),
    (JOINTS, (0.0, 0.0), (), 'safety.velocity_source:=filtered_derivative'),
    (JOINTS, (float('nan'), 0.0), (0.0, 0.0), 'non-finite position'),
    (JOINTS, (0.0, 2.0), (0.0, 0.0), 'Assumption 1'),
])
def test_a_refused_joint_state_is_counted_with_its_reason_and_changes_nothing(
        names, position, velocity, reason):
    events = []
    watch = supervisor(log=events)
    assert watch.on_joint_state(0, names, position, velocity) is None
    assert watch.refused == 1 and reason in watch.last_reason
    assert events == [('refused', watch.last_reason)]
    assert watch.loop.last_stamp is None and watch.samples == 0
    assert watch.status(0) == (WARN, f'1 samples dropped: {watch.last_reason}')


def test_the_watchdog_sends_the_safe_command_at_the_control_rate_once_input_is_stale():
    watch = supervisor({'input_timeout': 0.5, 'safe_command': 'zero'})
    assert sample(watch, 0, dq1=0.5) is not None
    assert watch.watch_period == pytest.approx(0.125)
    assert watch.watch(0) is None and watch.status(0) == (OK, 'running')
    assert watch.watch(400_000_000) is None  # 0.4 s: the drive holds the last command
    safe = watch.watch(600_000_000)
    assert safe is not None and safe.force == 0.0 and watch.loop.mode == STALE
    assert watch.watch_period == 0.01 and watch.status(600_000_000)[0] == ERROR
    assert sample(watch, 61) is not None  # input is back
    assert watch.watch(610_000_000) is None and watch.watch_period == pytest.approx(0.125)
    assert watch.loop.mode == RUNNING


def test_a_failure_inside_the_loop_gives_the_safe_command_and_a_restart():
    events = []
    watch = supervisor(log=events)
    sample(watch, 0, dq1=0.5)

    def broken(*arguments):
        raise RuntimeError('a bug')
    output = watch.handle(broken)
    assert output.force == 0.0 and watch.loop.mode == FAULT and watch.loop.restarts == 1
    assert events[-1][0] == 'failed' and 'RuntimeError: a bug' in events[-1][1]
    assert watch.status(0)[0] == ERROR


def test_a_zero_stop_is_complete_at_once_and_every_later_sample_gets_zero():
    watch = supervisor()
    watch.on_reference(5.0)
    running = [sample(watch, step, dq1=1.0).force for step in range(3)]
    assert all(force != 0.0 for force in running)
    first, = watch.stop('a test')
    assert first.force == 0.0 and watch.stopped and watch.loop.mode == STOPPING
    assert sample(watch, 3, dq1=1.0).force == 0.0
    assert watch.status(0) == (WARN, 'stopped, not commanding: stopping: a test')


def test_a_brake_stop_brakes_the_trolley_to_rest_then_gives_zero():
    config = CONFIG.with_parameters(safety={'safe_command': 'brake', 'brake_deceleration': 1.0})
    watch = Supervisor(make_loop(config), JOINTS, 0.01)
    plant = PlantSimulator(config.with_parameters(  # moving at 1.5 m/s, no disturbance
        disturbance={'amplitude': 0.0, 'offset': 0.0},
        simulation={'initial_state': (0.0, 1.5, 0.0, 0.0)}), 100.0)
    step = 0
    output = watch.on_joint_state(0, JOINTS, (0.0, 0.0), (1.5, 0.0))
    output, = watch.stop('a test')
    mass = sum(output.theta_hat)
    assert output.force == pytest.approx(-mass * 1.0) and not watch.stopped
    forces = [output.force]
    while not watch.stopped:
        plant.advance(forces[-1])
        step += 1
        q1, dq1, q2, dq2 = plant.measurement()
        forces.append(watch.on_joint_state(step * PERIOD, JOINTS, (q1, q2), (dq1, dq2)).force)
        assert step < 1000
    assert forces[-1] == 0.0 and all(force < 0.0 for force in forces[:-1])
    # at rest: the last braking step left less than a h; the real mass is heavier than M_hat
    assert abs(plant.state[1]) < 0.05
    assert step * 0.01 == pytest.approx(1.5 * 5460 / mass, rel=0.3)


def test_a_brake_stop_without_samples_ends_with_zero_at_the_bound():
    watch = Supervisor(make_loop(CONFIG.with_parameters(safety={'safe_command': 'brake'})),
                       JOINTS, 0.01)
    sample(watch, 0, dq1=50.0)
    assert watch.stop('a test')[0].force < 0.0 and not watch.stopped
    steps = int(BRAKE_STOP_LIMIT / 0.01) + 1
    forces = [sample(watch, step, dq1=50.0).force for step in range(1, steps + 1)]
    braking = [force for force in forces if force < 0.0]
    assert watch.stopped and forces[-1] == 0.0 and forces[0] < 0.0
    assert len(braking) + 1 == pytest.approx(BRAKE_STOP_LIMIT / 0.01, abs=1)
    assert watch.stop('a test', at_once=True) == []  # complete: nothing more to send


def test_resume_after_a_stop_keeps_theta_hat_and_starts_fresh_filters():
    watch = supervisor()
    watch.on_reference(10.0)
    plant = PlantSimulator(CONFIG, 100.0)
    force = 0.0
    for step in range(3000):
        plant.advance(force)
        q1, dq1, q2, dq2 = plant.measurement()
        force = watch.on_joint_state(step * PERIOD, JOINTS, (q1, q2), (dq1, dq2)).force
    kept = watch.loop.last_output.theta_hat
    assert kept != CONFIG.controller.initial_estimate
    watch.stop('deactivate')
    watch.resume()
    assert watch.loop.mode != STOPPING and watch.loop.last_stamp is None
    q1, dq1, q2, dq2 = plant.measurement()
    output = watch.on_joint_state(3000 * PERIOD, JOINTS, (q1, q2), (dq1, dq2))
    assert output.theta_hat == pytest.approx(kept, rel=1e-6)
    assert watch.loop.mode == RUNNING and watch.loop.restarts == 0


def test_the_status_and_the_log_say_when_the_fallback_holds_and_when_adaptation_returns():
    crane = load_config(Path(__file__).resolve().parents[1] / 'config' / 'crane.yaml')
    events = []
    watch = Supervisor(make_loop(crane), JOINTS, 0.01,
                       lambda event, text: events.append((event, text)))
    watch.on_reference(0.0)
    for step in range(3):  # 0.3 rad of swing, beyond adaptation.fallback_swing = 0.1745 rad
        sample(watch, step, q2=0.3)
    watch.watch(0)
    level, message = watch.status(0)
    assert level == WARN and message.startswith('running, fallback: |x3| = 0.300 rad beyond '
                                                'adaptation.fallback_swing')
    report = dict(watch.report())
    assert report['safeguard'] == 'fallback' and report['handovers'] == '1'
    assert report['trusted_M_hat'] == repr(4194.0)  # theta_hat(t0), on the data sheet's box
    assert [event for event, _ in events] == ['safeguard']
    # Settled below fallback_settle_swing for fallback_settle_time (5 s): adapting again.
    for step in range(3, 3 + 510):
        sample(watch, step, q2=0.0)
    assert dict(watch.report())['safeguard'] in ('adapting', 'gated')
    assert watch.status(0)[0] == OK
    assert events[-1][0] == 'safeguard' and events[-1][1].startswith('adapting: the swing settled')
    # With the paper's settings nothing ever stands in for theta_hat.
    paper = supervisor()
    paper.on_reference(0.0)
    for step in range(3):
        sample(paper, step, q2=0.3)
    assert dict(paper.report())['safeguard'] == 'adapting'
    assert dict(paper.report())['handovers'] == '0'


def test_a_runaway_is_an_error_with_its_reason_in_the_log_until_resumed():
    import math

    from crane_adaptive.core.loop import RUNAWAY

    events = []
    watch = supervisor(log=events)
    period = watch.loop.runaway.window / 1e9  # the pendulum period of the model
    step = 0
    while watch.loop.mode != RUNAWAY and step < 6000:  # a swing growing 1.4x per period
        t = step * PERIOD / 1e9
        swing = min(1.0, 0.02 * 1.4 ** (t / period)) * math.sin(2.0 * math.pi * t / period)
        watch.on_reference(0.0)
        sample(watch, step, q2=swing)
        step += 1
    assert watch.loop.mode == RUNAWAY
    level, message = watch.status(step * PERIOD)
    assert level == ERROR and 'runaway: the peak swing grew' in message
    assert 'deactivated and activated again' in message
    assert events[-1][0] == 'safe_command' and 'runaway' in events[-1][1]
    assert sample(watch, step + 1).force == 0.0 and watch.loop.mode == RUNAWAY
    watch.stop('deactivate')
    watch.resume()
    watch.on_reference(0.0)
    sample(watch, step + 2)
    assert watch.loop.mode == RUNNING and watch.status((step + 2) * PERIOD)[0] != ERROR


def test_a_resume_and_a_reset_start_from_an_estimate_on_the_box_floor():
    """m_hat = 0 is on the box (safety.theta_min m = 0): a deactivate-activate must take it."""
    from crane_adaptive.core.config import ConfigError

    floor = CONFIG.with_parameters(controller={'initial_estimate': [2330.0, 0.0]})
    watch = Supervisor(make_loop(floor), JOINTS, 0.01, lambda event, text: None)
    plant = PlantSimulator(floor, 100.0)
    force = 0.0
    for step in range(3):
        plant.advance(force)
        q1, dq1, q2, dq2 = plant.measurement()
        output = watch.on_joint_state(step * PERIOD, JOINTS, (q1, q2), (dq1, dq2))
        force = output.force
    watch.stop('deactivate')
    watch.resume()
    assert watch.loop.controller.theta_hat[1] >= 0.0
    for source in ('theta_hat', 'initial_estimate'):
        assert watch.loop.reset_estimate(source)[1] >= 0.0
    q1, dq1, q2, dq2 = plant.measurement()
    assert watch.on_joint_state(3 * PERIOD, JOINTS, (q1, q2), (dq1, dq2)).theta_hat[1] >= 0.0
    assert watch.loop.mode == RUNNING
    with pytest.raises(ConfigError, match=r'initial_estimate\[0\]'):
        CONFIG.with_parameters(controller={'initial_estimate': [0.0, 800.0]})
