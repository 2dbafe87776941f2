"""
``visualizer``: the crane as visualization_msgs/MarkerArray (RViz, Foxglove), at a bounded rate.

Subscribes ``joint_states`` (the two joints looked up by the names in ``joints``), the
set-point ``reference`` (std_msgs/Float64, x_1d), the command ``effort_controller/commands``
(data[0], the trolley force) and ``controller/theta_hat`` ([M_hat, m_hat]); ``bringup``
hands them over at the publishers instead (``subscribe=False``, :attr:`VisualizerNode.feeds`,
:attr:`VisualizerNode.sources`).
On a joint state, at most ``rate`` times per second of the node's clock (simulated time under
``use_sim_time``, from /clock; in the bringup, the joint states' stamps, which the plant gives
its clock's time; 30 Hz of a 100 Hz loop is 30 publications a second, in phase),
it publishes on ``crane/markers`` the scene of :func:`crane_adaptive.core.scene.scene`:
rail, trolley, rope, payload, the set-point, the force arrow and the label of theta_hat (with
the true masses ``crane.trolley_mass``, ``crane.payload_mass`` when ``show_true_masses``,
which also publishes them on ``crane/theta``, Float64MultiArray [M, m], for plots against
theta_hat: once a second, and when they change). The geometry is the core's, the
serialization the codec's (:class:`crane_adaptive.codec.MarkerArrayStream`, the bytes of
:func:`crane_adaptive.codec.encode_marker_array`); this node only maps one to the other.
In the lockstep ``bringup`` it publishes live at most ``rate`` times per second of the wall
clock too, and draws the frames in between into the recording when the run ends
(``wall_bound``, :meth:`VisualizerNode.keep_frames_for`).

With ``foxglove_port`` > 0 it also serves, at the same rate, the scene (foxglove.SceneUpdate on
``/crane/scene``), the markers and the joint states (as ROS 2 messages, the topics of the
recordings) live over the Foxglove WebSocket protocol (``foxglove-sdk``) on
``foxglove_host:foxglove_port`` (read at start).
"""

import math
import struct
import time
from typing import Callable, Iterator, Optional

from builtin_interfaces.msg import Time as TimeMessage
from geometry_msgs.msg import Point
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from .messages import decode_float64, Float64ArrayDecoder, joint_state_stamp, JointStateDecoder
from .messages import labelled_array_encoder, split_stamp
from .parameters import joint_names_check, NodeParameter, NodeParameters, positive_check
from .runtime import destroy_on_failure, follow_clock, HISTORY_DEPTH, QOS_DEPTH
from .runtime import quiet_after_shutdown, take_over_clock
from .. import topics
from ..codec import MarkerArrayStream, MarkerFields
from ..core.config import Bound, CraneConfig
from ..core.scene import ARROW, CUBE, FRAME, LINE, NAMES, scene, SPHERE, TEXT
from ..core.units import NANOSECONDS

IDENTITY = (0.0, 0.0, 0.0, 1.0)  # the markers' orientation (x, y, z, w)
# crane/theta (the true masses, constant for a run) goes out with the first markers, then with
# the first markers of each second and whenever the masses change: enough for a plot against
# theta_hat, and 1 message a second where 30 took 1.4 % of the lockstep demo loop's time
TRUE_THETA_PERIOD = NANOSECONDS
# the frames kept for a recording are drawn at the latest when there are this many (55 min of
# simulated time at 30 Hz, about 13 MB kept)
KEPT_FRAMES_LIMIT = 100_000
MARKER_TYPES = {CUBE: Marker.CUBE, SPHERE: Marker.SPHERE, LINE: Marker.LINE_STRIP,
                ARROW: Marker.ARROW, TEXT: Marker.TEXT_VIEW_FACING}


