"""
The visualizer's live view: a Foxglove WebSocket server (``foxglove-sdk``) of the scene.

Channels, on their own :class:`foxglove.Context` (so two servers in a process do not mix):
``/crane/scene`` (foxglove.SceneUpdate: one entity per scene primitive, the ids of
:data:`crane_adaptive.core.scene.NAMES`), and ``/crane/markers`` and ``/joint_states`` as ROS 2
messages (``cdr`` with the ``ros2msg`` schema rosbag2 writes, the very bytes published), so
that the shipped layout (foxglove/crane.json) shows the same topics live as in a recording.
Messages carry the node clock's time as their log time. Connect Foxglove to
``ws://localhost:8765`` (the port is the visualizer's ``foxglove_port``).
"""

from typing import Sequence

import foxglove
from foxglove.channels import SceneUpdateChannel
from foxglove.messages import (
    ArrowPrimitive, Color, CubePrimitive, LinePrimitive, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3)

from .. import topics
from ..core.scene import ARROW, arrow_pose, CUBE, LINE, SPHERE, TEXT
from ..core.units import NANOSECONDS
from ..recording.ros2_schemas import message_definition


def _color(rgba: Sequence[float]) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(position: Sequence[float], orientation=(0.0, 0.0, 0.0, 1.0)) -> Pose:
    return Pose(position=Vector3(x=position[0], y=position[1], z=position[2]),
                orientation=Quaternion(x=orientation[0], y=orientation[1], z=orientation[2],
                                       w=orientation[3]))


def entity(primitive, frame_id: str, timestamp: Timestamp) -> SceneEntity:
    """Return the SceneEntity of one scene primitive."""
    shapes: dict = {}
    kind = primitive.kind
    if kind in (CUBE, SPHERE):
        size = Vector3(x=primitive.scale[0], y=primitive.scale[1], z=primitive.scale[2])
        shape = (CubePrimitive if kind == CUBE else SpherePrimitive)(
            pose=_pose(primitive.position), size=size, color=_color(primitive.color))
        shapes['cubes' if kind == CUBE else 'spheres'] = [shape]
    elif kind == LINE:
        shapes['lines'] = [LinePrimitive(
            pose=_pose((0.0, 0.0, 0.0)), thickness=primitive.scale[0], color=_color(
                primitive.color), points=[Point3(x=x, y=y, z=z) for x, y, z in primitive.points])]
    elif kind == ARROW:
        tail, head = primitive.points
        length, orientation = arrow_pose(tail, head)
        head_length = min(primitive.scale[2], length)
        shapes['arrows'] = [ArrowPrimitive(
            pose=_pose(tail, orientation), shaft_length=length - head_length,
            shaft_diameter=primitive.scale[0], head_length=head_length,
            head_diameter=primitive.scale[1], color=_color(primitive.color))]
    elif kind == TEXT:
        shapes['texts'] = [TextPrimitive(
            pose=_pose(primitive.position), billboard=True, font_size=primitive.scale[2],
            color=_color(primitive.color), text=primitive.text)]
    return SceneEntity(timestamp=timestamp, frame_id=frame_id, id=primitive.name, **shapes)


class FoxgloveLive:
    """A Foxglove WebSocket server on ``host:port`` with the scene and joint-state channels."""

    def __init__(self, host: str, port: int) -> None:
        self.context = foxglove.Context()
        self.scene_channel = SceneUpdateChannel(topics.SCENE, context=self.context)
        self.ros_channels = {topic: self._ros_channel(topic, type_name) for topic, type_name in (
            (topics.JOINT_STATES, 'sensor_msgs/msg/JointState'),
            (topics.MARKERS, 'visualization_msgs/msg/MarkerArray'))}
        self.server = foxglove.start_server(name='crane_adaptive', host=host, port=port,
                                            context=self.context)

    @property
    def port(self) -> int:
        """Return the port the server listens on."""
        return self.server.port

    def scene(self, stamp: int, primitives: Sequence, frame_id: str) -> None:
        """Send the scene of ``primitives`` at ``stamp`` ns (to subscribed clients only)."""
        if not self.scene_channel.has_sinks():
            return  # no client subscribed: build nothing
        timestamp = Timestamp(stamp // NANOSECONDS, stamp % NANOSECONDS)
        self.scene_channel.log(SceneUpdate(entities=[
            entity(primitive, frame_id, timestamp) for primitive in primitives]),
            log_time=stamp)

    def _ros_channel(self, topic: str, type_name: str):
        schema = foxglove.Schema(name=type_name, encoding='ros2msg',
                                 data=message_definition(type_name).encode('utf-8'))
        return foxglove.Channel(topic, schema=schema, message_encoding='cdr',
                                context=self.context)

    def ros_message(self, topic: str, stamp: int, data: bytes) -> None:
        """Send one serialized ROS message of ``topic`` at ``stamp`` ns (if subscribed)."""
        channel = self.ros_channels[topic]
        if channel.has_sinks():
            channel.log(data, log_time=stamp)

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()
