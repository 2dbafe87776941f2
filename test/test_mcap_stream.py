"""Tests of the streaming MCAP writer, message definitions from .msg files and rosbag2 metadata."""

import ctypes
import io
import os
import shutil
import struct
import subprocess
import sys
import threading

from crane_adaptive.recording import cdr, ros2_schemas
from crane_adaptive.recording.mcap_writer import (
    FixedSizeChannel, McapWriter, write_ros2_mcap)
from crane_adaptive.recording.read import read_topics
import lz4.frame
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader, NonSeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
import yaml

FLOAT64 = (ros2_schemas.FLOAT64_SCHEMA_NAME, ros2_schemas.FLOAT64_SCHEMA)
JOINT_STATE = (ros2_schemas.JOINT_STATE_SCHEMA_NAME, ros2_schemas.JOINT_STATE_SCHEMA)
STRING_NAME = 'std_msgs/msg/String'
JOINT_NAMES = ['trolley', 'payload']
SEPARATOR = '=' * 80
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def float64_payload(value):
    """Return the CDR payload of one std_msgs/Float64."""
    return cdr.float64_messages([value])[0].tobytes()


def decode_float64(payload):
    """Decode a std_msgs/Float64 CDR payload by hand."""
    return struct.unpack_from('<d', payload, 4)[0]


def decode_string(payload):
    """Decode a std_msgs/String CDR payload by hand."""
    (length,) = struct.unpack_from('<I', payload, 4)
    return payload[8:8 + length - 1].decode()


def read_stream_messages(data):
    """
    Read (channel id, sequence, log time, publish time, data) in file order, CRCs checked.

    Uses mcap's streaming reader, which (unlike the seeking one) needs no summary or footer.
    """
    reader = NonSeekingReader(io.BytesIO(data), validate_crcs=True)
    messages = []
    try:
        for _, channel, message in reader.iter_messages(log_time_order=False):
            messages.append((channel.id, message.sequence, message.log_time,
                             message.publish_time, message.data))
    except EndOfFile:
        pass  # an unfinished file (no summary and footer yet)
    return messages


def chunk_contents(data):
    """Return ``[(Chunk, [Message...])]`` for every chunk of a complete file."""
    result = []
    for record in StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records:
        if isinstance(record, Chunk):
            records = (lz4.frame.decompress(record.data) if record.compression == 'lz4'
                       else record.data)
            result.append((record, parse_message_records(records)))
    return result


def parse_message_records(records):
    """Parse the Message records that make up a chunk's (uncompressed) records."""
    messages = []
    position = 0
    while position < len(records):
        opcode, length = struct.unpack_from('<BQ', records, position)
        assert opcode == 0x05
        channel_id, sequence, log_time, publish_time = struct.unpack_from(
            '<HIQQ', records, position + 9)
        messages.append(Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                                publish_time=publish_time,
                                data=bytes(records[position + 31:position + 9 + length])))
        position += 9 + length
    assert position == len(records)
    return messages


# --------------------------------------------------------------------------- streaming writer


@pytest.fixture
def streamed(tmp_path):
    """Write 3 channels one message at a time: interleaved, out of order, many chunks."""
    rng = np.random.default_rng(4)
    encode_string = serialize_dynamic(STRING_NAME,
                                      ros2_schemas.message_definition(STRING_NAME))[STRING_NAME]
    path = tmp_path / 'stream.mcap'
    written = []  # (channel id, sequence, log time, publish time, payload)
    with McapWriter(path, chunk_size=2000, compression='lz4') as writer:
        reference = writer.register_channel('/reference', *FLOAT64,
                                            ros2_schemas.rosbag2_qos_metadata())
        joints = writer.register_channel('/joint_states', *JOINT_STATE)
        text = writer.register_channel('/text', STRING_NAME,
                                       ros2_schemas.message_definition(STRING_NAME))
        sequences = {reference: 0, joints: 0, text: 0}
        for index in range(600):
            log_time = int(rng.integers(0, 10_000))
            channel = (reference, joints, text)[int(rng.integers(0, 3))]
            if channel == reference:
                payload = float64_payload(float(index))
            elif channel == joints:
                payload = cdr.joint_state_messages(
                    [log_time], JOINT_NAMES, [[index, -index]], None, None)[0].tobytes()
            else:
                payload = encode_string({'data': 'x' * int(rng.integers(0, 40))})
            publish_time = log_time + 5 if index % 7 == 0 else log_time
            writer.write_message(channel, log_time, payload,
                                 publish_time if index % 7 == 0 else None)
            written.append((channel, sequences[channel], log_time, publish_time, payload))
            sequences[channel] += 1
        assert writer.message_count == 600
    return path, written, writer


