"""The optimising experiments end to end on real test-split clips.

The network is a small one with random weights (accuracy is the
benchmark's business, not a unit test's); what is checked here is the
protocol: windows, goals, obstacles, the report and its invariants.
"""

import json

import numpy as np
import pytest

from hmp_ros.cli import main
from hmp_ros.dataset import load_motions
from hmp_ros.evaluation.experiments import ONSET_RISE, OBSERVED, reaching_windows
from hmp_ros.skeleton import KEY_POINT_INDEX
from tiny_checkpoint import save_tiny_checkpoint


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory, test_split_clips):
    motions = load_motions(test_split_clips[:4], cache_dir=tmp_path_factory.mktemp('c'),
                           progress=False)
    windows = np.concatenate([m.expmap[None, :60] for m in motions if len(m) >= 60])
    return save_tiny_checkpoint(tmp_path_factory.mktemp('model') / 'tiny.safetensors', windows,
                                seed=0, layers=1, out_std=None)


@pytest.fixture(scope='module')
def quick_config(tmp_path_factory):
    path = tmp_path_factory.mktemp('cfg') / 'optimization.yaml'
    path.write_text('solver:\n  max_iterations: 25\n')
    return path


def _run(tmp_path, experiment, clips, checkpoint, config, *extra):
    out = tmp_path / experiment
    code = main(['evaluate', '--experiment', experiment, '--data', *map(str, clips),
                 '--split', 'all', '--model', str(checkpoint), '--config', str(config),
                 '--out', str(out), '--cache-dir', str(tmp_path / 'cache'), *extra])
    assert code == 0
    return out, json.loads((out / 'report.json').read_text())


def test_reaching_windows_end_at_the_raise_onset(test_split_clips, tmp_path):
    raises = [c for c in test_split_clips if 'raise-up' in c.name]
    motions = load_motions(raises, cache_dir=tmp_path, progress=False)
    windows = reaching_windows(motions)
    assert len(windows) == len(raises)
    for window in windows:
        wrist = KEY_POINT_INDEX[window.wrist]
        rest = window.motion.model.key_points(window.motion.states[:1])[0, wrist, 2]
        # The last observed frame is the first one 5 cm above the rest height.
        assert window.last_points[wrist, 2] > rest + ONSET_RISE
        assert window.points(window.observed[-2:-1])[0, wrist, 2] <= rest + ONSET_RISE + 1e-9
        assert window.observed.shape == (OBSERVED, 66) and window.future.shape == (30, 66)
    assert {w.wrist for w in windows} == {'lWrist', 'rWrist'}


def test_reaching_report(tmp_path, test_split_clips, checkpoint, quick_config):
    raises = [c for c in test_split_clips if 'raise-up' in c.name]
    out, report = _run(tmp_path, 'reaching', raises, checkpoint, quick_config)
    methods = report['methods']
    assert set(methods) == {'zero_velocity', 'network', 'optimized_goal', 'interpolation'}
    assert 'body' not in methods['interpolation']
    assert methods['interpolation']['wrist'][-1] == pytest.approx(0.0, abs=1e-9)
    # Informed of the goal, the optimiser ends far closer to it than the network.
    assert methods['optimized_goal']['wrist'][-1] < 0.5 * methods['network']['wrist'][-1]
    assert report['n_windows'] == len(raises) and report['solver']['windows'] == len(raises)
    assert (out / 'reaching_top_view.png').stat().st_size > 10000


def test_obstacle_report(tmp_path, test_split_clips, checkpoint, quick_config):
    walks = [c for c in test_split_clips if c.name.startswith('dataset-2_walk')]
    out, report = _run(tmp_path, 'obstacle', walks, checkpoint, quick_config)
    assert set(report['methods']) == {'network', 'optimized_goal', 'optimized_goal_obstacle'}
    fractions = report['collision_fraction']
    assert set(fractions) == set(report['methods'])
    # Spheres sit where the goal-only prediction passes: it does collide.
    assert fractions['optimized_goal'] > 0
    assert len(report['obstacle']['spheres']) == report['n_windows'] > 0
    assert (out / 'obstacle_top_view.png').exists()


def test_crossing_report(tmp_path, test_split_clips, checkpoint, quick_config):
    walks = [c for c in test_split_clips if c.name.startswith('dataset-2_walk_')]
    out, report = _run(tmp_path, 'crossing', walks, checkpoint, quick_config, '--max-windows', '1')
    crossing = report['crossing']
    assert set(crossing) == {'with_joint', 'without_joint'}
    for summary in crossing.values():
        assert summary['windows'] == 1
        assert set(summary) >= {'collisions', 'min_distance', 'human_path_increase',
                                'robot_path_increase', 'human_goal_error', 'robot_goal_error'}
    # The robot's straight line is on a collision course by construction.
    assert crossing['without_joint']['collisions'] == 1
    assert crossing['with_joint']['min_distance'] > crossing['without_joint']['min_distance']
    assert (out / 'crossing_top_view.png').exists()


