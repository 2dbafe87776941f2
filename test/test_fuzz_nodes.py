"""
Property-based tests: random and malformed messages into the controller and the plant.

Hypothesis draws one byte string per case, which :class:`Genome` reads as a sequence of joint
states, set-points (reference and reference_stamped) and commands: random names and lengths
(the right joints, missing, duplicated, extra ones), NaN, infinities, extreme and subnormal
values, random stamps (backwards, repeated, huge, zero), missing velocities, and raw or
mutated CDR bytes. They go straight into the nodes' raw subscription callbacks (thousands of
cases) and, in one test, over real DDS. The properties: no exception escapes a callback;
every command sent is finite and within safety.max_effort (theta_hat finite, within its
projection bounds); the plant only takes a command of exactly one finite number; and after
the random input the controller controls a fresh valid sequence and is not left in ERROR.

Each test records its counts (``record_property('fuzz', ...)``); conftest prints their sum as
``fuzz: N cases, M messages, K commands published`` at the end of the run. ``make stress``
draws 5 times as many cases (``CRANE_FUZZ_SCALE=5``).
"""

import math
import os
import struct

from crane_adaptive import topics
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.loop import RUNNING, SECOND_SOURCE
from crane_adaptive.core.units import NANOSECONDS
from crane_adaptive.nodes.controller import ControllerNode
from crane_adaptive.nodes.messages import (
    decode_float64, decode_float64_array, JointStateDecoder, labelled_array_encoder)
from crane_adaptive.nodes.plant import PlantNode
from hypothesis import assume, given, HealthCheck, note, seed, settings, strategies as st
from node_helpers import (
    command_bytes, count_callbacks, ERROR, float64_bytes, joint_state_bytes, Listener, NodeRig,
    overrides, RecordingPublisher)
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

MAX_EFFORT = 3000.0  # small, so that the limit bites
PERIOD = 10_000_000  # ns, the nominal 100 Hz
RESTART_JUMP = NANOSECONDS  # safety.restart_jump default
INT32 = 2 ** 31
LOWEST_STAMP, HIGHEST_STAMP = -INT32 * NANOSECONDS, (INT32 - 1) * NANOSECONDS + NANOSECONDS - 1
SAFETY = CraneConfig().safety
THETA_MIN, THETA_MAX = SAFETY.theta_min, SAFETY.theta_max
FUZZ_SCALE = int(os.environ.get('CRANE_FUZZ_SCALE', '1'))  # cases x this (make stress: 5)
# Every case is drawn from this seed (printed with a failing case): CRANE_FUZZ_SEED=N reruns it.
FUZZ_SEED = int(os.environ.get('CRANE_FUZZ_SEED', '0'))
FUZZ_SETTINGS = {'deadline': None, 'database': None,
                 'suppress_health_check': [HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.large_base_example]}

# -- random input from one byte string per case ----------------------------------------------

SPECIAL_VALUES = [math.nan, -math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324,
                  2.2250738585072014e-308, 0.0, -0.0, 1e-300, 1.0e3, -1.0e3, 1000.0000000001,
                  0.5 * math.pi, math.nextafter(0.5 * math.pi, 0.0), 1.0, 1.0000001, 0.9, 99.9,
                  100.0001, 1e20]
STEPS = [0, 1, -1, -PERIOD, 2 * PERIOD, -NANOSECONDS // 2, -RESTART_JUMP, -RESTART_JUMP - 1,
         -2 * RESTART_JUMP, 25 * NANOSECONDS, 3600 * NANOSECONDS]
TARGETS = ('joint_states', 'reference', 'reference_stamped')
OTHER_NAMES = ('hoist_joint', '', 'trolley_joint ', 'Trolley_joint')


