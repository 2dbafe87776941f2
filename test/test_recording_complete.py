"""
Nothing lost: a DDS recording keeps every message, and says so when it cannot.

The lockstep composition as ``ros2 launch crane_adaptive crane_sim.launch.py record:=`` starts
it, without launch: the ``recorder`` as a process of its own, then ``reference``,
``controller`` and ``plant`` as processes. The wall-clock composition the same way. A loss
provoked on purpose: a recorder stopped (SIGSTOP) for 2 s beside a wall-clock publisher with
a shallow history. Under ``make stress`` (``-m trials``) the full-length runs, with the
machine's cores kept busy by a bounded CPU hog.
"""

from contextlib import contextmanager
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

from crane_adaptive import topics
from crane_adaptive.nodes.recorder import PER_STEP_TOPICS
from crane_adaptive.recording.losses import LOSS_METADATA, read_losses
from crane_adaptive.recording.read import read_topics
from process_helpers import executable, problems
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER_YAML = ROOT / 'config' / 'paper.yaml'
CORES = os.cpu_count() or 2
CONTROLLER_TOPICS = (topics.EFFORT_COMMANDS, topics.THETA_HAT, topics.DISTURBANCE_ESTIMATE,
                     topics.CONTROLLER_STATE)
# s the plant may take (a loaded machine: 2 cores shared with the hog and other work)
RUN_LIMIT, RUN_LIMIT_PER_SECOND = 120.0, 10.0
STARTUP_LIMIT = 120.0  # s for a process to start on that machine
STALL = 2.0  # s the provoked-loss recorder is stopped
PROVOKED_RATE = 1000.0  # Hz of the provoked-loss publisher: 2000 samples in the stall


class Running:
    """A process started with its output (stderr into stdout) collected line by line."""

    def __init__(self, name: str, command: list) -> None:
        assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'  # conftest
        self.name = name
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                        text=True)
        self.lines: list = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    def wait_for(self, pattern: str, timeout: float = STARTUP_LIMIT) -> None:
        """Wait until a line of the output matches ``pattern``."""
        deadline = time.monotonic() + timeout
        while not any(re.search(pattern, line) for line in self.lines):
            assert self.process.poll() is None, f'{self.name} ended:\n{self.output}'
            assert time.monotonic() < deadline, f'{self.name}: no {pattern!r}:\n{self.output}'
            time.sleep(0.02)

    def finish(self, sig=None, timeout: float = 30.0) -> int:
        """Signal the process (unless it has ended), wait for it; return its status."""
        if sig is not None and self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            status = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            status = 'killed: it did not exit'
        self._reader.join(5.0)
        return status

    @property
    def output(self) -> str:
        return ''.join(self.lines)


# Beside a CPU hog, tens of seconds each: make stress runs them (CRANE_TRIALS set), make test
# runs their quick versions.
UNDER_LOAD = pytest.mark.skipif(not os.environ.get('CRANE_TRIALS'),
                                reason='beside a CPU hog, tens of seconds: make stress runs it')


