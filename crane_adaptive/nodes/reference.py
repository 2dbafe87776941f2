"""
``reference``: publishes the trolley set-point x_1d of (4.35), or a constant one.

Publishes ``reference`` (std_msgs/Float64, x_1d [m]) and ``reference_stamped``
(sensor_msgs/JointState: one joint, the trolley joint; position = x_1d, header.stamp = the
time it holds for). The stamped variant lets the controller pair each joint state with the
set-point of the same instant (``reference_sync``), which makes lockstep runs deterministic.

- ``use_sim_time``: publishes on every /clock tick, x_1d at the clock's time (so that every
  control step of a lockstep run has its set-point; ``rate`` applies on the wall clock only).
- wall clock: a timer at ``rate`` Hz, x_1d integrated over the elapsed time.

x_1d(t0) = simulation.initial_state[0]: the trolley starts on its set-point. A clock that
jumps backwards (a simulation restart) restarts the profile.
"""

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .messages import float64_encoder, joint_state_encoder, split_stamp
from .parameters import NodeParameter, NodeParameters, positive_check
from .runtime import destroy_on_failure, follow_clock, HISTORY_DEPTH, quiet_after_shutdown
from .. import topics
from ..core.config import Bound, CraneConfig, NEW_REFERENCE
from ..core.reference import SetpointGenerator
from ..core.units import NANOSECONDS


def reference_parameters() -> list:
    """Return the reference node's own parameters (besides the library configuration)."""
    return [
        NodeParameter('rate', 100.0, 'Publication rate on the wall clock [Hz].',
                      positive_check, Bound(low=0.0, low_inclusive=False)),
        NodeParameter('trolley_joint', topics.TROLLEY_JOINT,
                      'Joint name in reference_stamped.',
                      lambda name: None if name else 'must not be empty'),
    ]


class ReferenceNode(Node):
    """The set-point generator (see the module docstring)."""

    @destroy_on_failure
    def __init__(self, **kwargs) -> None:
        super().__init__('reference', **kwargs)
        self.parameters = NodeParameters(self, reference_parameters(), self._reconfigure)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.generator = self._new_generator(self.parameters.config)
        self.last_stamp = self._start_stamp()
        self.published = 0
        self.publisher = self.create_publisher(Float64, topics.relative(topics.REFERENCE),
                                               HISTORY_DEPTH)
        self.stamped_publisher = self.create_publisher(
            JointState, topics.relative(topics.REFERENCE_STAMPED), HISTORY_DEPTH)
        self.float64_encoder = float64_encoder()
        self.stamped_encoder = joint_state_encoder([self.parameters.values['trolley_joint']],
                                                   position_only=True)
        if self.sim_time:
            follow_clock(self, self._publish_at)
            self.timer = None
        else:
            self.timer = self.create_timer(1.0 / self.parameters.values['rate'], self._on_timer)

    @staticmethod
    def _new_generator(config: CraneConfig) -> SetpointGenerator:
        return SetpointGenerator(config.reference, config.controller.initial_time,
                                 config.simulation.initial_state[0])

    def _start_stamp(self) -> int | None:
        """t0 in simulated time (a missed first tick is integrated over); none on the wall."""
        if not self.sim_time:
            return None
        return int(round(self.parameters.config.controller.initial_time * NANOSECONDS))

    def _on_timer(self) -> None:
        self._publish_at(self.get_clock().now().nanoseconds)

    @quiet_after_shutdown
    def _publish_at(self, stamp: int) -> None:
        last = self.last_stamp
        if last is not None and stamp < last:
            self.get_logger().warning('the clock jumped backwards; restarting the profile')
            self.generator = self._new_generator(self.parameters.config)
            last = self._start_stamp()
        if last is not None and stamp > last:
            self.generator.advance((stamp - last) / NANOSECONDS)
        self.last_stamp = stamp
        value = self.generator.value
        self.publisher.publish(self.float64_encoder.encode((value,)))
        sec, nanosec = split_stamp(stamp)
        self.stamped_publisher.publish(self.stamped_encoder.encode((sec,), (nanosec,), (value,)))
        self.published += 1

    def _reconfigure(self, config: CraneConfig, names: set) -> None:
        """Apply a profile change from the next sample, from the current x_1d and its speed."""
        if 'trolley_joint' in names:
            self.stamped_encoder = joint_state_encoder(
                [self.parameters.values['trolley_joint']], position_only=True)
        if 'rate' in names and self.timer is not None:
            self.timer.timer_period_ns = int(NANOSECONDS / self.parameters.values['rate'])
        at_run_time = self.parameters.at_run_time
        if any(NEW_REFERENCE in at_run_time.get(name, ()) for name in names):
            generator = self.generator  # mid-move x_1d' goes on (a jerk limit restarts it)
            self.generator = SetpointGenerator(config.reference, generator.time,
                                               generator.value, generator.velocity)


def main(args=None, signals=None) -> int:
    """``ros2 run crane_adaptive reference``."""
    from .runtime import run_nodes
    return run_nodes([ReferenceNode], args, signals=signals)
