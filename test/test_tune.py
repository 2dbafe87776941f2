"""crane-adaptive tune: the search space table, the objective, a study that resumes."""

import math
from pathlib import Path

from crane_adaptive.cli import main
from crane_adaptive.core.config import (
    ConfigError, CraneConfig, default_config_path, load_config)
from crane_adaptive.study.evaluate import Evaluation
from crane_adaptive.study.tune import (
    active_search_space, base_hold_constraint, constraint_value, crane_score, INFEASIBLE,
    NEVER_FACTOR, objective_value, payload_constraint, SEARCH_SPACE, SearchParameter,
    swing_constraint, write_params_file)
import pytest

ROOT = Path(__file__).resolve().parents[1]

ESTIMATOR = ['controller.window', 'controller.adaptation_gain', 'controller.averaging_power',
             'controller.averaging_offset', 'controller.filter_gain']


def test_the_search_space_is_a_table_of_known_parameters():
    names = [parameter.name for parameter in active_search_space()]
    assert names[:5] == ESTIMATOR
    assert 'controller.forgetting' in [parameter.name for parameter in SEARCH_SPACE]
    # Searched only once the configuration knows it.
    assert ('controller.forgetting' in names) == \
        ('forgetting' in CraneConfig().controller.__dataclass_fields__)
    extra = (*SEARCH_SPACE, SearchParameter('controller.gains', 1.0, 2.0))
    assert 'controller.gains' in [parameter.name for parameter in active_search_space(extra)]


def _evaluation(rows, duration=100.0):
    return Evaluation(1, duration, 100.0, None, [], [], [{'cranes': rows}])


def _row(time, ratio=1.0, errors=(0.0, 0.0), failed=False):
    return {'identification_time': time, 'hold_error_ratio': ratio, 'failed': failed,
            'oracle_failed': False, 'theta_final_relative_error': list(errors)}


def test_the_objective_is_the_p90_of_identification_with_a_graded_never():
    rows = [_row(float(time)) for time in range(10, 100, 10)]  # 10 .. 90 s
    assert objective_value(_evaluation(rows)) == 90.0
    never = _row(math.inf, errors=(0.02 * math.e, 0.0))  # e tolerances off: T (1 + 1)
    assert crane_score(never, 100.0) == pytest.approx(200.0)
    assert crane_score(_row(math.inf, failed=True), 100.0) == NEVER_FACTOR * 100.0
    # The p90 of 10 cranes is the 9th smallest score: 90 s with one never, 200 s with two.
    assert objective_value(_evaluation(rows[:8] + [never, rows[8]])) == 90.0
    assert objective_value(_evaluation(rows[:8] + [never, never])) == pytest.approx(200.0)


def test_the_constraint_is_the_worst_hold_error_ratio():
    assert constraint_value(_evaluation([_row(1.0, 1.05), _row(2.0, 0.9)])) == \
        pytest.approx(-0.05)
    assert constraint_value(_evaluation([_row(1.0, 1.3)])) == pytest.approx(0.2)
    assert constraint_value(_evaluation([_row(1.0, math.nan)])) > 100.0
    assert constraint_value(_evaluation([_row(1.0, failed=True)])) > 100.0


def test_the_constraints_against_the_base_settings_the_swing_and_the_payload_step():
    rows = [{**_row(1.0), 'index': 3, 'settled_hold_error': 0.12, 'max_swing_deg': 9.0},
            {**_row(1.0), 'index': 5, 'settled_hold_error': 0.30, 'max_swing_deg': 18.0}]
    evaluation = _evaluation(rows)
    # crane 3: 0.12 / 0.1 = 1.2 x the base's; crane 5's base run failed (not constrained)
    assert base_hold_constraint(evaluation, {3: 0.1, 5: math.nan}) == pytest.approx(0.1)
    assert base_hold_constraint(evaluation, {3: 0.2, 5: 0.3}) == pytest.approx(-0.1)
    assert swing_constraint(evaluation, 15.0) == pytest.approx(0.2)  # 18 deg: 20 % over
    assert swing_constraint(_evaluation(rows[:1]), 15.0) == pytest.approx(-0.4)
    # Against the frozen law on the same crane: at most max(10 deg, 1.5 x its swing).
    frozen = [{**rows[0], 'frozen_max_swing_deg': 5.0}]  # 9 deg against a bound of 10 deg
    assert swing_constraint(_evaluation(frozen), 15.0) == pytest.approx(-0.1)
    frozen = [{**rows[0], 'frozen_max_swing_deg': 4.0, 'max_swing_deg': 12.0}]
    assert swing_constraint(_evaluation(frozen), 15.0) == pytest.approx(0.2)
    frozen = [{**rows[0], 'frozen_max_swing_deg': 20.0, 'max_swing_deg': 18.0}]  # 15 caps it
    assert swing_constraint(_evaluation(frozen), 15.0) == pytest.approx(0.2)
    step = {'failed': False, 'reidentification_times': [450.0],
            'theta_final_relative_error': [0.0, 0.0]}
    assert payload_constraint(step, 600.0) == pytest.approx(-0.25)
    never = {**step, 'reidentification_times': [math.inf],
             'theta_final_relative_error': [0.0, 0.05 * math.e]}
    assert payload_constraint(never, 600.0) == pytest.approx(2.0)  # 1 + ln e
    assert payload_constraint({**step, 'failed': True}) == INFEASIBLE


