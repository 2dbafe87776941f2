#!/usr/bin/env python3
"""
Benchmark the controller on the wall clock, in its own process, closed with the plant's timer.

Layout (the deployment the package is made for: the controller is its own process, next to a
driver that publishes joint states on a timer and holds the last command):

- process 1, the crane side: the ``plant`` (wall clock: a timer at ``simulation.rate``
  publishing joint_states, the last command held) and the ``reference`` (a timer at the same
  rate) on one EventsExecutor;
- process 2: the ``controller`` alone, on its own EventsExecutor, ``simulation.rate`` as its
  nominal period;
- this process only starts them (network: localhost, domain ``--domain``), waits, stops them
  (terminate, then kill) and analyses what they recorded. It does not import rclpy.

The timing is taken inside the nodes' own callbacks (subclasses that note a clock reading and
call the node's method; no node code is changed, no extra subscriber competes for the 2 CPUs):
the plant notes every timer tick and every command at receipt, the controller every joint state
at receipt and every command it publishes, with the stamp and the force of the joint state it
answers. A command received is matched to the one sent by its force (the same double), which
gives the latency joint-state stamp -> command receipt at the plant without any extra field.

Measured over ``--seconds`` starting ``--warmup`` seconds after the plant's first command:

- the achieved command rate at the plant and the fraction of joint states answered;
- the intervals between consecutive commands at receipt (time.monotonic_ns): |interval - T|
  p50 / p99 / max and the interval's p99, T = 1 / rate;
- the plant's own tick rate and |interval - T| p99 (its timer jitter, to separate from the
  controller's response);
- the latency stamp -> command receipt (p50 / p99), split (p50) into stamp -> the
  controller's callback (transport and queueing), the callback up to the command's publish, and
  command publish -> receipt at the plant;
- the CPU used by each worker and by the whole machine over the window (cores; read from
  /proc every 0.1 s by this process), hence what the other processes on the machine took.

``--openblas-threads`` runs the workers with OPENBLAS_NUM_THREADS set (``inherit``: as the
environment has it, the default): on the wall clock every sample period differs, and the
controller's reference model then takes a matrix exponential (scipy, LAPACK) per sample, which
OpenBLAS spreads over its thread pool. Several values are interleaved like the rates.

Runs are interleaved: repetition after repetition, each over all the rates (rotated) and
variants. Medians and [min, max] over the repetitions are reported.

Usage: ``python benchmarks/bench_wall_clock.py [--rates HZ ...] [--seconds S] [--repeat N]
[--no-reference] [--openblas-threads inherit|N ...] [--json PATH]``
"""

import argparse
from array import array
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from crane_adaptive.core.units import NANOSECONDS  # noqa: E402
from crane_adaptive.nodes.runtime import apply_network_defaults, EXECUTORS  # noqa: E402
import numpy as np  # noqa: E402

INHERIT = 'inherit'
DEFAULT_DOMAIN = 61  # not the package's 42: a bringup running on this machine is not heard
CONNECT_TIMEOUT = 30.0  # s for a worker to start and the loop to close
TAIL = 0.3  # s the plant runs past the window
SILENCE = 1.0  # s without joint states after which the controller worker stops
LATENCY_LOOKBACK = 64  # sent commands searched back for the one received
TICKS_PER_SECOND = os.sysconf('SC_CLK_TCK')
CPU_SAMPLE_PERIOD = 0.1  # s between two readings of the workers' CPU time


