"""
Inputs that are not who they should be: a second publisher on joint_states or the set-point.

The core's stamp watch (:class:`StampOrder`) and the supervisor's latch without ROS; then the
controller node over real DDS: a second joint_states publisher is caught at its first message
at the latest, reported as ERROR with its name, answered with the safe command, and the
controller commands again only once it is gone and the operator resumed (deactivate,
activate); a configured count of publishers covers a driver of several processes. The fuzzer
interleaves two random sources into the controller's callbacks (seeded; ``CRANE_FUZZ_SCALE``
scales the cases, ``make stress`` runs 1,000).
"""

import math
import os

from crane_adaptive import topics
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.loop import RUNNING, SECOND_SOURCE, STOPPING
from crane_adaptive.core.sources import INTERLEAVE_WINDOW, StampOrder
from crane_adaptive.core.supervisor import ERROR as CORE_ERROR, Supervisor
from crane_adaptive.core.units import NANOSECONDS
from crane_adaptive.nodes.controller import ControllerNode
from node_helpers import (
    ERROR, float64_bytes, joint_state, joint_state_bytes, NodeRig, OK, overrides,
    RecordingPublisher)
import numpy as np
import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from sensor_msgs.msg import JointState
from test_node_safety import Bench, PERIOD, START

FUZZ_SCALE = int(os.environ.get('CRANE_FUZZ_SCALE', '1'))
FUZZ_CASES = 200  # x CRANE_FUZZ_SCALE: make stress runs 1,000
MAX_EFFORT = 3000.0  # small, so that the limit bites
CONFIG = CraneConfig()


# -- the core: stamps and the latch -----------------------------------------------------------

def stamps(order: StampOrder, values) -> list:
    return [order.update(int(value)) for value in values]


def test_one_source_in_order_a_restart_and_a_stray_old_stamp_are_not_a_second_source():
    order = StampOrder('joint_states')
    assert not any(stamps(order, range(0, 100 * PERIOD, PERIOD)))
    # a time source that restarts runs back once and goes on from there
    assert not any(stamps(order, range(10 * PERIOD, 200 * PERIOD, PERIOD)))
    # one stray old stamp (the loop drops it as out of order), then in order again
    assert not any(stamps(order, [200 * PERIOD, 150 * PERIOD, 201 * PERIOD, 202 * PERIOD]))


@pytest.mark.parametrize('offset', [-5 * NANOSECONDS, -PERIOD // 3, 7 * PERIOD,
                                    3600 * NANOSECONDS])
def test_two_interleaved_sources_are_told_apart_by_their_stamps(offset):
    order = StampOrder('joint_states')
    merged = [value for k in range(6) for value in (k * PERIOD, offset + k * PERIOD)]
    reasons = stamps(order, merged)
    found = [index for index, reason in enumerate(reasons) if reason]
    assert found and found[0] <= 5, (offset, reasons)
    assert 'interleave' in reasons[found[0]] and 'two sources' in reasons[found[0]]


def test_a_return_past_the_old_stamps_after_the_window_is_a_restart_not_a_second_source():
    order = StampOrder('joint_states')
    stamps(order, [100 * PERIOD, 101 * PERIOD])
    assert not any(stamps(order, [k * PERIOD for k in range(90, 100 + INTERLEAVE_WINDOW)]))
    stamps(order, [200 * PERIOD, 150 * PERIOD])
    assert not any(stamps(order, [k * PERIOD for k in range(151, 300)]))


def supervisor() -> Supervisor:
    loop = make_loop(CONFIG, 'adaptive')
    return Supervisor(loop, topics.JOINT_NAMES, 0.01)


def test_too_many_publishers_latch_the_safe_command_until_gone_and_resumed():
    events = []
    watched = supervisor()
    watched.log = lambda event, text: events.append((event, text))
    names, x = topics.JOINT_NAMES, ([0.0, 0.0], [0.1, 0.0])
    watched.on_reference(1.0)
    assert watched.on_joint_state(START, names, *x).force != 0.0
    output = watched.on_publishers('/joint_states', 2, 1, ('/driver', '/intruder'))
    assert output.force == 0.0 and watched.loop.mode == SECOND_SOURCE
    level, message = watched.status(0)
    assert level == CORE_ERROR and '/intruder' in message and '/driver' in message
    assert events[-1][0] == 'second_source' and '/intruder' in events[-1][1]
    assert watched.on_joint_state(START + PERIOD, names, *x).force == 0.0
    assert watched.on_publishers('/joint_states', 2, 1, ('/driver', '/intruder')) is None
    # gone: still latched until the resume
    assert watched.on_publishers('/joint_states', 1, 1, ('/driver',)) is None
    assert watched.on_joint_state(START + 2 * PERIOD, names, *x).force == 0.0
    assert watched.status(0)[0] == CORE_ERROR
    watched.stop('deactivated')
    assert watched.on_publishers('/joint_states', 3, 1, ('a', 'b', 'c')) is None  # stopped
    assert watched.loop.mode == STOPPING
    watched.on_publishers('/joint_states', 1, 1, ('/driver',))
    watched.resume()
    assert watched.on_joint_state(START + 3 * PERIOD, names, *x).force != 0.0
    assert watched.loop.mode == RUNNING
    # a configured count: two publishers of one driver are not a second source
    assert watched.on_publishers('/joint_states', 2, 2, ('/driver_a', '/driver_b')) is None
    assert watched.loop.mode == RUNNING


