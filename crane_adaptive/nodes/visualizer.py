"""
``visualizer``: the crane as visualization_msgs/MarkerArray (RViz, Foxglove), at a bounded rate.

Subscribes ``joint_states`` (the two joints looked up by the names in ``joints``), the
set-point ``reference`` (std_msgs/Float64, x_1d), the command ``effort_controller/commands``
(data[0], the trolley force) and ``controller/theta_hat`` ([M_hat, m_hat]). On a joint state,
at most ``rate`` times per second of the node's clock (simulated time under
``use_sim_time``, from /clock; at 100 Hz of joint states, 30 Hz is 30 publications a second,
in phase), it publishes on ``crane/markers``
the scene of :func:`crane_adaptive.core.scene.scene`: rail, trolley, rope, payload, the
set-point, the force arrow and the label of theta_hat (with the true masses
``crane.trolley_mass``, ``crane.payload_mass`` when ``show_true_masses``, which also publishes
them on ``crane/theta``, Float64MultiArray [M, m], for plots against theta_hat). The
geometry is the core's; this node only maps it to messages.

With ``foxglove_port`` > 0 it also serves, at the same rate, the scene (foxglove.SceneUpdate on
``/crane/scene``), the markers and the joint states (as ROS 2 messages, the topics of the
recordings) live over the Foxglove WebSocket protocol (``foxglove-sdk``) on
``foxglove_host:foxglove_port``.
"""

import math
from typing import Optional

from builtin_interfaces.msg import Time as TimeMessage
from geometry_msgs.msg import Point
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from .messages import decode_float64, decode_float64_array, JointStateDecoder
from .messages import labelled_array_encoder, split_stamp
from .parameters import joint_names_check, NodeParameter, NodeParameters, positive_check
from .runtime import destroy_on_failure, follow_clock, QOS_DEPTH, quiet_after_shutdown
from .. import topics
from ..core.config import Bound, CraneConfig
from ..core.scene import ARROW, CUBE, FRAME, LINE, NAMES, scene, SPHERE, TEXT
from ..core.units import NANOSECONDS

MARKER_TYPES = {CUBE: Marker.CUBE, SPHERE: Marker.SPHERE, LINE: Marker.LINE_STRIP,
                ARROW: Marker.ARROW, TEXT: Marker.TEXT_VIEW_FACING}


def visualizer_parameters() -> list:
    """Return the visualizer node's own parameters (besides the library configuration)."""
    return [
        NodeParameter('joints', list(topics.JOINT_NAMES),
                      'Joint names to read from joint_states: [trolley, payload swing].',
                      joint_names_check),
        NodeParameter('rate', 30.0, 'Largest marker publication rate on the node clock [Hz].',
                      positive_check, Bound(low=0.0, low_inclusive=False)),
        NodeParameter('frame_id', FRAME, 'Frame of the markers (the URDF root link).',
                      lambda name: None if name else 'must not be empty'),
        NodeParameter('show_true_masses', True,
                      'Label the true masses (crane.trolley_mass, crane.payload_mass) and '
                      'publish them on crane/theta: true for the simulated crane.'),
        NodeParameter('foxglove_port', 0,
                      'Serve the scene live over the Foxglove WebSocket protocol on this '
                      'port; 0: off.',
                      lambda port: None if isinstance(port, int) and 0 <= port <= 65535
                      else 'must be a port number, 0..65535'),
        NodeParameter('foxglove_host', '127.0.0.1', 'Address the Foxglove server binds to.',
                      lambda host: None if host else 'must not be empty'),
    ]


def marker(primitive, frame_id: str, stamp: TimeMessage, index: int) -> Marker:
    """Return the visualization_msgs/Marker of one scene primitive."""
    message = Marker(ns=primitive.name, id=index, type=MARKER_TYPES[primitive.kind],
                     action=Marker.ADD, frame_locked=False, text=primitive.text)
    message.header.frame_id = frame_id
    message.header.stamp = stamp
    message.pose.position.x, message.pose.position.y, message.pose.position.z = \
        (float(value) for value in primitive.position)
    message.pose.orientation.w = 1.0
    message.scale.x, message.scale.y, message.scale.z = (float(value)
                                                         for value in primitive.scale)
    message.color = ColorRGBA(r=primitive.color[0], g=primitive.color[1], b=primitive.color[2],
                              a=primitive.color[3])
    message.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in primitive.points]
    return message


