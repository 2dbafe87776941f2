"""
ROS 2 message definitions (``ros2msg`` schema texts) for the recorded message types.

The texts are embedded so that recordings can be written without a ROS installation.  The
per-type constants are verbatim copies of the Jazzy ``.msg`` files; the full schema texts are
concatenated exactly as rosbag2 (``rosbag2_cpp::LocalMessageDefinitionSource``) does it: the
top-level ``.msg`` text, then for every dependency (depth-first, each dependency set sorted,
each type once) a newline, a line of 80 ``=`` characters, a line ``MSG: pkg/Name`` and the
dependency's ``.msg`` text.

:func:`message_definition` builds that text for any message type installed in the environment
(from ``<share>/<pkg>/msg/<Name>.msg``), falling back to the embedded copies;
:func:`type_hash` and :func:`rosbag2_qos_metadata` give the Channel metadata rosbag2 (Jazzy)
writes.  Nothing here imports rclpy.
"""

import functools
import json
import os
import re
import sys

# Verbatim copy of std_msgs/Float64.msg (ROS 2 Jazzy).
FLOAT64_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

float64 data
"""


# Verbatim copy of std_msgs/Float64MultiArray.msg (ROS 2 Jazzy).
FLOAT64_MULTIARRAY_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
"""


# Verbatim copy of std_msgs/MultiArrayLayout.msg (ROS 2 Jazzy).
MULTIARRAY_LAYOUT_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
"""


# Verbatim copy of std_msgs/MultiArrayDimension.msg (ROS 2 Jazzy).
MULTIARRAY_DIMENSION_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
"""


# Verbatim copy of sensor_msgs/JointState.msg (ROS 2 Jazzy).
JOINT_STATE_MSG = """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
"""


# Verbatim copy of std_msgs/Header.msg (ROS 2 Jazzy).
HEADER_MSG = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""


# Verbatim copy of builtin_interfaces/Time.msg (ROS 2 Jazzy).
TIME_MSG = """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.\x20
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
"""


SEPARATOR_LINE = '=' * 80

# Every .msg definition embedded here, keyed by its full ROS type name.
MSG_DEFINITIONS = {
    'std_msgs/msg/Float64': FLOAT64_MSG,
    'std_msgs/msg/Float64MultiArray': FLOAT64_MULTIARRAY_MSG,
    'std_msgs/msg/MultiArrayLayout': MULTIARRAY_LAYOUT_MSG,
    'std_msgs/msg/MultiArrayDimension': MULTIARRAY_DIMENSION_MSG,
    'sensor_msgs/msg/JointState': JOINT_STATE_MSG,
    'std_msgs/msg/Header': HEADER_MSG,
    'builtin_interfaces/msg/Time': TIME_MSG,
}


def concatenate_definitions(top_level_text, dependencies):
    """
    Concatenate a top-level definition and its dependencies the way rosbag2 does.

    :param top_level_text: the ``.msg`` text of the top-level type.
    :param dependencies: ``(name, msg_text)`` pairs in rosbag2 order, where ``name`` is the type
        name as rosbag2 prints it after ``MSG:`` (``pkg/Name``, without ``/msg/``).
    :return: the complete ``ros2msg`` schema text.
    """
    parts = [top_level_text]
    for name, text in dependencies:
        parts.append(f'\n{SEPARATOR_LINE}\nMSG: {name}\n{text}')
    return ''.join(parts)


FLOAT64_SCHEMA_NAME = 'std_msgs/msg/Float64'
FLOAT64_SCHEMA = FLOAT64_MSG

FLOAT64_MULTIARRAY_SCHEMA_NAME = 'std_msgs/msg/Float64MultiArray'
FLOAT64_MULTIARRAY_SCHEMA = concatenate_definitions(
    FLOAT64_MULTIARRAY_MSG,
    [
        ('std_msgs/MultiArrayLayout', MULTIARRAY_LAYOUT_MSG),
        ('std_msgs/MultiArrayDimension', MULTIARRAY_DIMENSION_MSG),
    ],
)