def test_the_latch_survives_a_restart_and_stale_input_as_the_runaway_latch_does():
    watched = supervisor()
    names = topics.JOINT_NAMES
    watched.on_joint_state(START, names, [0.0, 0.0], [0.0, 0.0])
    watched.on_publishers('/reference', 2, 1, ('/a', '/b'))
    watched.loop.restart('the stamps jumped back')
    assert watched.loop.mode == SECOND_SOURCE
    assert watched.on_joint_state(START + PERIOD, names, [0.0, 0.0], [0.0, 0.0]).force == 0.0
    assert watched.loop.on_silence(START + 10 * NANOSECONDS).force == 0.0
    assert watched.loop.mode == SECOND_SOURCE


# -- the node over DDS ------------------------------------------------------------------------

@pytest.fixture
def rig(ros_context):
    with NodeRig(ros_context) as nodes:
        yield nodes


def resume(controller: ControllerNode) -> None:
    """Resume as the operator does: deactivate and activate."""
    assert controller.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    assert controller.trigger_activate() == TransitionCallbackReturn.SUCCESS


def test_a_second_joint_states_publisher_is_caught_at_its_first_message_and_named(rig):
    bench = Bench(rig, {})
    controller = bench.controller
    bench.reference(1.0)
    stamp = START
    for _ in range(3):
        assert bench.sample(stamp, [0.0, 0.0])[0] != 0.0
        stamp += PERIOD
    intruder = rig.add(Node('intruder', context=rig.context))
    publisher = intruder.create_publisher(JointState, topics.JOINT_STATES, 10)
    rig.spin_until(lambda: publisher.get_subscription_count() > 0, what='the intruder to match')
    # Its first message: the controller has caught it when it has taken this one.
    since, taken = len(bench.diagnostics), bench.handled[topics.JOINT_STATES]
    publisher.publish(joint_state(stamp + 40 * NANOSECONDS, [5.0, 0.0], [0.0, 0.0]))
    rig.spin_until(lambda: bench.handled[topics.JOINT_STATES] > taken,
                   what="the controller to take the intruder's message")
    bench.settle()
    assert controller.loop.mode == SECOND_SOURCE
    assert bench.commands[-1] == [0.0]  # the safe command (zero force)
    report = bench.wait_for_status(ERROR, '/intruder', since)
    assert '/driver' in report.message and 'deactivated and activated again' in report.message
    assert set(bench.sample(stamp, [0.0, 0.0])) == {0.0}
    # a resume while it is still there: latched again at once
    resume(controller)
    assert controller.loop.mode == SECOND_SOURCE
    stamp += PERIOD
    assert set(bench.sample(stamp, [0.0, 0.0])) == {0.0}
    # gone: still the safe command until the resume
    rig.executor.remove_node(intruder)
    rig.nodes.remove(intruder)
    intruder.destroy_node()

    def gone() -> bool:
        nonlocal stamp
        stamp += PERIOD
        assert set(bench.sample(stamp, [0.0, 0.0])) == {0.0}
        return '/joint_states' not in controller.supervisor.excess
    rig.spin_until(gone, what='the controller to see the intruder gone')
    assert controller.loop.mode == SECOND_SOURCE
    since = len(bench.diagnostics)
    resume(controller)
    bench.reference(1.0)  # (a resume starts with fresh history: the set-point again)
    for _ in range(3):
        stamp += PERIOD
        assert bench.sample(stamp, [0.0, 0.0])[-1] != 0.0
    assert controller.loop.mode == RUNNING
    bench.wait_for_status(OK, 'running', since)


def test_a_driver_of_two_processes_is_one_source_with_joint_state_publishers_2(rig):
    bench = Bench(rig, {'joint_state_publishers': 2})
    second = rig.add(Node('driver_part', context=rig.context))
    publisher = second.create_publisher(JointState, topics.JOINT_STATES, 10)
    rig.spin_until(lambda: publisher.get_subscription_count() > 0, what='the second to match')
    bench.reference(1.0)
    assert bench.sample(START, [0.0, 0.0])[0] != 0.0
    assert bench.controller.loop.mode == RUNNING