class KeptFrames:
    """
    Frames kept to be drawn later: stamp, joint positions and the inputs' bytes, in one buffer.

    Copied, not referenced: a list of the frames holding the published messages (the
    set-point, command and theta_hat of 3 steps in 10) kept them alive, and the lockstep demo
    loop ran 1.6 % slower by 100 s of simulated time (10 pairs of 10,001 steps: 5.4 % against
    3.8 % with nothing kept; 2.1 % with this buffer).
    """

    _FRAME = struct.Struct('<qdd3i')  # stamp, q1, q2, the inputs' lengths (-1: none)

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.count = 0

    def __len__(self) -> int:
        return self.count

    def append(self, stamp: int, q1: float, q2: float, setpoint: Optional[bytes],
               command: Optional[bytes], theta_hat: Optional[bytes]) -> None:
        buffer = self._buffer
        buffer += self._FRAME.pack(stamp, q1, q2, -1 if setpoint is None else len(setpoint),
                                   -1 if command is None else len(command),
                                   -1 if theta_hat is None else len(theta_hat))
        for message in (setpoint, command, theta_hat):
            if message is not None:
                buffer += message
        self.count += 1

    def take(self) -> Iterator[tuple]:
        """Yield the frames, (stamp, q1, q2, setpoint, command, theta_hat), and forget them."""
        buffer, self._buffer, self.count = self._buffer, bytearray(), 0
        offset = 0
        while offset < len(buffer):
            stamp, q1, q2, *lengths = self._FRAME.unpack_from(buffer, offset)
            offset += self._FRAME.size
            inputs = []
            for length in lengths:
                inputs.append(None if length < 0 else bytes(buffer[offset:offset + length]))
                offset += max(length, 0)
            yield (stamp, q1, q2, *inputs)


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
                      else 'must be a port number, 0..65535', Bound(low=0.0, high=65535.0)),
        NodeParameter('foxglove_host', '127.0.0.1', 'Address the Foxglove server binds to '
                      '(0.0.0.0 to reach it from another machine).',
                      lambda host: None if host else 'must not be empty'),
    ]


def marker_fields(primitives, frame_id: str, sec: int, nanosec: int) -> list:
    """
    Return the markers of a scene, by name: ADD for each primitive, DELETE for the others.

    Marker ids are the index in :data:`NAMES`, so that an input that went away (no set-point
    yet, a non-finite force) removes its marker. The scene's numbers are floats already.
    """
    shown = {primitive.name: primitive for primitive in primitives}
    markers = []
    for index, name in enumerate(NAMES):
        primitive = shown.get(name)
        if primitive is None:
            markers.append(MarkerFields(sec, nanosec, frame_id, name, index, Marker.ARROW,
                                        Marker.DELETE))
        else:
            markers.append(MarkerFields(
                sec, nanosec, frame_id, name, index, MARKER_TYPES[primitive.kind], Marker.ADD,
                primitive.position, IDENTITY, primitive.scale, primitive.color,
                primitive.points, primitive.text))
    return markers


UNCHANGED = (None, (), None)  # a marker's (position, points, text) as in its layout


def encode_scene(stream: MarkerArrayStream, primitives, frame_id: str, sec: int,
                 nanosec: int) -> bytes:
    """
    Return the serialized MarkerArray of :func:`marker_fields` (the same bytes), by ``stream``.

    A layout is which primitives there are, their kinds, sizes, colours, numbers of points and
    lengths of text; a scene differs from the last of its layout in the stamp, the positions,
    the points and the texts only.
    """
    shown = {primitive.name: primitive for primitive in primitives}
    key: list = [frame_id]
    changes = []
    for name in NAMES:
        primitive = shown.get(name)
        if primitive is None:
            key.append(None)
            changes.append(UNCHANGED)
        else:
            text = primitive.text.encode('utf-8')
            key.append((primitive.kind, primitive.scale, primitive.color,
                        len(primitive.points), len(text)))
            changes.append((primitive.position, primitive.points, text))
    return stream.encode(tuple(key), sec, nanosec, changes,
                         lambda: marker_fields(primitives, frame_id, sec, nanosec))


