"""
``bringup``: plant, reference and controller in one process, on one executor, recorded.

    bringup [--out DIR] [--no-record] [--no-visualizer] [--wall-clock] [--animate]
            [--executor events|single|multi]
            [--ros-args --params-file config/paper.yaml -p simulation.duration:=30.0 ...]

By default it runs the simulation in lockstep on simulated time (``use_sim_time``, the plant
publishing /clock, the controller pairing each joint state with the set-point of the same
stamp), as fast as the loop goes, for ``simulation.duration`` seconds of simulated time. It
records every topic to ``DIR/run.mcap`` and then writes ``summary.json`` and the figures from
the recording (and ``crane.gif`` with ``--animate``, as ``make demo`` does). ``--wall-clock``
runs the nodes on the system clock in real time instead.
The ``visualizer`` (the crane's markers, recorded too) runs with them unless
``--no-visualizer``.

:class:`Bringup` is the same composition as a library object; the tests use it in-process.
"""

import argparse
from datetime import datetime
import json
from pathlib import Path
import sys
import time
from typing import Iterable, Optional

from rclpy.parameter import Parameter

from .controller import ControllerNode
from .plant import PlantNode

from .recorder import PER_STEP_TOPICS, public_publishers, PublicationRecorder
from .recorder import RECORDED_TOPICS, TappedPublisher
from .reference import ReferenceNode
from .ros_arguments import check_ros_arguments, refuse_unknown_overrides
from .runtime import DEFAULT_EXECUTOR, EXECUTORS, init_rclpy, make_executor
from .runtime import quiet_garbage_collector, spin_until_shutdown, until_done_or_stopped
from .signals import StopSignals
from .visualizer import VisualizerNode
from .. import topics
from ..recording.losses import describe_losses


def feed_at_source(node, feeds: dict) -> None:
    """
    Hand what ``node`` publishes on the topics of ``feeds`` (topic -> callback) over directly.

    Each such publisher (plain or already tapped by the recorder) goes behind a
    :class:`TappedPublisher` that gives the serialized message to the callback: the visualizer
    in the bringup takes its inputs so, with no DDS subscription and no executor callback per
    message (over DDS it made the demo loop up to twice as slow).
    """
    for name, publisher in public_publishers(node):
        feed = feeds.get(publisher.topic_name)
        if feed is not None:
            setattr(node, name, TappedPublisher(publisher, feed))


def read_at_source(node, sources: dict) -> None:
    """
    Let the readers of ``sources`` (topic -> what takes a getter) read what ``node`` publishes.

    Each getter returns the newest serialized message of its topic (None before the first):
    that of the recorder's :class:`TappedPublisher` where it taps the publisher, else of one
    put there that records nothing. No call per message, where :func:`feed_at_source` makes
    one: the visualizer reads the set-point, the command and theta_hat so, at its rate instead
    of at every step.
    """
    for name, publisher in public_publishers(node):
        source = sources.get(publisher.topic_name)
        if source is None:
            continue
        if not isinstance(publisher, TappedPublisher):
            publisher = TappedPublisher(publisher, lambda data: None)
            setattr(node, name, publisher)
        source(lambda tapped=publisher: tapped.last)


def lockstep_overrides(sim_time: bool = True) -> list:
    """Return the parameters that make the composition a deterministic lockstep run."""
    return [Parameter('use_sim_time', value=sim_time), Parameter('lockstep', value=sim_time),
            Parameter('reference_sync', value=sim_time), Parameter('autostart', value=False)]