class Genome:
    """
    Read random choices from a byte string, as a fuzzer's data provider does.

    Hypothesis draws one byte string per case (cheap, where a structured strategy costs about
    a millisecond per message) and shrinks it towards zeros; a zero byte is always the
    simplest choice: the right joint names, one period later, a small value. Past the end
    every read gives zeros.
    """

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.at = 0

    @property
    def exhausted(self) -> bool:
        return self.at >= len(self.data)

    def take(self, size: int) -> bytes:
        chunk = self.data[self.at:self.at + size]
        self.at += size
        return chunk.ljust(size, b'\0')

    def byte(self) -> int:
        return self.take(1)[0]

    def below(self, count: int) -> int:
        return int.from_bytes(self.take(2 if count > 256 else 1), 'little') % count

    def signed(self, bits: int) -> int:
        return int.from_bytes(self.take(bits // 8), 'little', signed=True)

    def value(self) -> float:
        kind = self.byte()
        if kind < 192:  # plausible, a swing angle beyond swing_limit = 1 rad now and then
            return self.signed(16) / 32767 * 1.2
        if kind < 208:
            return self.signed(16) / 32767 * 50.0
        if kind < 232:
            return SPECIAL_VALUES[self.below(len(SPECIAL_VALUES))]
        return struct.unpack('<d', self.take(8))[0]  # any double: huge, subnormal, NaNs

    def values(self, count: int) -> list:
        """``count`` values most of the time, else 0 to count + 2."""
        length = count if self.byte() < 224 else self.below(count + 3)
        return [self.value() for _ in range(length)]

    def names(self) -> list:
        kind = self.byte()
        if kind < 192:
            return list(topics.JOINT_NAMES)
        if kind < 200:
            return list(reversed(topics.JOINT_NAMES))
        if kind < 208:
            return [topics.TROLLEY_JOINT, topics.TROLLEY_JOINT, topics.PAYLOAD_JOINT]
        if kind < 236:  # missing, extra, duplicated joints
            pool = topics.JOINT_NAMES + OTHER_NAMES
            return [pool[self.below(len(pool))] for _ in range(self.below(5))]
        return [self.take(self.below(8)).decode('latin-1').replace('\0', '')
                for _ in range(self.below(4))]

    def stamp(self) -> tuple:
        """Draw a stamp rule: ('step', ns after the previous stamp) or ('absolute', ns)."""
        kind = self.byte()
        if kind < 160:
            return ('step', PERIOD)
        if kind < 200:
            return ('step', STEPS[self.below(len(STEPS))])
        if kind < 230:  # any size, either sign
            return ('step', self.signed(64) >> self.below(64))
        if kind < 250:  # anywhere in builtin_interfaces/Time, nanosec up to 2^32 - 1
            return ('absolute', self.signed(32) * NANOSECONDS + self.signed(32) % 2 ** 32)
        return ('absolute', 0)

    def event(self) -> tuple:
        kind = self.byte()
        if kind < 128:
            names = self.names()
            count = len(names)
            position = self.values(count)
            velocity = [] if self.byte() >= 224 else self.values(count)  # positions only
            effort = [[0.0] * count, [], [0.0]][self.below(3)]  # the plant's layout, or not
            return ('joint_states', self.stamp(), names, position, velocity, effort)
        if kind < 150:
            return ('reference', self.value())
        if kind < 185:
            names = [topics.TROLLEY_JOINT] if self.byte() < 192 else self.names()
            return ('reference_stamped', self.stamp(), names, self.values(1), [], [])
        if kind < 205:
            return ('raw', TARGETS[self.below(3)], self.take(self.below(160)))
        # A valid message with some bytes changed, perhaps cut short or extended.
        mutations = [(self.signed(16) % 2 ** 16, self.byte()) for _ in range(self.below(5))]
        cut = None if self.byte() < 128 else self.below(200)
        return ('mutated', TARGETS[self.below(3)], mutations, cut, self.take(self.below(16)))

    def events(self, limit: int = 60) -> list:
        events = []
        while not self.exhausted and len(events) < limit:
            events.append(self.event())
        return events


GENOMES = st.binary(min_size=200, max_size=1500)


def mutate(data: bytes, mutations, cut, tail: bytes) -> bytes:
    """Overwrite bytes of ``data`` (positions modulo its length), cut it, extend it."""
    buffer = bytearray(data)
    for position, value in mutations:
        buffer[position % len(buffer)] = value
    if cut is not None:
        del buffer[cut:]
    return bytes(buffer) + tail


# -- the stream of events, as bytes -----------------------------------------------------------

class Feeder:
    """Turn events into bytes with consistent stamps; remember the range of stamps sent."""

    def __init__(self) -> None:
        self.stamp = 0
        self.lowest = self.highest = 0

    def next_stamp(self, rule: tuple) -> int:
        kind, value = rule
        stamp = value if kind == 'absolute' else \
            min(max(self.stamp + value, LOWEST_STAMP), HIGHEST_STAMP)
        self.stamp = stamp
        self.lowest, self.highest = min(self.lowest, stamp), max(self.highest, stamp)
        return stamp

    def encode(self, event: tuple) -> tuple:
        """Return (target topic, bytes) of ``event``."""
        kind = event[0]
        if kind in ('joint_states', 'reference_stamped'):
            _, rule, names, position, velocity, effort = event
            stamp = self.next_stamp(rule)
            sec, nanosec = divmod(stamp, NANOSECONDS)
            if rule[0] == 'absolute' and sec >= INT32:  # nanosec beyond 1e9: keep sec in range
                sec, nanosec = INT32 - 1, stamp - (INT32 - 1) * NANOSECONDS
            message = JointState(name=names, position=position, velocity=velocity,
                                 effort=effort)
            message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
            return kind, serialize_message(message)
        if kind == 'reference':
            return kind, float64_bytes(event[1])
        if kind == 'raw':
            return event[1], event[2]
        _, target, mutations, cut, tail = event
        stamp = self.next_stamp(('step', PERIOD))
        if target == 'joint_states':
            base = joint_state_bytes(stamp, [0.1, 0.01], [0.0, 0.0], [0.0, 0.0])
        elif target == 'reference_stamped':
            base = joint_state_bytes(stamp, [1.0], names=[topics.TROLLEY_JOINT])
        else:
            base = float64_bytes(1.0)
        return target, mutate(base, mutations, cut, tail)

    def recovery_base(self, restart: bool) -> int:
        """Return a stamp newer than all sent, or >= restart_jump older (None: none fits)."""
        base = self.lowest - 100 * NANOSECONDS if restart else self.highest + 10 * NANOSECONDS
        return base if LOWEST_STAMP <= base <= HIGHEST_STAMP - NANOSECONDS else None


# -- fixtures ---------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def fuzz_context():
    """Give this module an rclpy Context of its own (its nodes live for the whole module)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


CONTROLLER_VARIANTS = {
    'measured': {'safety.max_effort': MAX_EFFORT},
    'synced-positions-only': {'safety.max_effort': MAX_EFFORT, 'reference_sync': True,
                              'safety.velocity_source': 'filtered_derivative',
                              'safety.safe_command': 'brake'},
}


@pytest.fixture(scope='module', params=sorted(CONTROLLER_VARIANTS))
def controller(fuzz_context, request):
    """Give a ControllerNode whose command and theta_hat publishers record what they send."""
    # The runaway detector (D23) is off here: random valid swings latch it, by design until an
    # operator's deactivate and activate, which is not what this fuzzer checks (test_runaway.py
    # and test_supervisor.py do)
    settings = {**CONTROLLER_VARIANTS[request.param], 'safety.runaway_periods': 0}
    node = ControllerNode(context=fuzz_context, parameter_overrides=overrides(settings))
    node.command_publisher = RecordingPublisher(node.command_publisher)
    node.theta_hat_publisher = RecordingPublisher(node.theta_hat_publisher)
    yield node
    node.destroy_node()


@pytest.fixture(scope='module')
def plant(fuzz_context):
    node = PlantNode(context=fuzz_context)
    yield node
    node.destroy_node()


def callbacks(node: ControllerNode) -> dict:
    return {'joint_states': node._on_joint_state, 'reference': node._on_reference,
            'reference_stamped': node._on_stamped_reference}


def check_commands(node: ControllerNode, start: int = 0) -> None:
    """Every command from index ``start`` is one finite force within safety.max_effort."""
    for command in node.command_publisher.messages[start:]:
        assert len(command) == 1, command
        assert math.isfinite(command[0]) and abs(command[0]) <= MAX_EFFORT, command
    for theta in node.theta_hat_publisher.messages[start:]:
        assert all(math.isfinite(value) for value in theta), theta
        assert THETA_MIN[0] <= theta[0] <= THETA_MAX[0], theta
        assert THETA_MIN[1] <= theta[1] <= THETA_MAX[1], theta


def forget_stamps(node: ControllerNode) -> None:
    """Forget the stamps seen, as a resume does (the next ones are not interleaved with them)."""
    node.supervisor.joint_state_stamps.clear()
    node.supervisor.reference_stamps.clear()


def resume_if_latched(node: ControllerNode, counts: dict) -> None:
    """
    Resume (deactivate, activate) if random stamps latched the second-source safe command.

    It stays until the operator's resume, by design (test_input_sources.py); then the valid
    sequence of :func:`recover` is a source of its own.
    """
    if node.loop.mode == SECOND_SOURCE:
        counts['second_source'] = counts.get('second_source', 0) + 1
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    forget_stamps(node)


def recover(node: ControllerNode, feed, base: int, steps: int = 3) -> None:
    """
    Feed ``steps`` valid samples from ``base``; each must give one finite command.

    The set-point of each step comes after its joint state (after a restart the stamped
    set-points are only kept from the restart on).
    """
    sync = node.loop.reference_sync
    positions_only = node.loop.estimate_velocity
    before = len(node.command_publisher.messages)
    for step in range(steps):
        stamp = base + step * PERIOD
        velocity = [] if positions_only else [0.02, 0.0]
        feed('joint_states', joint_state_bytes(stamp, [0.2 * step * 1e-3, 0.0], velocity))
        if sync:
            feed('reference_stamped',
                 joint_state_bytes(stamp, [0.5], names=[topics.TROLLEY_JOINT]))
        else:
            feed('reference', float64_bytes(0.5))
        assert len(node.command_publisher.messages) == before + step + 1, \
            f'no command for the valid sample {step} after the random input ' \
            f'({node.supervisor.last_reason}; mode {node.loop.mode}: {node.loop.reason})'
    check_commands(node, before)
    assert node.loop.mode == RUNNING
    assert ord(node.level) < ERROR, node.status_message  # OK, or WARN for dropped samples


# -- direct: thousands of cases into the raw callbacks ----------------------------------------

CONTROLLER_CASES = 1000


@pytest.mark.trials
def test_random_messages_into_the_controller_callbacks(controller, record_property):
    """No exception escapes; commands stay finite and limited; valid input is then obeyed."""
    counts = {'cases': 0, 'messages': 0, 'commands': 0, 'second_source': 0}
    handlers = callbacks(controller)

    def feed(target, data):
        handlers[target](data)  # must not raise

    @seed(FUZZ_SEED)
    @settings(max_examples=CONTROLLER_CASES * FUZZ_SCALE, **FUZZ_SETTINGS)
    @given(data=GENOMES)
    def run(data):
        note(f'CRANE_FUZZ_SEED={FUZZ_SEED}')
        genome = Genome(data)
        restart = genome.byte() % 2 == 1
        events = genome.events()
        note(f'events = {events!r}')
        feeder = Feeder()
        controller.loop.restart('next case')  # start each case afresh
        forget_stamps(controller)
        published = len(controller.command_publisher.messages)
        for event in events:
            target, message = feeder.encode(event)
            start = len(controller.command_publisher.messages)
            feed(target, message)
            check_commands(controller, start)
        base = feeder.recovery_base(restart)
        if base is None:
            base = feeder.recovery_base(not restart)
        assume(base is not None)  # both ends of builtin_interfaces/Time were sent
        resume_if_latched(controller, counts)
        recover(controller, feed, base)
        counts['cases'] += 1
        counts['messages'] += len(events)
        counts['commands'] += len(controller.command_publisher.messages) - published

    run()
    record_property('fuzz', counts)
    print(f'\nfuzz controller: {counts}')
    assert counts['cases'] >= CONTROLLER_CASES // 2


def command_messages(genome: Genome, encoder) -> list:
    """Effort commands: random lengths and values, the controller's layout, raw, mutated."""
    messages = []
    while not genome.exhausted:
        kind = genome.byte()
        if kind < 128:
            count = 1 if genome.byte() < 160 else genome.below(4)
            messages.append(command_bytes([genome.value() for _ in range(count)]))
        elif kind < 170:
            messages.append(encoder.encode((genome.value(),)))
        elif kind < 200:
            messages.append(genome.take(genome.below(120)))
        else:
            base = encoder.encode((2.0,)) if genome.byte() < 128 else command_bytes([1.0])
            mutations = [(genome.signed(16) % 2 ** 16, genome.byte())
                         for _ in range(genome.below(5))]
            cut = None if genome.byte() < 128 else genome.below(120)
            messages.append(mutate(base, mutations, cut, genome.take(genome.below(16))))
    return messages


@pytest.mark.trials
def test_random_commands_into_the_plant(plant, record_property):
    """The held command is finite and changes only on exactly one finite number."""
    counts = {'cases': 0, 'messages': 0, 'commands': 0}
    encoder = labelled_array_encoder(topics.EFFORT_LABELS)

    @seed(FUZZ_SEED)
    @settings(max_examples=800 * FUZZ_SCALE, **FUZZ_SETTINGS)
    @given(data=st.binary(min_size=16, max_size=400))
    def run(data):
        note(f'CRANE_FUZZ_SEED={FUZZ_SEED}')
        plant.command = expected = 0.0
        for message in command_messages(Genome(data), encoder):
            counts['messages'] += 1
            plant._on_command(message)  # must not raise
            try:  # rclpy's deserializer is the reference
                values = list(deserialize_message(message, Float64MultiArray).data)
            except Exception:
                values = None
            if values is not None and len(values) == 1 and math.isfinite(values[0]):
                expected = values[0]
                counts['commands'] += 1
            assert math.isfinite(plant.command)
            assert plant.command == expected, (message, values)
        counts['cases'] += 1

    run()
    record_property('fuzz', counts)
    print(f'\nfuzz plant: {counts}')


@pytest.mark.trials
def test_the_fast_path_decoders_agree_with_rclpy(record_property):
    """Every message rclpy reads, the wire decoders read the same; none raises otherwise."""
    counts = {'cases': 0, 'messages': 0, 'commands': 0}
    decoder = JointStateDecoder(topics.JOINT_NAMES)
    reference_decoder = JointStateDecoder([topics.TROLLEY_JOINT], position_only=True)

    @seed(FUZZ_SEED)
    @settings(max_examples=800 * FUZZ_SCALE, **FUZZ_SETTINGS)
    @given(data=st.binary(min_size=8, max_size=200))
    def run(data):
        note(f'CRANE_FUZZ_SEED={FUZZ_SEED}')
        genome = Genome(data)
        values = [genome.value() for _ in range(6)]
        mutations = [(genome.signed(16) % 2 ** 16, genome.byte())
                     for _ in range(genome.below(5))]
        cut = None if genome.byte() < 128 else genome.below(120)
        stamp = genome.signed(32) * NANOSECONDS + genome.signed(32) % NANOSECONDS
        cases = [
            (JointState, decoder.decode,
             joint_state_bytes(stamp, values[:2], values[2:4], values[4:])),
            (JointState, reference_decoder.decode,
             joint_state_bytes(stamp, values[:1], names=[topics.TROLLEY_JOINT])),
            (Float64, decode_float64, float64_bytes(values[0])),
            (Float64MultiArray, decode_float64_array,
             labelled_array_encoder(topics.EFFORT_LABELS).encode(values[:1])),
        ]
        for message_type, decode, valid in cases:
            for message in (valid, mutate(valid, mutations, cut, b'')):
                counts['messages'] += 1
                try:
                    reference = deserialize_message(message, message_type)
                except Exception:
                    continue  # malformed: the nodes catch what the decoder raises
                assert _same(decode(message), _fields(reference)), message
        counts['cases'] += 1

    run()
    record_property('fuzz', counts)


def _fields(message):
    """Return what the wire decoders give for ``message`` (as rclpy read it)."""
    if isinstance(message, JointState):
        stamp = message.header.stamp.sec * NANOSECONDS + message.header.stamp.nanosec
        return (stamp, tuple(message.name), tuple(message.position), tuple(message.velocity),
                tuple(message.effort))
    if isinstance(message, Float64):
        return message.data
    return list(message.data)


def _same(left, right) -> bool:
    """Equality in which NaN equals NaN, for nested tuples and lists."""
    if isinstance(left, (tuple, list)) or isinstance(right, (tuple, list)):
        return len(left) == len(right) and all(_same(a, b) for a, b in zip(left, right))
    if isinstance(left, float) and isinstance(right, float):
        return left == right or (math.isnan(left) and math.isnan(right))
    return left == right


# -- through DDS ------------------------------------------------------------------------------

FUZZ_NAMESPACE = '/fuzz'  # the DDS fuzzer's nodes, apart from any other test's


@pytest.mark.trials
def test_random_messages_over_dds_to_a_running_controller(ros_context, record_property):
    """A few hundred random messages over DDS; the commands a subscriber gets stay safe."""
    counts = {'cases': 0, 'messages': 0, 'commands': 0}
    with NodeRig(ros_context) as rig:
        # The runaway detector off, as in the controller fixture: a random swing that latches it
        # would leave every later case without its recovery (seen with CRANE_FUZZ_SEED=0).
        controller = rig.add(ControllerNode(
            context=ros_context, namespace=FUZZ_NAMESPACE, parameter_overrides=overrides(
                {'safety.max_effort': MAX_EFFORT, 'diagnostics_period': 0.2,
                 'safety.input_timeout': 30.0, 'safety.runaway_periods': 0})))
        # Still published for real; kept to check each case's recovery as it happens.
        controller.command_publisher = RecordingPublisher(controller.command_publisher)
        controller.theta_hat_publisher = RecordingPublisher(controller.theta_hat_publisher)
        handled = count_callbacks(controller)
        fuzzer = rig.add(Listener(ros_context, 'fuzzer', namespace=FUZZ_NAMESPACE))
        publishers = {
            'joint_states': fuzzer.create_publisher(
                JointState, topics.relative(topics.JOINT_STATES), 10),
            'reference': fuzzer.create_publisher(Float64, topics.relative(topics.REFERENCE), 10),
            'reference_stamped': fuzzer.create_publisher(
                JointState, topics.relative(topics.REFERENCE_STAMPED), 10)}
        commands = fuzzer.commands(topics.relative(topics.EFFORT_COMMANDS))
        diagnostics = fuzzer.diagnostics()
        rig.spin_until(lambda: fuzzer.connected() and all(
            publisher.get_subscription_count() > 0 for publisher in publishers.values()),
            what='the fuzzer and the controller to connect')
        # the fuzzer the only publisher (a second one would latch a second source): the
        # namespace keeps out the joint states of an earlier test's processes (a participant
        # killed without a goodbye stays in the graph until its lease runs out; make stress
        # met one still there after 60 s)
        rig.spin_until(
            lambda: controller.count_publishers(topics.relative(topics.JOINT_STATES)) == 1,
            timeout=60.0, what='the fuzzer to be the one joint_states publisher')

        def feed(target, data):
            """Publish; wait until the controller has handled it (so none is lost)."""
            topic = f'{FUZZ_NAMESPACE}/{target}'
            if target == 'reference':  # Float64 is bounded: DDS sends at most its 12 bytes
                data = data[:12]
            before = handled[topic]
            publishers[target].publish(data)
            rig.spin_until(lambda: handled[topic] > before, timeout=5.0,
                           what=f'the controller to take a {target} message')

        @seed(FUZZ_SEED)
        @settings(max_examples=8 * FUZZ_SCALE, **FUZZ_SETTINGS)
        @given(data=st.binary(min_size=1500, max_size=2000))
        def run(data):
            note(f'CRANE_FUZZ_SEED={FUZZ_SEED}')
            events = Genome(data).events(limit=50)
            note(f'events = {events!r}')
            feeder = Feeder()
            controller.loop.restart('next case')
            forget_stamps(controller)
            for event in events:
                feed(*feeder.encode(event))
            base = feeder.recovery_base(False)
            if base is None:
                base = feeder.recovery_base(True)
            assume(base is not None)
            resume_if_latched(controller, counts)
            recover(controller, feed, base)
            counts['cases'] += 1
            counts['messages'] += len(events)

        run()
        # Everything the controller published has arrived: one command per sample.
        published = controller.command_publisher.messages
        rig.spin_until(lambda: len(commands) == len(published), timeout=10.0,
                       what='every command to arrive')
        last = len(diagnostics)
        rig.spin_until(lambda: len(diagnostics) > last + 1, timeout=10.0,
                       what='two more /diagnostics reports')
    counts['commands'] = len(commands)
    assert counts['cases'] >= 4 and counts['messages'] >= 200
    # The last one is the safe command sent as the controller was destroyed, after the fuzzer.
    assert commands == published[:-1] and published[-1] == [0.0]
    for command in commands:
        assert len(command) == 1 and math.isfinite(command[0]) and \
            abs(command[0]) <= MAX_EFFORT, command
    # The last sample was valid: the controller runs (OK, or WARN for dropped samples).
    assert diagnostics[-1].level < ERROR, diagnostics[-1]
    assert diagnostics[-1].values['mode'] == RUNNING
    record_property('fuzz', counts)
    print(f'\nfuzz over DDS: {counts}')