def test_streamed_file_reads_back_in_write_order(streamed):
    path, written, _ = streamed
    assert read_stream_messages(path.read_bytes()) == written
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        got = [(channel.id, message.sequence, message.log_time, message.publish_time,
                message.data) for _, channel, message in reader.iter_messages()]
    assert [item[2] for item in got] == sorted(item[2] for item in written)
    assert sorted(got) == sorted(written)
    assert [item[2] for item in written] != sorted(item[2] for item in written)


def test_streamed_summary_matches_what_was_written(streamed):
    path, written, writer = streamed
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    statistics = summary.statistics
    counts = {channel_id: sum(1 for item in written if item[0] == channel_id)
              for channel_id in (1, 2, 3)}
    assert statistics.message_count == len(written)
    assert statistics.channel_message_counts == counts
    assert statistics.message_start_time == min(item[2] for item in written)
    assert statistics.message_end_time == max(item[2] for item in written)
    assert (statistics.schema_count, statistics.channel_count) == (3, 3)
    assert statistics.chunk_count == len(summary.chunk_indexes) > 10
    assert writer.close() == {'message_count': len(written),
                              'chunk_count': statistics.chunk_count,
                              'channel_message_counts': counts}
    assert summary.channels[1].metadata == ros2_schemas.rosbag2_qos_metadata()
    assert summary.channels[2].metadata == {}
    assert summary.schemas[3].data.decode() == ros2_schemas.message_definition(STRING_NAME)


def test_chunks_hold_their_time_range_and_reach_chunk_size(streamed):
    path, written, _ = streamed
    data = path.read_bytes()
    with open(path, 'rb') as stream:
        chunk_indexes = make_reader(stream).get_summary().chunk_indexes
    chunks = chunk_contents(data)
    assert len(chunks) == len(chunk_indexes)
    assert sum(len(messages) for _, messages in chunks) == len(written)
    for position, ((chunk, messages), index) in enumerate(zip(chunks, chunk_indexes)):
        times = [message.log_time for message in messages]
        assert (chunk.message_start_time, chunk.message_end_time) == (min(times), max(times))
        assert (index.message_start_time, index.message_end_time) == (min(times), max(times))
        assert set(index.message_index_offsets) == {message.channel_id for message in messages}
        last_record_size = 9 + 22 + len(messages[-1].data)
        if position < len(chunks) - 1:  # closed because full, not one message too late
            assert chunk.uncompressed_size >= 2000 > chunk.uncompressed_size - last_record_size


def test_streamed_file_decodes_with_mcap_ros2_and_read_topics(streamed):
    path, written, _ = streamed
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = {(channel.id, message.sequence): value
                   for _, channel, message, value in reader.iter_decoded_messages()}
    assert len(decoded) == len(written)
    for channel, sequence, log_time, _, payload in written:
        message = decoded[channel, sequence]
        if channel == 1:
            assert message.data == decode_float64(payload)
        elif channel == 2:
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            assert stamp == log_time and message.name == JOINT_NAMES
        else:
            assert message.data == decode_string(payload)

    topics = read_topics(path)

    def expected(channel, value):
        return sorted((item[2], value(item)) for item in written if item[0] == channel)

    reference, joints, text = topics['/reference'], topics['/joint_states'], topics['/text']
    assert sorted(zip(reference.log_times_ns.tolist(), reference.values.tolist())) == expected(
        1, lambda item: decode_float64(item[4]))
    assert joints.names == JOINT_NAMES
    np.testing.assert_array_equal(joints.stamps_ns, joints.log_times_ns)
    assert sorted(zip(joints.log_times_ns.tolist(), joints.position[:, 0].tolist())) == (
        expected(2, lambda item: decoded[2, item[1]].position[0]))
    assert sorted(zip(text.log_times_ns.tolist(), [message.data for message in text.messages])
                  ) == expected(3, lambda item: decode_string(item[4]))
    assert np.all(np.diff(text.log_times_ns) >= 0)


