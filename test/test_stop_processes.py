"""
Every way the executables stop, with real processes over DDS on localhost, signalled here.

- **Safe stop**: a controller process stopped by SIGINT or SIGTERM mid-move, while it commands
  more than 1 kN, leaves the plant applying the safe command (the plant holds the last command,
  as ros2_control's JointGroupEffortController does), and the plant acknowledged it before the
  controller exited. 20 trials per signal.
- **Drive watchdog**: a controller killed with SIGKILL (no chance to stop safely) leaves the
  plant holding its last force without the watchdog, and zero force with it.
- **Clean exit**: plant, reference, controller and recorder in one process group, as
  ``ros2 launch`` runs them, signalled as a terminal's Ctrl-C reaches them: exit status 0, no
  traceback, no abort, no FATAL line, a valid MCAP; for one SIGINT, SIGINT twice 0-500 ms apart,
  SIGTERM, a signal during start-up (from the package's first line on: imports, rclpy, node
  creation, discovery; in lockstep, the launch file's default) and one during
  the last simulation step (on free-running simulated time, where a step lasts 10 ms). 20
  trials each.

``make test`` samples 3 trials of each of these patterns; ``make stress`` runs the 20
(``CRANE_TRIALS``). The trial counts go to the terminal summary (``signal trials: ...``).
"""

import os
from pathlib import Path
import random
import signal
import subprocess
import time

from crane_adaptive.nodes.plant import PlantNode
from crane_adaptive.nodes.reference import ReferenceNode
from node_helpers import NodeRig, overrides
from process_helpers import executable, finish, problems, start
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER_YAML = str(ROOT / 'config' / 'paper.yaml')
# make test samples 3 trials per pattern; make stress runs all 20 (CRANE_TRIALS=20)
TRIALS = int(os.environ.get('CRANE_TRIALS', '3'))
# The random moments of the signals come from random.Random(f'{SEED}/{pattern}/{trial}'): each
# trial's seed is in its failure message, and CRANE_SEED=N draws another set.
SEED = int(os.environ.get('CRANE_SEED', '0'))
RATE = 100.0


def trial_random(pattern: str, trial: int) -> tuple:
    """Return the trial's random generator and its seed, as a failure message names it."""
    name = f'{SEED}/{pattern}/{trial}'
    return random.Random(name), f'seed {name!r} (CRANE_SEED={SEED})'


# -- safe stop -------------------------------------------------------------------------------

def _crane_on_the_wall_clock(rig, context, command_timeout: float):
    """Start the plant (holding the last command unless ``command_timeout``) and reference."""
    settings = {'simulation.duration': 10000.0, 'command_timeout': command_timeout}
    plant = rig.add(PlantNode(context=context, parameter_overrides=overrides(settings)))
    rig.add(ReferenceNode(context=context, parameter_overrides=overrides(settings)))
    return plant


def _controller_mid_move(rig, plant, *settings: str) -> subprocess.Popen:
    """Start a controller process; return it once it commands more than 1 kN."""
    controller = start([executable('controller'), '--ros-args', '--params-file', PAPER_YAML,
                        '-p', 'simulation.duration:=10000.0', *settings])
    try:
        rig.spin_until(lambda: abs(plant.command) > 1000.0 or controller.poll() is not None,
                       timeout=60.0, what='the controller to command more than 1 kN')
    except AssertionError:
        controller.kill()
        raise
    assert controller.poll() is None, finish(controller)[1]
    return controller


@pytest.mark.slow
@pytest.mark.trials
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signalled_controller_leaves_the_plant_applying_the_safe_command(
        ros_context, record_property, sig):
    failures = []
    for trial in range(TRIALS):
        draw, seed = trial_random(f'safe stop {sig.name}', trial)
        with NodeRig(ros_context) as rig:
            plant = _crane_on_the_wall_clock(rig, ros_context, command_timeout=0.0)
            controller = _controller_mid_move(rig, plant)
            commanded = plant.command
            time.sleep(draw.uniform(0.0, 0.05))  # the signal at a random moment of the move
            controller.send_signal(sig)
            rig.spin_until(lambda: controller.poll() is not None, timeout=20.0,
                           what='the controller to exit')
            rig.spin_steps(plant, 5)  # the plant applies what it holds over a few steps
            status, output = finish(controller)
            found = [f'trial {trial}, {seed}: {problem}'
                     for problem in problems('controller', status, output)]
            if plant.command != 0.0 or plant.simulator.applied_force != 0.0:
                found.append(f'trial {trial}, {seed}: commanded {commanded:.0f} N; after the stop '
                             f'the plant holds {plant.command!r} N')
            if 'safe command 0 N' not in output:
                found.append(f'trial {trial}, {seed}: no safe-command log line:\n{output}')
            if 'not acknowledged' in output:  # the plant is there: it must acknowledge
                found.append(f'trial {trial}, {seed}: the safe command was not acknowledged')
            failures += found
    record_property('trials', (f'safe stop, {sig.name}', TRIALS, len(failures)))
    assert not failures, '\n'.join(failures)