class Bringup:
    """
    The three nodes (the visualizer with ``visualize``, and a recorder) on one executor.

    ``parameter_overrides`` apply to every node (each takes the ones it declares), after the
    lockstep settings; command-line ``--ros-args`` reach the nodes through ``context``.
    """

    def __init__(self, context=None, record_path=None, sim_time: bool = True,
                 parameter_overrides: Iterable[Parameter] = (),
                 executor_kind: str = DEFAULT_EXECUTOR, visualize: bool = True) -> None:
        overrides = lockstep_overrides(sim_time) + list(parameter_overrides)
        if context is None:
            import rclpy
            context = rclpy.get_default_context()
        self.context = context
        self.sim_time = sim_time
        self.nodes = []
        self.recorder = None
        self.run_wall_time = 0.0  # s from the first step to the last (after connecting)
        self.executor = make_executor(executor_kind, context)
        try:
            self.plant = self.add(PlantNode(context=context, parameter_overrides=overrides))
            self.reference = self.add(ReferenceNode(context=context,
                                                    parameter_overrides=overrides))
            # the plant's autostart (lockstep) is off; the controller's (lifecycle) is on
            self.controller = self.add(ControllerNode(
                context=context,
                parameter_overrides=overrides + [Parameter('autostart', value=True)]))
            # in the lockstep, live markers at their rate of the wall clock too, and the others
            # drawn for the recording when the run ends (VisualizerNode.keep_frames_for)
            self.visualizer = self.add(VisualizerNode(
                subscribe=False, wall_bound=sim_time, context=context,
                parameter_overrides=overrides)) if visualize else None
            if record_path is not None:
                now = (lambda: self.plant.stamp) if sim_time else time.time_ns
                self.recorder = PublicationRecorder(now, record_path, RECORDED_TOPICS)
                for node in self.nodes:
                    self.recorder.tap(node)
                if self.visualizer is not None:
                    markers = self.visualizer.markers_publisher.topic_name
                    self.visualizer.keep_frames_for(
                        lambda data, stamp: self.recorder.record_late(markers, data, stamp))
            if self.visualizer is not None:
                for node in (self.plant, self.reference, self.controller):
                    feed_at_source(node, self.visualizer.feeds)
                    read_at_source(node, self.visualizer.sources)
        except Exception:
            self.close()
            raise

    def add(self, node):
        """Put ``node`` on the executor; it is destroyed with the others at :meth:`close`."""
        self.nodes.append(node)
        self.executor.add_node(node)
        refuse_unknown_overrides(node)  # a ConfigError: __init__ closes what it built
        return node

    @property
    def config(self):
        return self.plant.parameters.config

    def connected(self) -> bool:
        """Every in-process subscription is matched and the plant sees a controller."""
        subscribers: dict[str, int] = {}
        for node in self.nodes:
            for subscription in node.subscriptions:
                subscribers[subscription.topic_name] = \
                    subscribers.get(subscription.topic_name, 0) + 1
        for node in self.nodes:
            for publisher in node.publishers:
                if publisher.get_subscription_count() < subscribers.get(publisher.topic_name, 0):
                    return False
        return self.plant.ready() and (self.recorder is None or self.recorder.matched())

    def run(self, connect_timeout: float = 10.0, wall_timeout: Optional[float] = None,
            signals: Optional[StopSignals] = None) -> bool:
        """
        Connect, start the plant, spin until it has simulated simulation.duration.

        Returns True when the run completed, False on a timeout, a shutdown or a stop signal
        (``signals``).
        """
        def stop() -> bool:
            return signals is not None and signals.requested
        deadline = time.monotonic() + connect_timeout
        while not self.connected():
            if time.monotonic() > deadline or stop() or not self._spin_once(0.01):
                return False
        quiet_garbage_collector()
        started = time.perf_counter()
        self.plant.start()
        from rclpy.executors import ExternalShutdownException
        try:
            until = self.plant.done if signals is None \
                else until_done_or_stopped(self.plant, signals, self.plant.done)
            # on the wall clock too until the plant has simulated the duration: its timer
            # starts after the connection, and a late tick is a step later, not one less
            spin_until_shutdown(self.executor, self.context, until, wall_timeout, stop=stop)
        except ExternalShutdownException:  # SIGTERM
            return False
        finally:
            self.run_wall_time = time.perf_counter() - started
        self._drain()
        return self.plant.finished and not self.plant.failed

    def _drain(self, timeout: float = 2.0) -> None:
        """Let the recorder take the messages of the last step, still in flight."""
        if self.recorder is None:
            return
        deadline = time.monotonic() + timeout
        steps = self.plant.steps_published
        # per step in lockstep; on the wall clock the plant's topics only (no /clock there,
        # and the set-point comes at the reference's own rate)
        per_step = PER_STEP_TOPICS if self.sim_time else (
            topics.JOINT_STATES, topics.PLANT_DISTURBANCE)
        while any(self.recorder.counts[topic] < steps for topic in per_step):
            if time.monotonic() > deadline or not self._spin_once(0.01):
                return

    def _spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while self._spin_once(max(0.0, min(0.01, deadline - time.monotonic()))) and \
                time.monotonic() < deadline:
            pass

    def _spin_once(self, timeout: float) -> bool:
        from rclpy.executors import ExternalShutdownException
        try:
            self.executor.spin_once(timeout_sec=timeout)
        except ExternalShutdownException:
            return False
        return self.context.ok()

    def close(self) -> Optional[dict]:
        """
        Stop the controller safely, then close the recording and the nodes.

        The recording is a valid MCAP whatever happened before.
        """
        if self.context.ok() and getattr(self, 'controller', None) is not None:
            self.controller.stop_safely(self._spin_for)
        try:
            if getattr(self, 'visualizer', None) is not None:
                self.visualizer.draw_kept()  # into the recording, before it is closed
        finally:
            statistics = self.recorder.close() if self.recorder is not None else None
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes = []
        self.executor.shutdown(timeout_sec=1.0)
        return statistics


