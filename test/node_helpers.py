"""
Helpers shared by the node tests: in-process nodes, spinning, messages as CDR bytes.

The tests run the nodes in-process on one EventsExecutor of an isolated Context (the
``ros_context`` fixture) and talk to them over real DDS on localhost, or call their raw
subscription callbacks directly with serialized messages. :class:`NodeRig` destroys every
node it holds on exit, whatever happened in the test.
"""

from dataclasses import dataclass, field
import time
from typing import Callable, Optional, Sequence

from crane_adaptive import topics
from crane_adaptive.nodes.messages import decode_float64_array, split_stamp
from crane_adaptive.nodes.recorder import TappedPublisher
from crane_adaptive.nodes.runtime import make_executor
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
LOG_WARN, LOG_ERROR = 30, 40  # rcl_interfaces/Log levels
# /rosout is transient local: a late subscriber still gets what was logged before.
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def overrides(values: dict) -> list:
    """Turn ``{'safety.max_effort': 500.0}`` into a parameter_overrides list."""
    return [Parameter(name, value=value) for name, value in values.items()]


def spin_until(executor, condition: Callable[[], bool], timeout: float = 30.0,
               what: str = 'the condition') -> None:
    """Spin ``executor`` until ``condition()`` holds; fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out after {timeout:g} s waiting for {what}'
        executor.spin_once(timeout_sec=0.01)


def connected(nodes: Sequence) -> bool:
    """
    Tell whether the in-process nodes are matched with each other.

    Every publisher has at least as many subscriptions as the nodes hold on its topic, and
    every subscription at least as many publishers (the rule of Bringup.connected).
    """
    subscribers: dict = {}
    publishers: dict = {}
    for node in nodes:
        for subscription in node.subscriptions:
            subscribers[subscription.topic_name] = subscribers.get(subscription.topic_name, 0) + 1
        for publisher in node.publishers:
            publishers[publisher.topic_name] = publishers.get(publisher.topic_name, 0) + 1
    for node in nodes:
        for publisher in node.publishers:
            if publisher.get_subscription_count() < subscribers.get(publisher.topic_name, 0):
                return False
        for subscription in node.subscriptions:
            if subscription.get_publisher_count() < publishers.get(subscription.topic_name, 0):
                return False
    return True


class NodeRig:
    """
    Nodes on one executor of ``context``, destroyed on :meth:`close`.

    The executor is an EventsExecutor unless told; a rig with a recorder takes
    ``executor='single'``: the recorder's callbacks take the message info, which the
    EventsExecutor cannot give.

    Use as a context manager; a node is registered for clean-up as soon as :meth:`add` gets
    it, so a failure in building the next one still destroys it.
    """

    def __init__(self, context, executor: str = 'events') -> None:
        self.context = context
        self.executor = make_executor(executor, context)
        self.nodes: list = []

    def add(self, node):
        """Register ``node`` for clean-up and spin it; return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, condition: Callable[[], bool], timeout: float = 30.0,
                   what: str = 'the condition') -> None:
        """Spin until ``condition()`` holds; fail after ``timeout`` seconds."""
        spin_until(self.executor, condition, timeout, what)

    def wait_connected(self, timeout: float = 30.0) -> None:
        """Spin until every node is matched with the others (see :func:`connected`)."""
        self.spin_until(lambda: connected(self.nodes), timeout, 'the nodes to connect')

    def spin_steps(self, plant, steps: int, timeout: float = 30.0) -> None:
        """Spin until ``plant`` has published ``steps`` more steps (its time, not the wall's)."""
        target = plant.steps_published + steps
        self.spin_until(lambda: plant.steps_published >= target, timeout,
                        f'{steps} more steps of the plant')

    def spin_for(self, seconds: float) -> None:
        """
        Spin for ``seconds`` of wall time: to pace a stimulus (samples at about a rate).

        Not a wait for a condition: wait with :meth:`spin_until` or :meth:`spin_steps`.
        """
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(deadline - time.monotonic(), 0)))

    def close(self) -> None:
        """Destroy every node and shut the executor down."""
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes = []
        self.executor.shutdown(timeout_sec=1.0)

    def __enter__(self) -> 'NodeRig':
        """Return the rig."""
        return self

    def __exit__(self, *exc_info) -> None:
        """Destroy the nodes."""
        self.close()


