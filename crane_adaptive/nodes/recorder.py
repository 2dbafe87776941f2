"""
Record ROS 2 topics to MCAP from inside a process, as rosbag2 would.

:class:`TopicRecorder` subscribes to each topic with ``raw=True`` (the serialized CDR bytes,
no deserialization) and passes the bytes to :class:`McapWriter` (on ``mcap``'s writer), as
``crane-adaptive simulate`` does: ros2 profile, full ``ros2msg`` schemas, rosbag2's channel
metadata. The log time is the recorder node's clock at reception (simulated time under
``use_sim_time``), kept non-decreasing. :meth:`close` writes the summary; the bringup calls
it on every exit path, Ctrl-C and SIGTERM included, so the file is always a valid MCAP.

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
from typing import Mapping, Optional

from rclpy.node import Node
from rclpy.qos import QoSProfile

from .runtime import destroy_on_failure, follow_clock
from .. import topics as topic_names
from ..core.config import ConfigError
from ..recording.mcap_writer import McapWriter

QOS_DEPTH = 10
ABSOLUTE_TOPICS = (topic_names.CLOCK, topic_names.DIAGNOSTICS)  # never namespaced
GRAPH_POLL_PERIOD = 0.2  # s between looks at the graph for a topic's type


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
    from .bringup import RECORDED_TOPICS  # lazily: bringup imports this module
    return {default_topic_name(topic): message_type
            for topic, message_type in RECORDED_TOPICS.items()}


def default_topic_name(topic: str) -> str:
    """Return how the recorder names a node topic by default: relative, unless absolute."""
    return topic if topic in ABSOLUTE_TOPICS else topic_names.relative(topic)


def default_output() -> Path:
    """Return ``runs/record-<date>-<time>/run.mcap``."""
    return Path('runs') / datetime.now().strftime('record-%Y%m%d-%H%M%S') / 'run.mcap'


class TopicRecorder:
    """Record ``topics`` (name -> message class) as seen by ``node``; more with :meth:`add`."""

    def __init__(self, node, path, topics: Mapping[str, type], qos_depth: int = QOS_DEPTH,
                 chunk_size: int = 1024 * 1024) -> None:
        self.node = node
        self.path = path
        self.writer = McapWriter(path, chunk_size=chunk_size)
        self.counts: dict[str, int] = {}
        self.subscriptions = []
        self._last_time = 0
        self._qos = QoSProfile(depth=qos_depth)
        for topic, message_type in topics.items():
            self.add(topic, message_type)

    def add(self, topic: str, message_type: type) -> None:
        """Record ``topic`` (named as in the file) from now on."""
        name = type_name(message_type)
        channel = self.writer.register_channel(topic, name, self._qos.depth)
        self.counts[topic] = 0
        self.subscriptions.append(self.node.create_subscription(
            message_type, topic, self._writer_for(topic, channel), self._qos, raw=True))

    def _writer_for(self, topic: str, channel: int):
        clock = self.node.get_clock()
        counts = self.counts
        write = self.writer.write_message

        def record(data: bytes) -> None:
            now = clock.now().nanoseconds
            if now < self._last_time:
                now = self._last_time
            self._last_time = now
            write(channel, now, data)
            counts[topic] += 1
        return record

    def matched(self) -> bool:
        """Every recorded topic's publishers are connected to the recorder."""
        return all(subscription.get_publisher_count() > 0
                   for subscription in self.subscriptions)

    def close(self) -> dict:
        """Write the summary and close the file (idempotent); return the writer's statistics."""
        for subscription in self.subscriptions:
            self.node.destroy_subscription(subscription)
        self.subscriptions = []
        return self.writer.close()


class RecorderNode(Node):
    """
    The ``recorder`` node: record ``topics`` to the MCAP file ``output`` until destroyed.

    Topics are resolved against the node's namespace and remappings and recorded under their
    resolved names. :meth:`destroy_node` closes the file (summary written) on every exit path.
    """

    @destroy_on_failure
    def __init__(self, node_name: str = 'recorder', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        known = known_topic_types()
        requested = self.declare_parameter('topics', list(known)).value
        output = self.declare_parameter('output', '').value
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
        self.recorder = TopicRecorder(self, self.path, resolved_types)
        self.graph_timer = self.create_timer(GRAPH_POLL_PERIOD, self._subscribe_appeared) \
            if self.waiting else None
        listed = ', '.join(f'{topic} ({type_name(message_type)})'
                           for topic, message_type in resolved_types.items())
        self.get_logger().info(f'recording {listed} to {self.path}' + (
            f'; waiting for the type of {", ".join(self.waiting)} in the graph'
            if self.waiting else ''))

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
        """Return the number of messages written so far."""
        return self.recorder.writer.message_count if self.recorder is not None else 0

    def close(self) -> Optional[dict]:
        """Close the recording (idempotent); return the writer's statistics."""
        if self.recorder is not None and self.statistics is None:
            self.statistics = self.recorder.close()
            counts = ', '.join(f'{topic} {count}'
                               for topic, count in self.recorder.counts.items())
            self.get_logger().info(f'recorded {self.statistics["message_count"]} messages '
                                   f'({counts}) to {self.path}')
        return self.statistics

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
