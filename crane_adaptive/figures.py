"""
Reproduction figures (Fig. 4.1 and Fig. 4.2) from a closed-loop MCAP recording.

Fig. 4.1 shows the parameter estimates theta_hat = [M_hat, m_hat] against their true values;
Fig. 4.2 shows tracking, tracking error, swing angle, the Assumption 2 term and the
disturbance with its estimate.
"""

from pathlib import Path

import matplotlib
from matplotlib.figure import Figure
import numpy as np

from . import topics as names
from .core.scene import ANIMATION_FPS, ANIMATION_SPEED
from .recording.read import read_topics

REQUIRED_TOPICS = (names.THETA_HAT, names.CONTROLLER_STATE, names.JOINT_STATES, names.REFERENCE,
                   names.PLANT_DISTURBANCE, names.DISTURBANCE_ESTIMATE)

# More points than a figure has pixels gains nothing; series are decimated to about this.
MAX_PLOT_POINTS = 5000


def decimate(times, *series, max_points=MAX_PLOT_POINTS):
    """Keep every k-th sample of ``times`` and ``series`` (and the last): ~max_points remain."""
    count = len(times)
    if count <= max_points:
        return (times, *series)
    step = int(np.ceil(count / max_points))
    keep = np.arange(0, count, step)
    if keep[-1] != count - 1:
        keep = np.append(keep, count - 1)
    return (times[keep], *(values[keep] for values in series))


def _require_topics(topics, mcap_path):
    """Raise a ValueError naming the first required topic missing or empty in the recording."""
    for topic in REQUIRED_TOPICS:
        if topic not in topics:
            raise ValueError(f'required topic {topic!r} is missing from {mcap_path}')
        if len(topics[topic]) == 0:
            raise ValueError(f'required topic {topic!r} has no messages in {mcap_path}')


def _plot(out_path, title, height, panels):
    """
    Write a figure of one panel per entry of ``panels``, sharing the time axis.

    A panel is (title or None, y label, curves); a curve is (times, values, plot keywords),
    or (None, y, keywords) for a horizontal line at y.
    """
    figure = Figure(figsize=(8, height))
    axes = figure.subplots(len(panels), 1, sharex=True)
    for axis, (panel_title, ylabel, curves) in zip(axes, panels):
        for times, values, style in curves:
            if times is None:
                axis.axhline(values, **style)
            else:
                axis.plot(*decimate(times, values), **style)
        axis.set_ylabel(ylabel)
        if panel_title:
            axis.set_title(panel_title)
        axis.grid(True)
        axis.legend(loc='best')
    axes[-1].set_xlabel('time [s]')
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_path, dpi=120)


def _plot_theta_hat(topics, true_theta, out_path):
    """Write Fig. 4.1: M_hat and m_hat against time with their true values dashed."""
    theta_hat = topics[names.THETA_HAT]
    entries = (('M_hat', r'$\hat{M}$', r'$M$', true_theta[0]),
               ('m_hat', r'$\hat{m}$', r'$m$', true_theta[1]))
    _plot(out_path, r'Fig. 4.1 (reproduction): parameter estimates $\hat{\theta}$', 6, [
        (None, f'{estimate} [kg]', [
            (theta_hat.log_times_s, theta_hat.column(label), {'label': f'{estimate} (estimate)'}),
            (None, true_value, {'linestyle': '--', 'color': 'k',
                                'label': f'{true_name} = {true_value:g}'})])
        for label, estimate, true_name, true_value in entries])


