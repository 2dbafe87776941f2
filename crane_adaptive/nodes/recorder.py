"""
Record ROS 2 topics to MCAP from inside a process, as rosbag2 would.

:class:`PublicationRecorder` records what the nodes of the process publish, at the source (the
``bringup`` composition). :class:`TopicRecorder` subscribes to each topic with ``raw=True``
(the serialized CDR bytes, no deserialization). Both pass the bytes to :class:`McapWriter` (on
``mcap``'s writer), as ``crane-adaptive simulate`` does: ros2 profile, full ``ros2msg``
schemas, rosbag2's channel metadata. The log time is the recorder node's clock at reception
(simulated time under ``use_sim_time``), or at the source the plant's step stamp, kept
non-decreasing. :meth:`close` writes the summary; the bringup calls it on every exit path,
Ctrl-C and SIGTERM included, so the file is always a valid MCAP.

:class:`RecorderNode` is the ``recorder`` executable's node around it::

    recorder --ros-args -p output:=runs/x/run.mcap -p topics:="['joint_states', '/clock']"

``topics`` defaults to every topic the nodes publish, relative to the recorder's namespace
(``/clock`` and ``/diagnostics`` stay absolute). A topic of another type waits until it
appears in the ROS graph, which gives its type. ``output`` defaults to
``runs/record-<date>-<time>/run.mcap``; an existing file is refused (exit status 2).
"""

from datetime import datetime
from importlib import import_module
from pathlib import Path
import threading
import time
from typing import Callable, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Log
from rclpy.clock import Clock as SteadyClock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import MarkerArray

from .messages import joint_state_stamp
from .parameters import descriptor, NodeParameter
from .runtime import destroy_on_failure, follow_clock, HISTORY_DEPTH, PROGRESS_EVERY, QOS_DEPTH
from .. import topics as topic_names
from ..core.config import ConfigError, READ_ONLY
from ..recording.losses import (describe_losses, LOSS_METADATA, loss_record, SequenceGaps,
                                StampGaps)
from ..recording.mcap_writer import McapWriter

# never namespaced
ABSOLUTE_TOPICS = (topic_names.CLOCK, topic_names.DIAGNOSTICS, topic_names.ROSOUT)
BATCH = 4096  # messages per write into the MCAP writer (Recording)
GRAPH_POLL_PERIOD = 0.2  # s between looks at the graph for a topic's type
DRAIN_SLICE = 0.05  # s: at a stop, the recorder spins in slices so long ...
DRAIN_LIMIT = 2.0  # s: ... and at most so long, before it closes the file

RECORDED_TOPICS = {
    topic_names.CLOCK: Clock,
    topic_names.JOINT_STATES: JointState,
    topic_names.PLANT_DISTURBANCE: Float64,
    topic_names.REFERENCE: Float64,
    topic_names.REFERENCE_STAMPED: JointState,
    topic_names.EFFORT_COMMANDS: Float64MultiArray,
    topic_names.THETA_HAT: Float64MultiArray,
    topic_names.DISTURBANCE_ESTIMATE: Float64,
    topic_names.CONTROLLER_STATE: Float64MultiArray,
    topic_names.DIAGNOSTICS: DiagnosticArray,
    topic_names.MARKERS: MarkerArray,  # the visualizer, at its rate
    topic_names.TRUE_THETA: Float64MultiArray,
}
# The recorder node records these too: the nodes' log (each parameter change and refusal, with
# the old and new values). rcl publishes it, so bringup cannot record it at the source.
LOG_TOPICS = {topic_names.ROSOUT: Log}

# published once per step (the drain at the end of a run waits for them)
PER_STEP_TOPICS = tuple(topic for topic in RECORDED_TOPICS if topic not in (
    topic_names.DIAGNOSTICS, topic_names.MARKERS, topic_names.TRUE_THETA))


def type_name(message_type) -> str:
    """Return the ROS type name of a message class ('sensor_msgs/msg/JointState')."""
    package = message_type.__module__.split('.')[0]
    return f'{package}/msg/{message_type.__name__}'


def message_class(name: str) -> type:
    """Import the message class of a ROS type name ('pkg/msg/Name' or 'pkg/Name')."""
    parts = name.split('/')
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[1] != 'msg'):
        raise ValueError(f'{name!r} is not a message type name (pkg/msg/Name)')
    return getattr(import_module(f'{parts[0]}.msg'), parts[-1])


