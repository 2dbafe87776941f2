"""
Read ROS 2 MCAP recordings back into numpy arrays, one :class:`TopicSeries` per topic.

``mcap``'s reader parses the file.  Payloads of one of the package's fixed CDR layouts are
then decoded column-wise with numpy (``codec``): mcap_ros2 decodes a message in ~20 us, which
for the 1.4 M messages of a ``crane-adaptive simulate`` recording would be half a minute.
Any other payload (other types, other layouts) is decoded by mcap_ros2.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
import os
from typing import Optional

from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import numpy as np

from .losses import read_losses
from .ros2_schemas import message_definition
from .. import codec
from ..codec import FLOAT64, FLOAT64_MULTIARRAY, JOINT_STATE

_CDR = 'cdr'
LAZY_TYPES = (codec.MARKER_ARRAY,)  # decoded on access only (LazyMessages)
_ROS2MSG = 'ros2msg'


@dataclass
class TopicSeries:
    """All messages of one topic as numpy arrays; N messages in log-time order, J joints."""

    topic: str
    schema_name: str  # the ROS type name, e.g. 'std_msgs/msg/Float64'
    log_times_ns: np.ndarray  # int64 (N,), non-decreasing
    log_times_s: np.ndarray  # the same in seconds (float64)
    values: Optional[np.ndarray] = None  # Float64: (N,); Float64MultiArray: (N, K)
    labels: list = field(default_factory=list)  # Float64MultiArray: dim[0].label split on ','
    names: list = field(default_factory=list)  # JointState: the joint names
    stamps_ns: Optional[np.ndarray] = None  # JointState: header stamps (N,) in ns
    position: Optional[np.ndarray] = None  # JointState: (N, J)
    velocity: Optional[np.ndarray] = None  # JointState: (N, J)
    effort: Optional[np.ndarray] = None  # JointState: (N, J)
    # Other types only: the mcap_ros2-decoded messages (ros2msg schemas; LAZY_TYPES decoded on
    # access, a LazyMessages), else the raw payloads
    messages: Optional[Sequence] = None
    # Messages the recorder counted as lost on this topic (its metadata record, losses.py);
    # None when the file does not say
    lost: Optional[int] = None

    def __len__(self):
        return int(self.log_times_ns.size)

    def column(self, label):
        """Return the Float64MultiArray column ``(N,)`` with the given label."""
        if label not in self.labels:
            raise ValueError(f'topic {self.topic!r} has no column {label!r} '
                             f'(labels: {self.labels})')
        return self.values[:, self.labels.index(label)]

    def joint(self, name, quantity='position'):
        """Return the JointState ``quantity`` ('position', 'velocity', 'effort') of a joint."""
        if name not in self.names:
            raise ValueError(f'topic {self.topic!r} has no joint {name!r} (joints: {self.names})')
        if quantity not in ('position', 'velocity', 'effort'):
            raise ValueError(f'unknown JointState quantity {quantity!r}')
        array = getattr(self, quantity)
        if array is None or array.shape[1] != len(self.names):
            raise ValueError(f'topic {self.topic!r} has no {quantity} for every joint')
        return array[:, self.names.index(name)]


def recorded_topics(path) -> list:
    """
    Return the topics of the MCAP file ``path`` (from its summary); ValueError if it is none.

    The error is one line: not an MCAP file, or one without a summary (a writer that did not
    close it).
    """
    import struct

    from mcap.exceptions import McapError

    with open(os.fspath(path), 'rb') as stream:
        try:
            summary = make_reader(stream).get_summary()
        except (McapError, OSError, struct.error, ValueError) as error:  # OSError: a seek
            reason = str(error) or type(error).__name__
            raise ValueError(f'{path} is not an MCAP recording ({reason})') from None
    if summary is None:
        raise ValueError(f'{path} has no MCAP summary (was its writer stopped before it '
                         f'closed the file?)')
    return sorted({channel.topic for channel in summary.channels.values()})


def root_namespace_topics(recorded: Sequence, required: Sequence, path) -> dict:
    """
    Find the ``required`` root-namespace topics among ``recorded``, maybe under a namespace.

    Return ``{}`` when they are recorded as they are; else, for the one namespace ``/NS``
    that has them all (a launch with ``namespace:=NS``), ``{topic: /NS + topic}`` for every
    topic recorded under it. ValueError naming what is missing, and the topics the file has.
    """
    if all(topic in recorded for topic in required):
        return {}
    first = required[0]
    namespaces = [topic[:-len(first)] for topic in recorded
                  if topic.endswith(first) and topic != first]
    complete = [namespace for namespace in namespaces
                if all(namespace + topic in recorded for topic in required)]
    if len(complete) == 1:
        namespace = complete[0]
        return {topic[len(namespace):]: topic for topic in recorded
                if topic.startswith(namespace + '/')}
    missing = [topic for topic in required if topic not in recorded]
    where = (f'it has them under several namespaces: {", ".join(complete)}' if complete
             else f'it has {", ".join(recorded) or "no topics"}')
    raise ValueError(f'{path} has no {", ".join(missing)}, in the root namespace or under '
                     f'one other; {where}')


def read_topics(path, topics=None):
    """
    Read a ROS 2 MCAP file and return ``{topic: TopicSeries}``, each in log-time order.

    Topics whose channels have no messages are included with zero-length arrays. With
    ``topics`` (names), only those that are recorded are read. Each series' ``lost`` is the
    number of its messages the recorder counted as lost (None if the file does not say).
    """
    with open(os.fspath(path), 'rb') as stream:
        reader = make_reader(stream)
        raw = {}  # channel id -> (log times, payloads)
        for _, channel, message in reader.iter_messages(
                topics=None if topics is None else list(topics), log_time_order=False):
            times, payloads = raw.setdefault(channel.id, ([], []))
            times.append(message.log_time)
            payloads.append(message.data)
        summary = reader.get_summary()
        losses = read_losses(reader)
    by_topic = {}
    for channel_id, channel in summary.channels.items():
        if topics is None or channel.topic in topics:
            by_topic.setdefault(channel.topic, []).append(channel_id)
    result = {}
    for topic, channel_ids in by_topic.items():
        schema_ids = {summary.channels[channel_id].schema_id for channel_id in channel_ids}
        if len(schema_ids) != 1:
            raise ValueError(f'topic {topic!r} is recorded with several schemas')
        parts = [raw.get(channel_id, ([], [])) for channel_id in channel_ids]
        times = [time for part_times, _ in parts for time in part_times]
        payloads = [data for _, part_payloads in parts for data in part_payloads]
        log_times = np.array(times, dtype=np.int64)
        order = np.argsort(log_times, kind='stable')
        payloads = [payloads[index] for index in order.tolist()]
        result[topic] = _decode_topic(topic, summary.schemas.get(schema_ids.pop()),
                                      summary.channels[channel_ids[0]].message_encoding,
                                      log_times[order], _as_rows(payloads))
        if losses is not None:
            result[topic].lost = losses.get(topic, 0)
    return result


def series_of_channels(channels):
    """
    Return what :func:`read_topics` gives for a file of these ``FixedSizeChannel`` s.

    ``crane-adaptive simulate`` draws its figures from the payloads it has just recorded
    this way: parsing its 1.4 M messages back with mcap's reader would take ~7 s of its 10 s
    budget.  ``test/test_recording.py`` checks that both give the same arrays.
    """
    result = {}
    for channel in channels:
        schema = Schema(id=1, name=channel.type_name, encoding=_ROS2MSG,
                        data=message_definition(channel.type_name).encode())
        order = np.argsort(channel.log_times_ns, kind='stable')
        result[channel.topic] = _decode_topic(
            channel.topic, schema, _CDR, np.asarray(channel.log_times_ns, dtype=np.int64)[order],
            channel.payloads[order])
    return result


def _as_rows(payloads):
    """Return equal-size payloads as one ``(N, S)`` uint8 array (to decode with numpy)."""
    if payloads and len({len(payload) for payload in payloads}) == 1:
        return np.frombuffer(b''.join(payloads), dtype=np.uint8).reshape(len(payloads), -1)
    return payloads


def _decode_topic(topic, schema, message_encoding, log_times, payloads):
    """Decode one topic's payloads into a :class:`TopicSeries`."""
    schema_name = schema.name if schema is not None else ''
    series = TopicSeries(topic=topic, schema_name=schema_name, log_times_ns=log_times,
                         log_times_s=log_times / 1e9)
    known = schema is not None and schema.encoding == _ROS2MSG and message_encoding == _CDR
    if not known:
        series.messages = [bytes(payload) for payload in payloads]
        return series
    if len(payloads) == 0:
        _fill_empty(series)
        return series
    decode = DecoderFactory().decoder_for(message_encoding, schema)
    if schema_name in LAZY_TYPES:
        series.messages = LazyMessages(decode, payloads)
        return series
    first = decode(bytes(payloads[0]))
    if isinstance(payloads, np.ndarray) and _decode_fixed_layout(series, first, payloads):
        return series
    _decode_generic(series, [decode(bytes(payload)) for payload in payloads])
    return series


