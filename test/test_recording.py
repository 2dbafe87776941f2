"""Tests of the vectorised ROS 2 MCAP recording: schemas, CDR, MCAP writer and reader."""

import io
import math
import os
import re
import struct
import sys
import zlib

from crane_adaptive.recording import cdr, read, ros2_schemas
from crane_adaptive.recording.mcap_writer import FixedSizeChannel, write_ros2_mcap
from crane_adaptive.recording.read import read_topics
import lz4.frame
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

SHARE_DIRECTORY = os.path.join(sys.prefix, 'share')
SEPARATOR = '=' * 80


def decoder_for(schema_name):
    """Return the mcap_ros2 decoder of one of our embedded schemas."""
    return generate_dynamic(schema_name, ros2_schemas.SCHEMAS[schema_name])[schema_name]


def encoder_for(schema_name):
    """Return the mcap_ros2 (reference, per-message) encoder of one of our schemas."""
    return serialize_dynamic(schema_name, ros2_schemas.SCHEMAS[schema_name])[schema_name]


def same_float(expected, actual):
    """Compare two floats bit-for-bit in value, treating NaN as equal to NaN."""
    if math.isnan(expected):
        return math.isnan(actual)
    return expected == actual and math.copysign(1, expected) == math.copysign(1, actual)


# --------------------------------------------------------------------------- schemas


def strip_comments(msg_text):
    """Return the non-comment content of a .msg text: stripped, non-empty lines."""
    lines = (line.split('#', 1)[0].strip() for line in msg_text.splitlines())
    return [re.sub(r'\s+', ' ', line) for line in lines if line]


@pytest.mark.parametrize('type_name', sorted(ros2_schemas.MSG_DEFINITIONS))
def test_embedded_definitions_match_installed_msg_files(type_name):
    installed_path = os.path.join(SHARE_DIRECTORY, type_name + '.msg')
    if not os.path.exists(installed_path):
        pytest.skip(f'{installed_path} is not installed')
    with open(installed_path, encoding='utf-8') as installed_file:
        installed = installed_file.read()
    assert strip_comments(ros2_schemas.MSG_DEFINITIONS[type_name]) == strip_comments(installed)


def rosbag2_full_text(type_name, definitions):
    """Re-implement rosbag2's LocalMessageDefinitionSource::get_full_text for .msg files."""
    field_type = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
    primitives = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                  'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'}
    seen = set()

    def full_name(short_name):
        package, name = short_name.split('/')
        return f'{package}/msg/{name}'

    def append_recursive(name):
        text = definitions[full_name(name) if name.count('/') == 1 else name]
        package = name.split('/')[0]
        dependencies = set()
        for match in field_type.finditer(text):
            dependency = match.group(1)
            if dependency in primitives:
                continue
            dependencies.add(dependency if '/' in dependency else f'{package}/{dependency}')
        result = text
        for dependency in sorted(dependencies):
            if dependency not in seen:
                seen.add(dependency)
                result += f'\n{SEPARATOR}\nMSG: {dependency}\n' + append_recursive(dependency)
        return result

    return append_recursive(type_name)


@pytest.mark.parametrize('schema_name', sorted(ros2_schemas.SCHEMAS))
def test_full_schema_texts_are_concatenated_like_rosbag2(schema_name):
    expected = rosbag2_full_text(schema_name, ros2_schemas.MSG_DEFINITIONS)
    assert ros2_schemas.SCHEMAS[schema_name] == expected


def test_schema_separator_lines():
    text = ros2_schemas.JOINT_STATE_SCHEMA
    assert text.startswith(ros2_schemas.JOINT_STATE_MSG)
    assert f'\n\n{SEPARATOR}\nMSG: std_msgs/Header\n' in text
    assert f'\n\n{SEPARATOR}\nMSG: builtin_interfaces/Time\n' in text
    assert text.index('MSG: std_msgs/Header') < text.index('MSG: builtin_interfaces/Time')
    multiarray = ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA
    assert (multiarray.index('MSG: std_msgs/MultiArrayLayout')
            < multiarray.index('MSG: std_msgs/MultiArrayDimension'))
    assert SEPARATOR not in ros2_schemas.FLOAT64_SCHEMA


@pytest.mark.parametrize('schema_name', sorted(ros2_schemas.SCHEMAS))
def test_schemas_are_accepted_by_mcap_ros2(schema_name):
    decoders = generate_dynamic(schema_name, ros2_schemas.SCHEMAS[schema_name])
    assert schema_name in decoders


# --------------------------------------------------------------------------- CDR