def known_topic_types() -> dict:
    """Map the nodes' topics, relative ('joint_states'; '/clock' stays absolute), to classes."""
    return {default_topic_name(topic): message_type
            for topic, message_type in {**RECORDED_TOPICS, **LOG_TOPICS}.items()}


def default_topic_name(topic: str) -> str:
    """Return how the recorder names a node topic by default: relative, unless absolute."""
    return topic if topic in ABSOLUTE_TOPICS else topic_names.relative(topic)


def default_output() -> Path:
    """Return ``runs/record-<date>-<time>/run.mcap``."""
    return Path('runs') / datetime.now().strftime('record-%Y%m%d-%H%M%S') / 'run.mcap'


class Recording:
    """
    An MCAP file of ROS topics; log times from ``now()`` (ns), kept non-decreasing.

    Messages are written in batches of BATCH (one call into the writer each): in the demo's
    loop a message written at once cost 7.5 us, 3.9 us outside the loop (cold caches between
    DDS callbacks), and batching cut what recording adds to the 200 s demo from 1.5-1.8 s to
    1.0-1.4 s (three runs each). The library's writer holds a chunk (1 MB, about 7,000
    messages) in memory anyway, so a batch loses nothing that a kill would not; :meth:`close`
    writes the rest. Thread-safe (multi-threaded executors).
    """

    def __init__(self, now: Callable[[], int], path) -> None:
        self.now = now
        self.path = path
        self.writer = McapWriter(path)
        self.counts: dict[str, int] = {}
        self.lost: dict[str, int] = {}  # topic -> messages lost before they reached it
        self.closed = False
        self._last_time = 0
        self._pending: list = []  # (channel, log time, data) not yet written
        self._records: dict[str, Callable[..., None]] = {}  # topic -> its writer_for
        self._lock = threading.Lock()

    def writer_for(self, topic: str, message_type: type) -> Callable[[bytes], None]:
        """
        Register ``topic`` (named as in the file); return what records one message of it.

        ``record(data)`` logs it now; ``record(data, log_time)`` at ``log_time`` ns instead,
        earlier than now (:meth:`record_late`).
        """
        channel = self.writer.register_channel(topic, type_name(message_type), HISTORY_DEPTH)
        self.counts[topic] = 0
        self.lost[topic] = 0
        now = self.now
        counts = self.counts
        pending = self._pending
        lock = self._lock

        def record(data: bytes, log_time: Optional[int] = None) -> None:
            with lock:
                if self.closed:
                    return
                if log_time is None:
                    stamp = max(now(), self._last_time)
                    self._last_time = stamp
                else:
                    stamp = log_time
                pending.append((channel, stamp, data))
                counts[topic] += 1
                if len(pending) >= BATCH:
                    self._write_pending()
        self._records[topic] = record
        return record

    def record_late(self, topic: str, data: bytes, log_time: int) -> None:
        """
        Record a message of ``topic`` (registered) logged at ``log_time`` ns, earlier than now.

        The file is written in log-time order but for these: the visualizer of a lockstep
        bringup draws the frames it did not publish live when the run ends (``bringup``). An
        indexed reader (mcap's, Foxglove) still gives every topic in log-time order.
        """
        self._records[topic](data, log_time)

    def _write_pending(self) -> None:
        if self._pending:
            channels, stamps, payloads = zip(*self._pending)
            self._pending.clear()
            self.writer.write_channel_messages(channels, stamps, payloads)

    def matched(self) -> bool:
        """Every recorded topic's publishers are connected to the recording."""
        return True

    def close(self) -> dict:
        """
        Write the rest, the loss counts and the summary, close the file (idempotent).

        Returns the writer's statistics, with ``lost`` (topic -> count) added.
        """
        with self._lock:
            if not self.closed:
                self.closed = True
                self._write_pending()
                self.writer.add_metadata(LOSS_METADATA, loss_record(self.lost))
        return dict(self.writer.close(), lost=dict(self.lost))