@pytest.mark.slow
def test_a_signalled_controller_with_the_brake_brakes_to_rest_then_sends_zero(ros_context):
    with NodeRig(ros_context) as rig:
        plant = _crane_on_the_wall_clock(rig, ros_context, command_timeout=0.0)
        controller = _controller_mid_move(rig, plant, '-p', 'safety.safe_command:=brake',
                                          '-p', 'safety.brake_deceleration:=2.0')
        rig.spin_until(lambda: abs(plant.simulator.state[1]) > 0.5, timeout=20.0,
                       what='the trolley to move at more than 0.5 m/s')
        braking_from = plant.simulator.state[1]
        controller.send_signal(signal.SIGINT)
        rig.spin_until(lambda: plant.command == 0.0 or controller.poll() is not None,
                       timeout=20.0, what='the final zero command')
        velocity_at_zero = plant.simulator.state[1]
        rig.spin_until(lambda: controller.poll() is not None, timeout=20.0,
                       what='the controller to exit')
        rig.spin_steps(plant, 5)
        status, output = finish(controller)
    assert not problems('controller', status, output)
    assert 'braking to rest' in output
    # It braked on the measured velocity until the last step (|v| <= a h), then sent zero;
    # the margin is the velocity one late sample and the disturbance add.
    assert abs(velocity_at_zero) <= 2.0 / RATE + 0.05 < abs(braking_from), output
    assert plant.command == 0.0


@pytest.mark.slow
@pytest.mark.parametrize('command_timeout', [0.0, 0.5], ids=['hold', 'watchdog'])
def test_a_killed_controller_leaves_the_force_to_the_drive_watchdog(
        ros_context, command_timeout):
    with NodeRig(ros_context) as rig:
        plant = _crane_on_the_wall_clock(rig, ros_context, command_timeout=command_timeout)
        controller = _controller_mid_move(rig, plant)
        controller.kill()
        controller.wait()
        held = plant.command
        assert abs(held) > 1000.0
        if command_timeout == 0.0:  # ros2_control's behaviour: the last command stays
            rig.spin_steps(plant, int(RATE))  # a second of the plant's steps, no command
            assert plant.command == held and not plant.watchdog_tripped
        else:
            rig.spin_until(lambda: plant.watchdog_tripped, timeout=20.0, what='the watchdog')
            assert plant.command == 0.0
            rig.spin_steps(plant, 2)
            assert plant.simulator.applied_force == 0.0


# -- clean exit -------------------------------------------------------------------------------

def _clock_listener(rig, context):
    """Add a node that keeps the latest /clock stamp [s] in ``latest[0]``; return the list."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    listener = rig.add(Node('clock_listener', context=context))
    latest = [-1.0]

    def tick(message) -> None:
        latest[0] = message.clock.sec + 1e-9 * message.clock.nanosec
    listener.create_subscription(Clock, '/clock', tick, 10)
    return latest


def _launch_like(record: Path, duration: float, lockstep: bool) -> dict:
    """
    Start plant, reference, controller, recorder in one new process group, as ros2 launch.

    As crane_sim.launch.py runs them: in lockstep (its default), or on free-running simulated
    time.
    """
    common = ['--params-file', PAPER_YAML, '-p', 'use_sim_time:=true',
              '-p', f'simulation.duration:={duration}']
    plant = ['-p', 'lockstep:=true', '-p', 'min_subscribers:=2'] if lockstep else []
    controller = ['-p', 'reference_sync:=true'] if lockstep else []
    commands = {
        'plant': [executable('plant'), '--ros-args', *common, *plant],
        'reference': [executable('reference'), '--ros-args', *common],
        'controller': [executable('controller'), '--ros-args', *common, *controller],
        'recorder': [executable('recorder'), '--ros-args', '-p', 'use_sim_time:=true',
                     '-p', f'output:={record}'],
    }
    processes = {}
    try:
        for name, command in commands.items():
            group = processes['plant'].pid if processes else 0  # 0: a new group, the plant's
            processes[name] = start(command, process_group=group)
    except BaseException:
        for process in processes.values():  # none may outlive the test
            process.kill()
            process.wait()
        raise
    return processes


def _handlers_installed(process: subprocess.Popen) -> bool:
    """
    Tell whether the package's stop handlers are installed in ``process`` (or it has ended).

    Python itself catches SIGINT only; the package's entry point (nodes/entry.py) catches
    SIGTERM too, first thing: so the SIGTERM bit of the kernel's SigCgt mask marks the moment
    the package's own start-up begins.
    """
    try:
        status = Path(f'/proc/{process.pid}/status').read_text()
    except OSError:
        return True
    caught = int(next(line for line in status.splitlines()
                      if line.startswith('SigCgt:')).split()[1], 16)
    return bool(caught & (1 << (signal.SIGTERM - 1))) or process.poll() is not None


def _signal_group(processes: dict, sig) -> None:
    try:
        os.killpg(processes['plant'].pid, sig)
    except ProcessLookupError:  # every process has exited already
        pass


def _valid_mcap(path: Path) -> str:
    """'' if ``path`` is a complete MCAP whose messages all decode, else the problem."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    try:
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            if reader.get_summary() is None:
                return f'{path}: no summary'
            for _ in reader.iter_decoded_messages():
                pass
    except Exception as error:
        return f'{path}: {type(error).__name__}: {error}'
    return ''