FLOAT_EDGE_VALUES = [0.0, -0.0, 1.5, -2.25, float('nan'), float('inf'), -float('inf'), 1e-310,
                     -1.7976931348623157e308]


def test_float64_messages_decode_with_mcap_ros2():
    messages = cdr.float64_messages(FLOAT_EDGE_VALUES)
    assert messages.dtype == np.uint8 and messages.shape == (len(FLOAT_EDGE_VALUES), 12)
    decode = decoder_for(ros2_schemas.FLOAT64_SCHEMA_NAME)
    encode = encoder_for(ros2_schemas.FLOAT64_SCHEMA_NAME)
    for value, payload in zip(FLOAT_EDGE_VALUES, messages):
        assert bytes(payload[:4]) == cdr.ENCAPSULATION_HEADER
        assert same_float(value, decode(payload.tobytes()).data)
        assert payload.tobytes() == encode({'data': value})
    decoded = cdr.decode_float64_messages(messages)
    assert all(same_float(value, got) for value, got in zip(FLOAT_EDGE_VALUES, decoded))


def test_float64_messages_empty_and_bad_shape():
    assert cdr.float64_messages([]).shape == (0, 12)
    with pytest.raises(ValueError):
        cdr.float64_messages(np.zeros((2, 2)))


@pytest.mark.parametrize('labels', [
    ['trolley'],
    ['M_hat', 'm_hat'],
    ['a', 'bb', 'ccc'],
    ['xi1', 'xi2', 'xi3', 'xi4', 'xi_ref1', 'xi_ref2', 'xi_ref3', 'xi_ref4', 'delta',
     'assumption2_term'],
])
def test_float64_multiarray_messages_decode_with_mcap_ros2(labels):
    rng = np.random.default_rng(len(labels))
    data = rng.standard_normal((6, len(labels))) * 1e3
    data[0, 0] = float('nan')
    data[1, -1] = -0.0
    messages = cdr.float64_multiarray_messages(data, labels)
    assert messages.dtype == np.uint8 and messages.shape[0] == 6
    decode = decoder_for(ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME)
    encode = encoder_for(ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME)
    for row, payload in zip(data, messages):
        message = decode(payload.tobytes())
        assert len(message.layout.dim) == 1
        dimension = message.layout.dim[0]
        assert dimension.label == ','.join(labels)
        assert dimension.size == len(labels) and dimension.stride == len(labels)
        assert message.layout.data_offset == 0
        assert len(message.data) == len(labels)
        assert all(same_float(expected, got) for expected, got in zip(row, message.data))
        assert cdr.parse_layout_labels(message) == labels
        reference = encode({'layout': {'dim': [{'label': ','.join(labels), 'size': len(labels),
                                                'stride': len(labels)}], 'data_offset': 0},
                            'data': row.tolist()})
        assert payload.tobytes() == reference
    decoded = cdr.decode_float64_multiarray_messages(messages, labels)
    np.testing.assert_array_equal(decoded, data)


def test_float64_multiarray_rejects_bad_labels():
    with pytest.raises(ValueError, match='separator'):
        cdr.float64_multiarray_messages(np.zeros((1, 2)), ['a,b', 'c'])
    with pytest.raises(ValueError, match='labels'):
        cdr.float64_multiarray_messages(np.zeros((1, 2)), ['a'])
    with pytest.raises(ValueError):
        cdr.float64_multiarray_messages(np.zeros(3), ['a'])


def test_parse_layout_labels_edge_cases():
    decode = decoder_for(ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME)
    encode = encoder_for(ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME)
    no_dimension = decode(encode({'layout': {'dim': [], 'data_offset': 0}, 'data': [1.0]}))
    assert cdr.parse_layout_labels(no_dimension) == []
    assert cdr.parse_layout_labels('x,y') == ['x', 'y']
    assert cdr.parse_layout_labels('') == []


JOINT_STAMPS_NS = np.array([
    0, 1, 999_999_999, 1_000_000_000, 1_999_999_999, 200 * 1_000_000_000 + 999_999_999,
    -1_700_000_000, 2 ** 31 * 1_000_000_000 - 1,
], dtype=np.int64)