@dataclass
class Diagnostic:
    """One controller status from /diagnostics."""

    level: int
    message: str
    values: dict = field(default_factory=dict)


def diagnostic(array: DiagnosticArray) -> Diagnostic:
    """Return the first status of a DiagnosticArray, the level as an int."""
    status = array.status[0]
    return Diagnostic(ord(status.level), status.message,
                      {item.key: item.value for item in status.values})


class Listener(Node):
    """A node that collects what arrives on the topics it is told to :meth:`listen` to."""

    def __init__(self, context, name: str = 'listener', **kwargs) -> None:
        super().__init__(name, context=context, **kwargs)

    def listen(self, topic: str, message_type, convert: Optional[Callable] = None,
               qos=100) -> list:
        """Subscribe ``topic``; return the list that receives each (converted) message."""
        received: list = []
        if convert is None:
            self.create_subscription(message_type, topic, received.append, qos)
        else:
            self.create_subscription(message_type, topic,
                                     lambda message: received.append(convert(message)), qos)
        return received

    def commands(self, topic: str = topics.EFFORT_COMMANDS) -> list:
        """Collect the effort commands as lists of floats."""
        return self.listen(topic, Float64MultiArray, lambda message: list(message.data))

    def diagnostics(self) -> list:
        """Collect the /diagnostics statuses as :class:`Diagnostic`."""
        return self.listen(topics.DIAGNOSTICS, DiagnosticArray, diagnostic)

    def log(self, node_name: str) -> list:
        """Collect the /rosout messages of ``node_name`` as (level, text)."""
        received: list = []

        def keep(message: Log) -> None:
            if message.name == node_name:
                received.append((message.level, message.msg))
        self.create_subscription(Log, '/rosout', keep, ROSOUT_QOS)
        return received

    def connected(self) -> bool:
        """Tell whether every subscription of this node has a publisher."""
        return all(subscription.get_publisher_count() > 0
                   for subscription in self.subscriptions)


class RecordingPublisher(TappedPublisher):
    """The node's publisher behind a tap that keeps, decoded, each message that goes out."""

    def __init__(self, publisher, decode: Callable = decode_float64_array) -> None:
        self.messages: list = []
        super().__init__(publisher, lambda data: self.messages.append(decode(data)))


def count_callbacks(node) -> dict:
    """
    Count the messages each subscription of ``node`` has handled, by topic.

    The callbacks are wrapped in place; the executor calls the wrapped one.
    """
    counts: dict = {}
    for subscription in node.subscriptions:
        topic = subscription.topic_name
        counts[topic] = 0

        def counted(data, callback=subscription.callback, topic=topic):
            try:
                callback(data)
            finally:
                counts[topic] += 1
        subscription.callback = counted
    return counts


# -- messages ---------------------------------------------------------------------------------

def joint_state(stamp: int, position: Sequence[float], velocity: Sequence[float] = (),
                effort: Sequence[float] = (),
                names: Sequence[str] = topics.JOINT_NAMES) -> JointState:
    """Build a JointState stamped ``stamp`` ns."""
    message = JointState(name=list(names), position=list(position),
                         velocity=list(velocity), effort=list(effort))
    message.header.stamp.sec, message.header.stamp.nanosec = split_stamp(stamp)
    return message


def joint_state_bytes(stamp: int, position: Sequence[float], velocity: Sequence[float] = (),
                      effort: Sequence[float] = (),
                      names: Sequence[str] = topics.JOINT_NAMES) -> bytes:
    """Serialize a JointState stamped ``stamp`` ns."""
    return serialize_message(joint_state(stamp, position, velocity, effort, names))


def float64_bytes(value: float) -> bytes:
    """Serialize a std_msgs/Float64."""
    return serialize_message(Float64(data=value))


def command_bytes(values: Sequence[float]) -> bytes:
    """Serialize a std_msgs/Float64MultiArray (no layout)."""
    return serialize_message(Float64MultiArray(data=list(values)))