@contextmanager
def cpu_hog(cores: int, seconds: float):
    """Keep ``cores`` cores busy (a spinning subprocess each, for ``seconds`` at most)."""
    spin = f'import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end:\n' \
           f'    pass\n'
    hogs = [subprocess.Popen([sys.executable, '-c', spin]) for _ in range(cores)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def record_composition(tmp_path, duration: float, lockstep: bool = True,
                       record: bool = True) -> tuple:
    """
    Run the recorder, then reference, controller and plant, until the plant ends.

    Returns the recording's topics and the processes' outputs (name -> output). Every
    process must end cleanly. Without ``record`` no recorder runs (benchmarks/
    bench_dds_recording.py compares the two) and the topics are None.
    """
    path = tmp_path / 'run.mcap'
    common = ['--ros-args', '--params-file', str(PAPER_YAML),
              '-p', f'use_sim_time:={str(lockstep).lower()}',
              '-p', f'simulation.duration:={duration}']
    processes = {}
    try:
        if record:
            recorder = processes['recorder'] = Running('recorder', [
                executable('recorder'), '--ros-args', '-p',
                f'use_sim_time:={str(lockstep).lower()}', '-p', f'output:={path}'])
            recorder.wait_for(r'recording .* to ')
        processes['reference'] = Running('reference', [executable('reference'), *common])
        processes['controller'] = Running('controller', [
            executable('controller'), *common, '-p', f'reference_sync:={str(lockstep).lower()}'])
        # the recorder has met every publisher of a per-step topic but the plant's
        for topic in PER_STEP_TOPICS if record else ():
            if topic not in (topics.JOINT_STATES, topics.PLANT_DISTURBANCE, topics.CLOCK) and \
                    (lockstep or topic != topics.REFERENCE_STAMPED):
                recorder.wait_for(f'connected: {re.escape(topic)}$')
        processes['plant'] = Running('plant', [
            executable('plant'), *common, '-p', f'lockstep:={str(lockstep).lower()}',
            '-p', f'min_subscribers:={2 if record else 1}'])
        processes['plant'].finish(timeout=RUN_LIMIT + RUN_LIMIT_PER_SECOND * duration)
    finally:
        # every process is stopped at once, as a launch stops them when the plant has ended
        # (none outlives the test, none meets the next test's)
        for running in processes.values():
            if running.process.poll() is None:
                running.process.send_signal(signal.SIGINT)
        statuses = {name: running.finish() for name, running in processes.items()}
    outputs = {name: running.output for name, running in processes.items()}
    for name, output in outputs.items():
        assert not problems(name, statuses[name], output), output
    return (read_topics(path) if record else None), outputs


def assert_complete(series, outputs, steps: int, lockstep: bool = True) -> None:
    """
    Every step on every per-step topic, and nothing counted lost.

    On the wall clock the controller takes the newest joint state (its own subscription: the
    control path does not wait) and under load may skip one, so its topics are not one per
    step: there they must hold what it published, no gap in its writer's sequence numbers
    (counted lost: zero) and its last command, the safe one, at the end.
    """
    per_step = PER_STEP_TOPICS if lockstep else (topics.JOINT_STATES, topics.PLANT_DISTURBANCE)
    counts = {topic: len(series[topic]) for topic in per_step}
    stamps = series[topics.JOINT_STATES].stamps_ns
    assert len(set(stamps.tolist())) == steps  # every step
    # a lockstep step that got no command within lockstep_timeout is published again (and
    # recorded again); the controller's topics may hold one more: its safe command at SIGINT
    again = len(stamps) - steps
    assert all(steps <= counts[topic] <= steps + again + (topic in CONTROLLER_TOPICS)
               for topic in per_step), (counts, outputs['recorder'][-3000:])
    assert {topic: recorded.lost for topic, recorded in series.items()} == \
        dict.fromkeys(series, 0)
    assert 'lost: nothing' in outputs['recorder']
    if not lockstep:
        assert series[topics.EFFORT_COMMANDS].values[-1, 0] == 0.0  # the safe command


def test_a_lockstep_dds_recording_has_every_step_of_every_topic(tmp_path):
    """A few seconds of simulated time through the recorder process: 301 of 301."""
    series, outputs = record_composition(tmp_path, duration=3.0)
    assert_complete(series, outputs, steps=301)


@pytest.mark.trials
@UNDER_LOAD
@pytest.mark.parametrize('run', range(int(os.environ.get('CRANE_TRIALS', '3')) // 2 or 1))
def test_a_lockstep_dds_recording_is_complete_with_every_core_busy(tmp_path, run):
    """20 s at 100 Hz, both cores kept busy beside it: 2001 of 2001 on every topic."""
    with cpu_hog(CORES, RUN_LIMIT + STARTUP_LIMIT + RUN_LIMIT_PER_SECOND * 20.0):
        series, outputs = record_composition(tmp_path, duration=20.0)
    assert_complete(series, outputs, steps=2001)


@pytest.mark.trials
@UNDER_LOAD
def test_a_wall_clock_dds_recording_is_complete_at_100_hz_with_a_core_busy(tmp_path):
    """
    20 s of the wall clock at 100 Hz, one core kept busy: every joint state the plant sent.

    And nothing counted lost: the ticks the plant's timer skips under load leave gaps in the
    stamps, not in the writer's sequence numbers, which the recorder counts.
    """
    with cpu_hog(max(1, CORES - 1), RUN_LIMIT + STARTUP_LIMIT + RUN_LIMIT_PER_SECOND * 20.0):
        series, outputs = record_composition(tmp_path, duration=20.0, lockstep=False)
    assert_complete(series, outputs, steps=2001, lockstep=False)


def provoke_a_loss(ros_context, path, depth: int = 10, samples: int = 3000) -> tuple:
    """
    Publish joint states beside a recorder process stopped (SIGSTOP) for STALL s.

    ``samples`` of them at PROVOKED_RATE with a history of ``depth``. Returns the recording's
    joint states, the recorder's output, and the number published.
    """
    from rclpy.node import Node
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from crane_adaptive.nodes.messages import joint_state_encoder, split_stamp
    from crane_adaptive.nodes.runtime import make_executor

    recorder = Running('recorder', [executable('recorder'), '--ros-args',
                                    '-p', f'output:={path}',
                                    '-p', f"topics:=['{topics.relative(topics.JOINT_STATES)}']"])
    node = Node('shallow_plant', context=ros_context)
    executor = make_executor('events', ros_context)
    executor.add_node(node)
    publisher = node.create_publisher(JointState, topics.relative(topics.JOINT_STATES), depth)
    encoder = joint_state_encoder(topics.JOINT_NAMES)
    period = 1.0 / PROVOKED_RATE
    stall_from = samples // 6
    stall_to = stall_from + int(STALL * PROVOKED_RATE)
    published = []

    def publish() -> None:
        index = len(published)
        if index >= samples:
            return
        if index == stall_from:
            os.kill(recorder.process.pid, signal.SIGSTOP)
        elif index == stall_to:
            os.kill(recorder.process.pid, signal.SIGCONT)
        sec, nanosec = split_stamp(int(round(index * period * 1e9)))
        publisher.publish(encoder.encode((sec,), (nanosec,), (0.1 * index, 0.0), (0.0, 0.0),
                                         (0.0, 0.0)))
        published.append(index)

    try:
        # both ends matched (a sample sent before the recorder has met the publisher is not
        # lost, it is not meant for it)
        recorder.wait_for(f'connected: {re.escape(topics.JOINT_STATES)}$')
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the recorder did not subscribe'
            executor.spin_until_future_complete(Future(), 0.02)
        node.create_timer(period, publish)
        deadline = time.monotonic() + 30.0 + samples * period
        while len(published) < samples:
            assert time.monotonic() < deadline, 'the publisher did not finish'
            executor.spin_until_future_complete(Future(), 0.05)
        # what the recorder is still to get, acknowledged (or given up by the history)
        publisher.wait_for_all_acked()
    finally:
        os.kill(recorder.process.pid, signal.SIGCONT)
        status = recorder.finish(signal.SIGINT)
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
    assert status == 0, recorder.output
    return read_topics(path)[topics.JOINT_STATES], recorder.output, len(published)


def _metadata_losses(path) -> dict:
    from mcap.reader import make_reader
    with open(path, 'rb') as stream:
        losses = read_losses(make_reader(stream))
    assert losses is not None, f'no {LOSS_METADATA} record'
    return losses


def _check_a_provoked_loss(ros_context, path) -> None:
    joint_states, output, published = provoke_a_loss(ros_context, path)
    missing = published - len(joint_states)
    # the 2000 samples of the stall overflow what the recorder can keep (its history, and the
    # shared-memory port it is handed over by): hundreds never arrive
    assert missing > STALL * PROVOKED_RATE / 4, output
    # counted: in read_topics, in the file's metadata, in the recorder's WARN at close
    assert joint_states.lost == missing, output
    assert _metadata_losses(path) == {topics.JOINT_STATES: missing}
    assert f'lost: {topics.JOINT_STATES} {missing}' in output, output
    warnings = [line for line in output.splitlines() if '[WARN]' in line and 'lost' in line]
    assert len(warnings) >= 2, output  # as it happened, and at close
    assert not problems('recorder', 0, output)


def test_a_loss_provoked_by_a_stopped_recorder_is_counted_warned_and_in_the_file(
        ros_context, tmp_path):
    _check_a_provoked_loss(ros_context, tmp_path / 'run.mcap')


@pytest.mark.trials
@UNDER_LOAD
def test_a_loss_provoked_with_every_core_busy_is_counted_exactly(ros_context, tmp_path):
    with cpu_hog(CORES, 120.0):
        _check_a_provoked_loss(ros_context, tmp_path / 'run.mcap')


def _free_port() -> int:
    import socket
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _bringup_wall_clock(out, record: bool, visualizer: bool, foxglove: bool,
                        duration: float) -> Running:
    command = [executable('bringup'), '--wall-clock', '--out', str(out)]
    command += [] if record else ['--no-record']
    command += [] if visualizer else ['--no-visualizer']
    command += ['--ros-args', '--params-file', str(PAPER_YAML),
                '-p', f'simulation.duration:={duration}']
    if foxglove:
        command += ['-p', f'foxglove_port:={_free_port()}']
    return Running('bringup', command)


def _steps_of(output: str) -> int:
    found = re.search(r'bringup: (\d+) steps in', output)
    assert found, output
    return int(found.group(1))


def _assert_every_published_sample(out, output: str) -> None:
    """Check that the recording has every joint state published, and says nothing was lost."""
    series = read_topics(out / 'run.mcap')
    steps = _steps_of(output)
    assert len(series[topics.JOINT_STATES]) == len(series[topics.PLANT_DISTURBANCE]) == steps
    assert all(recorded.lost == 0 for recorded in series.values())
    assert 'lost: nothing' in output


# (recorded, visualizer, foxglove_port): each on its own at least once, at the end and on SIGINT
WALL_CLOCK_CASES = [(True, True, True), (True, False, False), (False, False, False)]
WALL_CLOCK_SIGINT_CASES = [(True, True, True), (False, True, True)]


@pytest.mark.parametrize('record,visualizer,foxglove', WALL_CLOCK_CASES)
def test_the_wall_clock_bringup_ends_cleanly_at_the_end_of_its_run(
        tmp_path, record, visualizer, foxglove):
    """The README's "watch it live": exit 0, summary.json and the figures, every sample."""
    out = tmp_path / 'run'
    bringup = _bringup_wall_clock(out, record, visualizer, foxglove, duration=2.0)
    status = bringup.finish(timeout=120.0)
    assert not problems('bringup', status, bringup.output)
    assert 'stopped early' not in bringup.output
    if record:
        _assert_every_published_sample(out, bringup.output)
        assert (out / 'summary.json').stat().st_size > 0
        assert list(out.glob('fig_*.png')), bringup.output
    else:
        assert not (out / 'run.mcap').exists()


@pytest.mark.parametrize('record,visualizer,foxglove', WALL_CLOCK_SIGINT_CASES)
def test_the_wall_clock_bringup_ends_cleanly_on_sigint(
        ros_context, tmp_path, record, visualizer, foxglove):
    """Ctrl-C mid-run: exit 0, and the recording closed with every sample up to the stop."""
    from rclpy.node import Node
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from crane_adaptive.nodes.runtime import make_executor

    listener = Node('listener', context=ros_context)
    heard = []
    listener.create_subscription(JointState, topics.JOINT_STATES, heard.append, 10)
    executor = make_executor('events', ros_context)
    executor.add_node(listener)
    out = tmp_path / 'run'
    bringup = _bringup_wall_clock(out, record, visualizer, foxglove, duration=1000.0)
    try:
        deadline = time.monotonic() + 60.0
        while len(heard) < 50:  # half a second of the run
            assert bringup.process.poll() is None, bringup.output
            assert time.monotonic() < deadline, bringup.output
            executor.spin_until_future_complete(Future(), 0.05)
    finally:
        status = bringup.finish(signal.SIGINT)
        executor.remove_node(listener)
        listener.destroy_node()
        executor.shutdown(timeout_sec=1.0)
    assert not problems('bringup', status, bringup.output)
    assert 'stopped early (SIGINT)' in bringup.output
    if record:
        _assert_every_published_sample(out, bringup.output)