def test_empty_file_with_channels_is_valid(tmp_path):
    path = tmp_path / 'empty.mcap'
    with McapWriter(path) as writer:
        writer.register_channel('/a', *FLOAT64)
        writer.register_channel('/b', *FLOAT64)
    data = path.read_bytes()
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert list(reader.iter_messages()) == []
    assert summary.statistics.message_count == 0 and summary.chunk_indexes == []
    assert summary.statistics.channel_message_counts == {1: 0, 2: 0}
    assert sorted(summary.schemas) == [1] and sorted(summary.channels) == [1, 2]
    kinds = [type(record).__name__ for record in StreamReader(
        io.BytesIO(data), validate_crcs=True).records]
    assert kinds[:4] == ['Header', 'Schema', 'Channel', 'Channel'] and kinds[-1] == 'Footer'
    assert {topic: len(series) for topic, series in read_topics(path).items()} == {
        '/a': 0, '/b': 0}


def test_close_is_idempotent_and_refuses_later_writes(tmp_path):
    path = tmp_path / 'closed.mcap'
    writer = McapWriter(path)
    channel = writer.register_channel('/a', *FLOAT64)
    writer.write_message(channel, 5, float64_payload(1.0))
    assert not writer.closed
    first = writer.close()
    size = path.stat().st_size
    assert writer.closed
    assert first == {'message_count': 1, 'chunk_count': 1, 'channel_message_counts': {1: 1}}
    assert writer.close() == first
    with pytest.raises(ValueError, match='closed'):
        writer.write_message(channel, 6, float64_payload(2.0))
    with pytest.raises(ValueError, match='closed'):
        writer.register_channel('/b', *FLOAT64)
    with pytest.raises(ValueError, match='closed'):
        writer.write_batch(channel, [7], cdr.float64_messages([3.0]))
    writer.flush()  # a no-op once closed
    assert path.stat().st_size == size
    assert writer.message_count == 1


def test_context_manager_closes_on_exception(tmp_path):
    path = tmp_path / 'raised.mcap'
    with pytest.raises(RuntimeError):
        with McapWriter(path) as writer:
            channel = writer.register_channel('/a', *FLOAT64)
            writer.write_message(channel, 1, float64_payload(1.0))
            raise RuntimeError('boom')
    assert writer.closed
    with open(path, 'rb') as stream:
        assert make_reader(stream, validate_crcs=True).get_summary().statistics.message_count == 1