class VisualizerNode(Node):
    """The crane's markers (see the module docstring)."""

    @destroy_on_failure
    def __init__(self, **kwargs) -> None:
        super().__init__('visualizer', **kwargs)
        self.parameters = NodeParameters(self, visualizer_parameters(), self._reconfigure)
        self._reconfigure(self.parameters.config, set())
        self.position: Optional[tuple] = None  # (q1, q2)
        self.setpoint: Optional[float] = None
        self.force: Optional[float] = None
        self.theta_hat: Optional[list] = None
        self.next_due: Optional[int] = None  # ns on the node clock: the next publication
        self.published = 0
        self.theta_encoder = labelled_array_encoder(topics.TRUE_THETA_LABELS)
        follow_clock(self)
        self.markers_publisher = self.create_publisher(
            MarkerArray, topics.relative(topics.MARKERS), QOS_DEPTH)
        self.theta_publisher = self.create_publisher(
            Float64MultiArray, topics.relative(topics.TRUE_THETA), QOS_DEPTH)
        self.create_subscription(JointState, topics.relative(topics.JOINT_STATES),
                                 self._on_joint_state, QOS_DEPTH, raw=True)
        self.create_subscription(Float64, topics.relative(topics.REFERENCE),
                                 self._on_reference, QOS_DEPTH, raw=True)
        self.create_subscription(Float64MultiArray, topics.relative(topics.EFFORT_COMMANDS),
                                 self._on_command, QOS_DEPTH, raw=True)
        self.create_subscription(Float64MultiArray, topics.relative(topics.THETA_HAT),
                                 self._on_theta_hat, QOS_DEPTH, raw=True)
        self.live = None
        port = self.parameters.values['foxglove_port']
        if port:
            from .foxglove_live import FoxgloveLive
            self.live = FoxgloveLive(self.parameters.values['foxglove_host'], port)
            self.get_logger().info(f'Foxglove WebSocket server on ws://'
                                   f'{self.parameters.values["foxglove_host"]}:{port}')

    def _reconfigure(self, config: CraneConfig, names: set) -> None:
        values = self.parameters.values
        self.decoder = JointStateDecoder(values['joints'])
        self.joints = tuple(values['joints'])
        self.period = int(round(NANOSECONDS / values['rate']))
        self.cable_length = config.crane.cable_length
        self.theta = config.crane.theta if values['show_true_masses'] else None

    @quiet_after_shutdown
    def _on_joint_state(self, data: bytes) -> None:
        stamp, names, position, velocity, effort = self.decoder.decode(data)
        try:
            trolley, swing = (names.index(name) for name in self.joints)
            q1, q2 = position[trolley], position[swing]
        except (ValueError, IndexError):
            return  # not the crane's joints: nothing to draw
        if not (math.isfinite(q1) and math.isfinite(q2)):
            return
        self.position = (q1, q2)
        now = self.get_clock().now().nanoseconds
        due = self.next_due
        if due is not None and now < due and due - now <= self.period:
            return  # (a clock that jumped back by more than a period publishes at once)
        # at most one publication per period, in phase: 30 Hz of a 100 Hz input is 30 Hz
        resync = due is None or now < due or now >= due + self.period
        self.next_due = now + self.period if resync else due + self.period
        self.publish(now)
        if self.live is not None:
            self.live.ros_message(topics.JOINT_STATES, now, data)

    def _on_reference(self, data: bytes) -> None:
        self.setpoint = decode_float64(data)

    def _on_command(self, data: bytes) -> None:
        values = decode_float64_array(data)
        self.force = values[0] if len(values) == 1 else None

    def _on_theta_hat(self, data: bytes) -> None:
        self.theta_hat = decode_float64_array(data)

    def primitives(self) -> list:
        """Return the scene of the newest inputs (empty before the first joint state)."""
        if self.position is None:
            return []
        return scene(self.position[0], self.position[1], self.cable_length, self.setpoint,
                     self.force, self.theta_hat, self.theta)

    def publish(self, now: int) -> None:
        """Publish the markers (and the true masses) stamped ``now`` ns."""
        primitives = self.primitives()
        sec, nanosec = split_stamp(now)
        stamp = TimeMessage(sec=sec, nanosec=nanosec)
        frame_id = self.parameters.values['frame_id']
        shown = {primitive.name for primitive in primitives}
        markers = [marker(primitive, frame_id, stamp, NAMES.index(primitive.name))
                   for primitive in primitives]
        for index, name in enumerate(NAMES):  # an input that went away: its marker too
            if name not in shown:
                gone = Marker(ns=name, id=index, action=Marker.DELETE)
                gone.header.frame_id = frame_id
                gone.header.stamp = stamp
                markers.append(gone)
        data = serialize_message(MarkerArray(markers=markers))
        self.markers_publisher.publish(data)
        if self.theta is not None:
            self.theta_publisher.publish(self.theta_encoder.encode(self.theta))
        if self.live is not None:
            self.live.ros_message(topics.MARKERS, now, data)
            self.live.scene(now, primitives, frame_id)
        self.published += 1

    def destroy_node(self) -> None:
        """Stop the Foxglove server, then the node."""
        if self.live is not None:
            self.live.close()
            self.live = None
        super().destroy_node()


def main(args=None, signals=None) -> int:
    """``ros2 run crane_adaptive visualizer``."""
    from .runtime import run_nodes
    return run_nodes([VisualizerNode], args, signals=signals)