PATTERNS = ('SIGINT', 'SIGINT twice', 'SIGTERM', 'during start-up', 'during the last step')


@pytest.mark.slow
@pytest.mark.trials
@pytest.mark.parametrize('pattern', PATTERNS)
def test_every_process_exits_cleanly_whatever_the_signal(ros_context, tmp_path,
                                                         record_property, pattern):
    failures = []
    last_step = pattern == 'during the last step'
    duration = 4.0 if last_step else 10000.0  # free-running sim time: a step is 10 ms
    for trial in range(TRIALS):
        draw, seed = trial_random(pattern, trial)
        record = tmp_path / f'trial{trial}' / 'run.mcap'
        stalled = ''
        with NodeRig(ros_context) as rig:
            latest = _clock_listener(rig, ros_context)
            processes = _launch_like(record, duration, lockstep=not last_step)
            try:
                if pattern == 'during start-up':
                    # from the first line of the package's code on (imports, rclpy, the
                    # nodes, discovery); the interpreter's own start-up before it is Python's
                    rig.spin_until(lambda: all(map(_handlers_installed, processes.values())),
                                   timeout=30.0, what='the processes to start')
                    time.sleep(draw.uniform(0.0, 1.0))  # a random moment
                else:
                    start = duration - 1.0 / RATE if last_step else draw.uniform(0.1, 1.0)
                    try:
                        rig.spin_until(lambda: latest[0] >= start, timeout=60.0,
                                       what=f'the simulation to reach {start:g} s')
                    except AssertionError as error:  # stopped all the same, its logs shown
                        stalled = f'{error} (it is at {latest[0]:g} s)'
                    time.sleep(draw.uniform(0.0, 0.02 if last_step else 0.1))
                sig = signal.SIGTERM if pattern == 'SIGTERM' else signal.SIGINT
                _signal_group(processes, sig)
                if pattern == 'SIGINT twice':
                    time.sleep(draw.uniform(0.0, 0.5))
                    _signal_group(processes, signal.SIGINT)
            finally:
                results = {name: finish(process) for name, process in processes.items()}
        if stalled:
            logs = '\n'.join(f'--- {name}:\n{output[-3000:]}'
                             for name, (_, output) in results.items())
            failures.append(f'trial {trial}, {seed}: {stalled}\n{logs}')
        for name, (status, output) in results.items():
            failures += [f'trial {trial}, {seed}: {problem}'
                         for problem in problems(name, status, output)]
        if record.exists():
            problem = _valid_mcap(record)
            if problem:
                failures.append(f'trial {trial}, {seed}: {problem}')
        elif pattern != 'during start-up':
            failures.append(f'trial {trial}, {seed}: no recording at {record}')
    record_property('trials', (f'clean exit, {pattern}', TRIALS, len(failures)))
    assert not failures, '\n'.join(failures)


# -- a teardown that hangs ------------------------------------------------------------------

class _Node:
    def __init__(self, name: str, log: list, release=None, failure=None) -> None:
        self.name, self.log, self.release, self.failure = name, log, release, failure

    def destroy_node(self) -> None:
        if self.release is not None:
            self.release.wait()
        if self.failure is not None:
            raise self.failure
        self.log.append(self.name)