class LazyMessages(Sequence):
    """
    Messages decoded (by mcap_ros2) when read, not before: a list of them to the reader.

    For the types in LAZY_TYPES: the visualizer's 6001 MarkerArrays of a demo recording took
    mcap_ros2 about 0.5 ms each, several times what the 186,000 other messages take, for
    figures and a summary that do not look at them.
    """

    def __init__(self, decode, payloads) -> None:
        self._decode = decode
        self._payloads = payloads

    def __len__(self) -> int:
        return len(self._payloads)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self._decode(bytes(self._payloads[item]))
                    for item in range(*index.indices(len(self)))]
        return self._decode(bytes(self._payloads[index]))


def _fill_empty(series):
    """Give a topic without messages empty arrays of the right dimensionality."""
    if series.schema_name == FLOAT64:
        series.values = np.empty(0)
    elif series.schema_name == FLOAT64_MULTIARRAY:
        series.values = np.empty((0, 0))
    elif series.schema_name == JOINT_STATE:
        series.stamps_ns = np.empty(0, dtype=np.int64)
        series.position = series.velocity = series.effort = np.empty((0, 0))
    else:
        series.messages = []


def _decode_fixed_layout(series, first, payloads):
    """Decode with numpy if the payloads have our fixed layout; return whether it worked."""
    try:
        if series.schema_name == FLOAT64:
            series.values = codec.decode_float64_messages(payloads)
        elif series.schema_name == FLOAT64_MULTIARRAY:
            labels = codec.parse_layout_labels(first)
            if len(first.layout.dim) != 1 or len(labels) != len(first.data):
                return False
            series.values = codec.decode_float64_multiarray_messages(payloads, labels)
            series.labels = labels
        elif series.schema_name == JOINT_STATE:
            series.stamps_ns, series.position, series.velocity, series.effort = \
                codec.decode_joint_state_messages(
                    payloads, list(first.name), first.header.frame_id, len(first.position),
                    len(first.velocity), len(first.effort))  # a JointStateArrays
            series.names = list(first.name)
        else:
            return False
    except ValueError:
        return False
    return True


def _decode_generic(series, messages):
    """Fill ``series`` from mcap_ros2-decoded messages (any layout)."""
    if series.schema_name == FLOAT64:
        series.values = np.array([message.data for message in messages], dtype=np.float64)
    elif series.schema_name == FLOAT64_MULTIARRAY:
        series.values = np.array([list(message.data) for message in messages],
                                 dtype=np.float64)
        series.labels = codec.parse_layout_labels(messages[0])
    elif series.schema_name == JOINT_STATE:
        series.names = list(messages[0].name)
        series.stamps_ns = np.array(
            [message.header.stamp.sec * codec.NANOSECONDS + message.header.stamp.nanosec
             for message in messages], dtype=np.int64)
        for quantity in ('position', 'velocity', 'effort'):
            setattr(series, quantity, np.array(
                [list(getattr(message, quantity)) for message in messages], dtype=np.float64))
    else:
        series.messages = messages