def write_outputs(record_path: Path, out: Path, config, joints=topics.JOINT_NAMES,
                  animation: bool = False) -> list:
    """summary.json and the figures (and crane.gif), from the recording; the written paths."""
    from ..core.metrics import summarize
    from ..figures import animate, make_figures
    from ..recording.read import read_topics
    from ..recording.replay import result_from_recording

    series = read_topics(record_path)  # once: mcap's reader takes ~1 s for 180,000 messages
    summary = summarize(result_from_recording(record_path, config, joints, series))
    with open(out / 'summary.json', 'w', encoding='utf-8') as stream:
        json.dump(summary, stream, indent=2)
        stream.write('\n')
    written = [out / 'summary.json'] + make_figures(record_path, out, config.crane.theta,
                                                    joints, topics=series)
    if animation:
        started = time.perf_counter()
        frames = animate(record_path, out / 'crane.gif', config.crane.cable_length,
                         config.crane.theta, joints=joints, topics=series)
        print(f'bringup: crane.gif, {frames} frames, '
              f'{(out / "crane.gif").stat().st_size / 1e6:.2f} MB in '
              f'{time.perf_counter() - started:.1f} s', file=sys.stderr)
        written.append(out / 'crane.gif')
    return written


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='bringup', description='Plant, reference and controller in one process '
        '(lockstep simulation by default), recorded to MCAP.')
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default: a new folder under ./runs/)')
    parser.add_argument('--no-record', action='store_true', help='do not record')
    parser.add_argument('--no-visualizer', action='store_true',
                        help='do not run the visualizer (no crane/markers)')
    parser.add_argument('--wall-clock', action='store_true',
                        help='run on the system clock in real time instead of lockstep')
    parser.add_argument('--animate', action='store_true',
                        help='also write crane.gif, the run animated (crane-adaptive animate)')
    parser.add_argument('--executor', choices=EXECUTORS, default=DEFAULT_EXECUTOR,
                        help="rclpy's executor of the nodes: events (the default: the "
                             'EventsExecutor, 5 to 10 times as fast as the others in the '
                             'lockstep), single (SingleThreadedExecutor) or multi '
                             '(MultiThreadedExecutor, the slowest), for comparison; measured '
                             'in docs/ros.md, Executors')
    return parser


def main(args=None, signals=None) -> int:
    """
    ``ros2 run crane_adaptive bringup``.

    Exit status 0 when the run completed or was stopped by SIGINT / SIGTERM (the recording is
    then closed with every step up to the stop), 1 if it failed (diverged, did not connect),
    2 on invalid parameters.
    """
    from rclpy.utilities import remove_ros_args

    from ..core.config import ConfigError

    argv = sys.argv if args is None else args
    try:
        check_ros_arguments(argv)
    except ConfigError as error:
        print(f'bringup: {error}', file=sys.stderr)
        return 2
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    if options.animate and options.no_record:
        print('bringup: --animate draws the recording: it cannot go with --no-record',
              file=sys.stderr)
        return 2
    out = options.out or Path('runs') / datetime.now().strftime('bringup-%Y%m%d-%H%M%S')
    record_path = None if options.no_record else out / 'run.mcap'
    try:
        stop = init_rclpy(argv, signals)
    except ConfigError as error:
        print(f'bringup: {error}', file=sys.stderr)
        return 2
    if record_path is not None:
        out.mkdir(parents=True, exist_ok=True)
    import rclpy
    bringup = None
    completed = False
    try:
        bringup = Bringup(record_path=record_path, sim_time=not options.wall_clock,
                          executor_kind=options.executor,
                          visualize=not options.no_visualizer)
        config = bringup.config
        mode = 'wall clock' if options.wall_clock else 'lockstep, simulated time'
        print(f'bringup: {config.simulation.duration:g} s at {config.simulation.rate:g} Hz '
              f'({mode}) -> {out}', file=sys.stderr)
        started = time.perf_counter()
        completed = bringup.run(signals=stop)
        elapsed = time.perf_counter() - started
        steps = bringup.plant.steps_published
        print(f'bringup: {steps} steps in {elapsed:.2f} s ({steps / elapsed:.0f} steps/s)'
              + ('' if completed else f', stopped early ({stop.names or "failed"})'),
              file=sys.stderr)
        if bringup.plant.failed:
            print(f'bringup: {bringup.plant.failed}', file=sys.stderr)
    except ConfigError as error:
        print(f'bringup: invalid parameters: {error}', file=sys.stderr)
        return 2
    finally:
        statistics = bringup.close() if bringup is not None else None
        rclpy.try_shutdown()
    if statistics is not None:
        print(f'bringup: recorded {statistics["message_count"]} messages -> {record_path}; '
              f'lost: {describe_losses(statistics["lost"])}', file=sys.stderr)
        if completed:
            written = write_outputs(record_path, out, bringup.config,
                                    tuple(bringup.controller.parameters.values['joints']),
                                    options.animate)
            print('bringup: outputs:\n' + ''.join(f'  {path}\n' for path in [record_path]
                                                  + written), file=sys.stderr, end='')
    return 0 if completed or stop.requested else 1