def marker(primitive, frame_id: str, stamp: TimeMessage, index: int) -> Marker:
    """Return the visualization_msgs/Marker of one scene primitive (as rclpy objects)."""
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
    def __init__(self, subscribe: bool = True, wall_bound: bool = False, **kwargs) -> None:
        """
        Build the node; ``subscribe=False``: no subscriptions, :attr:`feeds` and :attr:`sources`.

        For a composition that hands the inputs over at the publishers (bringup), without a
        DDS subscription and a callback each: :attr:`feeds` maps joint_states to the callback
        that takes its serialized messages, and :attr:`sources` each other input to what takes
        a function returning its newest serialized message (None before the first), read only
        when it is needed. The node's time is then the joint states' stamp (the plant's clock,
        simulated time in the lockstep); under ``use_sim_time`` its clock is set to it at each
        publication.

        ``wall_bound``: publish also at most ``rate`` times per second of the wall clock, for a
        simulation that runs faster than real time (the lockstep bringup, at 30 times real
        time: a screen shows 30 frames a second of the wall clock, not 900). The frames due on
        the node clock in between are kept for a recording (:meth:`keep_frames_for`).
        """
        super().__init__('visualizer', **kwargs)
        self.parameters = NodeParameters(self, visualizer_parameters(), self._reconfigure)
        self._reconfigure(self.parameters.config, set())
        self.position: Optional[tuple] = None  # (q1, q2)
        # the newest set-point, command and theta_hat as received (serialized): decoded only
        # when the markers are published, at ``rate``, not at every message
        self._inputs: dict = {topics.REFERENCE: None, topics.EFFORT_COMMANDS: None,
                              topics.THETA_HAT: None}
        self._sources: dict = {}  # topic -> what returns its newest message (read at the source)
        self._set_clock = None  # at the source under use_sim_time: sets the node clock
        self._command_decoder = Float64ArrayDecoder()
        self._theta_hat_decoder = Float64ArrayDecoder()
        self.next_due: Optional[int] = None  # ns on the node clock: the next publication
        self.published = 0  # MarkerArrays published (live)
        self.wall_bound = wall_bound
        self._wall_due: Optional[int] = None  # ns of time.monotonic_ns: the next live frame
        self._record_late: Optional[Callable[[bytes, int], None]] = None
        self.kept = KeptFrames()  # the frames due but not live, for the recording (draw_kept)
        self.drawn_late = 0  # MarkerArrays of kept frames drawn for the recording
        self.marker_stream = MarkerArrayStream()
        self._theta_sent: Optional[tuple] = None  # the masses last sent on crane/theta
        self._theta_due: Optional[int] = None  # ns on the node clock: when they go out again
        self.theta_encoder = labelled_array_encoder(topics.TRUE_THETA_LABELS)
        self.markers_publisher = self.create_publisher(
            MarkerArray, topics.relative(topics.MARKERS), HISTORY_DEPTH)
        self.theta_publisher = self.create_publisher(
            Float64MultiArray, topics.relative(topics.TRUE_THETA), HISTORY_DEPTH)
        inputs = {topics.JOINT_STATES: (JointState, self._on_joint_state),
                  topics.REFERENCE: (Float64, self._on_reference),
                  topics.EFFORT_COMMANDS: (Float64MultiArray, self._on_command),
                  topics.THETA_HAT: (Float64MultiArray, self._on_theta_hat)}
        if subscribe:
            follow_clock(self)
            for topic, (message_type, callback) in inputs.items():
                self.create_subscription(message_type, topics.relative(topic),
                                         callback, QOS_DEPTH, raw=True)
            self.feeds: dict = {}
            self.sources: dict = {}
        else:  # read at the source (bringup)
            def source(topic):
                return lambda newest: self._sources.__setitem__(topic, newest)

            self.feeds = {self.resolve_topic_name(topics.relative(topics.JOINT_STATES)):
                          self._on_joint_state_at_source}
            self.sources = {self.resolve_topic_name(topics.relative(topic)): source(topic)
                            for topic in self._inputs}
            if self.get_parameter('use_sim_time').value:
                self._set_clock = take_over_clock(self).set_ros_time_override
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

    def _on_joint_state(self, data: bytes) -> None:
        """Take a joint state received, at the time of the node clock."""
        self._on_joint_state_at(data, self.get_clock().now().nanoseconds)

    def _on_joint_state_at_source(self, data: bytes) -> None:
        """Take a joint state handed over by its publisher (bringup), at its stamp."""
        self._on_joint_state_at(data, joint_state_stamp(data))

    def _on_joint_state_at(self, data: bytes, now: int) -> None:
        due = self.next_due
        if due is not None and now < due and due - now <= self.period:
            return  # (a clock that jumped back by more than a period publishes at once)
        self._draw(data, now, due)

    @quiet_after_shutdown
    def _draw(self, data: bytes, now: int, due: Optional[int]) -> None:
        # decoded only when due: at 30 Hz of a 100 Hz input, 7 of 10 are not
        stamp, names, position, velocity, effort = self.decoder.decode(data)
        try:
            trolley, swing = (names.index(name) for name in self.joints)
            q1, q2 = position[trolley], position[swing]
        except (ValueError, IndexError):
            return  # not the crane's joints: nothing to draw
        if not (math.isfinite(q1) and math.isfinite(q2)):
            return
        self.position = (q1, q2)
        # at most one publication per period, in phase: 30 Hz of a 100 Hz input is 30 Hz
        resync = due is None or now < due or now >= due + self.period
        self.next_due = now + self.period if resync else due + self.period
        if self._live_frame():
            self.publish(now)
            if self.live is not None:
                self.live.ros_message(topics.JOINT_STATES, now, data)
            return
        if self._record_late is not None:
            self.kept.append(now, q1, q2, self._newest(topics.REFERENCE),
                             self._newest(topics.EFFORT_COMMANDS), self._newest(topics.THETA_HAT))
            if len(self.kept) >= KEPT_FRAMES_LIMIT:
                self.draw_kept()
        if self.theta is not None:
            self._publish_theta(now)

    def _live_frame(self) -> bool:
        """Return whether a frame due now goes out live (always, unless ``wall_bound``)."""
        if not self.wall_bound:
            return True
        wall = time.monotonic_ns()
        if self._wall_due is not None and wall < self._wall_due:
            return False
        self._wall_due = wall + self.period
        return True

    def keep_frames_for(self, record_late: Callable[[bytes, int], None]) -> None:
        """
        Keep the frames that are not live (``wall_bound``) for ``record_late(data, stamp)``.

        :meth:`draw_kept` draws them (bringup: when the run ends, before the recording is
        closed; at the latest every KEPT_FRAMES_LIMIT frames), each MarkerArray stamped and
        recorded at its time on the node clock: the recording has every frame at ``rate``,
        the loop only keeps their inputs (the drawing was 12 % of the lockstep loop's time,
        docs/ros.md).
        """
        self._record_late = record_late

    def draw_kept(self) -> int:
        """Draw the kept frames for the recording; return how many."""
        frame_id = self.parameters.values['frame_id']
        drawn = 0
        for now, q1, q2, setpoint, command, theta_hat in self.kept.take():
            sec, nanosec = split_stamp(now)
            self._record_late(encode_scene(
                self.marker_stream, self._scene(q1, q2, setpoint, command, theta_hat),
                frame_id, sec, nanosec), now)
            drawn += 1
        self.drawn_late += drawn
        return drawn

    def _on_reference(self, data: bytes) -> None:
        self._inputs[topics.REFERENCE] = data

    def _on_command(self, data: bytes) -> None:
        self._inputs[topics.EFFORT_COMMANDS] = data

    def _on_theta_hat(self, data: bytes) -> None:
        self._inputs[topics.THETA_HAT] = data

    def _newest(self, topic: str) -> Optional[bytes]:
        source = self._sources.get(topic)
        return source() if source is not None else self._inputs[topic]

    @property
    def setpoint(self) -> Optional[float]:
        """Return the newest x_1d received (None before the first)."""
        return self._setpoint(self._newest(topics.REFERENCE))

    @property
    def force(self) -> Optional[float]:
        """Return the newest trolley force commanded (None before, or if not one number)."""
        return self._force(self._newest(topics.EFFORT_COMMANDS))

    @property
    def theta_hat(self) -> Optional[list]:
        """Return the newest theta_hat received (None before the first)."""
        return self._theta_hat(self._newest(topics.THETA_HAT))

    @staticmethod
    def _setpoint(data: Optional[bytes]) -> Optional[float]:
        return None if data is None else decode_float64(data)

    def _force(self, data: Optional[bytes]) -> Optional[float]:
        values = [] if data is None else self._command_decoder.decode(data)
        return values[0] if len(values) == 1 else None

    def _theta_hat(self, data: Optional[bytes]) -> Optional[list]:
        return None if data is None else self._theta_hat_decoder.decode(data)

    def _scene(self, q1: float, q2: float, setpoint: Optional[bytes], command: Optional[bytes],
               theta_hat: Optional[bytes]) -> list:
        """Return the scene of these joint positions and serialized inputs."""
        return scene(q1, q2, self.cable_length, self._setpoint(setpoint), self._force(command),
                     self._theta_hat(theta_hat), self.theta)

    def primitives(self) -> list:
        """Return the scene of the newest inputs (empty before the first joint state)."""
        if self.position is None:
            return []
        return self._scene(*self.position, self._newest(topics.REFERENCE),
                           self._newest(topics.EFFORT_COMMANDS), self._newest(topics.THETA_HAT))

    def publish(self, now: int) -> None:
        """Publish the markers (and the true masses) stamped ``now`` ns."""
        if self._set_clock is not None:  # at the source: the node clock follows the stamps
            self._set_clock(Time(nanoseconds=now, clock_type=ClockType.ROS_TIME))
        primitives = self.primitives()
        sec, nanosec = split_stamp(now)
        data = encode_scene(self.marker_stream, primitives, self.parameters.values['frame_id'],
                            sec, nanosec)
        self.markers_publisher.publish(data)
        if self.theta is not None:
            self._publish_theta(now)
        if self.live is not None:
            self.live.ros_message(topics.MARKERS, now, data)
            self.live.scene(now, primitives, self.parameters.values['frame_id'])
        self.published += 1

    def _publish_theta(self, now: int) -> None:
        due = self._theta_due
        if self.theta == self._theta_sent and due is not None and \
                due - TRUE_THETA_PERIOD <= now < due:
            return
        self.theta_publisher.publish(self.theta_encoder.encode(self.theta))
        self._theta_sent = self.theta
        in_phase = due is not None and due <= now < due + TRUE_THETA_PERIOD
        self._theta_due = due + TRUE_THETA_PERIOD if in_phase else now + TRUE_THETA_PERIOD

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