@pytest.mark.parametrize('names, frame_id', [
    (['trolley', 'payload'], ''),
    (['a', 'a_much_longer_joint_name'], 'base_link'),
    (['only_one'], 'world'),
])
def test_joint_state_messages_decode_with_mcap_ros2(names, frame_id):
    count = len(JOINT_STAMPS_NS)
    rng = np.random.default_rng(7)
    position = rng.standard_normal((count, len(names)))
    velocity = -rng.standard_normal((count, len(names)))
    effort = rng.standard_normal((count, len(names)))
    position[0, 0] = float('nan')
    messages = cdr.joint_state_messages(JOINT_STAMPS_NS, names, position, velocity, effort,
                                        frame_id=frame_id)
    assert messages.dtype == np.uint8 and messages.shape[0] == count
    decode = decoder_for(ros2_schemas.JOINT_STATE_SCHEMA_NAME)
    encode = encoder_for(ros2_schemas.JOINT_STATE_SCHEMA_NAME)
    for index, payload in enumerate(messages):
        message = decode(payload.tobytes())
        stamp_ns = int(JOINT_STAMPS_NS[index])
        assert message.header.stamp.sec == stamp_ns // 1_000_000_000
        assert message.header.stamp.nanosec == stamp_ns % 1_000_000_000
        assert 0 <= message.header.stamp.nanosec < 1_000_000_000
        assert message.header.frame_id == frame_id
        assert message.name == names
        for quantity, values in (('position', position), ('velocity', velocity),
                                 ('effort', effort)):
            decoded_values = getattr(message, quantity)
            assert len(decoded_values) == len(names)
            assert all(same_float(a, b) for a, b in zip(values[index], decoded_values))
        reference = encode({
            'header': {'stamp': {'sec': message.header.stamp.sec,
                                 'nanosec': message.header.stamp.nanosec},
                       'frame_id': frame_id},
            'name': names, 'position': position[index].tolist(),
            'velocity': velocity[index].tolist(), 'effort': effort[index].tolist()})
        assert payload.tobytes() == reference
    arrays = cdr.decode_joint_state_messages(messages, names, frame_id)
    np.testing.assert_array_equal(arrays.stamps_ns, JOINT_STAMPS_NS)
    np.testing.assert_array_equal(arrays.position, position)
    np.testing.assert_array_equal(arrays.velocity, velocity)
    np.testing.assert_array_equal(arrays.effort, effort)


def test_joint_state_negative_stamp_is_normalised():
    sec, nanosec = cdr.split_stamps([-1_700_000_000])
    assert (sec[0], nanosec[0]) == (-2, 300_000_000)
    with pytest.raises(ValueError):
        cdr.split_stamps([2 ** 31 * 1_000_000_000])


def test_joint_state_empty_arrays():
    names = ['trolley', 'payload']
    position = np.array([[1.0, 2.0], [3.0, 4.0]])
    messages = cdr.joint_state_messages([5, 6], names, position, None, None)
    decode = decoder_for(ros2_schemas.JOINT_STATE_SCHEMA_NAME)
    encode = encoder_for(ros2_schemas.JOINT_STATE_SCHEMA_NAME)
    message = decode(messages[1].tobytes())
    assert message.position == [3.0, 4.0] and message.velocity == [] and message.effort == []
    reference = encode({'header': {'stamp': {'sec': 0, 'nanosec': 6}, 'frame_id': ''},
                        'name': names, 'position': [3.0, 4.0], 'velocity': [], 'effort': []})
    assert messages[1].tobytes() == reference
    with pytest.raises(ValueError):
        cdr.joint_state_messages([5, 6], names, np.zeros((2, 3)), None, None)


# --------------------------------------------------------------------------- MCAP writer


STATE_LABELS = ['xi1', 'xi2', 'delta']
JOINT_NAMES = ['trolley', 'payload']


class Expected:
    """Expected content of one written message."""

    def __init__(self, topic, log_time, sequence, check):
        self.topic = topic
        self.log_time = log_time
        self.sequence = sequence
        self.check = check  # callable(decoded message) -> bool


