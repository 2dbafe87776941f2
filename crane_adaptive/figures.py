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


def animation_frame_times(start: float, end: float, speed: float, fps: float) -> np.ndarray:
    """Return the simulated times of the frames: every speed / fps s from start to end."""
    if not (speed > 0 and fps > 0):
        raise ValueError(f'speed and fps must be positive, got {speed!r}, {fps!r}')
    count = int(np.floor((end - start) * fps / speed + 1e-9)) + 1
    return start + np.arange(max(count, 1)) * (speed / fps)


def animate(mcap_path, gif_path, cable_length, true_theta=None, speed=10.0, fps=10.0,
            progress=None, joints=(names.TROLLEY_JOINT, names.PAYLOAD_JOINT)):
    """
    Write a GIF of the crane moving, with theta_hat and x1 beside it; return the frame count.

    One frame per ``speed / fps`` s of simulated time (``speed`` x real time at ``fps``
    frames per second), the crane drawn from :func:`crane_adaptive.core.scene.scene` as a side
    view (x, z) that follows the trolley. ``true_theta`` (default: the recording's
    crane/theta, if any) is drawn as dashed lines. ``progress(done, total)`` is called per
    frame written.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle, Rectangle

    from .core.scene import payload_position, RAIL_HALF_LENGTH, TROLLEY_SIZE

    topics = read_topics(mcap_path)
    for topic in ANIMATION_TOPICS:
        if topic not in topics or len(topics[topic]) == 0:
            raise ValueError(f'required topic {topic!r} has no messages in {mcap_path}')
    states = topics[names.JOINT_STATES]
    times = states.log_times_s
    q1, q2 = states.joint(joints[0]), states.joint(joints[1])
    theta_hat = topics[names.THETA_HAT]
    if true_theta is None and len(topics.get(names.TRUE_THETA, ())):
        true_theta = topics[names.TRUE_THETA].values[-1]
    reference = topics.get(names.REFERENCE)
    frame_times = animation_frame_times(times[0], times[-1], speed, fps)

    def at(series_times, values, t):
        index = max(int(np.searchsorted(series_times, t, side='right')) - 1, 0)
        return values[index]

    figure = Figure(figsize=(9.0, 4.5), dpi=80)
    crane = figure.add_subplot(1, 2, 1)
    estimate = figure.add_subplot(2, 2, 2)
    trolley = figure.add_subplot(2, 2, 4, sharex=estimate)
    half_width = 1.5 * cable_length + 0.5  # m: the view follows the trolley
    crane.set_xlim(-half_width, half_width)
    crane.set_ylim(-1.3 * cable_length, 0.3 + 0.2 * cable_length)
    crane.set_aspect('equal')
    crane.set_xlabel('x [m]')
    crane.set_ylabel('z [m]')
    crane.plot([-RAIL_HALF_LENGTH, RAIL_HALF_LENGTH], [TROLLEY_SIZE[2] / 2] * 2, color='0.5',
               linewidth=3)
    body = crane.add_patch(Rectangle((0, -TROLLEY_SIZE[2] / 2), TROLLEY_SIZE[0],
                                     TROLLEY_SIZE[2], color='tab:blue'))
    (rope,) = crane.plot([], [], color='k', linewidth=1.5)
    load = crane.add_patch(Circle((0, -cable_length), 0.08 * cable_length + 0.05,
                                  color='tab:orange'))
    (setpoint,) = crane.plot([], [], 'v', color='tab:green', markersize=10)
    label = crane.set_title('')
    for index, (name, color) in enumerate((('M_hat', 'tab:blue'), ('m_hat', 'tab:orange'))):
        estimate.plot(theta_hat.log_times_s, theta_hat.values[:, index], color=color,
                      label=name)
        if true_theta is not None:
            estimate.axhline(true_theta[index], color=color, linestyle='--', linewidth=0.8)
    estimate.set_ylabel('theta_hat [kg]')
    estimate.legend(loc='lower right', fontsize='small')
    trolley.plot(times, q1, label='x1')
    if reference is not None and len(reference):
        trolley.plot(reference.log_times_s, reference.values, label='x_1d', linestyle='--')
    trolley.set_xlabel('t [s]')
    trolley.set_ylabel('x [m]')
    trolley.legend(loc='lower right', fontsize='small')
    cursors = [axes.axvline(times[0], color='r', linewidth=0.8) for axes in (estimate, trolley)]
    figure.tight_layout()

    def draw(frame):
        t = frame_times[frame]
        x, angle = at(times, q1, t), at(times, q2, t)
        px, _, pz = payload_position(x, angle, cable_length)
        crane.set_xlim(x - half_width, x + half_width)
        body.set_x(x - TROLLEY_SIZE[0] / 2)
        rope.set_data([x, px], [0.0, pz])
        load.center = (px, pz)
        if reference is not None and len(reference):
            setpoint.set_data([at(reference.log_times_s, reference.values, t)],
                              [TROLLEY_SIZE[2] + 0.1])
        M_hat, m_hat = at(theta_hat.log_times_s, theta_hat.values, t)[:2]
        label.set_text(f't = {t:.1f} s   M_hat = {M_hat:.0f} kg, m_hat = {m_hat:.0f} kg')
        for cursor in cursors:
            cursor.set_xdata([t, t])
        return []

    animation = FuncAnimation(figure, draw, frames=len(frame_times), blit=False)
    gif_path = Path(gif_path)
    gif_path.parent.mkdir(parents=True, exist_ok=True)
    callback = None if progress is None else (lambda done, total: progress(done + 1, total))
    animation.save(gif_path, writer=PillowWriter(fps=fps), progress_callback=callback)
    return len(frame_times)