# -- workers (child processes) -------------------------------------------------------------
def process_cpu_seconds(pid: int) -> float:
    """Return the CPU seconds (user + system) process ``pid`` has used (/proc/PID/stat)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_SECOND


def machine_busy_seconds() -> float:
    """Return the CPU seconds all cores have spent busy since boot (/proc/stat)."""
    with open('/proc/stat', encoding='ascii') as stream:
        fields = [int(value) for value in stream.readline().split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return (sum(fields[:8]) - idle) / TICKS_PER_SECOND


def overrides(options) -> list:
    """Return the parameters of every node: wall clock, ``rate`` for the loop and reference."""
    from rclpy.parameter import Parameter
    rate = float(options.rate)
    return [Parameter('use_sim_time', value=False), Parameter('simulation.rate', value=rate),
            Parameter('rate', value=rate),
            Parameter('simulation.duration',
                      value=CONNECT_TIMEOUT + options.warmup + options.seconds + 60.0)]


def spin_for(executor, context, seconds: float) -> None:
    """Spin ``executor`` for ``seconds`` of wall time (or until shutdown)."""
    from crane_adaptive.nodes.runtime import spin_until_shutdown
    if seconds > 0.0:
        spin_until_shutdown(executor, context, timeout=seconds)


def plant_worker(options) -> int:
    """Run the plant (and the reference) on the wall clock; save the timings to options.data."""
    apply_network_defaults()
    import rclpy

    from crane_adaptive.nodes.plant import PlantNode
    from crane_adaptive.nodes.reference import ReferenceNode
    from crane_adaptive.nodes.runtime import make_executor, quiet_garbage_collector

    class TimedPlant(PlantNode):
        """The plant, noting its timer ticks and the commands it receives."""

        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            self.tick_times = array('q')  # monotonic ns at each timer tick
            self.command_times = array('q')  # monotonic ns at each valid command's receipt
            self.command_wall = array('q')  # the same on the system clock (the stamps' clock)
            self.command_values = array('d')
            self.tick_hook = self.note_tick
            self.command_hook = self.note_command

        def note_tick(self) -> None:
            self.tick_times.append(time.monotonic_ns())

        def note_command(self, force: float) -> None:
            self.command_times.append(time.monotonic_ns())
            self.command_wall.append(time.time_ns())
            self.command_values.append(force)

    rclpy.init()
    context = rclpy.get_default_context()
    nodes = []
    try:
        executor = make_executor(options.executor, context)
        plant = TimedPlant(parameter_overrides=overrides(options))
        nodes.append(plant)
        if not options.no_reference:
            nodes.append(ReferenceNode(parameter_overrides=overrides(options)))
        for node in nodes:
            executor.add_node(node)
        quiet_garbage_collector()
        deadline = time.monotonic() + CONNECT_TIMEOUT
        while not plant.command_times:
            if time.monotonic() > deadline or not context.ok():
                print('plant worker: no command from the controller', file=sys.stderr)
                return 3
            spin_for(executor, context, 0.05)
        start = plant.command_times[0] + int(options.warmup * NANOSECONDS)
        end = start + int(options.seconds * NANOSECONDS)
        spin_for(executor, context, (start - time.monotonic_ns()) / NANOSECONDS)
        wall_offset = time.time_ns() - time.monotonic_ns()  # stamps = monotonic + offset
        spin_for(executor, context, (end - time.monotonic_ns()) / NANOSECONDS + TAIL)
        np.savez(options.data, window=np.array([start, end]), wall_offset=wall_offset,
                 ticks=np.array(plant.tick_times),
                 command_times=np.array(plant.command_times),
                 command_wall=np.array(plant.command_wall),
                 command_values=np.array(plant.command_values),
                 counts=np.array([plant.steps_published, plant.commands_received,
                                  plant.commands_ignored,
                                  nodes[1].published if len(nodes) > 1 else 0]))
        return 0
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def controller_worker(options) -> int:
    """Run the controller on the wall clock until the plant stops; save its timings."""
    apply_network_defaults()
    import rclpy

    from crane_adaptive.nodes.controller import ControllerNode
    from crane_adaptive.nodes.runtime import make_executor, quiet_garbage_collector

    class TimedController(ControllerNode):
        """The controller, noting the joint states it receives and the commands it sends."""

        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            self.received_times = array('q')  # monotonic ns at each joint state's receipt
            self.received_wall = 0
            self.answered_stamps = array('q')  # per command: the joint state's stamp
            self.answered_wall = array('q')  # per command: that joint state's receipt
            self.sent_wall = array('q')  # per command: just before it is published
            self.sent_values = array('d')
            self.joint_state_hook = self.note_joint_state
            self.output_hook = self.note_command

        def note_joint_state(self) -> None:
            self.received_times.append(time.monotonic_ns())
            self.received_wall = time.time_ns()

        def note_command(self, output) -> None:
            self.sent_wall.append(time.time_ns())
            self.answered_wall.append(self.received_wall)
            self.answered_stamps.append(self.loop.last_stamp or 0)
            self.sent_values.append(output.force)

    rclpy.init()
    context = rclpy.get_default_context()
    controller = None
    try:
        executor = make_executor(options.executor, context)
        controller = TimedController(parameter_overrides=overrides(options))
        executor.add_node(controller)
        quiet_garbage_collector()
        deadline = time.monotonic() + 2 * CONNECT_TIMEOUT + options.warmup + options.seconds
        slices = array('q')  # monotonic ns at each return from a spin slice
        seen, last_change = 0, time.monotonic()
        while context.ok() and time.monotonic() < deadline:
            spin_for(executor, context, 0.2)
            slices.append(time.monotonic_ns())
            if len(controller.received_times) != seen:
                seen, last_change = len(controller.received_times), time.monotonic()
            elif seen and time.monotonic() - last_change > SILENCE:
                break
        np.savez(options.data, received_times=np.array(controller.received_times),
                 answered_stamps=np.array(controller.answered_stamps),
                 answered_wall=np.array(controller.answered_wall),
                 sent_wall=np.array(controller.sent_wall),
                 sent_values=np.array(controller.sent_values),
                 slices=np.array(slices),
                 counts=np.array([controller.supervisor.samples, len(controller.received_times)]))
        return 0
    finally:
        if controller is not None:
            controller.destroy_node()
        rclpy.try_shutdown()


# -- analysis ------------------------------------------------------------------------------
def interval_statistics(times: np.ndarray, window: np.ndarray, period_ns: float) -> dict:
    """Rate and period jitter of the events at ``times`` (ns) inside ``window``."""
    start, end = window
    inside = times[(times >= start) & (times < end)]
    intervals = np.diff(inside).astype(float)
    if len(intervals) == 0:
        return {'hz': 0.0, 'jitter_p50_us': None, 'jitter_p99_us': None,
                'jitter_max_us': None, 'interval_p99_us': None, 'interval_max_us': None,
                'count': int(len(inside))}
    deviation = np.abs(intervals - period_ns) / 1e3
    return {'hz': len(inside) / ((end - start) / NANOSECONDS),
            'jitter_p50_us': float(np.percentile(deviation, 50)),
            'jitter_p99_us': float(np.percentile(deviation, 99)),
            'jitter_max_us': float(deviation.max()),
            'interval_p99_us': float(np.percentile(intervals, 99)) / 1e3,
            'interval_max_us': float(intervals.max()) / 1e3,
            'count': int(len(inside))}


def match_commands(received_wall, received_values, sent_wall, sent_values) -> tuple:
    """
    Pair each received command with the sent one: the latest sent before, with the same force.

    Returns (received indices, sent indices) of the pairs found.
    """
    candidate = np.searchsorted(sent_wall, received_wall, side='right') - 1
    found = np.full(len(received_wall), -1)
    for back in range(LATENCY_LOOKBACK):
        index = candidate - back
        open_ = (found < 0) & (index >= 0)
        hit = open_.copy()
        hit[open_] = sent_values[index[open_]] == received_values[open_]
        found[hit] = index[hit]
    pairs = np.flatnonzero(found >= 0)
    return pairs, found[pairs]


def analyse(plant: dict, controller: dict, samples: np.ndarray, rate: float) -> dict:
    """
    Return the figures of one run from the two workers' recordings.

    ``samples``: rows (monotonic ns, plant CPU s, controller CPU s, machine busy CPU s).
    """
    window = plant['window']
    seconds = (window[1] - window[0]) / NANOSECONDS
    period = NANOSECONDS / rate
    commands = interval_statistics(plant['command_times'], window, period)
    ticks = interval_statistics(plant['ticks'], window, period)
    callbacks = interval_statistics(controller['received_times'], window, period)
    received, sent = match_commands(plant['command_wall'], plant['command_values'],
                                    controller['sent_wall'], controller['sent_values'])
    # The joint states answered: the stamps (plant's system clock) of the commands received.
    answered = np.unique(controller['answered_stamps'][sent])
    wall_window = window + int(plant['wall_offset'])
    answered = np.count_nonzero((answered >= wall_window[0]) & (answered < wall_window[1]))
    # The latency of the commands received in the window.
    inside = (plant['command_times'][received] >= window[0]) \
        & (plant['command_times'][received] < window[1])
    received, sent = received[inside], sent[inside]
    stamps = controller['answered_stamps'][sent]
    total = (plant['command_wall'][received] - stamps) / 1e3
    up = (controller['answered_wall'][sent] - stamps) / 1e3
    callback = (controller['sent_wall'][sent] - controller['answered_wall'][sent]) / 1e3
    down = (plant['command_wall'][received] - controller['sent_wall'][sent]) / 1e3
    cpu = [float(np.diff(np.interp(window, samples[:, 0], samples[:, column]))[0])
           / seconds for column in (1, 2, 3)]  # plant, controller, machine: cores
    spins = controller['slices']
    spins = spins[(spins >= window[0]) & (spins < window[1])]

    def percentile(values, q):
        return float(np.percentile(values, q)) if len(values) else None

    return {
        'requested_hz': rate,
        'achieved_hz': commands['hz'],
        'answered_fraction': answered / ticks['count'] if ticks['count'] else 0.0,
        'jitter_p50_us': commands['jitter_p50_us'],
        'jitter_p99_us': commands['jitter_p99_us'],
        'jitter_max_us': commands['jitter_max_us'],
        'interval_p99_us': commands['interval_p99_us'],
        'interval_max_us': commands['interval_max_us'],
        'plant_hz': ticks['hz'],
        'plant_jitter_p50_us': ticks['jitter_p50_us'],
        'plant_jitter_p99_us': ticks['jitter_p99_us'],
        'plant_jitter_max_us': ticks['jitter_max_us'],
        'plant_interval_p99_us': ticks['interval_p99_us'],
        'controller_callback_hz': callbacks['hz'],
        'controller_callback_jitter_p99_us': callbacks['jitter_p99_us'],
        'latency_p50_us': percentile(total, 50),
        'latency_p99_us': percentile(total, 99),
        'latency_max_us': float(total.max()) if len(total) else None,
        'latency_matched_fraction': len(total) / commands['count'] if commands['count']
        else 0.0,
        'stamp_to_callback_p50_us': percentile(up, 50),
        'controller_callback_p50_us': percentile(callback, 50),
        'controller_callback_p99_us': percentile(callback, 99),
        'command_transport_p50_us': percentile(down, 50),
        'plant_process_cpu': cpu[0],
        'controller_process_cpu': cpu[1],
        'machine_busy_cores': cpu[2],
        'other_processes_cores': cpu[2] - cpu[0] - cpu[1],
        # 0.2 s expected: rclpy's spin_until_future_complete(timeout) returns late when busy
        'controller_spin_slices_in_window': int(len(spins)),
        'commands_ignored': int(plant['counts'][2]),
        # over the whole run: joint states taken by the controller without a command
        'controller_unanswered': int(controller['counts'][1] - controller['counts'][0]),
    }


# -- the benchmark -------------------------------------------------------------------------
def stop(processes) -> None:
    """Terminate the workers still running; kill those that do not stop within 3 s."""
    for process in processes:
        if process.poll() is None:
            process.terminate()
    for process in processes:
        try:
            process.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run_once(rate: float, blas_threads: str, options, folder: Path) -> dict:
    """Start the controller and the crane-side process at ``rate``; return the run's figures."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=str(options.domain))
    if blas_threads != INHERIT:
        env['OPENBLAS_NUM_THREADS'] = blas_threads
    common = ['--rate', repr(rate), '--seconds', repr(options.seconds),
              '--warmup', repr(options.warmup), '--executor', options.executor]
    if options.no_reference:
        common.append('--no-reference')
    roles = ('controller', 'plant')
    data = {role: folder / f'{role}.npz' for role in roles}
    logs = {role: folder / f'{role}.log' for role in roles}
    processes = []
    load = os.getloadavg()
    try:
        for role in roles:
            with open(logs[role], 'w', encoding='utf-8') as log:
                processes.append(subprocess.Popen(
                    [sys.executable, __file__, '--role', role, '--data', str(data[role])]
                    + common, env=env, stdout=log, stderr=subprocess.STDOUT))
        deadline = time.monotonic() + 2 * CONNECT_TIMEOUT + options.warmup + options.seconds
        samples = []  # the CPU use, sampled from outside the workers
        while all(process.poll() is None for process in processes) \
                and time.monotonic() < deadline:
            now = time.monotonic_ns()
            try:
                samples.append((now, process_cpu_seconds(processes[1].pid),
                                process_cpu_seconds(processes[0].pid), machine_busy_seconds()))
            except (OSError, ValueError):  # a worker has just exited
                break
            time.sleep(CPU_SAMPLE_PERIOD)
        for role, process in zip(roles, processes):
            status = process.wait(timeout=max(0.0, deadline - time.monotonic()))
            if status != 0:
                raise RuntimeError(f'the {role} worker failed ({status}):\n'
                                   + logs[role].read_text(encoding='utf-8')[-2000:])
    finally:
        stop(processes)
    with np.load(data['plant']) as plant, np.load(data['controller']) as controller:
        result = analyse(dict(plant), dict(controller), np.array(samples), rate)
    result['load_average'] = list(load)
    result['openblas_threads'] = env.get('OPENBLAS_NUM_THREADS', 'unset')
    return result