def test_destroy_within_destroys_in_order_raises_here_and_gives_up_on_a_hang():
    import threading

    from crane_adaptive.nodes.runtime import destroy_within

    log: list = []
    assert destroy_within([_Node('a', log), _Node('b', log)], 5.0) and log == ['a', 'b']
    with pytest.raises(RuntimeError, match='rcl'):
        destroy_within([_Node('c', log, failure=RuntimeError('rcl said no'))], 5.0)
    release = threading.Event()
    guard = threading.Timer(30.0, release.set)  # only if it never gives up: then it fails
    guard.start()
    try:
        assert not destroy_within([_Node('stuck', log, release=release), _Node('d', log)], 0.3)
        assert not release.is_set() and 'd' not in log and 'stuck' not in log
    finally:
        guard.cancel()
        release.set()


HANGING_NODE = """
import ctypes, sys, threading
from crane_adaptive.nodes.signals import install_stop_signals
signals = install_stop_signals()
from rclpy.node import Node
from crane_adaptive.nodes.runtime import run_nodes

class HangingNode(Node):
    def __init__(self):
        super().__init__('hanging_teardown')
        print('ready', flush=True)

    def destroy_node(self):
        HANG

sys.exit(run_nodes([HangingNode], signals=signals))
"""
HANGS = {
    # as rclpy waiting for ever on an entity in use, the GIL released
    'waiting': 'threading.Event().wait()',
    # as rclpy blocked for ever in C++ holding the GIL: no Python thread runs again
    'holding the GIL': 'ctypes.PyDLL(None).pause()',
}


@pytest.mark.parametrize('hang', HANGS)
def test_a_process_whose_teardown_hangs_still_ends_cleanly_on_sigint(hang):
    """run_nodes gives up on a node destruction that hangs: the process still ends with 0."""
    import sys

    from crane_adaptive.nodes.runtime import DESTROY_LIMIT, TEARDOWN_LIMIT

    process = start([sys.executable, '-c', HANGING_NODE.replace('HANG', HANGS[hang])])
    assert process.stdout.readline().strip() == 'ready'
    process.send_signal(signal.SIGINT)
    # the destruction never returns: only the limits can end the process (the timeout only
    # stops the test on a hang)
    status, output = finish(process, timeout=TEARDOWN_LIMIT + 30.0)
    assert not problems('hanging', status, output)
    gave_up = f'within {DESTROY_LIMIT:g} s; ending the process without waiting'
    if hang == 'waiting':  # destroy_within gives up, says so and ends the process
        assert gave_up in output
    else:  # no Python thread runs again: only the native timer of end_process_after ends it
        assert gave_up not in output


def test_end_process_after_ends_a_process_stuck_holding_the_gil_with_its_status():
    import sys

    script = (
        'import ctypes, sys, time\n'
        'from crane_adaptive.nodes.runtime import end_process_after\n'
        'disarm = end_process_after(0.3, 7)\n'
        'if sys.argv[1] == "disarm":\n'
        '    disarm()\n'
        '    time.sleep(0.6)\n'
        '    sys.exit(0)\n'
        'ctypes.PyDLL(None).pause()\n')
    # hang: only the timer ends it, with its status 7; disarm: it outlives the 0.3 s and ends
    # with its own 0 (the timeout only stops the test on a hang)
    for mode, expected in (('hang', 7), ('disarm', 0)):
        completed = subprocess.run([sys.executable, '-c', script, mode], timeout=30.0)
        assert completed.returncode == expected, mode


FINALIZATION_HANGS = """
import atexit, ctypes, sys, types
module = types.ModuleType('hangs_at_exit')

def main(signals):
    # as rclpy's objects destroyed by Python's finalization, blocking in C++ with the GIL
    atexit.register(ctypes.PyDLL(None).pause)
    print('returning', flush=True)
    return 3

module.main = main
sys.modules['hangs_at_exit'] = module
from crane_adaptive.nodes.entry import _run
sys.exit(_run('hangs_at_exit'))
"""


def test_an_executable_whose_finalization_hangs_still_ends_with_its_status():
    """The entry point's timer ends a process whose finalization hangs, with main's status."""
    import sys

    from crane_adaptive.nodes.entry import FINALIZATION_LIMIT

    process = start([sys.executable, '-c', FINALIZATION_HANGS])
    assert process.stdout.readline().strip() == 'returning'
    # the exit handler never returns: only the timer ends the process, with main's status (the
    # timeout only stops the test on a hang)
    status, output = finish(process, timeout=FINALIZATION_LIMIT + 30.0)
    assert status == 3, output
