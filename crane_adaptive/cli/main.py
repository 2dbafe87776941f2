"""
``crane-adaptive``: command-line entry point.

``crane-adaptive simulate`` runs the closed loop of the paper's Section 4 and writes
``run.mcap``, ``summary.json`` and the figures into a new folder under ``runs/`` (or ``--out``).
``crane-adaptive evaluate``, ``tune`` and ``payload-report`` work on a family of cranes
(:mod:`.study`). ``crane-adaptive animate RUN.mcap`` writes a GIF of the crane moving.
``crane-adaptive design`` writes a crane's params file from its data sheet (:mod:`.design`).
"""

import argparse
from datetime import datetime
import json
from pathlib import Path
import sys
import time

from .arguments import (
    add_configuration, configuration, input_file, output_file, Parser, positive_float)
from .design import add_design_command, run_design
from .progress import Progress
from .study import add_commands, COMMANDS
from ..core.config import ConfigError, CraneConfig
from ..core.controllers import ADAPTIVE_KINDS, CONTROLLER_KINDS
from ..core.metrics import summarize
from ..core.plant import SimulationDiverged
from ..core.scenarios import SCENARIOS
from ..core.scene import ANIMATION_FPS, ANIMATION_SPEED
from ..core.simulator import simulate


def _new_run_folder(root: Path) -> Path:
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    candidate = root / f'simulate-{stamp}'
    suffix = 1
    while candidate.exists():
        suffix += 1
        candidate = root / f'simulate-{stamp}-{suffix}'
    return candidate


def with_assignments(config: CraneConfig, assignments: dict) -> CraneConfig:
    """Return ``config`` with the --set assignments (dotted names), validated."""
    if not assignments:
        return config
    return CraneConfig.from_parameters({**config.to_parameters(), **assignments})


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog='crane-adaptive',
        description='Adaptive disturbance-rejection control of a 2D crane (DREM with IV).')
    commands = parser.add_subparsers(dest='command', required=True)
    run = commands.add_parser(
        'simulate', help='run the closed loop and write run.mcap, summary.json and figures',
        description="Run the closed-loop simulation (the paper's Section 4 by default).")
    run.add_argument('--duration', type=positive_float, default=None,
                     help='simulated time in s (default: simulation.duration, 200 s)')
    run.add_argument('--rate', type=positive_float, default=None,
                     help='control rate in Hz (default: simulation.rate, 100 Hz)')
    add_configuration(run, base='the paper scenario, config/paper.yaml',
                      assignments='set a parameter, after the --config files and --scenario')
    run.add_argument('--out', type=Path, default=None,
                     help='output folder (default: a new folder under ./runs/)')
    run.add_argument('--no-record', action='store_true',
                     help='skip run.mcap and the figures (sweeps, benchmarks)')
    run.add_argument('--controller', choices=CONTROLLER_KINDS, default='adaptive',
                     help='control law: the adaptive law (default) or a baseline '
                          '(docs/benchmarks.md)')
    run.add_argument('--scenario', choices=sorted(SCENARIOS), default=None,
                     help='apply a named scenario on top of the configuration, e.g. '
                          'delay_100ms (docs/robustness.md)')
    add_commands(commands)  # evaluate, tune, payload-report
    add_design_command(commands)
    animate = commands.add_parser(
        'animate', help='write a GIF of the crane moving from a recording (run.mcap)',
        description='Animate a recording: the crane (trolley, rope, payload, set-point) with '
                    'theta_hat and x1 beside it, time-compressed by --speed.')
    animate.add_argument('recording', type=input_file,
                         help='a run.mcap (make demo, simulate, bringup, a launch)')
    animate.add_argument('--out', type=output_file, default=None,
                         help='the GIF (default: crane.gif beside the recording)')
    animate.add_argument('--speed', type=positive_float, default=ANIMATION_SPEED,
                         help=f'simulated seconds per second of the GIF (default '
                              f'{ANIMATION_SPEED:g})')
    animate.add_argument('--fps', type=positive_float, default=ANIMATION_FPS,
                         help=f'frames per second of the GIF (default {ANIMATION_FPS:g})')
    animate.add_argument('--start', type=float, default=None,
                         help='simulated time of the first frame [s] (default: the first '
                              'joint state)')
    animate.add_argument('--end', type=float, default=None,
                         help='simulated time of the last frame [s] (default: the last)')
    add_configuration(animate, base='the paper scenario', assignments='set a parameter of '
                      'the run (the cable length, the true masses)')
    return parser


def run_animate(arguments, stream=None) -> Path:
    from ..figures import animate, ANIMATION_EXTRA_TOPICS, ANIMATION_TOPICS
    from ..recording.losses import describe_losses
    from ..recording.read import read_topics, recorded_topics, root_namespace_topics

    stream = sys.stderr if stream is None else stream
    config, assignments = configuration(arguments)
    config = with_assignments(config, assignments)
    out = arguments.out or arguments.recording.with_name('crane.gif')
    # the recording's topics, from the root namespace or a launch's namespace:=NS, before
    # anything is drawn
    namespace = root_namespace_topics(recorded_topics(arguments.recording), ANIMATION_TOPICS,
                                      arguments.recording)
    stream.write(f'crane-adaptive animate: {arguments.recording} at {arguments.speed:g}x, '
                 f'{arguments.fps:g} fps -> {out}\n')
    topics = read_topics(arguments.recording, [namespace.get(topic, topic) for topic in
                                               ANIMATION_TOPICS + ANIMATION_EXTRA_TOPICS])
    known = all(recorded.lost is not None for recorded in topics.values())
    stream.write('  messages lost in the recording: ' + describe_losses(
        {topic: recorded.lost for topic, recorded in topics.items()} if known else None)
        + '\n')
    topics = {inverse: topics[recorded] for inverse, recorded in namespace.items()
              if recorded in topics} if namespace else topics
    frames = animate(arguments.recording, out, config.crane.cable_length,
                     speed=arguments.speed, fps=arguments.fps, start=arguments.start,
                     end=arguments.end, progress=Progress(stream, 'drew', 'frames'),
                     topics=topics)
    stream.write(f'  {frames} frames, {out.stat().st_size / 1e6:.2f} MB: {out}\n')
    return out


