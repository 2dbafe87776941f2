"""
What the crane looks like: the URDF text and the scene primitives of one instant (no ROS).

The frame is the URDF's ``world``: x along the rail, z up, the trolley's pivot at the origin
when q1 = 0. The payload hangs at (q1 + l sin q2, 0, -l cos q2), as in the model (2.1): a
positive q2 swings it toward +x. In the URDF that is a revolute joint about -y (a right-hand
rotation by q2 about -y takes (0, 0, -l) to (l sin q2, 0, -l cos q2)).

:func:`scene` maps one state to :class:`Primitive` s (cubes, spheres, lines, arrows, text);
the ``visualizer`` node turns them into visualization_msgs/Marker s, its Foxglove server into
SceneUpdate entities, and ``crane-adaptive animate`` draws them.
"""

import math
from typing import NamedTuple, Optional, Sequence

FRAME = 'world'
RAIL_HALF_LENGTH = 15.0  # m: the paper's set-point goes to +-10 m
TROLLEY_SIZE = (0.6, 0.4, 0.25)  # m
PAYLOAD_DIAMETER = 0.3  # m
ROPE_WIDTH = 0.02  # m
FORCE_SCALE = 1.0 / 2000.0  # m of arrow per N
TEXT_HEIGHT = 0.25  # m
SETPOINT_HEIGHT = 0.5  # m
# crane-adaptive animate's defaults: 10 x real time, a frame every 0.5 s of simulated time
# (4 frames per swing of the paper's 2 s pendulum)
ANIMATION_SPEED = 10.0
ANIMATION_FPS = 20.0

# RGBA colours
RAIL_COLOR = (0.45, 0.45, 0.5, 1.0)
TROLLEY_COLOR = (0.15, 0.35, 0.8, 1.0)
ROPE_COLOR = (0.1, 0.1, 0.1, 1.0)
PAYLOAD_COLOR = (0.9, 0.55, 0.1, 1.0)
SETPOINT_COLOR = (0.1, 0.7, 0.2, 0.8)
FORCE_COLOR = (0.85, 0.1, 0.1, 1.0)
TEXT_COLOR = (1.0, 1.0, 1.0, 1.0)

# primitive kinds
CUBE = 'cube'
SPHERE = 'sphere'
LINE = 'line'
ARROW = 'arrow'
TEXT = 'text'

# the primitives' names (marker namespaces, scene entity ids), in the order scene() gives them
NAMES = ('rail', 'trolley', 'rope', 'payload', 'setpoint', 'force', 'theta_hat')


class Primitive(NamedTuple):
    """
    One shape of the scene, in the ``world`` frame.

    ``position`` is the centre (cube, sphere, text); ``points`` the ends of a line or an
    arrow (tail, head); ``scale`` the size along x, y, z (a line's or an arrow shaft's width
    in x; a text's height in z).
    """

    name: str
    kind: str
    position: tuple = (0.0, 0.0, 0.0)
    scale: tuple = (1.0, 1.0, 1.0)
    color: tuple = (1.0, 1.0, 1.0, 1.0)
    points: tuple = ()
    text: str = ''


def payload_position(q1: float, q2: float, cable_length: float) -> tuple:
    """Return the payload's (x, y, z) for trolley position q1 and swing angle q2 (2.1)."""
    return (q1 + cable_length * math.sin(q2), 0.0, -cable_length * math.cos(q2))


def arrow_pose(tail: Sequence[float], head: Sequence[float]) -> tuple:
    """
    Return (length, quaternion (x, y, z, w)) of an arrow from ``tail`` to ``head``.

    The quaternion turns +x onto the arrow's direction (the frame of a SceneUpdate arrow);
    a zero-length arrow keeps the identity.
    """
    direction = [head[index] - tail[index] for index in range(3)]
    length = math.sqrt(sum(value * value for value in direction))
    if length == 0.0:
        return 0.0, (0.0, 0.0, 0.0, 1.0)
    dx, dy, dz = (value / length for value in direction)
    if dx < -1.0 + 1e-12:  # opposite to +x: half a turn about z
        return length, (0.0, 0.0, 1.0, 0.0)
    # half-way quaternion between +x and d: axis x cross d = (0, -dz, dy), w = 1 + x.d
    x, y, z, w = 0.0, -dz, dy, 1.0 + dx
    norm = math.sqrt(y * y + z * z + w * w)
    return length, (x / norm, y / norm, z / norm, w / norm)


def theta_text(theta_hat: Optional[Sequence[float]],
               theta: Optional[Sequence[float]] = None) -> str:
    """Return the estimate (and the true masses when known) as a label."""
    lines = []
    if theta_hat is not None and len(theta_hat) >= 2:
        lines.append(f'M_hat = {theta_hat[0]:.0f} kg, m_hat = {theta_hat[1]:.0f} kg')
    if theta is not None and len(theta) >= 2:
        lines.append(f'M = {theta[0]:.0f} kg, m = {theta[1]:.0f} kg')
    return '\n'.join(lines)