def three_channel_recording(rng):
    """Return (channels, expected messages in log-time order) for 3 channels + 1 empty."""
    float_times = np.arange(0, 500, 10, dtype=np.int64)  # 50 messages
    joint_times = np.sort(rng.choice(np.arange(0, 600, 5), size=37, replace=False))
    joint_times[3] = joint_times[2]  # duplicate time within a channel
    joint_times[5] = float_times[np.searchsorted(float_times, joint_times[5])]  # tie across
    joint_times = np.sort(joint_times)
    array_times = np.concatenate([[0, 0, 7], np.arange(100, 800, 41)])  # unequal, ties at 0

    float_values = rng.standard_normal(float_times.size)
    float_values[3] = float('nan')
    position = rng.standard_normal((joint_times.size, 2))
    velocity = rng.standard_normal((joint_times.size, 2))
    effort = np.column_stack([rng.standard_normal(joint_times.size), np.zeros(joint_times.size)])
    array_values = rng.standard_normal((array_times.size, len(STATE_LABELS)))

    channels = [
        FixedSizeChannel('/reference', ros2_schemas.FLOAT64_SCHEMA_NAME,
                         ros2_schemas.FLOAT64_SCHEMA, float_times,
                         cdr.float64_messages(float_values)),
        FixedSizeChannel('/joint_states', ros2_schemas.JOINT_STATE_SCHEMA_NAME,
                         ros2_schemas.JOINT_STATE_SCHEMA, joint_times,
                         cdr.joint_state_messages(joint_times, JOINT_NAMES, position, velocity,
                                                  effort)),
        FixedSizeChannel('/controller/state', ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME,
                         ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA, array_times,
                         cdr.float64_multiarray_messages(array_values, STATE_LABELS)),
        FixedSizeChannel('/empty', ros2_schemas.FLOAT64_SCHEMA_NAME,
                         ros2_schemas.FLOAT64_SCHEMA, np.empty(0, dtype=np.int64),
                         cdr.float64_messages([])),
    ]

    def float_check(value):
        return lambda message: same_float(value, message.data)

    def joint_check(index):
        def check(message):
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            return (stamp == joint_times[index] and message.name == JOINT_NAMES
                    and message.position == position[index].tolist()
                    and message.velocity == velocity[index].tolist()
                    and message.effort == effort[index].tolist())
        return check

    def array_check(index):
        return lambda message: (cdr.parse_layout_labels(message) == STATE_LABELS
                                and message.data == array_values[index].tolist())

    unordered = []
    for channel_order, (times, make_check) in enumerate([
            (float_times, lambda index: float_check(float_values[index])),
            (joint_times, joint_check), (array_times, array_check)]):
        for index, log_time in enumerate(times.tolist()):
            unordered.append((log_time, channel_order, index,
                              Expected(channels[channel_order].topic, log_time, index,
                                       make_check(index))))
    unordered.sort(key=lambda item: item[:3])
    return channels, [item[3] for item in unordered]


class NonSeekableStream(io.RawIOBase):
    """A read-only stream that cannot seek, like a pipe."""

    def __init__(self, data):
        self._buffer = io.BytesIO(data)

    def readable(self):
        """Return True: the stream can be read."""
        return True

    def seekable(self):
        """Return False: the stream cannot seek."""
        return False

    def readinto(self, buffer):
        """Read into ``buffer`` from the underlying data."""
        data = self._buffer.read(len(buffer))
        buffer[:len(data)] = data
        return len(data)


WRITER_VARIANTS = [
    pytest.param('lz4', 4 * 1024 * 1024, id='lz4-one-chunk'),
    pytest.param('', 4 * 1024 * 1024, id='uncompressed-one-chunk'),
    pytest.param('lz4', 700, id='lz4-small-chunks'),
    pytest.param('', 700, id='uncompressed-small-chunks'),
]


@pytest.fixture
def recording(tmp_path, request):
    compression, chunk_size = request.param
    channels, expected = three_channel_recording(np.random.default_rng(3))
    path = tmp_path / 'recording.mcap'
    write_ros2_mcap(path, channels, chunk_size=chunk_size, compression=compression)
    return path, channels, expected, compression


def check_decoded_sequence(decoded_messages, expected):
    decoded_messages = list(decoded_messages)
    assert len(decoded_messages) == len(expected)
    for (schema, channel, message, decoded), wanted in zip(decoded_messages, expected):
        assert (channel.topic, message.log_time, message.publish_time, message.sequence) == (
            wanted.topic, wanted.log_time, wanted.log_time, wanted.sequence)
        assert channel.message_encoding == 'cdr'
        assert schema.encoding == 'ros2msg'
        assert wanted.check(decoded), (wanted.topic, wanted.sequence)


@pytest.mark.parametrize('recording', [v.values for v in WRITER_VARIANTS], indirect=True,
                         ids=[v.id for v in WRITER_VARIANTS])