def run_simulate(arguments, stream=None) -> Path:
    stream = sys.stderr if stream is None else stream
    config, assignments = configuration(arguments)
    if arguments.scenario is not None:
        config = SCENARIOS[arguments.scenario].config(config)
    config = with_assignments(config, assignments)
    duration = arguments.duration or config.simulation.duration
    rate = arguments.rate or config.simulation.rate
    out = arguments.out or _new_run_folder(Path('runs'))
    out.mkdir(parents=True, exist_ok=True)
    stream.write(f'crane-adaptive simulate: {arguments.controller}, {duration:g} s at {rate:g} '
                 f'Hz -> {out}\n')
    result = simulate(config, duration=duration, rate=rate,
                      controller_kind=arguments.controller,
                      progress=Progress(stream, 'simulated', 's sim').fraction(duration))
    summary = summarize(result)
    summary['wall_time_s'] = result.wall_time
    written = [out / 'summary.json']
    if not arguments.no_record:
        from ..figures import make_figures
        from ..recording.mcap_writer import write_ros2_mcap
        from ..recording.read import series_of_channels
        from ..recording.simulation import simulation_channels

        started = time.perf_counter()
        mcap_path = out / 'run.mcap'
        channels = simulation_channels(result)
        write_ros2_mcap(mcap_path, channels)
        summary['recording_wall_time_s'] = time.perf_counter() - started
        written.append(mcap_path)
        written.extend(make_figures(mcap_path, out, true_theta=config.crane.theta,
                                    topics=series_of_channels(channels)))
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    final = summary['theta_hat_final']
    error = summary['theta_final_relative_error']
    estimate = (f'theta_hat = [{final["M_hat"]:.1f}, {final["m_hat"]:.1f}] kg '
                f'(errors {100 * error["M"]:+.2f} %, {100 * error["m"]:+.2f} %)'
                if arguments.controller in ADAPTIVE_KINDS
                else f'{arguments.controller} does not estimate theta')
    stream.write(f'  {estimate}, max swing = {describe_swing(summary)}, '
                 f'max |tau| = {summary["max_force"]:.0f} N\n')
    stream.write(''.join(f'  {line}\n' for line in describe_safety(summary['safety'])))
    stream.write('  outputs:\n' + ''.join(f'    {path}\n' for path in written))
    return out


def describe_swing(summary: dict) -> str:
    """Say the payload's max swing, and the rope's at the trolley where it differs."""
    payload, rope = summary['max_swing_deg'], summary['max_rope_swing_deg']
    text = f'{payload:.2f} deg'
    return text if f'{rope:.2f}' == f'{payload:.2f}' else \
        f'{text} (the payload; the rope at the trolley {rope:.2f} deg)'


SAFETY_LINES = 10  # mode changes printed at most; summary.json has every one


def describe_safety(changes: list | None) -> list:
    """Say what the safety layer did, a line per mode change (metrics.safety_record)."""
    if changes is None:
        return []
    if not changes:
        return ['safety: running throughout (no swing fault, stale input or runaway)']

    def line(change: dict) -> str:
        mode, reason = change['mode'], change['reason']
        reason = reason[len(mode) + 2:] if reason.startswith(f'{mode}: ') else reason
        return f'{mode} at {change["time"]:.2f} s' + (f': {reason}' if reason else '')

    lines = [line(change) for change in changes[:SAFETY_LINES]]
    if len(changes) > SAFETY_LINES:
        lines.append(f'... {len(changes) - SAFETY_LINES} more mode changes in summary.json')
    return [f'safety: {lines[0]}'] + [f'        {line}' for line in lines[1:]]


def main(argv=None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    try:
        if arguments.command == 'simulate':
            run_simulate(arguments)
        elif arguments.command == 'animate':
            run_animate(arguments)
        elif arguments.command == 'design':  # a refused design: one line, no file
            return 0 if run_design(arguments) is not None else 1
        else:
            COMMANDS[arguments.command](arguments)
    except ConfigError as error:
        print(f'crane-adaptive: configuration error: {error}', file=sys.stderr)
        return 2
    except OSError as error:
        print(f'crane-adaptive: cannot write the outputs: {error}', file=sys.stderr)
        return 1
    except ValueError as error:  # animate: a recording without the topics it needs
        print(f'crane-adaptive: {error}', file=sys.stderr)
        return 1
    except SimulationDiverged as error:  # e.g. the payload swung past 90 deg
        print(f'crane-adaptive: simulation failed: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('crane-adaptive: interrupted', file=sys.stderr)
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