class TopicRecorder(Recording):
    """
    Record ``topics`` (name -> class) as ``node`` receives them; more with :meth:`add`.

    Each subscription keeps HISTORY_DEPTH samples (reliable), as the nodes' publishers do. What
    is lost all the same is counted per topic in :attr:`lost` and logged as a WARN as it
    happens: the QoS message-lost event, or the samples missing between the publication
    sequence numbers of the topic's writer (:class:`SequenceGaps`), whichever is more; for
    joint states whose numbers do not tell (several writers, no numbers), the samples missing
    between header stamps (:class:`StampGaps`). With ``progress`` (a publisher of
    rosgraph_msgs/Clock), every PROGRESS_EVERY-th /clock recorded is published on it: the
    lockstep plant does not run more than RECORDER_WINDOW steps ahead of it.

    The callbacks take the message info (the sequence numbers), which Jazzy's EventsExecutor
    cannot give (``SystemError: null argument to internal routine`` at the first sample,
    measured): spin the node on a SingleThreadedExecutor or a MultiThreadedExecutor
    (:attr:`RecorderNode.TAKES_MESSAGE_INFO`).
    """

    def __init__(self, node, path, topics: Mapping[str, type], progress=None) -> None:
        clock = node.get_clock()
        super().__init__(lambda: clock.now().nanoseconds, path)
        self.node = node
        self.progress = progress
        self.subscriptions = []
        self._lost_events: dict[str, int] = {}  # topic -> the middleware's count
        self._sequences: dict[str, SequenceGaps] = {}  # topic -> its writer's numbers
        self._stamps: dict[str, StampGaps] = {}  # joint-state topics -> their stamps
        for topic, message_type in topics.items():
            self.add(topic, message_type)

    def add(self, topic: str, message_type: type) -> None:
        """Record ``topic`` (named as in the file) from now on."""
        from rclpy.event_handler import SubscriptionEventCallbacks

        record = self.writer_for(topic, message_type)
        self._lost_events[topic] = 0
        if topic == topic_names.CLOCK and self.progress is not None:
            record = self._reporting_progress(record)
        subscriptions: list = []
        record = self._counting_gaps(topic, record, message_type is JointState,
                                     lambda: subscriptions[0].get_publisher_count())
        callbacks = SubscriptionEventCallbacks(
            message_lost=lambda info, topic=topic: self._on_lost(topic, info.total_count))
        subscriptions.append(self.node.create_subscription(
            message_type, topic, record, HISTORY_DEPTH, raw=True, event_callbacks=callbacks))
        self.subscriptions.append(subscriptions[0])

    def _counting_gaps(self, topic: str, record: Callable, stamped: bool,
                       publishers: Callable[[], int]) -> Callable:
        sequences = self._sequences[topic] = SequenceGaps(publishers)
        stamps = self._stamps[topic] = StampGaps() if stamped else None

        def record_counting(data: bytes, info: dict) -> None:
            record(data)
            missing = sequences.add(info['publication_sequence_number'])
            if stamps is not None:
                try:
                    missing += stamps.add(joint_state_stamp(data))
                except Exception:  # rclpy raises plain exceptions on malformed CDR
                    pass
            if missing:
                self._count_lost(topic)
        return record_counting

    def _reporting_progress(self, record: Callable) -> Callable:
        progress = self.progress
        counts = self.counts

        def record_reporting(data: bytes) -> None:
            record(data)
            if counts[topic_names.CLOCK] % PROGRESS_EVERY == 0:
                progress.publish(data)
        return record_reporting

    def _on_lost(self, topic: str, total: int) -> None:
        self._lost_events[topic] = total
        self._count_lost(topic)

    def _count_lost(self, topic: str) -> None:
        sequences, stamps = self._sequences[topic], self._stamps[topic]
        counted = sequences.missing if sequences.usable or stamps is None else stamps.missing
        lost = max(self._lost_events[topic], counted)
        if lost <= self.lost[topic]:
            return
        newly = lost - self.lost[topic]
        self.lost[topic] = lost
        self.node.get_logger().warning(
            f'lost {newly} messages of {topic} before they reached the recorder; lost so far: '
            + describe_losses(self.lost))

    def matched(self) -> bool:
        """Every recorded topic's publishers are connected to the recorder."""
        return all(subscription.get_publisher_count() > 0
                   for subscription in self.subscriptions)

    def publishers_left(self, exclude=()) -> bool:
        """Tell whether a recorded topic (but those of ``exclude``) still has a publisher."""
        return any(subscription.get_publisher_count() > 0
                   for subscription in self.subscriptions
                   if subscription.topic_name not in exclude)

    def close(self) -> dict:
        """Drop the subscriptions, write the summary and close the file (idempotent)."""
        for subscription in self.subscriptions:
            self.node.destroy_subscription(subscription)
        self.subscriptions = []
        return super().close()