class TestWrittenFile:
    """Read back a 3-channel (+1 empty) recording with the official mcap readers."""

    def test_seeking_reader_decodes_every_message_in_order(self, recording):
        path, _, expected, _ = recording
        with open(path, 'rb') as stream:
            reader = make_reader(stream, validate_crcs=True,
                                 decoder_factories=[DecoderFactory()])
            assert reader.get_header().profile == 'ros2'
            assert reader.get_header().library == 'crane_adaptive'
            check_decoded_sequence(reader.iter_decoded_messages(), expected)

    def test_non_seeking_reader_decodes_every_message_in_order(self, recording):
        path, _, expected, _ = recording
        stream = NonSeekableStream(path.read_bytes())
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        assert type(reader).__name__ == 'NonSeekingReader'
        check_decoded_sequence(reader.iter_decoded_messages(), expected)

    def test_non_seeking_reader_sees_the_summary(self, recording):
        path, channels, expected, _ = recording
        summary = make_reader(NonSeekableStream(path.read_bytes())).get_summary()
        assert summary.statistics.message_count == len(expected)
        assert {channel.topic for channel in summary.channels.values()} == {
            channel.topic for channel in channels}

    def test_summary_statistics_and_ids(self, recording):
        path, channels, expected, _ = recording
        with open(path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        statistics = summary.statistics
        assert statistics.message_count == len(expected)
        assert statistics.channel_count == 4
        assert statistics.schema_count == 3
        assert statistics.attachment_count == 0 and statistics.metadata_count == 0
        assert statistics.channel_message_counts == {
            channel_id: len(channel.log_times_ns)
            for channel_id, channel in enumerate(channels, start=1)}
        assert statistics.message_start_time == min(item.log_time for item in expected)
        assert statistics.message_end_time == max(item.log_time for item in expected)
        assert statistics.chunk_count == len(summary.chunk_indexes)

        assert sorted(summary.channels) == [1, 2, 3, 4]
        for channel_id, channel in enumerate(channels, start=1):
            record = summary.channels[channel_id]
            assert record.topic == channel.topic and record.message_encoding == 'cdr'
            schema = summary.schemas[record.schema_id]
            assert schema.name == channel.schema_name and schema.encoding == 'ros2msg'
            assert schema.data.decode() == channel.schema_text
        assert summary.channels[1].schema_id == summary.channels[4].schema_id == 1
        assert sorted(summary.schemas) == [1, 2, 3]

    def test_chunk_and_message_indexes(self, recording):
        path, _, expected, compression = recording
        data = path.read_bytes()
        with open(path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        assert summary.chunk_indexes
        if len(summary.chunk_indexes) > 1:
            assert summary.statistics.chunk_count > 1
        seen_messages = 0
        previous_end = -1
        for chunk_index in summary.chunk_indexes:
            assert chunk_index.compression == compression
            assert chunk_index.message_start_time >= previous_end
            previous_end = chunk_index.message_end_time
            start = chunk_index.chunk_start_offset
            assert data[start] == 0x06
            (length,) = struct.unpack_from('<Q', data, start + 1)
            assert chunk_index.chunk_length == 9 + length
            chunk = Chunk.read(_data_stream(data[start + 9:start + 9 + length]))
            assert chunk.uncompressed_size == chunk_index.uncompressed_size
            assert len(chunk.data) == chunk_index.compressed_size
            assert (chunk.message_start_time, chunk.message_end_time) == (
                chunk_index.message_start_time, chunk_index.message_end_time)
            records = lz4.frame.decompress(chunk.data) if compression == 'lz4' else chunk.data
            assert zlib.crc32(records) == chunk.uncompressed_crc
            assert len(records) == chunk.uncompressed_size
            index_block_start = min(chunk_index.message_index_offsets.values())
            assert index_block_start == start + chunk_index.chunk_length
            index_block_length = 0
            for channel_id, offset in chunk_index.message_index_offsets.items():
                assert data[offset] == 0x07
                (index_length,) = struct.unpack_from('<Q', data, offset + 1)
                index_block_length += 9 + index_length
                message_index = MessageIndex.read(
                    _data_stream(data[offset + 9:offset + 9 + index_length]))
                assert message_index.channel_id == channel_id
                assert message_index.records
                for log_time, message_offset in message_index.records:
                    assert records[message_offset] == 0x05
                    record_channel, _, record_time = struct.unpack_from(
                        '<HIQ', records, message_offset + 9)
                    assert (record_channel, record_time) == (channel_id, log_time)
                    assert chunk_index.message_start_time <= log_time
                    assert log_time <= chunk_index.message_end_time
                    seen_messages += 1
            assert index_block_length == chunk_index.message_index_length
        assert seen_messages == len(expected)

    def test_filtered_iteration_uses_indexes(self, recording):
        path, _, expected, _ = recording
        topics = ['/joint_states', '/controller/state']
        starting_at, ending_before = 100, 451
        wanted = [item for item in expected
                  if item.topic in topics and starting_at <= item.log_time < ending_before]
        assert wanted
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            got = list(reader.iter_decoded_messages(topics=topics, starting_at=starting_at,
                                                    ending_before=ending_before))
        check_decoded_sequence(got, wanted)
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            with pytest.warns(DeprecationWarning):
                got = list(reader.iter_messages(topics=topics, start_time=starting_at,
                                                end_time=ending_before))
        assert [(c.topic, m.log_time, m.sequence) for _, c, m in got] == [
            (item.topic, item.log_time, item.sequence) for item in wanted]

    def test_filtered_iteration_non_seeking(self, recording):
        path, _, expected, _ = recording
        topics = ['/reference']
        wanted = [item for item in expected
                  if item.topic in topics and 50 <= item.log_time < 300]
        reader = make_reader(NonSeekableStream(path.read_bytes()),
                             decoder_factories=[DecoderFactory()])
        check_decoded_sequence(
            reader.iter_decoded_messages(topics=topics, starting_at=50, ending_before=300),
            wanted)

    def test_stream_crcs_and_summary_offsets(self, recording):
        path, _, _, _ = recording
        data = path.read_bytes()
        records = list(StreamReader(io.BytesIO(data), validate_crcs=True,
                                    emit_chunks=True).records)
        kinds = [type(record).__name__ for record in records]
        assert kinds[0] == 'Header' and kinds[-1] == 'Footer'
        data_end = kinds.index('DataEnd')
        assert records[data_end].data_section_crc != 0
        assert kinds[1:4] == ['Schema'] * 3 and kinds[4:8] == ['Channel'] * 4
        assert set(kinds[8:data_end]) == {'Chunk', 'MessageIndex'}
        assert kinds[data_end + 1:-1].count('Statistics') == 1

        footer = records[-1]
        assert data.endswith(b'\x89MCAP0\r\n') and data.startswith(b'\x89MCAP0\r\n')
        footer_start = len(data) - 8 - (1 + 8 + 20)
        expected_crc = zlib.crc32(data[footer.summary_start:footer_start + 1 + 8 + 16])
        assert footer.summary_crc == expected_crc
        offsets = records[kinds.index('SummaryOffset'):-1]
        assert [offset.group_opcode for offset in offsets] == [0x03, 0x04, 0x0B, 0x08]
        assert offsets[0].group_start == footer.summary_start
        for offset in offsets:
            group_opcodes = _record_opcodes(data, offset.group_start, offset.group_length)
            assert group_opcodes and set(group_opcodes) == {offset.group_opcode}
        assert offsets[-1].group_start + offsets[-1].group_length == footer.summary_offset_start

    def test_read_topics(self, recording):
        path, channels, _, _ = recording
        topics = read_topics(path)
        assert set(topics) == {channel.topic for channel in channels}
        reference, joints, state, empty = (topics[channel.topic] for channel in channels)
        np.testing.assert_array_equal(reference.log_times_ns, channels[0].log_times_ns)
        np.testing.assert_allclose(reference.log_times_s, channels[0].log_times_ns / 1e9)
        np.testing.assert_array_equal(reference.values,
                                      cdr.decode_float64_messages(channels[0].payloads))
        assert joints.names == JOINT_NAMES
        expected_joints = cdr.decode_joint_state_messages(channels[1].payloads, JOINT_NAMES)
        np.testing.assert_array_equal(joints.position, expected_joints.position)
        np.testing.assert_array_equal(joints.velocity, expected_joints.velocity)
        np.testing.assert_array_equal(joints.effort, expected_joints.effort)
        np.testing.assert_array_equal(joints.stamps_ns, channels[1].log_times_ns)
        np.testing.assert_array_equal(joints.joint('payload'), expected_joints.position[:, 1])
        assert state.labels == STATE_LABELS
        np.testing.assert_array_equal(
            state.values, cdr.decode_float64_multiarray_messages(channels[2].payloads,
                                                                 STATE_LABELS))
        np.testing.assert_array_equal(state.column('delta'), state.values[:, 2])
        with pytest.raises(ValueError, match='no column'):
            state.column('missing')
        assert len(empty) == 0 and empty.values.shape == (0,)


def _data_stream(data):
    """Wrap bytes for the mcap record parsers."""
    return ReadDataStream(io.BytesIO(data))


def _record_opcodes(data, start, length):
    """Return the opcodes of the records exactly filling ``data[start:start + length]``."""
    opcodes = []
    position = start
    while position < start + length:
        opcode, content_length = struct.unpack_from('<BQ', data, position)
        opcodes.append(opcode)
        position += 9 + content_length
    assert position == start + length
    return opcodes


@pytest.mark.parametrize('compression', ['lz4', ''])
def test_large_recording_spans_several_chunks(tmp_path, compression):
    count = 30_000
    rng = np.random.default_rng(11)
    stamps = np.arange(count, dtype=np.int64) * 1_000_000
    joint_position = rng.standard_normal((count, 2))
    state = rng.standard_normal((count, 3))
    force = rng.standard_normal(count)
    channels = [
        FixedSizeChannel('/joint_states', ros2_schemas.JOINT_STATE_SCHEMA_NAME,
                         ros2_schemas.JOINT_STATE_SCHEMA, stamps,
                         cdr.joint_state_messages(stamps, JOINT_NAMES, joint_position,
                                                  joint_position * 2, joint_position * 3)),
        FixedSizeChannel('/controller/state', ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME,
                         ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA, stamps[::2],
                         cdr.float64_multiarray_messages(state[::2], STATE_LABELS)),
        FixedSizeChannel('/plant/disturbance', ros2_schemas.FLOAT64_SCHEMA_NAME,
                         ros2_schemas.FLOAT64_SCHEMA, stamps + 500_000,
                         cdr.float64_messages(force)),
    ]
    path = tmp_path / 'large.mcap'
    result = write_ros2_mcap(path, channels, chunk_size=256 * 1024, compression=compression)
    assert result['chunk_count'] > 5
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) == result['chunk_count']
        assert all(chunk.compression == compression for chunk in summary.chunk_indexes)
        assert summary.statistics.message_count == count + count // 2 + count
        log_times = [message.log_time for _, _, message in reader.iter_messages()]
        assert log_times == sorted(log_times) and len(log_times) == 2 * count + count // 2
        middle = list(reader.iter_messages(topics=['/plant/disturbance'],
                                           starting_at=int(stamps[12_345]),
                                           ending_before=int(stamps[12_350])))
        assert [message.sequence for _, _, message in middle] == list(range(12_345, 12_350))
    topics = read_topics(path)
    np.testing.assert_array_equal(topics['/joint_states'].position, joint_position)
    np.testing.assert_array_equal(topics['/joint_states'].effort, joint_position * 3)
    np.testing.assert_array_equal(topics['/controller/state'].values, state[::2])
    np.testing.assert_array_equal(topics['/plant/disturbance'].values, force)
    np.testing.assert_array_equal(topics['/plant/disturbance'].log_times_ns, stamps + 500_000)


def test_unsorted_channel_times_are_merged_with_sequences_in_given_order(tmp_path):
    times = np.array([30, 10, 20, 10], dtype=np.int64)
    values = np.array([3.0, 1.0, 2.0, 1.5])
    other_times = np.array([10, 25], dtype=np.int64)
    channels = [
        FixedSizeChannel('/a', ros2_schemas.FLOAT64_SCHEMA_NAME, ros2_schemas.FLOAT64_SCHEMA,
                         times, cdr.float64_messages(values)),
        FixedSizeChannel('/b', ros2_schemas.FLOAT64_SCHEMA_NAME, ros2_schemas.FLOAT64_SCHEMA,
                         other_times, cdr.float64_messages([-1.0, -2.0])),
    ]
    path = tmp_path / 'unsorted.mcap'
    write_ros2_mcap(path, channels, chunk_size=60)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        got = [(channel.topic, message.log_time, message.sequence, decoded.data)
               for _, channel, message, decoded in reader.iter_decoded_messages()]
    assert got == [('/a', 10, 1, 1.0), ('/a', 10, 3, 1.5), ('/b', 10, 0, -1.0),
                   ('/a', 20, 2, 2.0), ('/b', 25, 1, -2.0), ('/a', 30, 0, 3.0)]
    series = read_topics(path)['/a']
    np.testing.assert_array_equal(series.log_times_ns, [10, 10, 20, 30])
    np.testing.assert_array_equal(series.values, [1.0, 1.5, 2.0, 3.0])


def test_file_with_only_empty_channels(tmp_path):
    channels = [FixedSizeChannel('/empty', ros2_schemas.FLOAT64_SCHEMA_NAME,
                                 ros2_schemas.FLOAT64_SCHEMA, np.empty(0, dtype=np.int64),
                                 cdr.float64_messages([]))]
    path = tmp_path / 'empty.mcap'
    write_ros2_mcap(path, channels)
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 0 and summary.chunk_indexes == []
        assert summary.channels[1].topic == '/empty'
        assert list(reader.iter_messages()) == []
    topics = read_topics(path)
    assert list(topics) == ['/empty'] and len(topics['/empty']) == 0


def test_writer_rejects_bad_input(tmp_path):
    good = cdr.float64_messages([1.0, 2.0])
    path = tmp_path / 'bad.mcap'
    float64 = (ros2_schemas.FLOAT64_SCHEMA_NAME, ros2_schemas.FLOAT64_SCHEMA)
    with pytest.raises(ValueError, match='compression'):
        write_ros2_mcap(path, [], compression='zstd')
    with pytest.raises(ValueError, match='payloads'):
        write_ros2_mcap(path, [FixedSizeChannel('/a', *float64, np.array([1]), good)])
    with pytest.raises(ValueError, match='non-negative'):
        write_ros2_mcap(path, [FixedSizeChannel('/a', *float64, np.array([-1, 2]), good)])
    with pytest.raises(ValueError, match='different texts'):
        write_ros2_mcap(path, [
            FixedSizeChannel('/a', *float64, np.array([1, 2]), good),
            FixedSizeChannel('/b', float64[0], float64[1] + '# extra\n', np.array([1, 2]), good),
        ])


def test_channel_metadata_is_written(tmp_path):
    path = tmp_path / 'metadata.mcap'
    write_ros2_mcap(path, [FixedSizeChannel(
        '/a', ros2_schemas.FLOAT64_SCHEMA_NAME, ros2_schemas.FLOAT64_SCHEMA, np.array([1]),
        cdr.float64_messages([1.0]), metadata={'offered_qos_profiles': ''})])
    with open(path, 'rb') as stream:
        assert make_reader(stream).get_summary().channels[1].metadata == {
            'offered_qos_profiles': ''}


# --------------------------------------------------------------------------- reader fallbacks


def write_with_official_writer(path, index_types, joint_names_per_message):
    """Write a JointState + Float64MultiArray file with mcap's own (per-message) writer."""
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=500, compression=CompressionType.NONE,
                        index_types=index_types)
        writer.start(profile='ros2', library='test')
        joint_schema = writer.register_schema(
            ros2_schemas.JOINT_STATE_SCHEMA_NAME, 'ros2msg',
            ros2_schemas.JOINT_STATE_SCHEMA.encode())
        array_schema = writer.register_schema(
            ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME, 'ros2msg',
            ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA.encode())
        joints = writer.register_channel('/joint_states', 'cdr', joint_schema)
        arrays = writer.register_channel('/theta', 'cdr', array_schema)
        for index, names in enumerate(joint_names_per_message):
            position = np.full((1, 2), float(index))
            payload = cdr.joint_state_messages([index * 10], names, position, position, None)
            writer.add_message(joints, index * 10, payload[0].tobytes(), index * 10, index)
            theta = cdr.float64_multiarray_messages([[index, -index]], ['M_hat', 'm_hat'])
            writer.add_message(arrays, index * 10 + 5, theta[0].tobytes(), index * 10 + 5, index)
        writer.finish()