JOINT_STATE_SCHEMA_NAME = 'sensor_msgs/msg/JointState'
JOINT_STATE_SCHEMA = concatenate_definitions(
    JOINT_STATE_MSG,
    [
        ('std_msgs/Header', HEADER_MSG),
        ('builtin_interfaces/Time', TIME_MSG),
    ],
)

# Complete schema texts, keyed by schema name (the MCAP Schema record name).
SCHEMAS = {
    FLOAT64_SCHEMA_NAME: FLOAT64_SCHEMA,
    FLOAT64_MULTIARRAY_SCHEMA_NAME: FLOAT64_MULTIARRAY_SCHEMA,
    JOINT_STATE_SCHEMA_NAME: JOINT_STATE_SCHEMA,
}

# RIHS01 type hashes of the embedded schemas (from the Jazzy ``<share>/<pkg>/msg/<Name>.json``).
TYPE_HASHES = {
    FLOAT64_SCHEMA_NAME:
        'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a',
    FLOAT64_MULTIARRAY_SCHEMA_NAME:
        'RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f',
    JOINT_STATE_SCHEMA_NAME:
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e',
}

# --------------------------------------------------------------------------- .msg files

BUILTIN_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})
_MAX_DEPENDENCY_DEPTH = 50  # as rosbag2's LocalMessageDefinitionSource
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
# A field type: base type, optional string bound, optional array suffix.
_FIELD_TYPE = re.compile(
    rf'(?P<base>{_NAME}(?:/{_NAME}){{0,2}})(?:<=\d+)?(?:\[(?:<=)?\d*\])?')
_FIELD_NAME = re.compile(r'\s+[A-Za-z][A-Za-z0-9_]*')  # whitespace, then the name


def _split_type_name(type_name):
    """Return ``(package, interface_namespace, name)`` of ``pkg/Name`` or ``pkg/msg/Name``."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts.insert(1, 'msg')
    if len(parts) != 3 or not all(re.fullmatch(_NAME, part) for part in parts):
        raise ValueError(f'not a ROS message type name: {type_name!r} '
                         "(expected 'pkg/msg/Name' or 'pkg/Name')")
    return tuple(parts)


def msg_dependencies(msg_text, package):
    """
    Return the message types (``pkg/Name``) that the fields of a ``.msg`` text refer to.

    Comments, blank lines, constants (``TYPE NAME=VALUE``) and builtin types (also bounded
    strings ``string<=N``) are skipped; array suffixes (``T[]``, ``T[N]``, ``T[<=N]``) are
    removed; ``Header`` means ``std_msgs/Header`` and a type without package is one of
    ``package``.
    """
    dependencies = set()
    for number, line in enumerate(msg_text.splitlines(), start=1):
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = _FIELD_TYPE.match(line)
        field_name = field_type and _FIELD_NAME.match(line, field_type.end())
        if not field_name:
            raise ValueError(f'line {number} of a {package} message is not a field or '
                             f'constant: {line!r}')
        if line[field_name.end():].lstrip().startswith('='):
            continue  # a constant (always of a builtin type)
        base = field_type.group('base')
        if base in BUILTIN_TYPES:
            continue
        if base == 'Header':
            base = 'std_msgs/Header'
        parts = base.split('/')
        if len(parts) == 1:
            base = f'{package}/{base}'
        elif len(parts) == 3:
            base = f'{parts[0]}/{parts[2]}'
        dependencies.add(base)
    return dependencies


def _share_directories(package):
    """Candidate share directories of ``package``: the ament index's, then sys.prefix/share."""
    directories = []
    try:
        from ament_index_python.packages import get_package_share_directory
        directories.append(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):
        pass  # no ament index, AMENT_PREFIX_PATH unset, or package not registered
    fallback = os.path.join(sys.prefix, 'share', package)
    if fallback not in directories:
        directories.append(fallback)
    return directories


def _find_interface_file(type_name, extension):
    """Return the path of ``<share>/<pkg>/<ns>/<Name><extension>``, or None."""
    package, namespace, name = _split_type_name(type_name)
    for directory in _share_directories(package):
        path = os.path.join(directory, namespace, name + extension)
        if os.path.isfile(path):
            return path
    return None


