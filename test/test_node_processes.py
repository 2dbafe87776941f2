"""The installed executables as separate OS processes over DDS on localhost, and signals."""

from pathlib import Path
import signal
import subprocess
import sys
import time

from crane_adaptive import topics
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.simulator import simulate
from crane_adaptive.nodes.recorder import PER_STEP_TOPICS
from crane_adaptive.recording.read import read_topics
import numpy as np
from process_helpers import executable, problems, start, stop
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER_YAML = ROOT / 'config' / 'paper.yaml'
BIN = Path(sys.executable).parent
DURATION = 5.0


@pytest.mark.slow
def test_three_processes_close_the_loop_in_sim_time_and_stop_cleanly(ros_context):
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from rclpy.task import Future

    from crane_adaptive.nodes.runtime import make_executor

    listener = Node('listener', context=ros_context)
    joint_states, theta_hat = [], []
    listener.create_subscription(JointState, topics.JOINT_STATES, joint_states.append, 100)
    theta_hat_subscription = listener.create_subscription(
        Float64MultiArray, topics.THETA_HAT, lambda message: theta_hat.append(list(message.data)),
        100)
    executor = make_executor('events', ros_context)
    executor.add_node(listener)
    library = simulate(CraneConfig(), duration=DURATION, rate=100.0)
    expected_stamps = np.rint(library['t'] * 1e9).astype(np.int64)

    def arrived() -> bool:  # the last step and the final theta_hat, in flight after the plant
        return bool(joint_states) and bool(theta_hat) and np.allclose(
            theta_hat[-1], library.theta_hat[-1], rtol=1e-9, atol=0.0) and any(
            message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
            == expected_stamps[-1] for message in joint_states[-5:])

    common = ['--ros-args', '--params-file', str(PAPER_YAML), '-p', 'use_sim_time:=true',
              '-p', f'simulation.duration:={DURATION}']
    processes = {
        'reference': start([executable('reference'), *common]),
        'controller': start([executable('controller'), *common,
                             '-p', 'reference_sync:=true']),
    }
    try:
        # The listener hears the controller, and the plant starts once the controller and the
        # listener subscribe.
        deadline = time.monotonic() + 30.0
        while theta_hat_subscription.get_publisher_count() < 1:
            assert time.monotonic() < deadline, 'the controller did not connect'
            executor.spin_until_future_complete(Future(), 0.05)
        processes['plant'] = start([executable('plant'), *common, '-p', 'lockstep:=true',
                                    '-p', 'min_subscribers:=2'])
        # The plant process ends by itself after the last step (and its acknowledgement).
        deadline = time.monotonic() + 60.0
        while processes['plant'].poll() is None:
            assert time.monotonic() < deadline, f'{len(joint_states)} joint states so far'
            for name in ('reference', 'controller'):
                assert processes[name].poll() is None, \
                    f'{name} exited:\n{processes[name].stdout.read()}'
            executor.spin_until_future_complete(Future(), 0.1)
        deadline = time.monotonic() + 10.0
        while not arrived() and time.monotonic() < deadline:  # what is still in flight
            executor.spin_until_future_complete(Future(), 0.05)
    finally:
        results = {name: stop(process, signal.SIGINT) for name, process in processes.items()}
        executor.remove_node(listener)
        listener.destroy_node()
    assert not sum((problems(name, *result) for name, result in results.items()), [])
    # Deterministic whatever the load: a step published twice (lockstep_timeout) has one
    # stamp, and a listener that falls 10 messages behind the publishers' keep-last history
    # loses some (it is not part of the lockstep; on a loaded 2-core CI machine it lost 121 of
    # 501 once). Every step that arrived must be the library's, most must arrive, and the
    # last one must.
    by_stamp = {}
    for message in joint_states:
        by_stamp.setdefault(message.header.stamp.sec * 10**9 + message.header.stamp.nanosec,
                            message)
    stamps = np.array(sorted(by_stamp))
    assert set(stamps) <= set(expected_stamps)
    assert len(stamps) >= 0.5 * len(expected_stamps) and stamps[-1] == expected_stamps[-1]
    index = np.searchsorted(expected_stamps, stamps)
    position = np.array([list(by_stamp[stamp].position) for stamp in stamps])
    np.testing.assert_allclose(position[:, 0], library['q1'][index], rtol=1e-9, atol=1e-12)
    # effort = the force applied over the step that ends at the stamp: the previous command
    effort = np.array([by_stamp[stamp].effort[0] for stamp in stamps])
    later = index > 0
    np.testing.assert_allclose(effort[later], library['force'][index[later] - 1], rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose(theta_hat[-1], library.theta_hat[-1], rtol=1e-9)


def _wait_for_steps(path: Path, process: subprocess.Popen, timeout=60.0):
    """
    Wait until bringup has written its first chunk of messages (about a thousand steps).

    The header, schemas and channels take about 8 kB; a chunk holds 1 MiB of messages
    before compression, about half of that on disk.
    """
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.stat().st_size > 64 * 1024):
        assert process.poll() is None, process.stdout.read()
        assert time.monotonic() < deadline, 'bringup wrote no chunk of messages'
        time.sleep(0.05)


