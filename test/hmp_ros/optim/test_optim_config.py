"""Optimisation config: the shipped YAML and errors that name the key."""

import pytest

from hmp_ros.optim.config import ConfigError, OptimizationConfig
from hmp_ros.resources import config_path


def test_shipped_yaml_matches_the_documented_defaults():
    cfg = OptimizationConfig.from_yaml(config_path('optimization.yaml'))
    assert cfg == OptimizationConfig() == OptimizationConfig.default()
    assert cfg.human_robot.form == 'margin' and cfg.smoothness == 'free_end'
    assert cfg.solver.line_search == 'strong_wolfe' and cfg.solver.wall_time is None


def test_partial_dicts_keep_the_other_defaults():
    cfg = OptimizationConfig.from_dict({'weights': {'goal': 5}, 'solver': {'wall_time': 0.2}})
    assert cfg.weights.goal == 5.0 and cfg.weights.control == OptimizationConfig().weights.control
    assert cfg.solver.wall_time == 0.2 and cfg.solver.max_iterations == 100
    assert cfg.with_weights(human_robot=0).weights.human_robot == 0.0
    # exact_min_budget: null means that goal rows are always carried.
    always = OptimizationConfig.from_dict({'solver': {'exact_min_budget': None, 'wall_time': 9}})
    assert always.solver.exact_min_budget is None and always.solver.carries_goal_rows()
    assert not cfg.solver.carries_goal_rows()          # 0.2 s holds an exact linearisation
    assert cfg.with_solver(wall_time=0.025).solver.carries_goal_rows()


@pytest.mark.parametrize('data, message', [
    ({'weight': {}}, r"unknown keys \['weight'\]"),
    ({'weights': {'goal': -1}}, 'weights: goal must not be negative'),
    ({'weights': {'lambda_8': 1}}, r"weights: unknown keys \['lambda_8'\]"),
    ({'alpha': 0}, 'alpha must be positive'),
    ({'alpha': 'big'}, 'alpha must be a number'),
    ({'smoothness': 'chomp'}, 'smoothness must be one of'),
    ({'delta_mode': 'jerk'}, 'delta_mode must be one of'),
    ({'base_position_control': 0}, 'base_position_control must be positive'),
    ({'off_limb_control': 0}, 'off_limb_control must be positive'),
    ({'off_limb_states': 'both'}, 'off_limb_states must be one of'),
    ({'standing_lower_body': 'still'}, 'standing_lower_body must be one of'),
    ({'standing_travel': 0.5}, r'standing_travel \(0.5\) must be below moving_travel \(0.3\)'),
    ({'moving_travel': -1}, 'moving_travel must be positive'),
    ({'beyond_reach': 0.4}, r'within_reach \(0.5\) must be below beyond_reach \(0.4\)'),
    ({'human_robot': {'form': 'barrier'}}, 'human_robot: form must be one of'),
    ({'human_robot': {'planar': 1}}, 'planar must be true or false'),
    ({'solver': {'max_iterations': 2.5}}, 'max_iterations must be an integer'),
    ({'solver': {'secant_steps': -1}}, 'secant_steps must not be negative'),
    ({'solver': {'warm_start_alignment': 'steps'}}, 'warm_start_alignment must be one of'),
    ({'solver': {'secant_steps': 1.5}}, 'secant_steps must be an integer'),
    ({'solver': {'carried_cycles': -2}}, 'carried_cycles must not be negative'),
    ({'solver': {'speculative_step': 'yes'}}, 'speculative_step must be true or false'),
    ({'solver': {'robot_block': 1}}, 'robot_block must be true or false'),
    ({'solver': {'exact_min_budget': 0}}, 'exact_min_budget must be positive'),
    ({'solver': {'line_search': 'armijo'}}, "line_search must be 'strong_wolfe' or null"),
    ({'solver': {'wall_time': float('inf')}}, 'wall_time must be finite'),
    ({'weights': {'goal': True}}, 'goal must be a number'),
    ([1, 2], 'expected a mapping'),
])
def test_bad_values(data, message):
    with pytest.raises(ConfigError, match=message):
        OptimizationConfig.from_dict(data, source='opt.yaml')


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        OptimizationConfig.from_yaml(tmp_path / 'none.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('weights: [')
    with pytest.raises(ConfigError, match='not valid YAML'):
        OptimizationConfig.from_yaml(bad)


def test_off_limb_weights_follow_the_observed_travel():
    import math

    import torch

    from hmp_ros.skeleton import JOINT_NAMES, KEY_POINT_INDEX, rotation_slice

    cfg = OptimizationConfig().replace(off_limb_control=1000.0)   # travel 0.1 -> 0.3 m
    wrist = KEY_POINT_INDEX['rWrist']
    standing = cfg.control_channel_weights(wrist, base_travel=0.02, goal_reach=0.3)
    limb = torch.zeros(66, dtype=torch.bool)
    for joint in ('rElbow', 'rShoulder', 'rinnerShoulder'):
        limb[rotation_slice(JOINT_NAMES.index(joint) + 1)] = True
    assert torch.all(standing[limb] == 1.0)
    assert torch.all(standing[~limb] == cfg.off_limb_control)
    assert cfg.replace(base_position_control=10.0).control_channel_weights(
        wrist, 0.0, 0.0)[0] == 10.0 * cfg.off_limb_control
    # Walking, a goal beyond reach, or either unknown: the paper's plain ||delta||^2.
    assert cfg.control_channel_weights(wrist, base_travel=1.0, goal_reach=0.3) is None
    assert cfg.control_channel_weights(wrist, base_travel=0.0, goal_reach=1.2) is None
    assert cfg.control_channel_weights(wrist, base_travel=None, goal_reach=0.3) is None
    assert cfg.control_channel_weights(wrist, base_travel=0.0, goal_reach=None) is None
    assert cfg.control_channel_weights(wrist, base_travel=float('nan'), goal_reach=0.3) is None
    # Half way on either: log-linear; both half way: a quarter of the exponent.
    root = math.sqrt(cfg.off_limb_control)
    assert cfg.off_limb_factor(0.2, 0.0) == pytest.approx(root)
    assert cfg.off_limb_factor(0.0, 0.6) == pytest.approx(root)
    assert cfg.off_limb_factor(0.2, 0.6) == pytest.approx(cfg.off_limb_control ** 0.25)
    assert cfg.off_limb_factor(0.1, 0.5) == cfg.off_limb_control
    assert cfg.off_limb_factor(0.3, 0.0) == cfg.off_limb_factor(0.0, 0.7) == 1.0
    # A goal on the pelvis is the base's to carry, standing or not.
    assert cfg.control_channel_weights(KEY_POINT_INDEX['pelvis'], 0.0, 0.0) is None
    assert cfg.replace(off_limb_control=1.0).control_channel_weights(wrist, 0.0, 0.0) is None