def test_a_second_set_point_publisher_latches_the_safe_command(rig):
    bench = Bench(rig, {})
    bench.reference(1.0)
    assert bench.sample(START, [0.0, 0.0])[0] != 0.0
    operator = rig.add(Node('operator_tool', context=rig.context))
    publisher = operator.create_publisher(JointState, topics.REFERENCE_STAMPED, 10)
    rig.spin_until(lambda: publisher.get_subscription_count() > 0, what='the tool to match')
    # the latch's safe command, then the sample's
    assert bench.sample(START + PERIOD, [0.0, 0.0]) == [0.0, 0.0]
    assert bench.controller.loop.mode == SECOND_SOURCE
    assert '/operator_tool' in bench.controller.status_message


def test_one_publisher_interleaving_two_clocks_is_caught_by_the_stamps(rig):
    bench = Bench(rig, {})
    bench.reference(1.0)
    commands = []
    for k in range(6):
        commands += bench.sample(START + k * PERIOD, [0.0, 0.0])
        commands += bench.sample(START + 3 * NANOSECONDS + k * PERIOD, [0.0, 0.0])
    assert bench.controller.loop.mode == SECOND_SOURCE
    assert 'interleave' in bench.controller.status_message
    assert commands[-1] == 0.0 and commands[0] != 0.0


# -- fuzz: two random sources interleaved -----------------------------------------------------

def two_sources(seed: int) -> tuple:
    """Return the merged (stamp, position, velocity) messages of two sources, and their offset."""
    rng = np.random.default_rng(seed)
    offset = int(rng.choice([-1, 1]) * rng.uniform(0.0, 5.0) * NANOSECONDS)
    other_period = int(rng.uniform(3e6, 5e7))
    start = int(rng.uniform(0, 20)) * PERIOD
    first = [(k * PERIOD, START + k * PERIOD, 0) for k in range(60)]
    second = [(start + j * other_period, START + offset + start + j * other_period, 1)
              for j in range((60 * PERIOD - start) // other_period)]
    merged = sorted(first + second)
    for index in range(len(merged) - 1):  # delivery from two writers: neighbours may swap
        if rng.random() < 0.1:
            merged[index], merged[index + 1] = merged[index + 1], merged[index]
    messages = []
    for _, stamp, source in merged:
        scale = 0.05 if source == 0 else 1.0
        position = [float(rng.uniform(-scale, scale)), float(rng.uniform(-0.3, 0.3) * scale)]
        velocity = [float(rng.uniform(-scale, scale)), float(rng.uniform(-scale, scale))]
        messages.append((stamp, position, velocity, source))
    return messages, offset, other_period, len(second)


@pytest.mark.trials
def test_random_interleavings_of_two_sources_keep_the_command_finite_and_limited(
        ros_context, record_property):
    node = ControllerNode(context=ros_context, parameter_overrides=overrides(
        {'safety.max_effort': MAX_EFFORT, 'safety.runaway_periods': 0}))
    node.command_publisher = RecordingPublisher(node.command_publisher)
    counts = {'cases': 0, 'messages': 0, 'commands': 0, 'second_source': 0}
    try:
        for seed in range(FUZZ_CASES * FUZZ_SCALE):
            messages, offset, other_period, others = two_sources(seed)
            case = f'seed {seed}: offset {offset} ns, other period {other_period} ns'
            node._on_reference(float64_bytes(0.5))
            latched_at = None
            for index, (stamp, position, velocity, source) in enumerate(messages):
                before = len(node.command_publisher.messages)
                node._on_joint_state(joint_state_bytes(stamp, position, velocity))
                for (force,) in node.command_publisher.messages[before:]:
                    assert math.isfinite(force) and abs(force) <= MAX_EFFORT, (case, force)
                    if latched_at is not None:
                        assert force == 0.0, f'{case}: a command after the latch'
                if latched_at is None and node.loop.mode == SECOND_SOURCE:
                    latched_at = index
            separated = abs(offset) > 2 * max(PERIOD, other_period)
            if separated and others >= 8:
                assert latched_at is not None, f'{case}: two sources not caught'
            counts['cases'] += 1
            counts['messages'] += len(messages)
            counts['commands'] += len(node.command_publisher.messages)
            counts['second_source'] += latched_at is not None
            node.command_publisher.messages.clear()
            resume(node)
    finally:
        node.destroy_node()
    record_property('fuzz', counts)
    print(f'\nfuzz two sources: {counts}')
    assert counts['second_source'] >= counts['cases'] // 2