def summarize(runs: list) -> dict:
    """Median and [min, max] of every figure of a rate's repetitions."""
    summary = {'requested_hz': runs[0]['requested_hz'], 'repetitions': len(runs),
               'openblas_threads': runs[0]['openblas_threads']}
    for name in runs[0]:
        if name in ('requested_hz', 'load_average', 'openblas_threads'):
            continue
        values = [run[name] for run in runs if run[name] is not None]
        summary[name] = statistics.median(values) if values else None
        summary[name + '_range'] = [min(values), max(values)] if values else None
    summary['load_average'] = [run['load_average'][0] for run in runs]
    summary['runs'] = runs
    return summary


ROWS = [  # (label, key, format)
    ('commands/s at the plant', 'achieved_hz', '.1f'),
    ('joint states answered', 'answered_fraction', '.4f'),
    ('|dT - T| p50 [us]', 'jitter_p50_us', '.0f'),
    ('|dT - T| p99 [us]', 'jitter_p99_us', '.0f'),
    ('|dT - T| max [us]', 'jitter_max_us', '.0f'),
    ('dT p99 [us]', 'interval_p99_us', '.0f'),
    ('plant ticks/s', 'plant_hz', '.1f'),
    ('plant |dT - T| p99 [us]', 'plant_jitter_p99_us', '.0f'),
    ('ctl callback |dT - T| p99 [us]', 'controller_callback_jitter_p99_us', '.0f'),
    ('latency p50 [us]', 'latency_p50_us', '.0f'),
    ('latency p99 [us]', 'latency_p99_us', '.0f'),
    ('  to callback/callback/back', None, None),
    ('latency matched', 'latency_matched_fraction', '.3f'),
    ('CPU crane-side process', 'plant_process_cpu', '.2f'),
    ('CPU controller process', 'controller_process_cpu', '.2f'),
    ('machine busy [cores of 2]', 'machine_busy_cores', '.2f'),
    ('  of it other processes', 'other_processes_cores', '.2f'),
]