def _clock_stamps(series) -> np.ndarray:
    return np.array([message.clock.sec * 10**9 + message.clock.nanosec
                     for message in series.messages], dtype=np.int64)


@pytest.mark.slow
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_bringup_stopped_by_a_signal_leaves_a_valid_complete_recording(tmp_path, sig):
    """Nothing is lost: every step up to the signal is in the MCAP, on every per-step topic."""
    from mcap.reader import make_reader

    out = tmp_path / 'run'
    process = start([executable('bringup'), '--out', str(out), '--ros-args', '-p',
                     'simulation.duration:=100000.0'])
    path = out / 'run.mcap'
    try:
        _wait_for_steps(path, process)
    finally:
        returncode, output = stop(process, sig)
    assert returncode == 0, output  # a stop asked for is a clean exit
    assert f'stopped early ({sig.name})' in output and 'recorded' in output
    series = read_topics(path)  # reads the summary: the file was closed properly
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        in_file_order = [(channel.topic, message.log_time) for _, channel, message in
                         reader.iter_messages(log_time_order=False)]
    assert summary is not None
    assert summary.statistics.message_count == len(in_file_order) == \
        sum(len(recorded) for recorded in series.values())
    # in log-time order, but for the markers that were not live: drawn at the end
    assert np.all(np.diff([time for topic, time in in_file_order if topic != topics.MARKERS])
                  >= 0)
    # the markers at 30 Hz of simulated time up to the stop
    markers = series[topics.MARKERS].log_times_ns
    assert markers[0] == 0 and set(np.diff(markers)) <= {30_000_000, 40_000_000}
    assert 0 <= series[topics.JOINT_STATES].log_times_ns[-1] - markers[-1] < 40_000_000
    counts = {topic: len(series[topic]) for topic in PER_STEP_TOPICS}
    assert min(counts.values()) > 100
    # Every step's messages are there, up to the step in flight when the signal came.
    assert max(counts.values()) - min(counts.values()) <= 1, counts
    for topic in PER_STEP_TOPICS:
        assert np.all(np.diff(series[topic].log_times_ns) >= 0), topic
    # The stamped topics hold one contiguous sequence t0, t0 + h, ... (a step published again
    # after lockstep_timeout repeats a stamp, it leaves no gap).
    period = 10_000_000
    for topic, stamps in [(topics.JOINT_STATES, series[topics.JOINT_STATES].stamps_ns),
                          (topics.REFERENCE_STAMPED,
                           series[topics.REFERENCE_STAMPED].stamps_ns),
                          (topics.CLOCK, _clock_stamps(series[topics.CLOCK]))]:
        assert stamps[0] == 0, topic
        assert set(np.diff(stamps)) <= {0, period}, topic
    # Commands are neither lost nor reordered: the plant applied command k over step k + 1.
    commands = series[topics.EFFORT_COMMANDS].values[:, 0]
    effort = series[topics.JOINT_STATES].effort[:, 0]
    steps = min(len(commands), len(effort) - 1)
    np.testing.assert_array_equal(effort[1:steps + 1], commands[:steps])
    # The set-points of both reference topics are the same sequence.
    setpoints = series[topics.REFERENCE].values
    stamped = series[topics.REFERENCE_STAMPED].position[:, 0]
    steps = min(len(setpoints), len(stamped))
    np.testing.assert_array_equal(setpoints[:steps], stamped[:steps])
