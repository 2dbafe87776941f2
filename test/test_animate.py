"""``crane-adaptive animate``: a recording to a GIF of the crane, time-compressed."""

from crane_adaptive import topics
from crane_adaptive.cli.main import main
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.scene import ANIMATION_FPS, ANIMATION_SPEED
from crane_adaptive.core.simulator import simulate
from crane_adaptive.figures import (
    animate, ANIMATION_COLORS, animation_frame_times, animation_renderer, GIF_COLORS)
from crane_adaptive.recording.mcap_writer import write_ros2_mcap
from crane_adaptive.recording.simulation import simulation_channels
from matplotlib.colors import to_rgb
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


def _frames(gif) -> list:
    image = Image.open(gif)
    frames = []
    for index in range(image.n_frames):
        image.seek(index)
        frames.append(np.asarray(image.convert('RGB')).astype(int))
    return frames


def test_the_gif_keeps_the_figure_colours_on_one_palette_without_dithering(recording, tmp_path):
    gif = tmp_path / 'crane.gif'
    assert animate(recording, gif, 1.0, speed=2.0, fps=5.0) == 11
    frames = _frames(gif)
    for color in ANIMATION_COLORS:  # each drawn colour is in the GIF as itself (to 1 level)
        rgb = np.round(255 * np.array(to_rgb(color)))
        assert any(np.any(np.abs(frame - rgb).max(axis=2) <= 1) for frame in frames), color
    colours = {tuple(colour) for frame in frames
               for colour in np.unique(frame.reshape(-1, 3), axis=0)}
    assert len(colours) <= GIF_COLORS  # one palette for the whole GIF


def test_start_and_end_pick_the_animated_stretch(recording, tmp_path, capsys):
    gif = tmp_path / 'part.gif'
    assert main(['animate', str(recording), '--out', str(gif), '--start', '1', '--end', '3',
                 '--speed', '1', '--fps', '5']) == 0
    assert Image.open(gif).n_frames == 11  # 1.0, 1.2, ..., 3.0 s
    assert main(['animate', str(recording), '--out', str(tmp_path / 'none.gif'), '--start',
                 '9']) == 1
    assert 'nothing to animate' in capsys.readouterr().err


def test_bringup_writes_the_animation_next_to_the_figures(recording, tmp_path):
    from crane_adaptive.nodes.bringup import write_outputs
    written = write_outputs(recording, tmp_path, CraneConfig(), animation=True)
    assert tmp_path / 'crane.gif' in written and (tmp_path / 'fig_4_1_theta_hat.png') in written
    assert Image.open(tmp_path / 'crane.gif').n_frames == \
        int(DURATION * ANIMATION_FPS / ANIMATION_SPEED) + 1


def test_a_frame_drawn_after_others_is_the_frame_drawn_first(recording):
    """Blitting leaves nothing of the frames before (no trail of the rope or the cursors)."""
    from crane_adaptive.figures import ANIMATION_EXTRA_TOPICS, ANIMATION_TOPICS
    from crane_adaptive.recording.read import read_topics

    series = read_topics(recording, ANIMATION_TOPICS + ANIMATION_EXTRA_TOPICS)
    joints = (topics.TROLLEY_JOINT, topics.PAYLOAD_JOINT)
    render = animation_renderer(series, joints, 1.0, None)
    early = render(0.5)
    for t in (1.0, 2.5, 3.9):
        render(t)
    np.testing.assert_array_equal(render(0.5), early)
    fresh = animation_renderer(series, joints, 1.0, None)
    np.testing.assert_array_equal(fresh(3.9), render(3.9))
    assert np.any(early != fresh(3.9))
