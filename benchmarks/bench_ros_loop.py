#!/usr/bin/env python3
"""
Benchmark the three-node lockstep loop against the bare rclpy floor, in the same run.

1. The floor: two nodes on one executor echo a round trip, JointState -> Float64MultiArray
   -> the next JointState, with plain rclpy messages: the least a ROS control loop can cost.
2. The loop: plant, reference and controller (``Bringup``, lockstep, simulated time; without
   the visualizer, which benchmarks/bench_visualizer.py measures) on one executor, without
   and with the MCAP recording; steps per second of wall time, and the seconds recording
   adds (``--steps 20001`` is the demo: 200 s at 100 Hz, 180,000 messages).

Target: the loop (without recording) reaches >= 50 % of the floor's round trips per second.
Both use the same executor (``--executor``, default rclpy's EventsExecutor). Measurements are
interleaved and repeated; medians are reported.

Usage: ``python benchmarks/bench_ros_loop.py [--steps N] [--repeat N] [--executor KIND]``
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '42')
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core import compiled_modules  # noqa: E402
from crane_adaptive.nodes.bringup import Bringup  # noqa: E402
from crane_adaptive.nodes.runtime import EXECUTORS, make_executor  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402


def echo_floor(round_trips: int, executor_kind: str) -> float:
    """Measure round trips per second of a JointState -> Float64MultiArray echo."""
    context = Context()
    rclpy.init(context=context)
    try:
        plant = rclpy.create_node('floor_plant', context=context)
        controller = rclpy.create_node('floor_controller', context=context)
        joint_states = plant.create_publisher(JointState, 'floor/joint_states', 10)
        commands = controller.create_publisher(Float64MultiArray, 'floor/commands', 10)
        message = JointState(name=['trolley_joint', 'payload_swing_joint'],
                             position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        done = [0]

        def on_joint_state(received):
            commands.publish(Float64MultiArray(data=[received.position[0]]))

        def on_command(received):
            done[0] += 1
            if done[0] < round_trips:
                message.position[0] = received.data[0] + 1.0
                joint_states.publish(message)

        controller.create_subscription(JointState, 'floor/joint_states', on_joint_state, 10)
        plant.create_subscription(Float64MultiArray, 'floor/commands', on_command, 10)
        executor = make_executor(executor_kind, context)
        executor.add_node(plant)
        executor.add_node(controller)
        while joint_states.get_subscription_count() < 1 or commands.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.01)
        started = time.perf_counter()
        joint_states.publish(message)
        while done[0] < round_trips:
            executor.spin_once(timeout_sec=1.0)
        elapsed = time.perf_counter() - started
        executor.shutdown()
        plant.destroy_node()
        controller.destroy_node()
        return round_trips / elapsed
    finally:
        rclpy.try_shutdown(context=context)


def lockstep_loop(steps: int, executor_kind: str, record: bool) -> tuple:
    """
    Run the three-node lockstep loop (optionally recording) for ``steps`` steps.

    Returns (steps per second of the loop, seconds of the loop and of closing the recording).
    """
    context = Context()
    rclpy.init(context=context)
    folder = tempfile.mkdtemp(prefix='crane-bench-')
    try:
        bringup = Bringup(context=context, executor_kind=executor_kind, visualize=False,
                          record_path=Path(folder) / 'run.mcap' if record else None,
                          parameter_overrides=[
                              Parameter('simulation.duration', value=(steps - 1) / 100.0)])
        try:
            assert bringup.run(wall_timeout=600.0), 'the loop did not complete'
        finally:
            started = time.perf_counter()
            bringup.close()
            closing = time.perf_counter() - started if record else 0.0
        return (bringup.plant.steps_published / bringup.run_wall_time,
                bringup.run_wall_time + closing)
    finally:
        rclpy.try_shutdown(context=context)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=6001, help='steps per measurement')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--executor', choices=EXECUTORS, default='events')
    parser.add_argument('--json', type=Path, default=None, help='also write the results here')
    arguments = parser.parse_args()
    results = {'floor': [], 'loop': [], 'loop_recording': []}
    added = []  # s that recording adds to the run, closing the file included
    for _ in range(arguments.repeat):
        results['floor'].append(echo_floor(arguments.steps, arguments.executor))
        rate, plain = lockstep_loop(arguments.steps, arguments.executor, False)
        results['loop'].append(rate)
        rate, recorded = lockstep_loop(arguments.steps, arguments.executor, True)
        results['loop_recording'].append(rate)
        added.append(recorded - plain)
    medians = {name: statistics.median(values) for name, values in results.items()}
    medians['recording_adds_s'] = statistics.median(added)
    ratio = medians['loop'] / medians['floor']
    print(f'executor: {arguments.executor}; compiled core modules: {compiled_modules()}')
    print(f'bare rclpy echo floor:   {medians["floor"]:8.0f} round trips/s '
          f'(runs: {", ".join(f"{v:.0f}" for v in results["floor"])})')
    print(f'three-node lockstep:     {medians["loop"]:8.0f} steps/s '
          f'(runs: {", ".join(f"{v:.0f}" for v in results["loop"])})')
    print(f'  with MCAP recording:   {medians["loop_recording"]:8.0f} steps/s '
          f'(runs: {", ".join(f"{v:.0f}" for v in results["loop_recording"])})')
    print(f'  recording adds:        {medians["recording_adds_s"]:8.2f} s to {arguments.steps} '
          f'steps, {9 * arguments.steps} messages (runs: {", ".join(f"{v:.2f}" for v in added)};'
          f' budget for the demo, 20001 steps: 1.5 s)')
    pairs = [loop / floor for loop, floor in zip(results['loop'], results['floor'])]
    print(f'loop / floor: {100 * ratio:.0f} % of the medians (target >= 50 %); run by run '
          f'{", ".join(f"{100 * value:.0f}" for value in pairs)} %')
    if arguments.json is not None:
        results['recording_adds_s'] = added
        arguments.json.write_text(json.dumps({'runs': results, 'medians': medians,
                                              'ratio': ratio, 'pair_ratios': pairs},
                                             indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