@functools.lru_cache(maxsize=None)
def _msg_text(type_name):
    """Return the ``.msg`` text of ``pkg/Name``: installed file, else the embedded copy."""
    package, namespace, name = _split_type_name(type_name)
    path = _find_interface_file(type_name, '.msg')
    if path is not None:
        with open(path, encoding='utf-8') as msg_file:
            return msg_file.read()
    embedded = MSG_DEFINITIONS.get(f'{package}/{namespace}/{name}')
    if embedded is not None:
        return embedded
    raise LookupError(
        f'no message definition for {type_name!r}: {namespace}/{name}.msg is in none of '
        f'{_share_directories(package)} (is the {package} package installed?) and it is '
        f'not embedded in {__name__}')


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """
    Return the complete ``ros2msg`` schema text of a message type, as rosbag2 writes it.

    The ``.msg`` files are read from the package share directories (ament index, then
    ``sys.prefix/share``); a missing file falls back to the embedded copy.  Results are
    cached.

    :param type_name: ``'pkg/msg/Name'`` (or ``'pkg/Name'``).
    :raises LookupError: a definition (of the type or a dependency) was not found.
    :raises ValueError: malformed type name or ``.msg`` text.
    """
    package, _, name = _split_type_name(type_name)
    seen = set()

    def append_recursive(short_name, depth):
        if depth <= 0:
            raise ValueError(f'message definition of {type_name!r} nests too deeply')
        text = _msg_text(short_name)
        parts = []
        # Depth-first, each dependency set sorted, each type once (rosbag2's get_full_text).
        for dependency in sorted(msg_dependencies(text, short_name.split('/')[0])):
            if dependency not in seen:
                seen.add(dependency)
                parts.append((dependency, append_recursive(dependency, depth - 1)))
        return concatenate_definitions(text, parts)

    try:
        return append_recursive(f'{package}/{name}', _MAX_DEPENDENCY_DEPTH)
    except LookupError as error:
        raise LookupError(f'cannot build the definition of {type_name!r}: {error}') from error


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """
    Return the RIHS01 type hash of a message type (``''`` if unknown, as rosbag2 does).

    Read from the ``<share>/<pkg>/msg/<Name>.json`` type description that rosidl installs
    next to the ``.msg`` file; falls back to :data:`TYPE_HASHES`.
    """
    package, namespace, name = _split_type_name(type_name)
    full_name = f'{package}/{namespace}/{name}'
    path = _find_interface_file(type_name, '.json')
    if path is not None:
        with open(path, encoding='utf-8') as description_file:
            description = json.load(description_file)
        for entry in description.get('type_hashes', []):
            if entry.get('type_name') == full_name:
                return entry['hash_string']
    return TYPE_HASHES.get(full_name, '')


# --------------------------------------------------------------------------- rosbag2 QoS

# Policy names by rmw enum value, as rmw_qos_*_policy_to_str spells them (None: no name).
_POLICY_NAMES = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                   'best_available'),
    'liveliness': ('system_default', 'automatic', None, 'manual_by_topic', 'unknown',
                   'best_available'),
}
_DURATION_POLICIES = ('deadline', 'lifespan', 'liveliness_lease_duration')
_NANOSECONDS_PER_SECOND = 1_000_000_000

# The QoS the crane nodes publish with: rclpy's QoSProfile(depth=10) (rmw's default profile).
NODE_QOS = {
    'history': 'keep_last',
    'depth': 10,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': 0,
    'lifespan': 0,
    'liveliness': 'system_default',
    'liveliness_lease_duration': 0,
    'avoid_ros_namespace_conventions': False,
}


def _policy_name(policy, value):
    """Return rosbag2's name of a policy value given as rmw int / rclpy enum / name."""
    names = _POLICY_NAMES[policy]
    if isinstance(value, str):
        name = value.strip().lower()
        if name in names:
            return name
    elif 0 <= int(value) < len(names) and names[int(value)] is not None:
        return names[int(value)]
    raise ValueError(f'{policy} policy {value!r} has no rosbag2 name '
                     f'(one of {[name for name in names if name]})')


