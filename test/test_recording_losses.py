"""What a recording lost: sequence and stamp gaps, the MCAP record, read_topics and animate."""

from crane_adaptive import topics
from crane_adaptive.cli.main import main
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.simulator import simulate
from crane_adaptive.recording.losses import (CALIBRATION_GAPS, describe_losses, SequenceGaps,
                                             StampGaps)
from crane_adaptive.recording.mcap_writer import McapWriter, write_ros2_mcap
from crane_adaptive.recording.read import read_topics
from crane_adaptive.recording.simulation import simulation_channels
import numpy as np

PERIOD = 10_000_000  # ns, 100 Hz


def _missing(stamps) -> int:
    gaps = StampGaps()
    return sum(gaps.add(int(stamp)) for stamp in stamps)


def test_stamp_gaps_count_exactly_the_samples_missing_at_a_fixed_period():
    stamps = np.arange(1000) * PERIOD
    assert _missing(stamps) == 0
    kept = np.delete(stamps, [5, 300, 301, 302] + list(range(500, 690)))
    assert _missing(kept) == 194
    # a step published again (lockstep) or an older stamp counts nothing
    assert _missing(np.concatenate([stamps[:50], stamps[49:51], stamps[40:41], stamps[51:]])) == 0


def test_stamp_gaps_are_not_fooled_by_a_wall_clock_timers_jitter():
    seed = 30
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(0.0, 0.4 * PERIOD, 6000).astype(np.int64)  # a late timer callback
    stamps = np.arange(6000) * PERIOD + jitter
    assert _missing(stamps) == 0, f'seed {seed}'
    assert _missing(np.delete(stamps, range(3000, 3050))) == 50, f'seed {seed}'
    # a loss within the calibration counts once calibrated
    assert _missing(np.delete(stamps, [CALIBRATION_GAPS // 2])) == 1, f'seed {seed}'


def _sequence_missing(numbers, publishers: int = 1) -> tuple:
    gaps = SequenceGaps(lambda: publishers)
    return sum(gaps.add(number) for number in numbers), gaps.usable


def test_sequence_gaps_count_exactly_what_a_writer_sent_and_the_reader_did_not_get():
    numbers = np.arange(1, 3001)
    assert _sequence_missing(numbers) == (0, True)
    kept = np.delete(numbers, [4, 300, 301, 302] + list(range(500, 2490)))
    assert _sequence_missing(kept) == (1994, True)
    # a reader that met the writer late counts nothing before its first sample
    assert _sequence_missing(numbers[700:]) == (0, True)
    # a writer started again numbers from 1: nothing missing
    assert _sequence_missing(np.concatenate([numbers[:100], numbers[:100]])) == (0, True)


def test_sequence_gaps_give_way_where_they_cannot_tell():
    # two writers interleaved: their numbers jump, which is not a loss
    interleaved = [number for pair in zip(range(100, 200), range(1, 101)) for number in pair]
    assert _sequence_missing(interleaved, publishers=2) == (0, False)
    # a middleware without sequence numbers gives None
    assert _sequence_missing([None, None, None]) == (0, False)


def test_a_recording_says_what_it_lost_and_read_topics_gives_it_back(tmp_path):
    from crane_adaptive.nodes.recorder import PublicationRecorder
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    path = tmp_path / 'run.mcap'
    recording = PublicationRecorder(lambda: 0, path, {topics.JOINT_STATES: JointState,
                                                      topics.REFERENCE: Float64})
    record = recording.writer_for(topics.JOINT_STATES, JointState)
    recording.writer_for(topics.REFERENCE, Float64)
    recording.lost[topics.JOINT_STATES] = 7  # as a DDS recorder counts them
    assert record is not None
    statistics = recording.close()
    assert statistics['lost'] == {topics.JOINT_STATES: 7, topics.REFERENCE: 0}
    series = read_topics(path)
    assert series[topics.JOINT_STATES].lost == 7 and series[topics.REFERENCE].lost == 0
    assert describe_losses({topic: s.lost for topic, s in series.items()}) == \
        f'{topics.JOINT_STATES} 7'


def test_a_file_without_the_record_does_not_say(tmp_path):
    path = tmp_path / 'other.mcap'
    with McapWriter(path) as writer:
        writer.register_channel(topics.REFERENCE, 'std_msgs/msg/Float64')
    assert read_topics(path)[topics.REFERENCE].lost is None
    assert describe_losses(None).startswith('not known')


def test_the_library_recording_lost_nothing_and_animate_says_so(tmp_path, capsys):
    path = tmp_path / 'run.mcap'
    write_ros2_mcap(path, simulation_channels(simulate(CraneConfig(), duration=1.0, rate=100.0)))
    series = read_topics(path)
    assert {recorded.lost for recorded in series.values()} == {0}
    assert main(['animate', str(path), '--fps', '2']) == 0
    assert 'messages lost in the recording: nothing' in capsys.readouterr().err
