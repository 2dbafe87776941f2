"""
Node-level safety: what the controller and the plant do with bad input, over real DDS.

Each test runs the nodes in-process on an isolated Context and talks to them through topics:
malformed or stale joint states, swing faults, stamps jumping back, bad set-points and
commands, the effort limit, sensor faults of the plant, and a positions-only driver.
"""

import math

from crane_adaptive import topics
from crane_adaptive.core.config import ConfigError, CraneConfig
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.loop import FAULT, RUNNING
from crane_adaptive.core.plant import PlantSimulator
from crane_adaptive.core.simulator import simulate
from crane_adaptive.core.units import NANOSECONDS
from crane_adaptive.nodes.bringup import Bringup
from crane_adaptive.nodes.controller import ControllerNode
from crane_adaptive.nodes.plant import PlantNode
from crane_adaptive.nodes.reference import main as reference_main, ReferenceNode
from crane_adaptive.recording.read import read_topics
from node_helpers import (
    command_bytes, count_callbacks, ERROR, float64_bytes, joint_state_bytes, Listener, LOG_WARN,
    NodeRig, OK, overrides, RecordingPublisher, WARN)
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

CONFIG = CraneConfig()
PERIOD = 10_000_000  # ns
START = 100 * NANOSECONDS  # stamps of the hand-made joint states start here
INITIAL_ESTIMATE = list(CONFIG.controller.initial_estimate)
BRAKE = CONFIG.safety.brake_deceleration


class Bench:
    """
    A controller node and a driver node that talks to it over DDS.

    The controller's command, theta_hat and state publishers are wrapped (they still
    publish), so :meth:`settle` can wait until everything published has arrived.
    """

    count = 0

    def __init__(self, rig: NodeRig, parameters: dict) -> None:
        values = {'safety.input_timeout': 5.0, 'diagnostics_period': 0.1}
        values.update(parameters)
        self.rig = rig
        context = rig.context
        # A name of its own: rcl sends a node's logs to /rosout through one publisher per node
        # name, and a same-named node of an earlier test that is destroyed late (collected)
        # would unregister it, so that this controller's log lines never reach /rosout.
        Bench.count += 1
        self.name = f'controller_{Bench.count}'
        self.controller = controller = rig.add(ControllerNode(
            context=context, parameter_overrides=overrides(values),
            cli_args=['--ros-args', '-r', f'__node:={self.name}']))
        self.published = {}
        for name in ('command', 'theta_hat', 'state'):
            recorder = RecordingPublisher(getattr(controller, f'{name}_publisher'))
            setattr(controller, f'{name}_publisher', recorder)
            self.published[name] = recorder.messages
        self.handled = count_callbacks(controller)
        self.driver = driver = rig.add(Listener(context, 'driver'))
        self.publishers = {
            topics.JOINT_STATES: driver.create_publisher(JointState, topics.JOINT_STATES, 10),
            topics.REFERENCE: driver.create_publisher(Float64, topics.REFERENCE, 10),
            topics.REFERENCE_STAMPED: driver.create_publisher(
                JointState, topics.REFERENCE_STAMPED, 10)}
        array = (lambda message: list(message.data))
        self.commands = driver.commands()
        self.theta_hat = driver.listen(topics.THETA_HAT, Float64MultiArray, array)
        self.state = driver.listen(topics.CONTROLLER_STATE, Float64MultiArray, array)
        self.diagnostics = driver.diagnostics()
        self.log = driver.log(self.name)
        rig.wait_connected()

    def publish(self, topic: str, data: bytes) -> None:
        """Publish ``data`` on ``topic``; return once the controller has handled it."""
        before = self.handled[topic]
        self.publishers[topic].publish(data)
        self.rig.spin_until(lambda: self.handled[topic] > before, timeout=10.0,
                            what=f'the controller to take the {topic} message')
        self.settle()

    def settle(self) -> None:
        """Wait until everything the controller published has arrived."""
        self.rig.spin_until(lambda: len(self.commands) == len(self.published['command'])
                            and len(self.theta_hat) == len(self.published['theta_hat'])
                            and len(self.state) == len(self.published['state']),
                            timeout=10.0, what='the controller outputs to arrive')

    def sample(self, stamp: int, position, velocity=(0.0, 0.0), **kwargs) -> list:
        """Send one joint state; return the commands it gave (one force each)."""
        before = len(self.commands)
        self.publish(topics.JOINT_STATES, joint_state_bytes(stamp, position, velocity,
                                                            **kwargs))
        return [command[0] for command in self.commands[before:]]

    def reference(self, value: float) -> None:
        self.publish(topics.REFERENCE, float64_bytes(value))

    def wait_for_status(self, levels, text: str = '', since: int = 0, timeout=10.0):
        """Wait for a /diagnostics report of a level in ``levels`` whose message has ``text``."""
        levels = (levels,) if isinstance(levels, int) else tuple(levels)

        def matching():
            return [report for report in self.diagnostics[since:]
                    if report.level in levels and text in report.message]
        self.rig.spin_until(matching, timeout, f'a /diagnostics report {levels} "{text}"')
        return matching()[0]


