"""
Record ROS 2 topics to MCAP from inside a process, as rosbag2 would.

:class:`TopicRecorder` subscribes to each topic with ``raw=True`` (the serialized CDR bytes,
no deserialization) and writes every message through :class:`McapWriter`, the writer that
``crane-adaptive simulate`` uses too: ros2 profile, full ``ros2msg`` schemas, rosbag2's
channel metadata. The log time is the recorder node's clock at reception (simulated time under
``use_sim_time``), kept non-decreasing. :meth:`close` writes the summary; the bringup calls
it on every exit path, Ctrl-C and SIGTERM included, so the file is always a valid MCAP.
"""

from typing import Mapping

from rclpy.qos import QoSProfile

from ..recording.mcap_writer import McapWriter
from ..recording.ros2_schemas import message_definition, rosbag2_qos_metadata

QOS_DEPTH = 10


def type_name(message_type) -> str:
    """Return the ROS type name of a message class ('sensor_msgs/msg/JointState')."""
    package = message_type.__module__.split('.')[0]
    return f'{package}/msg/{message_type.__name__}'


class TopicRecorder:
    """Record ``topics`` (name -> message class) as seen by ``node``."""

    def __init__(self, node, path, topics: Mapping[str, type], qos_depth: int = QOS_DEPTH,
                 chunk_size: int = 1024 * 1024) -> None:
        self.node = node
        self.path = path
        self.writer = McapWriter(path, chunk_size=chunk_size)
        self.counts: dict[str, int] = {}
        self.subscriptions = []
        self._last_time = 0
        qos = QoSProfile(depth=qos_depth)
        for topic, message_type in topics.items():
            name = type_name(message_type)
            channel = self.writer.register_channel(
                topic, name, message_definition(name),
                rosbag2_qos_metadata(qos, type_name=name))
            self.counts[topic] = 0
            self.subscriptions.append(node.create_subscription(
                message_type, topic, self._writer_for(topic, channel), qos, raw=True))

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
