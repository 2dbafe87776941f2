"""
The shipped Foxglove layout, foxglove/crane.json (made with ``foxglove.layouts``).

A 3D panel on the visualizer's ``/crane/markers`` (frame ``world``), and plots of theta_hat
against the true masses, the trolley (x1, x1_ref, x_1d), the swing (x3, x3_ref) and the
forces (tau, tau_d, tau_df), on the package's topics and message paths. The same layout serves
a recording (``run.mcap`` of ``make demo``) and the visualizer's live server
(``foxglove_port``; the live server has the markers and joint states only).

    python -m crane_adaptive.cli.layout [--write foxglove/crane.json]
"""

import argparse
import json
from pathlib import Path
import sys

from .. import topics
from ..core.control import DIAGNOSTIC_LABELS
from ..core.scene import FRAME

STATE = topics.CONTROLLER_STATE


def _state(label: str) -> str:
    return f'{STATE}.data[{DIAGNOSTIC_LABELS.index(label)}]'


# (title, [(message path, legend label)]), each a plot panel
PLOTS = (
    ('M_hat vs M [kg]', [(f'{topics.THETA_HAT}.data[0]', 'M_hat'),
                         (f'{topics.TRUE_THETA}.data[0]', 'M')]),
    ('m_hat vs m [kg]', [(f'{topics.THETA_HAT}.data[1]', 'm_hat'),
                         (f'{topics.TRUE_THETA}.data[1]', 'm')]),
    ('trolley [m]', [(f'{topics.JOINT_STATES}.position[0]', 'x1'),
                     (_state('x1_ref'), 'x1_ref'), (f'{topics.REFERENCE}.data', 'x_1d')]),
    ('swing angle [rad]', [(f'{topics.JOINT_STATES}.position[1]', 'x3 = q2'),
                           (_state('x3_ref'), 'x3_ref')]),
    ('forces [N]', [(f'{topics.EFFORT_COMMANDS}.data[0]', 'tau'),
                    (f'{topics.PLANT_DISTURBANCE}.data', 'tau_d'),
                    (f'{topics.DISTURBANCE_ESTIMATE}.data', 'tau_df')]),
)
SCENE_TOPICS = (topics.MARKERS,)


def crane_layout() -> str:
    """Return the layout's JSON text (indented, with a final newline)."""
    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(title='crane', config=fl.ThreeDeeConfig(
        follow_tf=FRAME,
        topics={topic: fl.BaseRendererRosMarkerTopicSettings(visible=True)
                for topic in SCENE_TOPICS}))
    plots = [fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=path, label=label, enabled=True,
                             timestamp_method='receiveTime') for path, label in series],
        show_legend=True))) for title, series in PLOTS]
    layout = fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=1, content=scene),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction='column',
                                                             items=plots))]))
    return json.dumps(json.loads(layout.to_json()), indent=2) + '\n'


def main(argv=None) -> int:
    """Print the layout, or write it to ``--write``."""
    parser = argparse.ArgumentParser(prog='python -m crane_adaptive.cli.layout',
                                     description='The shipped Foxglove layout.')
    parser.add_argument('--write', type=Path, default=None)
    arguments = parser.parse_args(argv)
    text = crane_layout()
    if arguments.write is None:
        sys.stdout.write(text)
    else:
        arguments.write.write_text(text, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