def _plot_tracking(topics, out_path, joints):
    """Write Fig. 4.2: tracking, error, swing angle, Assumption 2 term, disturbance."""
    trolley_joint, swing_joint = joints
    joint_states = topics[names.JOINT_STATES]
    reference = topics[names.REFERENCE]
    state = topics[names.CONTROLLER_STATE]
    disturbance = topics[names.PLANT_DISTURBANCE]
    estimate = topics[names.DISTURBANCE_ESTIMATE]
    dashed = {'linestyle': '--'}
    _plot(out_path, 'Fig. 4.2 (reproduction)', 12, [
        ('(a) trolley position and reference', 'trolley position [m]', [
            (joint_states.log_times_s, joint_states.joint(trolley_joint), {'label': r'$x_1$'}),
            (reference.log_times_s, reference.values, {**dashed, 'label': r'$x_{1d}$'})]),
        ('(b) tracking error', r'$\tilde{\xi}_1$ [m]', [
            (state.log_times_s, state.column('xi1') - state.column('xi_ref1'),
             {'label': r'$\tilde{\xi}_1 = \xi_1 - \xi_{ref,1}$'})]),
        ('(c) swing angle', r'$x_3$ [deg]', [
            (joint_states.log_times_s, np.degrees(joint_states.joint(swing_joint)),
             {'label': r'$x_3$'})]),
        ('(d) Assumption 2 term', r'term [m/s$^2$]', [
            (state.log_times_s, state.column('assumption2_term'),
             {'label': r'$l\,\xi_3\,\xi_4^2/(g^2+\xi_3^2)^{3/2}$'})]),
        ('(e) disturbance and its estimate', 'force [N]', [
            (disturbance.log_times_s, disturbance.values, {'label': r'$\tau_d$'}),
            (estimate.log_times_s, estimate.values, {**dashed, 'label': r'$\tau_{df}$'})]),
    ])