class TappedPublisher:
    """A publisher that also gives each message it sends to ``record`` (serialized)."""

    def __init__(self, publisher, record: Callable[[bytes], None]) -> None:
        self.publisher = publisher
        self.record = record
        self.last: Optional[bytes] = None  # the last message that went out, serialized
        self._managed = hasattr(publisher, 'is_activated')  # a lifecycle publisher

    def publish(self, message) -> None:
        """Publish ``message`` (bytes or a message object) and record what went out."""
        self.publisher.publish(message)
        if self._managed and not self.publisher.is_activated:
            return  # an inactive lifecycle publisher drops the message
        data = message if isinstance(message, bytes) else serialize_message(message)
        self.last = data
        self.record(data)

    def __getattr__(self, name: str):
        """Everything else (wait_for_all_acked, counts) is the real publisher's."""
        return getattr(self.publisher, name)


def public_publishers(node, kinds: tuple = (Publisher, TappedPublisher)) -> list:
    """Return (attribute name, publisher) of each of ``node``'s public publishers of ``kinds``."""
    return [(name, publisher) for name, publisher in vars(node).items()
            if not name.startswith('_') and isinstance(publisher, kinds)]


class PublicationRecorder(Recording):
    """
    Record what the nodes of this process publish on ``topics``, at the source.

    :meth:`tap` puts each of a node's publishers of a recorded topic behind a
    :class:`TappedPublisher`, so the file gets the bytes as they are published, with no
    subscription: the same messages a :class:`TopicRecorder` in the process takes over DDS
    (test_recording_at_the_source_is_the_dds_recording), without an executor callback each. In
    the 200 s demo (180,000 messages, 20,001 steps in about 2 s) recording adds 0.97-1.12 s this
    way against 2.8 s over DDS (benchmarks/bench_ros_loop.py). ``now()`` gives the log times in
    ns (bringup: the plant's step stamp, the simulated time of the step).
    """

    def __init__(self, now: Callable[[], int], path, topics: Mapping[str, type]) -> None:
        super().__init__(now, path)
        self.topics = dict(topics)
        self._writers: dict[str, Callable[[bytes], None]] = {}

    def tap(self, node) -> None:
        """Record every public publisher of ``node`` whose topic is recorded."""
        for name, publisher in public_publishers(node, (Publisher,)):
            topic = publisher.topic_name
            if topic in self.topics:
                if topic not in self._writers:
                    self._writers[topic] = self.writer_for(topic, self.topics[topic])
                setattr(node, name, TappedPublisher(publisher, self._writers[topic]))


def recorder_parameters() -> list:
    """Return the recorder's parameters."""
    return [
        NodeParameter('topics', list(known_topic_types()),
                      'Topics to record (default: every topic the nodes publish, and /rosout, '
                      "the nodes' log), relative to the recorder's namespace (/clock, "
                      '/diagnostics stay absolute) and recorded under the resolved name; a '
                      'topic of another type is recorded once it appears in the ROS graph, '
                      'with the type found there.', at_run_time=(READ_ONLY,)),
        NodeParameter('output', '', 'The MCAP file to write (default: '
                      'runs/record-<date>-<time>/run.mcap); folders are created; an existing '
                      'file is refused (exit status 2), never overwritten.',
                      at_run_time=(READ_ONLY,)),
    ]