def test_a_params_file_with_an_unknown_parameter_is_not_written_silently(tmp_path):
    with pytest.raises(ConfigError, match='unknown parameter'):
        write_params_file(tmp_path / 'bad.yaml', {'controller.no_such_thing': 1.0})


@pytest.mark.slow
def test_a_tune_resumes_and_writes_a_params_file_that_loads(tmp_path, capsys):
    storage = f'sqlite:///{tmp_path / "study.db"}'
    out = tmp_path / 'tuned.yaml'
    arguments = ['tune', '--cranes', '2', '--duration', '60', '--rate', '50', '--workers', '1',
                 '--trials', '2', '--storage', storage, '--study', 'resume', '--out', str(out),
                 '--seed', '3', '--holdout-seed', '4']
    assert main(arguments) == 0
    import optuna

    study = optuna.load_study(study_name='resume', storage=storage)
    assert len(study.trials) == 2
    assert main(arguments) == 0
    study = optuna.load_study(study_name='resume', storage=storage)
    assert len(study.trials) == 4
    assert len({tuple(sorted(trial.params.items())) for trial in study.trials}) == 4
    printed = capsys.readouterr().out
    assert 'family seed 3 (tuned on)' in printed and 'family seed 4 (held apart)' in printed
    loaded = load_config(out)  # what `crane-adaptive simulate --config` loads
    chosen = min(study.trials, key=lambda trial: (max(trial.constraints.values()),
                                                  trial.value, trial.number))
    feasible = [trial for trial in study.trials
                if all(value <= 0.0 for value in trial.constraints.values())]
    if feasible:
        chosen = min(feasible, key=lambda trial: (trial.value, trial.number))
    for name in ESTIMATOR:
        assert getattr(loaded.controller, name.split('.')[1]) == \
            pytest.approx(chosen.params[name])
    paper = CraneConfig()
    assert loaded.crane == paper.crane and loaded.controller.gains == paper.controller.gains
    text = out.read_text()
    assert 'ros__parameters' in text and 'crane:' not in text  # only the tuned values


def test_the_tuned_params_file_loads_in_the_controller_node(tmp_path, ros_context):
    from crane_adaptive.nodes.controller import ControllerNode

    values = {'controller.window': 37.5, 'controller.adaptation_gain': 2.5e5}
    path = write_params_file(tmp_path / 'tuned.yaml', values)
    node = ControllerNode(context=ros_context, cli_args=[
        '--ros-args', '--params-file', str(default_config_path()), '--params-file', str(path)])
    try:
        assert node.get_parameter('controller.window').value == 37.5
        assert node.get_parameter('controller.adaptation_gain').value == 2.5e5
        assert node.get_parameter('controller.averaging_power').value == 1.0  # the paper's
    finally:
        node.destroy_node()


def test_a_tune_on_the_crane_defaults_writes_their_safeguards_with_the_tuned_values(tmp_path):
    out = tmp_path / 'tuned.yaml'
    crane = ROOT / 'config' / 'crane.yaml'
    assert main(['tune', '--config', str(crane), '--cranes', '1', '--duration', '40', '--rate',
                 '50', '--workers', '1', '--trials', '1', '--no-payload-check', '--storage',
                 f'sqlite:///{tmp_path / "study.db"}', '--study', 'safe', '--out', str(out),
                 '--seed', '3', '--holdout-seed', '4']) == 0
    loaded, defaults = load_config(out), load_config(crane)
    assert loaded.adaptation == defaults.adaptation  # the safeguards it was tuned with
    assert loaded.adaptation.projection == 'datasheet' and loaded.adaptation.gate == 'consistency'
    assert 'fill in your crane' in out.read_text()