@pytest.fixture
def rig(ros_context):
    with NodeRig(ros_context) as nodes:
        yield nodes


def warnings_of(log: list, text: str) -> list:
    return [message for level, message in log if level == LOG_WARN and text in message]


# -- malformed joint states -------------------------------------------------------------------

def malformed(name: str, reason: str, position=(0.0, 0.0), velocity=(0.0, 0.0),
              names=topics.JOINT_NAMES, offset: int = PERIOD) -> tuple:
    """Describe a bad joint state: stamped ``offset`` after the last valid one."""
    return name, list(position), list(velocity), list(names), offset, reason


MALFORMED = [
    malformed('a joint missing', 'lacks the joints', [0.0], [0.0], [topics.TROLLEY_JOINT]),
    malformed('a position missing', 'needs a position per name', position=[0.0]),
    malformed('a velocity missing', 'needs a velocity per name', velocity=[0.0]),
    malformed('NaN position', 'non-finite position', position=[math.nan, 0.0]),
    malformed('infinite swing angle', 'non-finite position', position=[0.0, -math.inf]),
    malformed('NaN velocity', 'non-finite or implausible velocity', velocity=[0.0, math.nan]),
    malformed('a huge position', 'implausible trolley position', position=[1e308, 0.0]),
    malformed('a huge velocity', 'implausible velocity', velocity=[1e6, 0.0]),
    malformed('a swing angle past 90 deg', 'outside (-pi/2, pi/2)', position=[0.0, 2.0]),
    malformed('the same stamp, other values', 'a second, different measurement',
              position=[0.5, 0.0], offset=0),
    malformed('an older stamp', 'older than the last one', offset=-PERIOD // 2),
]


def test_malformed_joint_states_are_dropped_with_a_warning_and_no_command(rig):
    bench = Bench(rig, {})
    controller = bench.controller
    stamp = START
    assert len(bench.sample(stamp, [0.0, 0.0])) == 1
    drops_logged = len(warnings_of(bench.log, 'sample dropped'))
    for name, position, velocity, names, offset, reason in MALFORMED:
        refused, since = controller.supervisor.refused, len(bench.diagnostics)
        assert bench.sample(stamp + offset, position, velocity, names=names) == [], name
        supervisor = controller.supervisor
        assert supervisor.refused == refused + 1 and reason in supervisor.last_reason, name
        report = bench.wait_for_status(WARN, reason, since)
        assert 'samples dropped' in report.message, name
        stamp += PERIOD  # the next valid sample: exactly one command
        assert len(bench.sample(stamp, [0.0, 0.0])) == 1, name
    # Undecodable bytes are dropped the same way.
    since = len(bench.diagnostics)
    bench.publish(topics.JOINT_STATES, b'\x00\x01\x00\x00\xff\xff\xff\x7f')
    bench.wait_for_status(WARN, 'undecodable joint_states message', since)
    assert len(bench.commands) == len(MALFORMED) + 1
    # A joint state with the joints in another order and an extra joint is valid.
    stamp += PERIOD
    names = ['hoist_joint', topics.PAYLOAD_JOINT, topics.TROLLEY_JOINT]
    assert len(bench.sample(stamp, [3.0, 0.0, 0.0], [0.0, 0.0, 0.0], names=names)) == 1
    assert controller.loop.mode == RUNNING
    # The warning is throttled (1 s): fewer warnings than the 12 samples dropped.
    bench.rig.spin_until(lambda: len(warnings_of(bench.log, 'sample dropped')) > drops_logged,
                         what='the dropped-sample warning on /rosout')
    logged = warnings_of(bench.log, 'sample dropped')
    assert 1 <= len(logged) < len(MALFORMED) + 1
    assert not [message for level, message in bench.log if level > LOG_WARN]


def test_a_repeated_sample_gets_the_same_command_again(rig):
    bench = Bench(rig, {})
    bench.reference(1.0)
    first = bench.sample(START, [0.0, 0.0], [0.1, 0.0])
    again = bench.sample(START, [0.0, 0.0], [0.1, 0.0])  # a lockstep plant repeating a step
    assert first == again and len(first) == 1 and first[0] != 0.0
    assert bench.controller.supervisor.refused == 0


# -- restarts ---------------------------------------------------------------------------------

def test_stamps_jumping_back_restart_the_controller_from_theta_hat_t0(rig):
    bench = Bench(rig, {})
    controller = bench.controller
    # Replay 3 s of the library run (set-point, then joint state): theta_hat moves as there.
    library = simulate(CONFIG, duration=3.0, rate=100.0)
    columns = ('x1d', 'q1', 'dq1', 'q2', 'dq2')
    for step, (x1d, q1, dq1, q2, dq2) in enumerate(zip(*(library[c] for c in columns))):
        bench.reference(x1d)
        assert len(bench.sample(START + step * PERIOD, [q1, q2], [dq1, dq2])) == 1
    np.testing.assert_allclose(bench.theta_hat, library.theta_hat, rtol=1e-12)
    assert bench.theta_hat[0] == INITIAL_ESTIMATE
    assert bench.theta_hat[-1][1] > INITIAL_ESTIMATE[1] + 0.1
    assert controller.loop.restarts == 0
    # The driver restarted: its stamps begin again at 10 s, 90 s before the last one.
    restart = 10 * NANOSECONDS
    before = len(bench.theta_hat)
    assert len(bench.sample(restart, [0.0, 0.0])) == 1
    assert bench.theta_hat[before] == INITIAL_ESTIMATE
    assert controller.loop.restarts == 1
    for step in range(1, 6):  # it keeps controlling
        assert len(bench.sample(restart + step * PERIOD, [0.0, 0.0])) == 1
    assert controller.loop.mode == RUNNING
    bench.rig.spin_until(lambda: warnings_of(bench.log, 'controller restarted from theta_hat(t0)'),
                         what='the restart warning on /rosout')
    since = len(bench.diagnostics)
    bench.rig.spin_until(lambda: len(bench.diagnostics) > since, what='a /diagnostics report')
    assert bench.diagnostics[-1].values['restarts'] == '1'
    # A jump back of less than safety.restart_jump is an out-of-order sample, not a restart.
    assert bench.sample(restart, [0.0, 0.0]) == [] and controller.loop.restarts == 1


# -- positions only ---------------------------------------------------------------------------

def test_positions_only_are_refused_with_the_parameter_to_set(rig):
    bench = Bench(rig, {'safety.velocity_source': 'measured'})
    assert bench.sample(START, [0.0, 0.0], velocity=[]) == []
    report = bench.wait_for_status(WARN, 'velocity_source')
    assert 'safety.velocity_source:=filtered_derivative' in report.message
    assert 'safety.velocity_source:=filtered_derivative' in bench.controller.supervisor.last_reason
    assert bench.commands == []


class VelocityStripper(Node):
    """A driver that publishes positions only: republishes joint_states without velocities."""

    def __init__(self, context, output: str) -> None:
        super().__init__('positions_only_driver', context=context)
        self.publisher = self.create_publisher(JointState, output, 10)
        self.create_subscription(JointState, topics.JOINT_STATES, self._relay, 10)
        self.positions: list = []

    def _relay(self, message: JointState) -> None:
        self.positions.append(list(message.position))
        message.velocity = []
        self.publisher.publish(message)


def test_positions_only_close_the_loop_with_the_filtered_derivative(rig):
    """Plant, reference and controller in lockstep; the controller sees positions only."""
    duration = 15.0
    common = {'use_sim_time': True, 'simulation.duration': duration,
              'safety.velocity_source': 'filtered_derivative'}
    context = rig.context
    plant = rig.add(PlantNode(context=context, parameter_overrides=overrides(
        {**common, 'lockstep': True, 'autostart': False})))
    rig.add(ReferenceNode(context=context, parameter_overrides=overrides(common)))
    relay = rig.add(VelocityStripper(context, '/crane/joint_states'))
    controller = rig.add(ControllerNode(
        context=context, cli_args=['--ros-args', '-r', 'joint_states:=/crane/joint_states'],
        parameter_overrides=overrides({**common, 'reference_sync': True})))
    theta_hat = RecordingPublisher(controller.theta_hat_publisher)
    controller.theta_hat_publisher = theta_hat
    rig.wait_connected()
    assert controller.count_publishers('/crane/joint_states') == 1
    plant.start()
    rig.spin_until(lambda: plant.finished, timeout=60.0, what='the run to finish')
    assert not plant.failed and controller.supervisor.refused == 0
    steps = int(round(duration * 100.0)) + 1
    assert len(relay.positions) == plant.steps_published == steps == len(theta_hat.messages)
    # The library run with the same setting (its loop ignores the measured velocities).
    config = CONFIG.with_parameters(safety={'velocity_source': 'filtered_derivative'})
    library = simulate(config, duration=duration, rate=100.0)
    np.testing.assert_allclose(np.array(theta_hat.messages), library.theta_hat, rtol=1e-9)
    position = np.array(relay.positions)
    np.testing.assert_allclose(position[:, 0], library['q1'], rtol=1e-9, atol=1e-12)
    # theta_hat moves (m_hat by more than 20 kg) and the trolley follows x1d: within 0.2 m
    # over the last 2 s (the hold at 10 m), the swing under 6 deg throughout.
    assert theta_hat.messages[-1][1] > INITIAL_ESTIMATE[1] + 20.0
    settled = library['t'] >= duration - 2.0
    assert np.abs(position[settled, 0] - library['x1d'][settled]).max() < 0.2
    assert np.degrees(np.abs(position[:, 1]).max()) < 6.0


# -- stale input ------------------------------------------------------------------------------

@pytest.mark.parametrize('safe_command', ['zero', 'brake'])
def test_stale_input_gives_the_safe_command_until_valid_input_returns(rig, safe_command):
    bench = Bench(rig, {'safety.input_timeout': 0.2, 'safety.safe_command': safe_command,
                        'diagnostics_period': 1.0})
    controller, clock = bench.controller, bench.driver.get_clock()
    bench.reference(1.0)
    speed = 0.5  # m/s, the trolley moving towards the set-point

    def drive(seconds: float) -> int:
        """Send valid joint states stamped with the wall clock for ``seconds``."""
        started, count = clock.now().nanoseconds, 0
        while clock.now().nanoseconds - started < seconds * NANOSECONDS:
            stamp = clock.now().nanoseconds
            position = speed * (stamp - started) / NANOSECONDS
            count += len(bench.sample(stamp, [position, 0.0], [speed, 0.0]))
            bench.rig.spin_for(0.005)
        return count

    assert drive(0.3) == len(bench.commands)  # one command per sample, nothing else
    assert controller.loop.mode == RUNNING
    theta = bench.theta_hat[-1]
    stopped, since = len(bench.commands), len(bench.diagnostics)
    report = bench.wait_for_status(ERROR, 'no valid joint state', since)
    assert 'safe command' in report.message and report.values['mode'] == 'stale'
    bench.rig.spin_until(lambda: len(bench.commands) >= stopped + 5,
                         what='the safe command, repeatedly')
    safe = [command[0] for command in bench.commands[stopped:]]
    if safe_command == 'zero':
        assert safe == [0.0] * len(safe)
    else:  # decelerate at safety.brake_deceleration against the last velocity
        assert safe[:5] == pytest.approx([-(theta[0] + theta[1]) * BRAKE] * 5, rel=1e-12)
    since = len(bench.diagnostics)
    drive(0.3)
    bench.wait_for_status(OK, 'running', since)
    assert controller.loop.mode == RUNNING and not controller.supervisor.sending_safe
    # Normal commands again: one per sample, the controller's own.
    before = len(bench.commands)
    normal = bench.sample(clock.now().nanoseconds, [0.2, 0.0], [speed, 0.0])
    assert len(bench.commands) == before + 1 and normal[0] != 0.0
    assert normal != safe[-1:]


# -- swing fault ------------------------------------------------------------------------------

@pytest.mark.parametrize('safe_command', ['zero', 'brake'])
def test_a_swing_fault_gives_the_safe_command_until_the_swing_is_back(rig, safe_command):
    bench = Bench(rig, {'safety.safe_command': safe_command})
    controller = bench.controller
    bench.reference(2.0)
    limit = CONFIG.safety.swing_limit
    stamps = iter(range(START, START + 100 * PERIOD, PERIOD))
    for _ in range(3):
        (normal,) = bench.sample(next(stamps), [0.0, 0.0], [0.3, 0.0])
    assert normal != 0.0
    theta = bench.theta_hat[-1]
    expected = 0.0 if safe_command == 'zero' else -(theta[0] + theta[1]) * BRAKE
    since = len(bench.diagnostics)
    assert bench.sample(next(stamps), [0.0, 1.2 * limit], [0.3, 0.0]) == [expected]
    report = bench.wait_for_status(ERROR, 'swing fault', since)
    assert 'safety.swing_limit' in report.message and controller.loop.mode == FAULT
    # Hysteresis: still faulted between 0.9 and 1.0 of the limit.
    assert bench.sample(next(stamps), [0.0, 0.95 * limit], [0.3, 0.0]) == [expected]
    assert controller.loop.mode == FAULT
    since = len(bench.diagnostics)
    (recovered,) = bench.sample(next(stamps), [0.0, 0.5 * limit], [0.3, 0.0])
    assert controller.loop.mode == RUNNING and recovered != expected
    bench.wait_for_status((OK, WARN), since=since)  # WARN: before the first watchdog tick
    bench.rig.spin_until(lambda: any('safe command' in message for _, message in bench.log),
                         what='the safe-command error on /rosout')


def test_a_fault_on_the_first_sample_brakes_with_theta_hat_t0(rig):
    """Before the controller's first update its estimate is theta_hat(t0), not zero."""
    bench = Bench(rig, {'safety.safe_command': 'brake'})
    assert bench.sample(START, [0.0, 1.2], [0.3, 0.0]) == \
        [-(INITIAL_ESTIMATE[0] + INITIAL_ESTIMATE[1]) * BRAKE]
    assert bench.theta_hat == [INITIAL_ESTIMATE]


def test_samples_after_a_long_gap_are_controlled(rig):
    """A gap longer than the estimator window (2 T = 20 s) must not break the controller."""
    bench = Bench(rig, {'safety.input_timeout': 60.0})
    for step in range(10):
        assert len(bench.sample(START + step * PERIOD, [0.01 * step, 0.0], [1.0, 0.0])) == 1
    later = START + 10 * PERIOD + 25 * NANOSECONDS
    for step in range(3):
        (command,) = bench.sample(later + step * PERIOD, [0.2, 0.0], [0.0, 0.0])
        assert math.isfinite(command)
    assert bench.controller.loop.mode == RUNNING and bench.controller.supervisor.refused == 0


# -- effort limit -----------------------------------------------------------------------------

def test_every_command_stays_within_the_effort_limit_while_more_is_demanded(
        ros_context, tmp_path):
    path = tmp_path / 'run.mcap'
    bringup = Bringup(context=ros_context, record_path=path, parameter_overrides=overrides(
        {'safety.max_effort': 500.0, 'simulation.duration': 5.0}))
    try:
        assert bringup.run(wall_timeout=60.0)
    finally:
        bringup.close()
    series = read_topics(path)
    force = series[topics.EFFORT_COMMANDS].values[:, 0]
    demanded = series[topics.CONTROLLER_STATE].column('demanded_force')
    assert len(force) == len(demanded) == 502 and force[-1] == 0.0  # the safe stop's last
    force, demanded = force[:-1], demanded[:-1]
    assert np.abs(force).max() == 500.0
    beyond = np.abs(demanded) > 500.0
    assert beyond.sum() > 100
    np.testing.assert_array_equal(force[beyond], 500.0 * np.sign(demanded[beyond]))
    np.testing.assert_array_equal(force[~beyond], demanded[~beyond])
    # The plant applied exactly the limited command over the next step.
    effort = series[topics.JOINT_STATES].effort[:, 0]
    np.testing.assert_array_equal(effort[1:], force[:-1])


# -- bad set-points ---------------------------------------------------------------------------

def test_a_bad_reference_is_ignored_and_the_previous_set_point_kept(rig):
    bench = Bench(rig, {})
    controller = bench.controller
    twin = make_loop(CONFIG)  # the same loop, fed only the valid set-point
    twin.on_reference(1.0)
    bench.reference(1.0)
    bad = [('nan', float64_bytes(math.nan), 'non-finite set-point'),
           ('inf', float64_bytes(math.inf), 'non-finite set-point'),
           ('-inf', float64_bytes(-math.inf), 'non-finite set-point'),
           ('absurd', float64_bytes(1e20), 'implausible set-point'),
           ('huge', float64_bytes(1e308), 'implausible set-point'),
           ('stamped nan', joint_state_bytes(START, [math.nan], names=[topics.TROLLEY_JOINT]),
            'non-finite set-point'),
           ('undecodable', b'\x00\x01\x00\x00\x01', 'undecodable reference')]
    for step, (name, data, reason) in enumerate(bad):
        x = (0.01 * step, 0.1, 0.001 * step, 0.0)
        stamp = START + step * PERIOD
        topic = topics.REFERENCE_STAMPED if name.startswith('stamped') else topics.REFERENCE
        since = len(bench.diagnostics)
        bench.publish(topic, data)
        assert reason in controller.supervisor.last_reason, name
        assert controller.loop.setpoint == 1.0, name
        bench.wait_for_status(WARN, reason, since)
        (command,) = bench.sample(stamp, [x[0], x[2]], [x[1], x[3]])
        assert command == twin.on_measurement(stamp, x).force, name
    bench.rig.spin_until(lambda: warnings_of(bench.log, 'sample dropped: non-finite set-point'),
                         what='the warning on /rosout')


def test_the_reference_node_refuses_an_invalid_profile_at_start_up(ros_context, capfd):
    with pytest.raises(ConfigError, match=r"reference.profile = 'triangle' is not allowed"):
        ReferenceNode(context=ros_context, parameter_overrides=[
            Parameter('reference.profile', value='triangle')])
    # The executable reports it and exits with status 2 (runtime.run_nodes).
    status = reference_main(['reference', '--ros-args', '-p', 'reference.profile:=triangle'])
    error = capfd.readouterr().err
    assert status == 2
    assert "invalid parameters: reference.profile = 'triangle' is not allowed: use one of " \
        "['square_wave', 'constant']" in error


# -- the plant --------------------------------------------------------------------------------

def test_the_plant_ignores_a_bad_command_and_holds_the_last_valid_one(rig):
    context = rig.context
    plant = rig.add(PlantNode(context=context))  # wall clock, free running at 100 Hz
    driver = rig.add(Listener(context, 'driver'))
    joint_states = driver.listen(topics.JOINT_STATES, JointState)
    log = driver.log('plant')
    commands = driver.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, 10)
    rig.wait_connected()
    rig.spin_until(lambda: joint_states, what='the first step')  # the initial state: no effort
    commands.publish(command_bytes([1234.0]))
    rig.spin_until(lambda: plant.commands_received == 1, what='the valid command')
    bad = [[math.nan], [], [1.0, 2.0], [math.inf], [-math.inf]]
    for values in bad:
        commands.publish(command_bytes(values))
    commands.publish(b'\x00\x01\x00\x00\xff')  # undecodable
    rig.spin_until(lambda: plant.commands_ignored == len(bad) + 1, what='the bad commands')
    assert plant.command == 1234.0 and plant.commands_received == 1
    since = plant.get_clock().now().nanoseconds  # the plant stamps with its clock

    def later():
        return [message for message in joint_states if message.header.stamp.sec * NANOSECONDS
                + message.header.stamp.nanosec > since]
    rig.spin_until(lambda: len(later()) >= 5, what='more joint states')
    assert [message.effort[0] for message in later()] == [1234.0] * len(later())
    rig.spin_until(lambda: warnings_of(log, 'holding 1234 N'), what='the warning')
    ignored = warnings_of(log, 'ignored')
    assert 1 <= len(ignored) < len(bad) + 1  # throttled
    assert 'need data = [trolley force in N], one finite number' in ignored[0]