class RecorderNode(Node):
    """
    The ``recorder`` node: record ``topics`` to the MCAP file ``output`` until destroyed.

    Topics are resolved against the node's namespace and remappings and recorded under their
    resolved names. :meth:`destroy_node` closes the file (summary written) on every exit path.
    """

    TAKES_MESSAGE_INFO = True  # run_nodes spins it on a SingleThreadedExecutor, not 'events'

    @destroy_on_failure
    def __init__(self, node_name: str = 'recorder', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        known = known_topic_types()
        values = {parameter.name: self.declare_parameter(parameter.name, parameter.default,
                                                         descriptor(parameter)).value
                  for parameter in recorder_parameters()}
        requested, output = values['topics'], values['output']
        self.path = Path(output) if output else default_output()
        self.recorder: Optional[TopicRecorder] = None
        self.statistics: Optional[dict] = None
        if self.path.exists():
            super().destroy_node()
            raise ConfigError(f'output {self.path} already exists; the recorder does not '
                              f'overwrite a recording (choose another output)')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        follow_clock(self)
        namespace = self.get_namespace().rstrip('/') + '/'
        resolved_types = {}
        self.waiting: dict = {}  # resolved topic -> its type, when it appears in the graph
        for topic in requested:
            resolved = self.resolve_topic_name(topic)
            relative = resolved[len(namespace):] if resolved.startswith(namespace) else resolved
            message_type = known.get(topic) or known.get(relative) \
                or known.get(topic_names.relative(relative))
            if message_type is None:
                self.waiting[resolved] = None
            else:
                resolved_types[resolved] = message_type
        progress = self.create_publisher(
            Clock, topic_names.relative(topic_names.RECORDER_PROGRESS), QOS_DEPTH) \
            if topic_names.CLOCK in resolved_types else None
        self.recorder = TopicRecorder(self, self.path, resolved_types, progress)
        self.graph_timer = self.create_timer(GRAPH_POLL_PERIOD, self._subscribe_appeared) \
            if self.waiting else None
        self.connected: set = set()  # topics whose publishers the recorder has met
        self.connect_timer = self.create_timer(  # steady: simulated time may not run yet
            GRAPH_POLL_PERIOD, self._log_connected,
            clock=SteadyClock(clock_type=ClockType.STEADY_TIME))
        listed = ', '.join(f'{topic} ({type_name(message_type)})'
                           for topic, message_type in resolved_types.items())
        self.get_logger().info(f'recording {listed} to {self.path}' + (
            f'; waiting for the type of {", ".join(self.waiting)} in the graph'
            if self.waiting else ''))

    def _log_connected(self) -> None:
        """Log each topic once its first publisher is connected (what is recorded from then)."""
        for subscription in self.recorder.subscriptions:
            if subscription.topic_name not in self.connected and \
                    subscription.get_publisher_count() > 0:
                self.connected.add(subscription.topic_name)
                self.get_logger().info(f'connected: {subscription.topic_name}')

    def _subscribe_appeared(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic not in self.waiting or not types:
                continue
            try:
                message_type = message_class(types[0])
            except (ImportError, AttributeError, ValueError) as error:
                self.get_logger().error(f'cannot record {topic} ({types[0]}): {error}')
                del self.waiting[topic]
                continue
            self.recorder.add(topic, message_type)
            del self.waiting[topic]
            self.get_logger().info(f'recording {topic} ({types[0]})')
        if not self.waiting:
            self.destroy_timer(self.graph_timer)
            self.graph_timer = None

    @property
    def message_count(self) -> int:
        """Return the number of messages recorded so far."""
        return sum(self.recorder.counts.values()) if self.recorder is not None else 0

    def close(self) -> Optional[dict]:
        """Close the recording (idempotent); return the writer's statistics."""
        if self.recorder is not None and self.statistics is None:
            self.statistics = self.recorder.close()
            counts = ', '.join(f'{topic} {count}'
                               for topic, count in self.recorder.counts.items())
            lost = describe_losses(self.statistics['lost'])
            log = self.get_logger().info if lost == 'nothing' else self.get_logger().warning
            log(f'recorded {self.statistics["message_count"]} messages ({counts}) to '
                f'{self.path}; lost: {lost}')
        return self.statistics

    def stop_safely(self, spin) -> None:
        """
        Before the process exits: take what DDS delivers, then close the recording.

        The executor spins in slices of DRAIN_SLICE s until a slice brings nothing new and the
        recorded topics have no publisher left, for DRAIN_LIMIT s at most. Stopped together
        with the nodes it records (a launch ends them all at once), the recorder so takes their
        last samples: each node leaves once they are acknowledged (``runtime.run_nodes``),
        which a recorder that closed at the first quiet slice would have lost (measured: the
        last 3-12 samples of the reference's and the controller's topics in 1 of 10 launches
        with both cores busy). /rosout is not waited for: the recorder publishes on it too.
        """
        recorder = self.recorder
        deadline = time.monotonic() + DRAIN_LIMIT
        seen = None
        while time.monotonic() < deadline:
            if self.message_count == seen and (
                    recorder is None or not recorder.publishers_left(exclude=LOG_TOPICS)):
                break
            seen = self.message_count
            spin(DRAIN_SLICE)
        self.close()

    def destroy_node(self) -> None:
        """Close the recording, then the node."""
        self.close()
        super().destroy_node()


def main(args=None, signals=None) -> int:
    """
    ``ros2 run crane_adaptive recorder``.

    Exit status 0 when stopped by SIGINT / SIGTERM (the file is then closed with every message
    received), 2 on invalid parameters or an existing output file.
    """
    from .runtime import run_nodes
    return run_nodes([RecorderNode], args, signals=signals)