def cell(summary: dict, key: str, spec: str) -> str:
    """``median [min, max]`` of one figure."""
    value, span = summary[key], summary[key + '_range']
    if value is None:
        return '-'
    if span[0] == span[1]:
        return format(value, spec)
    return f'{value:{spec}} [{span[0]:{spec}}, {span[1]:{spec}}]'


def print_table(summaries: list) -> None:
    """Print one column per rate, one row per figure."""
    width = 26
    rates = ''.join(f'{summary["requested_hz"]:>{width}g}' for summary in summaries)
    print(f'{"requested rate [Hz]":30}{rates}')
    for label, key, spec in ROWS:
        if key is None:
            cells = [f'{s["stamp_to_callback_p50_us"]:.0f} / '
                     f'{s["controller_callback_p50_us"]:.0f} / '
                     f'{s["command_transport_p50_us"]:.0f}'
                     if s['stamp_to_callback_p50_us'] is not None else '-' for s in summaries]
        else:
            cells = [cell(s, key, spec) for s in summaries]
        print(f'{label:30}' + ''.join(f'{text:>{width}}' for text in cells))
    print(f'{"load average (1 min) per run":30}' + ''.join(
        f'{", ".join(f"{v:.1f}" for v in s["load_average"]):>{width}}' for s in summaries))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 500.0, 1000.0],
                        help='requested rates [Hz] (simulation.rate of every node)')
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='measured seconds per run')
    parser.add_argument('--warmup', type=float, default=1.0,
                        help='seconds after the first command before the measurement')
    parser.add_argument('--repeat', type=int, default=3, help='repetitions (interleaved)')
    parser.add_argument('--no-reference', action='store_true',
                        help='no reference node: the controller holds the first position')
    parser.add_argument('--openblas-threads', nargs='+', default=[INHERIT],
                        help='OPENBLAS_NUM_THREADS of the workers, or inherit (default); '
                        'several values are interleaved')
    parser.add_argument('--executor', choices=EXECUTORS, default='events')
    parser.add_argument('--domain', type=int, default=DEFAULT_DOMAIN, help='ROS_DOMAIN_ID')
    parser.add_argument('--json', type=Path, default=None, help='also write the results here')
    parser.add_argument('--role', choices=('plant', 'controller'), help=argparse.SUPPRESS)
    parser.add_argument('--rate', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--data', type=Path, help=argparse.SUPPRESS)
    return parser


def main() -> int:
    options = build_parser().parse_args()
    if options.role == 'plant':
        return plant_worker(options)
    if options.role == 'controller':
        return controller_worker(options)
    from crane_adaptive.core import compiled_modules
    started = time.monotonic()
    load_before = os.getloadavg()
    cases = [(rate, threads) for rate in options.rates for threads in options.openblas_threads]
    results: dict = {case: [] for case in cases}
    with tempfile.TemporaryDirectory(prefix='crane-wall-') as folder:
        for repetition in range(options.repeat):
            shift = repetition % len(cases)
            for rate, threads in cases[shift:] + cases[:shift]:
                run = run_once(rate, threads, options, Path(folder))
                results[rate, threads].append(run)
                print(f'run {repetition + 1}/{options.repeat} at {rate:g} Hz, '
                      f'OPENBLAS_NUM_THREADS {run["openblas_threads"]}: '
                      f'{run["achieved_hz"]:.1f} commands/s, |dT - T| p99 '
                      f'{run["jitter_p99_us"]:.0f} us, load {run["load_average"][0]:.2f}',
                      file=sys.stderr)
    summaries = [summarize(results[case]) for case in cases]
    load_after = os.getloadavg()
    elapsed = time.monotonic() - started
    print(f'wall clock, controller in its own process, plant'
          f'{"" if options.no_reference else " + reference"} in another; executor '
          f'{options.executor}; compiled core modules: {compiled_modules() or "none"}; '
          f'{options.seconds:g} s x {options.repeat} per rate (interleaved); median [min, max]')
    for threads in options.openblas_threads:
        chosen = [summary for summary, case in zip(summaries, cases) if case[1] == threads]
        print(f'\nOPENBLAS_NUM_THREADS: {chosen[0]["openblas_threads"]}')
        print_table(chosen)
    print(f'load average (1, 5, 15 min): before {", ".join(f"{v:.2f}" for v in load_before)};'
          f' after {", ".join(f"{v:.2f}" for v in load_after)}; {os.cpu_count()} CPUs; '
          f'{elapsed:.0f} s in all')
    if options.json is not None:
        options.json.write_text(json.dumps({
            'layout': 'plant' + ('' if options.no_reference else '+reference')
                      + ' | controller (two processes)',
            'executor': options.executor, 'seconds': options.seconds,
            'warmup': options.warmup, 'repeat': options.repeat,
            'compiled_modules': list(compiled_modules()), 'cpus': os.cpu_count(),
            'load_average_before': list(load_before), 'load_average_after': list(load_after),
            'elapsed_s': elapsed, 'rates': summaries}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