def make_figures(mcap_path, out_dir, true_theta, joints=names.JOINT_NAMES, topics=None):
    """
    Read a closed-loop recording and write the Fig. 4.1 and Fig. 4.2 PNGs.

    :param mcap_path: ROS 2 MCAP recording with the topics in :data:`REQUIRED_TOPICS`.
    :param out_dir: output directory (created if needed).
    :param true_theta: true parameters ``(M, m)`` in kg, drawn as dashed lines in Fig. 4.1.
    :param joints: the JointState names of the trolley and the swing joint.
    :param topics: the recording's topics if already read (``read_topics(mcap_path)``).
    :return: the list of written PNG paths.
    :raises ValueError: naming the topic, if a required topic is missing or empty.
    """
    matplotlib.use('Agg')
    topics = read_topics(mcap_path) if topics is None else topics
    _require_topics(topics, mcap_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    theta_path = out_dir / 'fig_4_1_theta_hat.png'
    tracking_path = out_dir / 'fig_4_2_tracking.png'
    _plot_theta_hat(topics, tuple(float(value) for value in true_theta), theta_path)
    _plot_tracking(topics, tracking_path, joints)
    return [theta_path, tracking_path]


ANIMATION_TOPICS = (names.JOINT_STATES, names.THETA_HAT)
ANIMATION_EXTRA_TOPICS = (names.TRUE_THETA, names.REFERENCE)  # drawn when recorded
GIF_COLORS = 64  # one palette for every frame; from PALETTE_SAMPLES frames spread over the run
PALETTE_SAMPLES = 5
ANIMATION_COLORS = ('tab:blue', 'tab:orange', 'tab:green', 'r', 'k', '0.5', '0.3')


def animation_frame_times(start: float, end: float, speed: float, fps: float) -> np.ndarray:
    """Return the simulated times of the frames: every speed / fps s from start to end."""
    if not (speed > 0 and fps > 0):
        raise ValueError(f'speed and fps must be positive, got {speed!r}, {fps!r}')
    count = int(np.floor((end - start) * fps / speed + 1e-9)) + 1
    return start + np.arange(max(count, 1)) * (speed / fps)


def animate(mcap_path, gif_path, cable_length, true_theta=None, speed=ANIMATION_SPEED,
            fps=ANIMATION_FPS, progress=None, joints=(names.TROLLEY_JOINT, names.PAYLOAD_JOINT),
            start=None, end=None, topics=None):
    """
    Write a GIF of the crane moving, with theta_hat and x1 beside it; return the frame count.

    One frame per ``speed / fps`` s of simulated time (``speed`` x real time at ``fps``
    frames per second) from ``start`` to ``end`` (default: the whole recording), the crane
    drawn from :func:`crane_adaptive.core.scene.scene` as a side view (x, z) that follows the
    trolley. ``true_theta`` (default: the recording's crane/theta, if any) is drawn as dashed
    lines. ``progress(done, total)`` is called per frame written; ``topics`` is the
    recording if already read (:func:`read_topics`).

    Every frame is quantised, without dithering, to one palette of GIF_COLORS colours: the
    frames then differ only where the picture moves, which the GIF encoder crops to (the
    demo's 201 frames at 10 fps: 0.51 MB, against 3.4 MB with a palette per frame, dithered).
    """
    from PIL import Image

    if topics is None:
        topics = read_topics(mcap_path, ANIMATION_TOPICS + ANIMATION_EXTRA_TOPICS)
    for topic in ANIMATION_TOPICS:
        if topic not in topics or len(topics[topic]) == 0:
            raise ValueError(f'required topic {topic!r} has no messages in {mcap_path}')
    states = topics[names.JOINT_STATES]
    times = states.log_times_s
    first = times[0] if start is None else max(float(start), times[0])
    last = times[-1] if end is None else min(float(end), times[-1])
    if not first <= last:
        raise ValueError(f'the recording runs {times[0]:.3f}..{times[-1]:.3f} s: nothing to '
                         f'animate from {start} to {end} s')
    if true_theta is None and len(topics.get(names.TRUE_THETA, ())):
        true_theta = topics[names.TRUE_THETA].values[-1]
    frame_times = animation_frame_times(first, last, speed, fps)
    draw = animation_renderer(topics, joints, cable_length, true_theta)

    def render(t):
        return Image.fromarray(draw(t))

    palette = _shared_palette([render(t) for t in frame_times[np.linspace(
        0, len(frame_times) - 1, min(PALETTE_SAMPLES, len(frame_times))).astype(int)]])
    frames = []
    for index, t in enumerate(frame_times):
        frames.append(render(t).quantize(palette=palette, dither=Image.Dither.NONE))
        if progress is not None:
            progress(index + 1, len(frame_times))
    gif_path = Path(gif_path)
    gif_path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(gif_path, save_all=True, append_images=frames[1:], loop=0,
                   duration=round(1000.0 / fps))
    return len(frame_times)


def _shared_palette(samples):
    """Return a P image whose palette of GIF_COLORS suits every frame like ``samples``."""
    from matplotlib.colors import to_rgb
    from PIL import Image

    width, height = samples[0].size
    swatch = width // len(ANIMATION_COLORS)
    montage = Image.new('RGB', (width, height * (len(samples) + 1)))
    for index, sample in enumerate(samples):
        montage.paste(sample, (0, index * height))
    # the figure's own colours as swatches too: a small marker's colour would be lost
    for index, color in enumerate(ANIMATION_COLORS):
        montage.paste(tuple(round(255 * value) for value in to_rgb(color)),
                      (index * swatch, len(samples) * height, (index + 1) * swatch,
                       (len(samples) + 1) * height))
    return montage.quantize(colors=GIF_COLORS, dither=Image.Dither.NONE)


def animation_renderer(topics, joints, cable_length, true_theta):
    """
    Return ``render(t)``: the RGB array of the animation's figure at simulated time t.

    The crane's view follows the trolley (x - x1 on its axis, the rail's metre marks sliding
    by), so that nothing but the moving parts changes from frame to frame: the rest is drawn
    once and each frame only redraws those (blitting: the demo's 201 frames took 29 s drawn in
    full, 3.3 s so, reading the recording aside).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.patches import Circle, Rectangle

    from .core.scene import payload_position, TROLLEY_SIZE

    states = topics[names.JOINT_STATES]
    times = states.log_times_s
    q1, q2 = states.joint(joints[0]), states.joint(joints[1])
    theta_hat = topics[names.THETA_HAT]
    reference = topics.get(names.REFERENCE)
    if reference is not None and not len(reference):
        reference = None

    def at(series_times, values, t):
        index = max(int(np.searchsorted(series_times, t, side='right')) - 1, 0)
        return values[index]

    figure = Figure(figsize=(9.0, 4.5), dpi=80)
    canvas = FigureCanvasAgg(figure)
    crane = figure.add_subplot(1, 2, 1)
    estimate = figure.add_subplot(2, 2, 2)
    trolley = figure.add_subplot(2, 2, 4, sharex=estimate)
    half_width = 1.5 * cable_length + 0.5  # m
    rail_height = TROLLEY_SIZE[2] / 2
    crane.set_xlim(-half_width, half_width)
    crane.set_ylim(-1.3 * cable_length, 0.3 + 0.2 * cable_length)
    crane.set_aspect('equal')
    crane.set_xlabel('x - x1 [m] (the view follows the trolley)')
    crane.set_ylabel('z [m]')
    crane.axhline(rail_height, color='0.5', linewidth=3)
    crane.add_patch(Rectangle((-TROLLEY_SIZE[0] / 2, -TROLLEY_SIZE[2] / 2), TROLLEY_SIZE[0],
                              TROLLEY_SIZE[2], color='tab:blue'))
    moving = [
        crane.plot([], [], '|', color='0.3', markersize=12)[0],  # the rail's metre marks
        crane.plot([], [], color='k', linewidth=1.5)[0],  # the rope
        crane.add_patch(Circle((0, -cable_length), 0.08 * cable_length + 0.05,
                               color='tab:orange')),
        crane.plot([], [], 'v', color='tab:green', markersize=10)[0],  # the set-point
        crane.set_title(''),
        crane.text(0.02, 0.96, '', transform=crane.transAxes, va='top'),  # x1
    ]
    marks, rope, load, setpoint, label, position = moving
    for index, (name, color) in enumerate((('M_hat', 'tab:blue'), ('m_hat', 'tab:orange'))):
        estimate.plot(*decimate(theta_hat.log_times_s, theta_hat.values[:, index]),
                      color=color, label=name)
        if true_theta is not None:
            estimate.axhline(true_theta[index], color=color, linestyle='--', linewidth=0.8)
    estimate.set_ylabel('theta_hat [kg]')
    estimate.legend(loc='lower right', fontsize='small')
    trolley.plot(*decimate(times, q1), label='x1')
    if reference is not None:
        trolley.plot(*decimate(reference.log_times_s, reference.values), label='x_1d',
                     linestyle='--')
    trolley.set_xlabel('t [s]')
    trolley.set_ylabel('x [m]')
    trolley.legend(loc='lower right', fontsize='small')
    moving += [axes.axvline(times[0], color='r', linewidth=0.8) for axes in (estimate, trolley)]
    figure.tight_layout()
    for artist in moving:
        artist.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)

    def render(t):
        x, angle = at(times, q1, t), at(times, q2, t)
        px, _, pz = payload_position(0.0, angle, cable_length)
        metres = np.arange(np.ceil(x - half_width), np.floor(x + half_width) + 1.0)
        marks.set_data(metres - x, np.full(len(metres), rail_height))
        rope.set_data([0.0, px], [0.0, pz])
        load.center = (px, pz)
        if reference is not None:
            setpoint.set_data([at(reference.log_times_s, reference.values, t) - x],
                              [TROLLEY_SIZE[2] + 0.1])
        M_hat, m_hat = at(theta_hat.log_times_s, theta_hat.values, t)[:2]
        label.set_text(f't = {t:.1f} s   M_hat = {M_hat:.0f} kg, m_hat = {m_hat:.0f} kg')
        position.set_text(f'x1 = {x:.2f} m')
        for cursor in moving[-2:]:
            cursor.set_xdata([t, t])
        canvas.restore_region(background)
        for artist in moving:
            figure.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    return render