@pytest.mark.parametrize('index_types, varying_names', [
    (IndexType.ALL, False),
    (IndexType.ALL, True),
    (IndexType.NONE, False),
])
def test_read_topics_on_files_from_other_writers(tmp_path, index_types, varying_names):
    count = 12
    names = [['trolley', 'payload'] if not varying_names or index % 2 else ['x', 'payload']
             for index in range(count)]
    path = tmp_path / 'official.mcap'
    write_with_official_writer(path, index_types, names)
    topics = read_topics(path)
    joints = topics['/joint_states']
    np.testing.assert_array_equal(joints.log_times_ns, np.arange(count) * 10)
    np.testing.assert_array_equal(joints.position[:, 1], np.arange(count, dtype=float))
    assert joints.effort.shape == (count, 0)
    assert joints.names == names[0]
    theta = topics['/theta']
    assert theta.labels == ['M_hat', 'm_hat']
    np.testing.assert_array_equal(theta.column('m_hat'), -np.arange(count, dtype=float))


def test_read_topics_uses_the_index_fast_path_for_our_files(tmp_path, monkeypatch):
    channels, _ = three_channel_recording(np.random.default_rng(5))
    path = tmp_path / 'fast.mcap'
    write_ros2_mcap(path, channels, chunk_size=1000)

    def no_fallback(stream):
        """Fail: the fast path must handle this file."""
        raise AssertionError('the per-message fallback should not be needed')

    monkeypatch.setattr(read, '_gather_raw_by_iteration', no_fallback)
    topics = read_topics(path)
    assert len(topics['/joint_states']) == len(channels[1].log_times_ns)


def test_read_topics_keeps_other_message_types_decoded(tmp_path):
    string_payloads = np.frombuffer(
        cdr.ENCAPSULATION_HEADER + struct.pack('<I', 4) + b'abc\x00', dtype=np.uint8)
    channels = [FixedSizeChannel('/chatter', 'std_msgs/msg/String', 'string data\n',
                                 np.array([1, 2]), np.tile(string_payloads, (2, 1)))]
    path = tmp_path / 'string.mcap'
    write_ros2_mcap(path, channels)
    series = read_topics(path)['/chatter']
    assert series.values is None
    assert [message.data for message in series.messages] == ['abc', 'abc']
