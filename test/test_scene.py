"""The crane's URDF and scene geometry: the joints and the sign convention of the model (2.1)."""

import math
from pathlib import Path
import xml.etree.ElementTree as ElementTree

from crane_adaptive import topics
from crane_adaptive.core.config import load_config
from crane_adaptive.core.scene import NAMES, payload_position, scene, urdf
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_URDF = ROOT / 'urdf' / 'crane.urdf'


def _vector(text: str) -> np.ndarray:
    return np.array([float(value) for value in text.split()])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the right-hand rotation by ``angle`` about the unit ``axis``."""
    axis = axis / np.linalg.norm(axis)
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                      [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


def _rpy(values: np.ndarray) -> np.ndarray:
    roll, pitch, yaw = values
    return (_rotation(np.array([0.0, 0.0, 1.0]), yaw) @ _rotation(np.array([0.0, 1.0, 0.0]), pitch)
            @ _rotation(np.array([1.0, 0.0, 0.0]), roll))


def _transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = translation
    return matrix


def _origin(element) -> np.ndarray:
    origin = element.find('origin')
    if origin is None:
        return np.eye(4)
    return _transform(_rpy(_vector(origin.get('rpy', '0 0 0'))),
                      _vector(origin.get('xyz', '0 0 0')))


def _link_pose(robot, link: str, positions: dict) -> np.ndarray:
    """Compose the joint transforms from the root to ``link`` (URDF semantics)."""
    joints = {joint.find('child').get('link'): joint for joint in robot.findall('joint')}
    chain = []
    while link in joints:
        chain.append(joints[link])
        link = joints[link].find('parent').get('link')
    pose = np.eye(4)
    for joint in reversed(chain):
        motion = np.eye(4)
        value = positions.get(joint.get('name'), 0.0)
        axis = _vector(joint.find('axis').get('xyz')) if joint.find('axis') is not None \
            else np.array([1.0, 0.0, 0.0])
        if joint.get('type') == 'prismatic':
            motion = _transform(np.eye(3), axis / np.linalg.norm(axis) * value)
        elif joint.get('type') in ('revolute', 'continuous'):
            motion = _transform(_rotation(axis, value), np.zeros(3))
        pose = pose @ _origin(joint) @ motion
    return pose


def _sphere_centre(robot, link: str, positions: dict) -> np.ndarray:
    element = robot.find(f"link[@name='{link}']")
    visual = next(visual for visual in element.findall('visual')
                  if visual.find('geometry/sphere') is not None)
    return (_link_pose(robot, link, positions) @ _origin(visual))[:3, 3]


@pytest.fixture(scope='module')
def robot():
    return ElementTree.parse(SHIPPED_URDF).getroot()


def test_the_shipped_urdf_is_the_generated_one_for_the_paper_cable_length():
    length = load_config(ROOT / 'config' / 'paper.yaml').crane.cable_length
    assert SHIPPED_URDF.read_text(encoding='utf-8') == urdf(length)


def test_urdf_joints_are_the_topic_joint_names_with_their_types_and_axes(robot):
    joints = {joint.get('name'): joint for joint in robot.findall('joint')}
    assert set(topics.JOINT_NAMES) <= set(joints)
    trolley = joints[topics.TROLLEY_JOINT]
    swing = joints[topics.PAYLOAD_JOINT]
    assert trolley.get('type') == 'prismatic'
    assert np.allclose(_vector(trolley.find('axis').get('xyz')), [1.0, 0.0, 0.0])
    assert swing.get('type') == 'revolute'
    assert swing.find('parent').get('link') == trolley.find('child').get('link')
    fixed = [joint for joint in joints.values() if joint.get('type') == 'fixed']
    assert [joint.find('child').get('link') for joint in fixed] == ['rail']
    links = {link.get('name') for link in robot.findall('link')}
    assert {'world', 'rail', 'trolley', 'payload'} <= links


@pytest.mark.parametrize('q1', [0.0, -2.5, 7.0])
@pytest.mark.parametrize('q2', [0.3, -0.3, 1.2])
def test_composing_the_urdf_joints_puts_the_payload_where_the_model_does(robot, q1, q2):
    positions = {topics.TROLLEY_JOINT: q1, topics.PAYLOAD_JOINT: q2}
    centre = _sphere_centre(robot, 'payload', positions)
    expected = (q1 + math.sin(q2), 0.0, -math.cos(q2))  # (2.1) with l = 1 m
    assert np.allclose(centre, expected, atol=1e-9)
    assert np.allclose(payload_position(q1, q2, 1.0), expected, atol=1e-12)
    # positive q2 swings the payload toward +x of the trolley
    assert math.copysign(1.0, centre[0] - q1) == math.copysign(1.0, q2)


def test_the_urdf_follows_the_cable_length_and_joint_names():
    robot = ElementTree.fromstring(urdf(2.5, joints=('cart', 'swing')))
    centre = _sphere_centre(robot, 'payload', {'cart': 1.0, 'swing': 0.3})
    assert np.allclose(centre, payload_position(1.0, 0.3, 2.5), atol=1e-9)
    with pytest.raises(ValueError):
        urdf(0.0)


@pytest.mark.parametrize('q2', [0.3, -0.3])
def test_scene_places_trolley_rope_payload_setpoint_and_force(q2):
    length = 1.7
    shapes = {shape.name: shape for shape in scene(
        2.0, q2, length, setpoint=5.0, force=-3000.0, theta_hat=(4000.0, 700.0),
        theta=(4660.0, 800.0))}
    assert tuple(shapes) == NAMES
    payload = (2.0 + length * math.sin(q2), 0.0, -length * math.cos(q2))
    assert np.allclose(shapes['payload'].position, payload, atol=1e-9, rtol=0)
    assert np.allclose(shapes['rope'].points, [(2.0, 0.0, 0.0), payload], atol=1e-9, rtol=0)
    assert shapes['trolley'].position == (2.0, 0.0, 0.0)
    assert all(point[0] == 5.0 for point in shapes['setpoint'].points)
    tail, head = shapes['force'].points
    assert tail[0] == 2.0 and head[0] < tail[0]  # a negative force points toward -x
    assert 'M_hat = 4000 kg' in shapes['theta_hat'].text and 'm = 800 kg' in shapes[
        'theta_hat'].text


def test_scene_without_the_optional_inputs_has_the_crane_only():
    names = [shape.name for shape in scene(0.0, 0.0, 1.0)]
    assert names == ['rail', 'trolley', 'rope', 'payload']
    assert 'force' not in [shape.name for shape in scene(0.0, 0.0, 1.0, force=math.nan)]


@pytest.mark.parametrize('head', [(3.0, 0.0, 0.5), (-2.0, 0.0, 0.5), (0.0, 0.0, -0.5),
                                  (1.0, 2.0, -2.0)])
def test_arrow_pose_turns_x_onto_the_arrow(head):
    from crane_adaptive.core.scene import arrow_pose

    tail = (1.0, 0.0, 0.5)
    direction = np.subtract(head, tail)
    length, (x, y, z, w) = arrow_pose(tail, head)
    assert length == pytest.approx(np.linalg.norm(direction))
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(rotation @ [1.0, 0.0, 0.0], direction / length, atol=1e-12)