def scene(q1: float, q2: float, cable_length: float, setpoint: Optional[float] = None,
          force: Optional[float] = None, theta_hat: Optional[Sequence[float]] = None,
          theta: Optional[Sequence[float]] = None) -> list:
    """
    Return the primitives of the crane at one instant.

    Rail, trolley, rope and payload always; the set-point x_1d, the force arrow (FORCE_SCALE
    m per N, from the trolley along x) and the label of theta_hat (with the true masses
    ``theta`` when known) when given.
    """
    payload = payload_position(q1, q2, cable_length)
    trolley = (q1, 0.0, 0.0)
    primitives = [
        Primitive('rail', CUBE, (0.0, 0.0, TROLLEY_SIZE[2] / 2 + 0.05),
                  (2 * RAIL_HALF_LENGTH, 0.1, 0.1), RAIL_COLOR),
        Primitive('trolley', CUBE, trolley, TROLLEY_SIZE, TROLLEY_COLOR),
        Primitive('rope', LINE, scale=(ROPE_WIDTH, 0.0, 0.0), color=ROPE_COLOR,
                  points=(trolley, payload)),
        Primitive('payload', SPHERE, payload, (PAYLOAD_DIAMETER,) * 3, PAYLOAD_COLOR),
    ]
    if setpoint is not None and math.isfinite(setpoint):
        primitives.append(Primitive(
            'setpoint', ARROW, scale=(0.05, 0.12, 0.15), color=SETPOINT_COLOR,
            points=((setpoint, 0.0, TROLLEY_SIZE[2] / 2 + SETPOINT_HEIGHT),
                    (setpoint, 0.0, TROLLEY_SIZE[2] / 2))))
    if force is not None and math.isfinite(force):
        primitives.append(Primitive(
            'force', ARROW, scale=(0.05, 0.12, 0.15), color=FORCE_COLOR,
            points=(trolley, (q1 + FORCE_SCALE * force, 0.0, 0.0))))
    label = theta_text(theta_hat, theta)
    if label:
        primitives.append(Primitive(
            'theta_hat', TEXT, (q1, 0.0, TROLLEY_SIZE[2] / 2 + SETPOINT_HEIGHT + 0.5),
            (0.0, 0.0, TEXT_HEIGHT), TEXT_COLOR, text=label))
    return primitives


def urdf(cable_length: float = 1.0, name: str = 'crane',
         joints: Sequence[str] = ('trolley_joint', 'payload_swing_joint')) -> str:
    """
    Return the URDF of the crane: rail (fixed to ``world``), trolley, rope and payload.

    ``joints`` names the prismatic trolley joint (along x) and the revolute swing joint
    (about -y, so that a positive angle swings the payload toward +x, as in (2.1)).
    """
    if not (math.isfinite(cable_length) and cable_length > 0.0):
        raise ValueError(f'cable_length must be positive and finite, got {cable_length!r}')
    length = f'{cable_length:g}'
    half = f'{cable_length / 2:g}'
    trolley_joint, swing_joint = joints
    sx, sy, sz = TROLLEY_SIZE
    rail_z = sz / 2 + 0.05

    def rgba(color: tuple) -> str:
        return ' '.join(f'{value:g}' for value in color)

    return f"""<?xml version="1.0"?>
<!-- The 2D overhead crane of crane_adaptive (crane_adaptive.core.scene.urdf, l = {length} m).
     x along the rail, z up; the payload at (q1 + l sin q2, 0, -l cos q2), as in (2.1). -->
<robot name="{name}">
  <material name="rail"><color rgba="{rgba(RAIL_COLOR)}"/></material>
  <material name="trolley"><color rgba="{rgba(TROLLEY_COLOR)}"/></material>
  <material name="rope"><color rgba="{rgba(ROPE_COLOR)}"/></material>
  <material name="payload"><color rgba="{rgba(PAYLOAD_COLOR)}"/></material>
  <link name="{FRAME}"/>
  <link name="rail">
    <visual>
      <origin xyz="0 0 {rail_z:g}" rpy="0 0 0"/>
      <geometry><box size="{2 * RAIL_HALF_LENGTH:g} 0.1 0.1"/></geometry>
      <material name="rail"/>
    </visual>
  </link>
  <joint name="rail_joint" type="fixed">
    <parent link="{FRAME}"/>
    <child link="rail"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="trolley">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="{sx:g} {sy:g} {sz:g}"/></geometry>
      <material name="trolley"/>
    </visual>
  </link>
  <joint name="{trolley_joint}" type="prismatic">
    <parent link="rail"/>
    <child link="trolley"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="{-RAIL_HALF_LENGTH:g}" upper="{RAIL_HALF_LENGTH:g}" effort="1e5" velocity="10"/>
  </joint>
  <link name="payload">
    <visual>
      <origin xyz="0 0 -{half}" rpy="0 0 0"/>
      <geometry><cylinder radius="{ROPE_WIDTH / 2:g}" length="{length}"/></geometry>
      <material name="rope"/>
    </visual>
    <visual>
      <origin xyz="0 0 -{length}" rpy="0 0 0"/>
      <geometry><sphere radius="{PAYLOAD_DIAMETER / 2:g}"/></geometry>
      <material name="payload"/>
    </visual>
  </link>
  <joint name="{swing_joint}" type="revolute">
    <parent link="trolley"/>
    <child link="payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="0" velocity="10"/>
  </joint>
</robot>
"""
