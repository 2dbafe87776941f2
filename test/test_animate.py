"""``crane-adaptive animate``: a recording to a GIF of the crane, time-compressed."""

from crane_adaptive import topics
from crane_adaptive.cli.main import main
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.simulator import simulate
from crane_adaptive.figures import animation_frame_times
from crane_adaptive.recording.mcap_writer import write_ros2_mcap
from crane_adaptive.recording.simulation import simulation_channels
import numpy as np
from PIL import Image
import pytest

DURATION = 4.0  # s


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('animate') / 'run.mcap'
    write_ros2_mcap(path, simulation_channels(simulate(CraneConfig(), duration=DURATION,
                                                       rate=100.0)))
    return path


def test_frame_times_cover_the_run_every_speed_over_fps_seconds():
    np.testing.assert_allclose(animation_frame_times(0.0, 4.0, 2.0, 10.0),
                               np.arange(21) * 0.2)
    assert len(animation_frame_times(0.0, 200.0, 10.0, 10.0)) == 201
    assert len(animation_frame_times(5.0, 5.0, 10.0, 10.0)) == 1
    with pytest.raises(ValueError):
        animation_frame_times(0.0, 1.0, 0.0, 10.0)


def test_animate_writes_a_gif_with_one_frame_per_step_of_compressed_time(recording, capsys):
    gif = recording.with_name('crane.gif')
    assert main(['animate', str(recording), '--speed', '2', '--fps', '10']) == 0
    image = Image.open(gif)
    assert image.format == 'GIF' and image.n_frames == int(DURATION * 10 / 2) + 1 == 21
    assert image.info['duration'] == pytest.approx(100, abs=10)  # ms per frame at 10 fps
    # the crane moves: the first and the last frame differ
    image.seek(0)
    first = np.asarray(image.convert('RGB'))
    image.seek(image.n_frames - 1)
    last = np.asarray(image.convert('RGB'))
    assert np.any(first != last)
    error = capsys.readouterr().err
    assert 'drew 100 % (21/21 frames)' in error and '21 frames' in error


def test_a_recording_without_joint_states_is_refused(tmp_path, capsys):
    path = tmp_path / 'empty.mcap'
    channels = [channel for channel in simulation_channels(simulate(
        CraneConfig(), duration=0.1, rate=100.0)) if channel.topic != topics.JOINT_STATES]
    write_ros2_mcap(path, channels)
    assert main(['animate', str(path), '--out', str(tmp_path / 'x.gif')]) == 1
    assert 'joint_states' in capsys.readouterr().err
    assert not (tmp_path / 'x.gif').exists()
