"""Tests of the Fig. 4.1 / Fig. 4.2 reproduction from a synthetic recording."""

from crane_adaptive import codec, topics
from crane_adaptive.figures import make_figures, REQUIRED_TOPICS
from crane_adaptive.recording.mcap_writer import FixedSizeChannel, write_ros2_mcap
import numpy as np
import pytest

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
TRUE_THETA = (10.0, 1.5)
GRAVITY = 9.81
CABLE_LENGTH = 0.8
STATE_LABELS = ['xi1', 'xi2', 'xi3', 'xi4', 'xi_ref1', 'xi_ref2', 'xi_ref3', 'xi_ref4',
                'delta', 'assumption2_term']


def synthetic_channels(sample_count=400, skip_topic=None, joints=topics.JOINT_NAMES):
    """Return plausible closed-loop signals on the 7 recorded topics (1 kHz)."""
    stamps = np.arange(sample_count, dtype=np.int64) * 1_000_000
    time = stamps / 1e9
    reference = 1.0 - np.exp(-5.0 * time)
    trolley = reference - 0.05 * np.exp(-3.0 * time)
    swing = 0.1 * np.exp(-time) * np.sin(8.0 * time)
    force = 20.0 * np.exp(-2.0 * time)
    xi = np.column_stack([trolley, np.gradient(trolley, time), swing,
                          np.gradient(swing, time)])
    xi_ref = np.column_stack([reference, np.gradient(reference, time),
                              np.zeros(sample_count), np.zeros(sample_count)])
    assumption2 = CABLE_LENGTH * xi[:, 2] * xi[:, 3] ** 2 / (GRAVITY ** 2 + xi[:, 2] ** 2) ** 1.5
    state = np.column_stack([xi, xi_ref, 0.1 * np.ones(sample_count), assumption2])
    theta_hat = np.column_stack([TRUE_THETA[0] * (1 - np.exp(-4 * time)),
                                 TRUE_THETA[1] * (1 - np.exp(-6 * time))])
    disturbance = 0.5 * np.sin(2 * np.pi * time)

    float64, multiarray, joint_state = codec.FLOAT64, codec.FLOAT64_MULTIARRAY, codec.JOINT_STATE
    channels = [
        FixedSizeChannel('/joint_states', joint_state, stamps, codec.joint_state_messages(
            stamps, list(joints), np.column_stack([trolley, swing]),
            np.column_stack([xi[:, 1], xi[:, 3]]),
            np.column_stack([force, np.zeros(sample_count)]))),
        FixedSizeChannel('/effort_controller/commands', multiarray, stamps,
                         codec.float64_multiarray_messages(force[:, None], topics.EFFORT_LABELS)),
        FixedSizeChannel('/controller/theta_hat', multiarray, stamps,
                         codec.float64_multiarray_messages(theta_hat, ['M_hat', 'm_hat'])),
        FixedSizeChannel('/controller/disturbance_estimate', float64, stamps,
                         codec.float64_messages(0.9 * disturbance)),
        FixedSizeChannel('/controller/state', multiarray, stamps,
                         codec.float64_multiarray_messages(state, STATE_LABELS)),
        FixedSizeChannel('/plant/disturbance', float64, stamps,
                         codec.float64_messages(disturbance)),
        FixedSizeChannel('/reference', float64, stamps, codec.float64_messages(reference)),
    ]
    return [channel for channel in channels if channel.topic != skip_topic]


def test_make_figures_writes_two_pngs(tmp_path):
    recording = tmp_path / 'run.mcap'
    write_ros2_mcap(recording, synthetic_channels())
    paths = make_figures(recording, tmp_path / 'figures', true_theta=TRUE_THETA)
    assert [path.name for path in paths] == ['fig_4_1_theta_hat.png', 'fig_4_2_tracking.png']
    for path in paths:
        assert path.exists()
        content = path.read_bytes()
        assert content.startswith(PNG_MAGIC)
        assert len(content) > 10_000


def test_make_figures_reads_the_trolley_joint_by_the_name_given(tmp_path):
    recording = tmp_path / 'driver.mcap'
    write_ros2_mcap(recording, synthetic_channels(joints=('cart', 'rope_angle')))
    with pytest.raises(ValueError, match='no joint'):
        make_figures(recording, tmp_path / 'default', true_theta=TRUE_THETA)
    paths = make_figures(recording, tmp_path / 'named', TRUE_THETA, ('cart', 'rope_angle'))
    assert all(path.read_bytes().startswith(PNG_MAGIC) for path in paths)


def test_make_figures_decimates_long_recordings(tmp_path):
    recording = tmp_path / 'long.mcap'
    write_ros2_mcap(recording, synthetic_channels(sample_count=20_000))
    paths = make_figures(recording, tmp_path, true_theta=TRUE_THETA)
    assert all(path.read_bytes().startswith(PNG_MAGIC) for path in paths)


@pytest.mark.parametrize('missing_topic', REQUIRED_TOPICS)
def test_missing_topic_raises_value_error_naming_it(tmp_path, missing_topic):
    recording = tmp_path / 'incomplete.mcap'
    write_ros2_mcap(recording, synthetic_channels(sample_count=50, skip_topic=missing_topic))
    with pytest.raises(ValueError, match=missing_topic):
        make_figures(recording, tmp_path / 'figures', true_theta=TRUE_THETA)
    assert not (tmp_path / 'figures').exists()


def test_required_column_missing_raises_value_error(tmp_path):
    channels = synthetic_channels(sample_count=50)
    state = next(channel for channel in channels if channel.topic == '/controller/state')
    state.payloads = codec.float64_multiarray_messages(np.zeros((50, 2)), ['xi1', 'xi_ref1'])
    recording = tmp_path / 'no_assumption2.mcap'
    write_ros2_mcap(recording, channels)
    with pytest.raises(ValueError, match='assumption2_term'):
        make_figures(recording, tmp_path, true_theta=TRUE_THETA)
