"""
What rosbag2 (Jazzy) writes with each MCAP channel: the schema text and the channel metadata.

The schema (``ros2msg``) is built from the ``.msg`` files that the installed message packages
ship in ``<share>/<pkg>/msg/``, concatenated as rosbag2's ``LocalMessageDefinitionSource``
does: the top-level text, then for every dependency (depth-first, each dependency set sorted,
each type once) a newline, a line of 80 ``=``, a line ``MSG: pkg/Name`` and its text.  The
type hash comes from the ``<Name>.json`` type description rosidl installs next to the
``.msg``.  Nothing here imports rclpy, so that ``crane-adaptive simulate`` records without it.
"""

import functools
import json
import os
import re

from ..core.config import share_directory

SEPARATOR_LINE = '=' * 80
BUILTIN_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
# A field: type (base, optional string bound, optional array suffix), whitespace, name.
_FIELD = re.compile(rf'(?P<base>{_NAME}(?:/{_NAME}){{0,2}})(?:<=\d+)?(?:\[(?:<=)?\d*\])?'
                    rf'\s+{_NAME}\s*(?P<constant>=)?')


def _split_type_name(type_name):
    """Return ``(package, name)`` of ``pkg/msg/Name`` or ``pkg/Name``."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        del parts[1]
    if len(parts) != 2 or not all(re.fullmatch(_NAME, part) for part in parts):
        raise ValueError(f'not a ROS message type name: {type_name!r} '
                         "(expected 'pkg/msg/Name' or 'pkg/Name')")
    return tuple(parts)


def _interface_file(type_name, extension):
    """Return the text of ``<share>/<pkg>/msg/<Name><extension>``."""
    package, name = _split_type_name(type_name)
    path = os.path.join(share_directory(package), 'msg', name + extension)
    try:
        with open(path, encoding='utf-8') as interface_file:
            return interface_file.read()
    except FileNotFoundError:
        raise LookupError(f'no definition of {type_name!r}: {path} does not exist (is the '
                          f'{package} message package installed?)') from None


def msg_dependencies(msg_text, package):
    """
    Return the message types (``pkg/Name``) that the fields of a ``.msg`` text refer to.

    Comments, blank lines, constants and builtin types are skipped; ``Header`` means
    ``std_msgs/Header`` and a type without package is one of ``package``.
    """
    dependencies = set()
    for number, line in enumerate(msg_text.splitlines(), start=1):
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field = _FIELD.match(line)
        if not field:
            raise ValueError(f'line {number} of a {package} message is not a field or '
                             f'constant: {line!r}')
        base = field.group('base')
        if field.group('constant') or base in BUILTIN_TYPES:
            continue
        parts = ['std_msgs', 'Header'] if base == 'Header' else base.split('/')
        dependencies.add(f'{parts[0]}/{parts[-1]}' if len(parts) > 1 else f'{package}/{base}')
    return dependencies


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """
    Return the complete ``ros2msg`` schema text of a message type, as rosbag2 writes it.

    :param type_name: ``'pkg/msg/Name'`` (or ``'pkg/Name'``).
    :raises LookupError: a ``.msg`` file (of the type or a dependency) is not installed.
    """
    seen = set()

    def with_dependencies(short_name):
        text = _interface_file(short_name, '.msg')
        for dependency in sorted(msg_dependencies(text, short_name.split('/')[0])):
            if dependency not in seen:
                seen.add(dependency)
                text += f'\n{SEPARATOR_LINE}\nMSG: {dependency}\n{with_dependencies(dependency)}'
        return text

    return with_dependencies('/'.join(_split_type_name(type_name)))


@functools.lru_cache(maxsize=None)
def type_hash(type_name):
    """Return the RIHS01 type hash of a message type, from its installed type description."""
    package, name = _split_type_name(type_name)
    description = json.loads(_interface_file(type_name, '.json'))
    full_name = f'{package}/msg/{name}'
    return next(entry['hash_string'] for entry in description['type_hashes']
                if entry['type_name'] == full_name)


def rosbag2_metadata(type_name, depth=10):
    """
    Return the Channel metadata rosbag2 (Jazzy) writes for a topic of ``type_name``.

    ``offered_qos_profiles`` is rosbag2's YAML (``YAML::Dump``, metadata version 9) of the one
    profile the crane nodes publish with, rclpy's ``QoSProfile(depth=depth)``: keep_last,
    reliable, volatile, no deadline, lifespan or lease.
    """
    zero = '\n    sec: 0\n    nsec: 0'
    return {
        'offered_qos_profiles': (
            f'- history: keep_last\n  depth: {int(depth)}\n  reliability: reliable\n'
            f'  durability: volatile\n  deadline:{zero}\n  lifespan:{zero}\n'
            f'  liveliness: system_default\n  liveliness_lease_duration:{zero}\n'
            f'  avoid_ros_namespace_conventions: false'),
        'topic_type_hash': type_hash(type_name),
    }