class Responder(Node):
    """Stand in for the controller of a lockstep plant: a constant command per joint state."""

    def __init__(self, context) -> None:
        super().__init__('responder', context=context)
        self.joint_states: list = []
        self.clock: list = []
        self.commands = self.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, 10)
        self.create_subscription(JointState, topics.JOINT_STATES, self._answer, 100)
        self.create_subscription(Clock, topics.CLOCK, lambda message: self.clock.append(
            message.clock.sec * NANOSECONDS + message.clock.nanosec), 100)

    def _answer(self, message: JointState) -> None:
        self._keep(message)
        self.commands.publish(Float64MultiArray(data=[0.0]))

    def _keep(self, message: JointState) -> int:
        """Keep the joint state; return its stamp [ns]."""
        stamp = message.header.stamp.sec * NANOSECONDS + message.header.stamp.nanosec
        self.joint_states.append((stamp, list(message.position), list(message.velocity)))
        return stamp


class SlowResponder(Responder):
    """
    A controller late once: it answers step ``late`` only when the plant publishes it again.

    Then it answers that step twice, as the controller does (the same command for a repeated
    step). Every other step gets its answer at once; step k's force is ``10 k`` N.
    """

    def __init__(self, context, late: int) -> None:
        super().__init__(context)
        self.late = late * PERIOD
        self.withheld = False

    def _answer(self, message: JointState) -> None:
        stamp = self._keep(message)
        command = Float64MultiArray(data=[10.0 * (stamp // PERIOD)])
        if stamp == self.late and not self.withheld:
            self.withheld = True  # too slow: the plant publishes the step again meanwhile
            return
        for _ in range(2 if stamp == self.late else 1):
            self.commands.publish(command)


class HoldingResponder(Responder):
    """
    A controller that never sees step ``missed``'s first publication, then holds its command.

    As at the start, when the plant's first publication meets a subscription not yet connected
    on the controller's side: it answers the step published again, once. From that step on its
    command is the same (a hold, or the force limit): ``10 min(k, missed)`` N for step k.
    """

    def __init__(self, context, missed: int) -> None:
        super().__init__(context)
        self.missed = missed
        self.missed_once = False

    def _answer(self, message: JointState) -> None:
        stamp = self._keep(message)
        if stamp == self.missed * PERIOD and not self.missed_once:
            self.missed_once = True
            return
        self.commands.publish(Float64MultiArray(data=[10.0 * min(stamp // PERIOD,
                                                                 self.missed)]))


def run_plant(context, parameters: dict) -> tuple:
    """Run a lockstep plant against a :class:`Responder`; return (plant, responder)."""
    with NodeRig(context) as rig:
        plant = rig.add(PlantNode(context=context, parameter_overrides=overrides(
            {'use_sim_time': True, 'lockstep': True, 'autostart': False,
             'lockstep_timeout': 0.2, **parameters})))
        responder = rig.add(Responder(context))
        rig.wait_connected()
        plant.start()
        rig.spin_until(lambda: plant.finished, timeout=60.0, what='the run to finish')
        final = plant.steps_published
        rig.spin_until(lambda: len(set(responder.clock)) == final, timeout=10.0,
                       what='the last /clock messages')
    assert not plant.failed
    return plant, responder


def library_measurements(config: CraneConfig, steps: int) -> list:
    """(stamp, measurement or None) of the library's plant, held at zero force."""
    simulator = PlantSimulator(config, config.simulation.rate)
    measured = []
    for _ in range(steps):
        measured.append((int(round(simulator.time * NANOSECONDS)), simulator.measurement()))
        simulator.advance(0.0)
    return measured


def run_against(context, responder_for) -> tuple:
    """
    Run a lockstep plant for 0.5 s against ``responder_for(context)``.

    Return (the stamps of the joint states it received, in order; {stamp: the force applied
    over the step that ends at it}, as the plant's joint states report it).
    """
    with NodeRig(context) as rig:
        listener = rig.add(Listener(context))
        efforts = listener.listen(topics.JOINT_STATES, JointState, lambda message: (
            message.header.stamp.sec * NANOSECONDS + message.header.stamp.nanosec,
            message.effort[0]))
        plant = rig.add(PlantNode(context=context, parameter_overrides=overrides(
            {'use_sim_time': True, 'lockstep': True, 'autostart': False,
             'lockstep_timeout': 0.2, 'simulation.duration': 0.5})))
        responder = rig.add(responder_for(context))
        rig.wait_connected()
        plant.start()
        rig.spin_until(lambda: plant.finished, timeout=60.0, what='the run to finish')
        rig.spin_until(lambda: any(stamp == 50 * PERIOD for stamp, _ in efforts),
                       timeout=10.0, what='the last joint state')
    return [stamp for stamp, _, _ in responder.joint_states], dict(efforts)


def test_a_late_answer_given_twice_is_taken_once_in_lockstep(ros_context):
    """
    A step published again after a slow answer: each step still gets its own command.

    The second answer to the repeated step comes while the plant waits for the next step's;
    taken for it, every later step would be one command behind (the plant's docstring).
    """
    stamps, applied = run_against(ros_context, lambda context: SlowResponder(context, late=3))
    assert stamps.count(3 * PERIOD) == 2  # the step was published again
    assert sorted(applied) == [step * PERIOD for step in range(51)]
    assert [applied[step * PERIOD] for step in range(1, 51)] == \
        [10.0 * step for step in range(50)]


def test_a_step_whose_first_publication_was_lost_costs_one_wait_however_long_the_hold(
        ros_context):
    """
    The step published again gets one answer; the next ones, all the same force, go on at once.

    The plant cannot tell the next step's answer, equal to the last, from a stale second answer
    to the repeated step: it holds it, and takes it when no other comes. Published again
    instead, every later step of the hold would be published twice and wait a timeout each.
    """
    stamps, applied = run_against(ros_context,
                                  lambda context: HoldingResponder(context, missed=3))
    assert stamps.count(3 * PERIOD) == 2
    assert sorted(set(stamps)) == [step * PERIOD for step in range(51)]
    assert len(stamps) == 52, 'a step of the hold was published again'
    assert [applied[step * PERIOD] for step in range(1, 51)] == \
        [10.0 * min(step, 3) for step in range(50)]


def test_a_sensor_dropout_stops_the_joint_states_while_the_clock_runs_on(ros_context):
    faults = {'faults.dropout_start': 0.5, 'faults.dropout_duration': 0.3,
              'simulation.duration': 1.5}
    plant, responder = run_plant(ros_context, faults)
    steps = 151
    assert plant.steps_published == steps
    clock = sorted(set(responder.clock))
    np.testing.assert_array_equal(clock, np.arange(steps) * PERIOD)  # every step, no gap
    received = sorted({stamp for stamp, _, _ in responder.joint_states})
    config = CONFIG.with_parameters(faults={'dropout_start': 0.5, 'dropout_duration': 0.3})
    expected = [stamp for stamp, measured in library_measurements(config, steps)
                if measured is not None]
    assert received == expected
    missing = sorted(set(clock) - set(received))
    assert missing[0] == 50 * PERIOD and missing[-1] == 79 * PERIOD  # [0.5 s, 0.8 s)
    assert len(missing) == 30 and received[-1] == 150 * PERIOD  # and the run went on


def test_measurement_noise_changes_the_published_positions_only(ros_context):
    noise = [0.01, 0.002]
    clean = run_plant(ros_context, {'simulation.duration': 1.0})[1].joint_states
    noisy = run_plant(ros_context, {'simulation.duration': 1.0, 'faults.noise_std': noise,
                                    'faults.noise_seed': 7})[1].joint_states
    clean = {stamp: (position, velocity) for stamp, position, velocity in clean}
    noisy = {stamp: (position, velocity) for stamp, position, velocity in noisy}
    assert sorted(clean) == sorted(noisy) == list(np.arange(101) * PERIOD)
    stamps = sorted(clean)
    difference = np.array([np.subtract(noisy[s][0], clean[s][0]) for s in stamps])
    assert np.all(difference != 0.0)
    np.testing.assert_allclose(difference.std(axis=0), noise, rtol=0.3)
    # Only the published positions: the velocities (and the motion) are the same.
    assert all(noisy[s][1] == clean[s][1] for s in stamps)
    config = CONFIG.with_parameters(faults={'noise_std': noise, 'noise_seed': 7})
    library = dict(library_measurements(config, 101))
    np.testing.assert_allclose([noisy[s][0] for s in stamps],
                               [[library[s][0], library[s][2]] for s in stamps], rtol=1e-12)