def test_bad_messages_and_channels_are_rejected_without_side_effects(tmp_path):
    with McapWriter(tmp_path / 'bad.mcap') as writer:
        channel = writer.register_channel('/a', *FLOAT64)
        assert writer.register_channel('/a_again', *FLOAT64) == 2  # schema shared
        with pytest.raises(ValueError, match='different texts'):
            writer.register_channel('/b', FLOAT64[0], FLOAT64[1] + '# changed\n')
        with pytest.raises(ValueError, match='unknown channel'):
            writer.write_message(99, 1, float64_payload(1.0))
        with pytest.raises(ValueError, match='unknown channel'):
            writer.write_message(0, 1, float64_payload(1.0))
        with pytest.raises(ValueError):
            writer.write_message(channel, -1, float64_payload(1.0))
        with pytest.raises(ValueError):
            writer.write_message(channel, 1, float64_payload(1.0), publish_time_ns=-5)
        with pytest.raises(ValueError):
            writer.write_message(channel, 2 ** 64, float64_payload(1.0))
        with pytest.raises(ValueError, match='non-negative'):
            writer.write_batch(channel, [3, -3], cdr.float64_messages([1.0, 2.0]))
        writer.write_message(channel, 1, np.frombuffer(float64_payload(4.0), np.uint8))
        assert writer.message_count == 1
        assert writer.register_channel('/c', *JOINT_STATE) == 3
    with open(tmp_path / 'bad.mcap', 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        messages = [(channel.topic, message.sequence, message.data)
                    for _, channel, message in reader.iter_messages()]
    assert messages == [('/a', 0, float64_payload(4.0))]
    assert sorted(summary.schemas) == [1, 2] and len(summary.channels) == 3


def test_write_batch_writes_the_same_bytes_as_single_messages(tmp_path):
    rng = np.random.default_rng(8)
    times = [rng.integers(0, 1000, 300), rng.integers(0, 1000, 250)]
    payloads = [cdr.float64_messages(rng.standard_normal(300)),
                cdr.joint_state_messages(times[1], JOINT_NAMES, rng.standard_normal((250, 2)),
                                         None, None)]

    def write(path, batched):
        with McapWriter(path, chunk_size=3000) as writer:
            ids = [writer.register_channel('/f', *FLOAT64),
                   writer.register_channel('/j', *JOINT_STATE)]
            writer.write_message(ids[1], 50, payloads[1][0].tobytes())
            for channel_id, channel_times, rows in zip(ids, times, payloads):
                for part in (slice(0, 120), slice(120, None)):
                    if batched:
                        writer.write_batch(channel_id, channel_times[part], rows[part])
                    else:
                        for log_time, row in zip(channel_times[part], rows[part]):
                            writer.write_message(channel_id, int(log_time), row.tobytes())
                writer.write_message(ids[0], 7, payloads[0][-1].tobytes())
            return writer.close()

    assert write(tmp_path / 'batched.mcap', True) == write(tmp_path / 'single.mcap', False)
    batched = (tmp_path / 'batched.mcap').read_bytes()
    assert batched == (tmp_path / 'single.mcap').read_bytes()
    assert len(chunk_contents(batched)) > 10


def test_write_ros2_mcap_matches_streaming_the_merged_messages(tmp_path):
    rng = np.random.default_rng(9)
    float_times = np.sort(rng.integers(0, 5000, 400))
    joint_times = np.sort(rng.integers(0, 5000, 300))
    channels = [
        FixedSizeChannel('/f', *FLOAT64, float_times,
                         cdr.float64_messages(rng.standard_normal(400)),
                         metadata=ros2_schemas.rosbag2_qos_metadata(None, FLOAT64[0])),
        FixedSizeChannel('/j', *JOINT_STATE, joint_times,
                         cdr.joint_state_messages(joint_times, JOINT_NAMES,
                                                  rng.standard_normal((300, 2)), None, None)),
        FixedSizeChannel('/none', *FLOAT64, np.empty(0, np.int64), cdr.float64_messages([])),
    ]
    bulk_result = write_ros2_mcap(tmp_path / 'bulk.mcap', channels, chunk_size=2500)
    merged = sorted(((int(time), position, row) for position, channel in enumerate(channels)
                     for row, time in enumerate(channel.log_times_ns)))
    with McapWriter(tmp_path / 'stream.mcap', chunk_size=2500) as writer:
        for channel in channels:
            writer.register_channel(channel.topic, channel.schema_name, channel.schema_text,
                                    channel.metadata)
        for log_time, position, row in merged:
            writer.write_message(position + 1, log_time, channels[position].payloads[row])
    assert writer.close() == bulk_result

    def contents(path):
        data = path.read_bytes()
        with open(path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        chunks = [(chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size,
                   chunk.uncompressed_crc, [(message.channel_id, message.sequence,
                                             message.log_time, message.data)
                                            for message in messages])
                  for chunk, messages in chunk_contents(data)]
        return chunks, summary.statistics, summary.channels, summary.schemas

    bulk, stream = contents(tmp_path / 'bulk.mcap'), contents(tmp_path / 'stream.mcap')
    assert len(bulk[0]) > 10
    assert bulk == stream
    np.testing.assert_array_equal(read_topics(tmp_path / 'bulk.mcap')['/f'].values,
                                  cdr.decode_float64_messages(channels[0].payloads))


# --------------------------------------------------------------------------- flush, threads


def test_flush_makes_everything_written_so_far_recoverable(tmp_path):
    path = tmp_path / 'live.mcap'
    writer = McapWriter(path, chunk_size=1 << 20)
    channel = writer.register_channel('/a', *FLOAT64)
    for index in range(50):
        writer.write_message(channel, index, float64_payload(float(index)))
    writer.flush()
    writer.write_message(channel, 50, float64_payload(50.0))  # still in the open chunk
    shutil.copy(path, tmp_path / 'copy1.mcap')
    late = writer.register_channel('/late', *JOINT_STATE)
    writer.write_message(late, 51, cdr.joint_state_messages(
        [51], JOINT_NAMES, [[1.0, 2.0]], None, None)[0].tobytes())
    writer.flush()
    shutil.copy(path, tmp_path / 'copy2.mcap')
    writer.close()

    first = read_stream_messages((tmp_path / 'copy1.mcap').read_bytes())
    assert [(item[0], item[1], item[4]) for item in first] == [
        (1, index, float64_payload(float(index))) for index in range(50)]
    second = read_stream_messages((tmp_path / 'copy2.mcap').read_bytes())
    assert [(item[0], item[2]) for item in second] == [(1, t) for t in range(51)] + [(2, 51)]
    assert len(read_stream_messages(path.read_bytes())) == 52


def test_a_crash_after_flush_loses_nothing_flushed(tmp_path):
    path = tmp_path / 'crash.mcap'
    script = (
        'import os, sys\n'
        'from crane_adaptive.recording.mcap_writer import McapWriter\n'
        'from crane_adaptive.recording import ros2_schemas as s\n'
        'writer = McapWriter(sys.argv[1])\n'
        'channel = writer.register_channel("/a", s.FLOAT64_SCHEMA_NAME, s.FLOAT64_SCHEMA)\n'
        'payload = bytes(4) + bytes(8)\n'
        'for index in range(1000):\n'
        '    writer.write_message(channel, index, payload)\n'
        'writer.flush()\n'
        'for index in range(1000, 1500):\n'
        '    writer.write_message(channel, index, payload)\n'
        'os._exit(3)\n')
    process = subprocess.run([sys.executable, '-c', script, str(path)], cwd=ROOT,
                             env=dict(os.environ, PYTHONPATH=ROOT), check=False)
    assert process.returncode == 3
    messages = read_stream_messages(path.read_bytes())
    assert [item[2] for item in messages] == list(range(1000))


def test_concurrent_writers_lose_no_message_and_keep_sequences(tmp_path):
    path = tmp_path / 'threads.mcap'
    thread_count, per_thread = 4, 5000
    writer = McapWriter(path, chunk_size=4096)
    shared = writer.register_channel('/shared', *FLOAT64)
    own = [writer.register_channel(f'/own_{index}', *FLOAT64) for index in range(thread_count)]
    barrier = threading.Barrier(thread_count)
    errors = []

    def work(thread):
        try:
            barrier.wait()
            for index in range(per_thread):
                channel = own[thread] if index % 2 else shared
                value = thread * per_thread + index
                writer.write_message(channel, value, float64_payload(float(value)))
                if index == per_thread // 2:
                    writer.flush()
        except Exception as error:  # reported below, on the main thread
            errors.append(error)

    threads = [threading.Thread(target=work, args=(index,)) for index in range(thread_count)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    result = writer.close()
    assert errors == []
    assert result['message_count'] == thread_count * per_thread
    assert result['channel_message_counts'] == {
        shared: thread_count * per_thread // 2, **{channel: per_thread // 2 for channel in own}}

    by_channel = {}
    for channel, sequence, log_time, _, payload in read_stream_messages(path.read_bytes()):
        assert payload == float64_payload(float(log_time))
        by_channel.setdefault(channel, []).append((sequence, log_time))
    for channel, items in by_channel.items():
        assert [sequence for sequence, _ in items] == list(range(len(items)))  # file order
        for thread in range(thread_count):  # each thread's messages keep their order
            times = [time for _, time in items if time // per_thread == thread]
            assert times == sorted(times)
    assert [time for _, time in by_channel[own[1]]] == list(range(per_thread + 1, 2 * per_thread,
                                                                  2))


# --------------------------------------------------------------------------- message definitions


@pytest.mark.parametrize('type_name', sorted(ros2_schemas.SCHEMAS))
def test_generated_definitions_equal_the_embedded_ones(type_name):
    if not os.path.exists(os.path.join(sys.prefix, 'share', type_name + '.msg')):
        pytest.skip('message package not installed')
    assert ros2_schemas.message_definition(type_name) == ros2_schemas.SCHEMAS[type_name]


def installed_msg(type_name):
    """Return the installed .msg text of ``pkg/msg/Name``."""
    with open(os.path.join(sys.prefix, 'share', type_name + '.msg'), encoding='utf-8') as file:
        return file.read()


def test_diagnostic_array_definition_has_each_dependency_once():
    type_name = 'diagnostic_msgs/msg/DiagnosticArray'
    text = ros2_schemas.message_definition(type_name)
    sections = text.split(f'\n{SEPARATOR}\n')
    assert sections[0] == installed_msg(type_name)
    names = [section.split('\n', 1)[0] for section in sections[1:]]
    assert names == ['MSG: diagnostic_msgs/DiagnosticStatus', 'MSG: diagnostic_msgs/KeyValue',
                     'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    for section in sections[1:]:
        name, body = section.split('\n', 1)
        package, short_name = name[len('MSG: '):].split('/')
        assert body == installed_msg(f'{package}/msg/{short_name}')
    assert ros2_schemas.message_definition('diagnostic_msgs/DiagnosticArray') == text


def test_every_installed_message_gets_a_complete_definition():
    share = os.path.join(sys.prefix, 'share')
    type_names = sorted(f'{package}/msg/{name[:-4]}' for package in os.listdir(share)
                        if os.path.isdir(os.path.join(share, package, 'msg'))
                        for name in os.listdir(os.path.join(share, package, 'msg'))
                        if name.endswith('.msg'))
    assert 'rosgraph_msgs/msg/Clock' in type_names and len(type_names) > 50
    for type_name in type_names:
        text = ros2_schemas.message_definition(type_name)
        names = [line for line in text.splitlines() if line.startswith('MSG: ')]
        assert len(names) == len(set(names)), type_name


def test_msg_dependencies_parse_field_types():
    text = (
        '# Header comment with a Type name\n'
        'Header header  # the ROS 1 alias\n'
        'uint8 KIND_A=1\n'
        'string NAME = "x"\n'
        'int32[] values\n'
        'float64[3] fixed\n'
        'Point[<=4] bounded_points\n'
        'string<=10 short_text\n'
        'wstring<=5[<=2] wide\n'
        'Local nested 0  # relative type of this package\n'
        'geometry_msgs/Pose pose\n'
        'builtin_interfaces/msg/Time stamp\n'
        '   \n'
        'bool flag true\n')
    assert ros2_schemas.msg_dependencies(text, 'my_msgs') == {
        'std_msgs/Header', 'my_msgs/Point', 'my_msgs/Local', 'geometry_msgs/Pose',
        'builtin_interfaces/Time'}
    with pytest.raises(ValueError, match='line 1'):
        ros2_schemas.msg_dependencies('float64\n', 'my_msgs')


def test_definitions_come_from_the_ament_index(tmp_path, monkeypatch):
    share = tmp_path / 'prefix' / 'share'
    (share / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (share / 'ament_index' / 'resource_index' / 'packages' / 'crane_test_msgs').write_text('')
    (share / 'crane_test_msgs' / 'msg').mkdir(parents=True)
    (share / 'crane_test_msgs' / 'msg' / 'Thing.msg').write_text(
        'Header header\nPart[] parts\nstd_msgs/Float64 gain\n')
    (share / 'crane_test_msgs' / 'msg' / 'Part.msg').write_text('# a part\nstring name\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'prefix'))
    text = ros2_schemas.message_definition('crane_test_msgs/msg/Thing')
    assert text == ros2_schemas.concatenate_definitions(
        'Header header\nPart[] parts\nstd_msgs/Float64 gain\n', [
            ('crane_test_msgs/Part', '# a part\nstring name\n'),
            ('std_msgs/Float64', ros2_schemas.FLOAT64_MSG),
            ('std_msgs/Header', ros2_schemas.concatenate_definitions(
                ros2_schemas.HEADER_MSG,
                [('builtin_interfaces/Time', ros2_schemas.TIME_MSG)])),
        ])


def test_missing_files_fall_back_to_embedded_texts_or_raise(monkeypatch, tmp_path):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.setattr(sys, 'prefix', str(tmp_path))  # no share directory at all
    for cached in (ros2_schemas.message_definition, ros2_schemas._msg_text,
                   ros2_schemas.type_hash):
        cached.cache_clear()
    try:
        for name, text in ros2_schemas.SCHEMAS.items():
            assert ros2_schemas.message_definition(name) == text
            assert ros2_schemas.type_hash(name) == ros2_schemas.TYPE_HASHES[name]
        with pytest.raises(LookupError, match='diagnostic_msgs/msg/DiagnosticArray'):
            ros2_schemas.message_definition('diagnostic_msgs/msg/DiagnosticArray')
        assert ros2_schemas.type_hash('diagnostic_msgs/msg/DiagnosticArray') == ''
    finally:
        for cached in (ros2_schemas.message_definition, ros2_schemas._msg_text,
                       ros2_schemas.type_hash):
            cached.cache_clear()
    with pytest.raises(ValueError, match='type name'):
        ros2_schemas.message_definition('not a type')


def rclpy_messages():
    """Return ``[(type name, message)]`` built with the rclpy message classes."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    diagnostics = DiagnosticArray()
    diagnostics.header.stamp = Time(sec=12, nanosec=345)
    diagnostics.header.frame_id = 'crane'
    diagnostics.status = [
        DiagnosticStatus(level=DiagnosticStatus.WARN, name='estimator', message='slow',
                         hardware_id='hw', values=[KeyValue(key='M_hat', value='2.5'),
                                                   KeyValue(key='m_hat', value='0.8')]),
        DiagnosticStatus(level=DiagnosticStatus.OK, name='plant'),
    ]
    joints = JointState(name=JOINT_NAMES, position=[0.25, -1.5], velocity=[1.0, 2.0])
    joints.header.stamp = Time(sec=3, nanosec=7)
    return [('diagnostic_msgs/msg/DiagnosticArray', diagnostics),
            ('rosgraph_msgs/msg/Clock', Clock(clock=Time(sec=42, nanosec=999_999_999))),
            ('sensor_msgs/msg/JointState', joints)]


def test_rclpy_serialized_messages_decode_with_generated_schemas(tmp_path):
    from rclpy.serialization import serialize_message

    messages = rclpy_messages()
    path = tmp_path / 'rclpy.mcap'
    with McapWriter(path) as writer:
        for type_name, message in messages:
            channel = writer.register_channel(
                '/' + type_name.rsplit('/', 1)[1], type_name,
                ros2_schemas.message_definition(type_name),
                ros2_schemas.rosbag2_qos_metadata(type_name=type_name))
            writer.write_message(channel, 1, serialize_message(message))
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = {schema.name: value
                   for schema, _, _, value in reader.iter_decoded_messages()}
    diagnostics = decoded['diagnostic_msgs/msg/DiagnosticArray']
    assert (diagnostics.header.stamp.sec, diagnostics.header.stamp.nanosec) == (12, 345)
    assert diagnostics.header.frame_id == 'crane'
    assert [(status.level, status.name, status.message, status.hardware_id,
             [(pair.key, pair.value) for pair in status.values])
            for status in diagnostics.status] == [
        (1, 'estimator', 'slow', 'hw', [('M_hat', '2.5'), ('m_hat', '0.8')]),
        (0, 'plant', '', '', [])]
    clock = decoded['rosgraph_msgs/msg/Clock'].clock
    assert (clock.sec, clock.nanosec) == (42, 999_999_999)
    joints = decoded['sensor_msgs/msg/JointState']
    assert joints.name == JOINT_NAMES and list(joints.position) == [0.25, -1.5]
    assert list(joints.velocity) == [1.0, 2.0] and list(joints.effort) == []


# --------------------------------------------------------------------------- rosbag2 metadata

NODE_QOS_YAML = (
    '- history: keep_last\n'
    '  depth: 10\n'
    '  reliability: reliable\n'
    '  durability: volatile\n'
    '  deadline:\n'
    '    sec: 0\n'
    '    nsec: 0\n'
    '  lifespan:\n'
    '    sec: 0\n'
    '    nsec: 0\n'
    '  liveliness: system_default\n'
    '  liveliness_lease_duration:\n'
    '    sec: 0\n'
    '    nsec: 0\n'
    '  avoid_ros_namespace_conventions: false')


def test_qos_metadata_uses_rosbag2_jazzy_format():
    metadata = ros2_schemas.rosbag2_qos_metadata(type_name='sensor_msgs/msg/JointState')
    assert metadata == {
        'offered_qos_profiles': NODE_QOS_YAML,
        'topic_type_hash': ros2_schemas.TYPE_HASHES['sensor_msgs/msg/JointState']}
    assert ros2_schemas.rosbag2_qos_metadata()['topic_type_hash'] == ''
    assert ros2_schemas.offered_qos_profiles_yaml([]) == '[]'
    endpoint = {'history': 3, 'depth': 0, 'reliability': 'RELIABLE', 'durability': 2,
                'deadline': 2 ** 63 - 1, 'lifespan': (1, 500), 'liveliness': 1,
                'liveliness_lease_duration': {'sec': 2, 'nsec': 0},
                'avoid_ros_namespace_conventions': True}
    parsed = yaml.safe_load(ros2_schemas.offered_qos_profiles_yaml(
        [ros2_schemas.NODE_QOS, endpoint]))
    assert parsed[1] == {
        'history': 'unknown', 'depth': 0, 'reliability': 'reliable', 'durability': 'volatile',
        'deadline': {'sec': 9223372036, 'nsec': 854775807}, 'lifespan': {'sec': 1, 'nsec': 500},
        'liveliness': 'automatic', 'liveliness_lease_duration': {'sec': 2, 'nsec': 0},
        'avoid_ros_namespace_conventions': True}
    assert parsed[0] == yaml.safe_load(NODE_QOS_YAML)[0]
    for bad in ({'liveliness': 2}, {'reliability': 'sometimes'}, {'depth': -1},
                {'deadline': -1}, {'durabilty': 'volatile'}):
        with pytest.raises(ValueError):
            ros2_schemas.offered_qos_profiles_yaml(bad)


def test_qos_policy_names_match_rmw():
    library = os.path.join(sys.prefix, 'lib', 'librmw.so')
    if not os.path.exists(library):
        pytest.skip('librmw.so is not installed')
    rmw = ctypes.CDLL(library)
    for policy, names in ros2_schemas._POLICY_NAMES.items():
        to_str = getattr(rmw, f'rmw_qos_{policy}_policy_to_str')
        to_str.restype, to_str.argtypes = ctypes.c_char_p, [ctypes.c_int]
        for value, name in enumerate(names):
            rmw_name = to_str(value)
            if name == 'unknown':  # rosbag2 writes 'unknown' where rmw has no name
                assert rmw_name is None
            else:
                assert (rmw_name.decode() if rmw_name else None) == name, (policy, value)


def test_qos_metadata_accepts_rclpy_profiles():
    from rclpy.duration import Infinite
    from rclpy.qos import (
        QoSHistoryPolicy, QoSLivelinessPolicy, QoSProfile, QoSReliabilityPolicy)

    assert ros2_schemas.offered_qos_profiles_yaml(QoSProfile(depth=10)) == NODE_QOS_YAML
    discovered = QoSProfile(history=QoSHistoryPolicy.UNKNOWN, depth=0,
                            reliability=QoSReliabilityPolicy.BEST_EFFORT,
                            deadline=Infinite, liveliness=QoSLivelinessPolicy.AUTOMATIC)
    parsed = yaml.safe_load(ros2_schemas.rosbag2_qos_metadata([discovered])
                            ['offered_qos_profiles'])
    assert (parsed[0]['history'], parsed[0]['reliability'], parsed[0]['liveliness']) == (
        'unknown', 'best_effort', 'automatic')
    assert parsed[0]['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


def test_recording_helpers_do_not_import_rclpy():
    script = ('import sys\n'
              'from crane_adaptive.recording import mcap_writer, read, ros2_schemas, simulation\n'
              'ros2_schemas.rosbag2_qos_metadata(type_name="std_msgs/msg/Float64")\n'
              'ros2_schemas.message_definition("diagnostic_msgs/msg/DiagnosticArray")\n'
              'assert "rclpy" not in sys.modules, "rclpy imported"\n')
    subprocess.run([sys.executable, '-c', script], cwd=ROOT, check=True,
                   env=dict(os.environ, PYTHONPATH=ROOT))


def test_simulation_recordings_carry_rosbag2_metadata(tmp_path):
    from crane_adaptive.core.config import CraneConfig
    from crane_adaptive.core.simulator import LOG_COLUMNS, SimulationResult
    from crane_adaptive.recording.simulation import record_simulation

    log = np.random.default_rng(2).standard_normal((20, len(LOG_COLUMNS)))
    log[:, LOG_COLUMNS.index('t')] = np.arange(20) * 1e-2
    path = record_simulation(SimulationResult(log=log, config=CraneConfig(), wall_time=0.0),
                             tmp_path / 'sim.mcap')
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert len(summary.channels) == 7
    for channel in summary.channels.values():
        schema_name = summary.schemas[channel.schema_id].name
        assert channel.metadata == {'offered_qos_profiles': NODE_QOS_YAML,
                                    'topic_type_hash': ros2_schemas.type_hash(schema_name)}
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