def _duration(policy, value):
    """Return ``(sec, nsec)`` of a duration given in ns, as (sec, nsec), a dict or a Duration."""
    if hasattr(value, 'nanoseconds'):  # rclpy.duration.Duration (Infinite: 2**63 - 1 ns)
        value = value.nanoseconds
    if isinstance(value, dict):
        sec, nsec = value['sec'], value['nsec']
    elif isinstance(value, (tuple, list)):
        sec, nsec = value
    else:
        sec, nsec = divmod(int(value), _NANOSECONDS_PER_SECOND)
    if sec < 0 or nsec < 0:
        raise ValueError(f'{policy} must not be negative: {value!r}')
    return int(sec), int(nsec)


def _profile_yaml(profile):
    """Serialise one QoS profile as an item of rosbag2's offered_qos_profiles YAML list."""
    profile = getattr(profile, 'qos_profile', profile)  # rclpy TopicEndpointInfo
    if isinstance(profile, dict):
        unknown = set(profile) - set(NODE_QOS)
        if unknown:
            raise ValueError(f'unknown QoS policies {sorted(unknown)}')
        values = {**NODE_QOS, **profile}
    else:  # rclpy.qos.QoSProfile or anything with the same attributes
        values = {policy: getattr(profile, policy) for policy in NODE_QOS}
    lines = []
    for policy in NODE_QOS:
        value = values[policy]
        if policy in _POLICY_NAMES:
            lines.append(f'{policy}: {_policy_name(policy, value)}')
        elif policy in _DURATION_POLICIES:
            sec, nsec = _duration(policy, value)
            lines += [f'{policy}:', f'  sec: {sec}', f'  nsec: {nsec}']
        elif policy == 'depth':
            if int(value) < 0:
                raise ValueError(f'depth must not be negative: {value!r}')
            lines.append(f'depth: {int(value)}')
        else:
            lines.append(f'{policy}: {"true" if value else "false"}')
    return '- ' + '\n  '.join(lines)


def offered_qos_profiles_yaml(profiles):
    """
    Serialise QoS profiles exactly as rosbag2 (Jazzy) stores ``offered_qos_profiles``.

    That is ``YAML::Dump`` of a sequence of maps, policies as names (metadata version 9,
    rosbag2_storage ``qos.cpp``), durations as ``{sec, nsec}``, no trailing newline; an empty
    list is ``[]``.

    :param profiles: a profile or a list of them (one per publisher), each an
        ``rclpy.qos.QoSProfile``, an rclpy ``TopicEndpointInfo`` or a dict of policies (missing
        ones from :data:`NODE_QOS`); policies may be rmw integers, rclpy enums or names;
        durations nanoseconds, ``(sec, nsec)``, ``{'sec', 'nsec'}`` or rclpy Durations.
    """
    if not isinstance(profiles, (list, tuple)):
        profiles = [profiles]
    if not profiles:
        return '[]'
    return '\n'.join(_profile_yaml(profile) for profile in profiles)


def rosbag2_qos_metadata(profile=None, type_name=None):
    """
    Return the Channel metadata rosbag2 (Jazzy) writes for a topic.

    The keys are ``offered_qos_profiles`` (see :func:`offered_qos_profiles_yaml`) and
    ``topic_type_hash``.

    :param profile: as for :func:`offered_qos_profiles_yaml`; None means :data:`NODE_QOS`
        (reliable, volatile, keep_last 10).  rosbag2 itself records the profiles that
        ``get_publishers_info_by_topic`` reports, so passing those endpoint infos gives the
        very text ``ros2 bag record`` would write.
    :param type_name: message type for ``topic_type_hash`` (see :func:`type_hash`); without
        it the hash is empty, as rosbag2 writes it when the hash is unknown.
    """
    return {
        'offered_qos_profiles': offered_qos_profiles_yaml(NODE_QOS if profile is None
                                                          else profile),
        'topic_type_hash': type_hash(type_name) if type_name else '',
    }