def test_optimising_experiments_need_a_model(tmp_path, test_split_clips, capsys):
    code = main(['evaluate', '--experiment', 'reaching', '--data', str(test_split_clips[6]),
                 '--split', 'all', '--no-model', '--out', str(tmp_path / 'o'),
                 '--cache-dir', str(tmp_path / 'c')])
    assert code == 1 and 'needs a network' in capsys.readouterr().err


def test_a_standing_person_reaches_with_the_limb(test_split_clips, tmp_path):
    """With the shipped model on real raises (the person stands: the base moved
    less than standing_travel): by default (off_limb_states 'network') the key
    points off the goal's limb stay where the network put them; in the paper's
    rollout the network's reaction moves them. With off_limb_control 1000 delta
    off the limb is nearly untouched, with the paper's plain ||delta||^2 it is
    not. Every set-up brings the wrist toward the goal. With standing_lower_body
    'held' the base and legs stay still, nearer the truth than the network's."""
    import torch

    from hmp_ros.evaluation.experiments import _network, _optimise
    from hmp_ros.model.predictor import MotionPredictor
    from hmp_ros.optim.config import OptimizationConfig
    from hmp_ros.optim.problem import goal_reach, observed_base_travel
    from hmp_ros.resources import models_path
    from hmp_ros.skeleton import JOINT_NAMES, KEY_POINTS, limb_of, rotation_slice

    def others(wrist):
        # key points that no joint of the wrist's limb moves: not the wrist, not its elbow
        side = wrist[0]
        return [i for i, k in enumerate(KEY_POINTS) if k not in (wrist, side + 'Elbow')]

    raises = [c for c in test_split_clips if 'raise-up' in c.name]
    windows = reaching_windows(load_motions(raises, cache_dir=tmp_path, progress=False))
    travel = observed_base_travel(np.stack([w.observed for w in windows]))
    # 'shipped' here: the network's states off the limb, the lower body too ('held'
    # is the default since 2026-12-18, checked below on its own).
    shipped = OptimizationConfig.default().with_solver(max_iterations=20).replace(
        standing_lower_body='network')
    assert np.all(travel < shipped.standing_travel)
    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'),
                                                dtype=torch.float64)
    index = np.array([KEY_POINT_INDEX[w.wrist] for w in windows])
    goals = np.stack([w.truth_points[-1, i] for w, i in zip(windows, index)])
    network = _network(predictor, windows, 30)
    net_miss = [np.linalg.norm(w.points(s)[-1, i] - g)
                for w, s, i, g in zip(windows, network, index, goals)]
    share, moved, lower_miss = {}, {}, {}
    paper = shipped.replace(off_limb_control=1.0, off_limb_states='optimised')
    weighted = paper.replace(off_limb_control=1000.0)
    held = OptimizationConfig.default().with_solver(max_iterations=20)
    assert held.standing_lower_body == 'held'
    lower = [KEY_POINT_INDEX[k] for k in ('pelvis', 'lKnee', 'rKnee', 'lAnkle', 'rAnkle')]
    lower_miss['network'] = np.mean([np.linalg.norm(w.points(s)[-1, lower] - w.truth_points[-1, lower],
                                                    axis=-1).mean() for w, s in zip(windows, network)])
    for name, config in (('shipped', shipped), ('paper', paper), ('weighted', weighted),
                         ('held', held)):
        states, deltas, _ = _optimise(predictor, windows, 30, config, goals, index)
        lower_miss[name] = np.mean([np.linalg.norm(w.points(s)[-1, lower] - w.truth_points[-1, lower],
                                                   axis=-1).mean() for w, s in zip(windows, states)])
        # Off the limb: the other arm, the pelvis and the legs (fully gated windows).
        gated = [k for k, (w, g) in enumerate(zip(windows, goals))
                 if shipped.off_limb_share(travel[k], goal_reach(g, w.last_points)) == 1.0]
        assert len(gated) >= len(windows) // 2
        if name == 'held':     # the base and legs stay where the network's first frame has them
            for k in gated:
                points = windows[k].points(states[k])
                np.testing.assert_allclose(points[-1, lower], points[0, lower], atol=1e-6)
        moved[name] = max(
            float(np.abs(windows[k].points(states[k])[-1][others(windows[k].wrist)]
                         - windows[k].points(network[k])[-1][others(windows[k].wrist)]).max())
            for k in gated)
        off = []
        for w, delta in zip(windows, deltas):
            on = torch.zeros(66, dtype=torch.bool)
            for joint in limb_of(w.wrist):
                on[rotation_slice(JOINT_NAMES.index(joint) + 1)] = True
            energy = (delta.detach() ** 2).sum(0)
            off.append(float(energy[~on].sum() / energy.sum()))
        share[name] = np.mean(off)
        miss = [np.linalg.norm(w.points(s)[-1, i] - g)
                for w, s, i, g in zip(windows, states, index, goals)]
        assert np.mean(miss) < 0.5 * np.mean(net_miss), name
    assert share['weighted'] < 0.05 < 0.5 < share['paper']
    assert moved['shipped'] < 1e-6 < 0.01 < moved['paper']
    # People raising a hand keep their feet: held, the lower body is nearer the truth.
    assert lower_miss['held'] < 0.8 * lower_miss['shipped']
    assert lower_miss['shipped'] == pytest.approx(lower_miss['network'], abs=1e-6)
