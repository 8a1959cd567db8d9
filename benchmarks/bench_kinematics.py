"""Forward kinematics side by side.

    .venv/bin/python benchmarks/bench_kinematics.py [--states N]   # batched torch FK against Pinocchio
    .venv/bin/python benchmarks/bench_kinematics.py --levels       # by tree level against joint by joint
    .venv/bin/python benchmarks/bench_kinematics.py --goal-cycles 12  # the same in hmp bench's goal cycles

``--levels``: the package's FK (one batched product per level of the tree)
against the chain joint by joint (one product per joint, as it was), at the
sizes the online solver uses, forward and forward + backward.
``--goal-cycles N``: ``hmp bench``'s goal cycles (N reaching clips of the test
split at 30 Hz, 25 ms a solve) with either FK, alternating clip by clip.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.timing import compare, report  # noqa: E402
from hmp_ros import state as state_layout  # noqa: E402
from hmp_ros.kinematics import _PARENT_INDEX, HumanModel, forward_kinematics  # noqa: E402

LEVEL_SHAPES = ((1, 66), (30, 66), (3, 30, 66), (8, 30, 66))


def joint_by_joint(states: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """The chain one joint at a time (the package's FK before 2026-12-18)."""
    base_pos, rot = state_layout.rotation_matrices(states, 'expmap')
    frames, positions = [rot[..., 0, :, :]], [base_pos]
    for i, parent in enumerate(_PARENT_INDEX):
        parent_rot = frames[parent]
        positions.append(positions[parent] + (parent_rot @ offsets[..., i, :, None])[..., 0])
        frames.append(parent_rot @ rot[..., i + 1, :, :])
    return torch.stack(positions, dim=-2)


def levels(repeats: int) -> None:
    offsets = torch.as_tensor(HumanModel.default().offset_array, dtype=torch.float32)
    print(f'forward kinematics, float32, medians of {repeats} interleaved calls')
    for shape in LEVEL_SHAPES:
        x = torch.randn(*shape, generator=torch.Generator().manual_seed(0))
        assert float((joint_by_joint(x, offsets) - forward_kinematics(x, offsets)).abs().max()) < 1e-5
        xg = x.clone().requires_grad_()
        m = compare({
            'joints': lambda: joint_by_joint(x, offsets),
            'levels': lambda: forward_kinematics(x, offsets),
            'joints_backward': lambda: joint_by_joint(xg, offsets).sum().backward(),
            'levels_backward': lambda: forward_kinematics(xg, offsets).sum().backward(),
        }, repeats=repeats)
        print(f'  states {str(shape):<13} forward {m["levels"] * 1e3:5.2f} against '
              f'{m["joints"] * 1e3:5.2f} ms ({m["joints"] / m["levels"]:.2f} x), with backward '
              f'{m["levels_backward"] * 1e3:5.2f} against {m["joints_backward"] * 1e3:5.2f} ms '
              f'({m["joints_backward"] / m["levels_backward"]:.2f} x)')


def goal_cycles(clips: int) -> None:
    from hmp_ros import kinematics
    from hmp_ros.bench import cycles, data as bench_data
    from hmp_ros.model.predictor import MotionPredictor
    from hmp_ros.optim.config import OptimizationConfig
    from hmp_ros.resources import models_path

    levels_fk = kinematics.forward_kinematics

    def joints_fk(states, offsets, representation='expmap'):
        if representation != 'expmap':          # the clips' goal points, outside the cycles
            return levels_fk(states, offsets, representation)
        return joint_by_joint(states, offsets)

    predictor = MotionPredictor.from_checkpoint(models_path('hmp_default.safetensors'))
    data = Path(__file__).resolve().parents[2] / 'shared/data/bandai-namco-2'
    chosen = bench_data.reaching_clips(data, clips, predictor.rate)
    config = OptimizationConfig.default().with_solver(wall_time=0.025)
    cycles.goal_cycles(predictor, chosen[:1], config, 10, 30)      # warm-up
    runs = {'levels': cycles.GoalRun(), 'joints': cycles.GoalRun()}
    try:
        for n, clip in enumerate(chosen):
            for name in ('levels', 'joints')[::1 if n % 2 == 0 else -1]:
                kinematics.forward_kinematics = levels_fk if name == 'levels' else joints_fk
                runs[name].extend(cycles.goal_cycles(predictor, [clip], config, 30, 30))
    finally:
        kinematics.forward_kinematics = levels_fk
    for name, run in runs.items():
        c = np.asarray(run.cycle_ms)
        print(f'  {name:<7} {len(c)} goal cycles: p50 {np.median(c):.1f} ms, p95 '
              f'{np.percentile(c, 95):.1f} ms (solve p50 {np.median(run.solve_ms):.1f} ms), goal '
              f'error median {1e3 * np.median(run.goal_error):.1f} mm')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--states', type=int, default=3000)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--levels', action='store_true',
                        help='by tree level against joint by joint, at the solver\'s sizes')
    parser.add_argument('--repeats', type=int, default=41)
    parser.add_argument('--goal-cycles', type=int, default=0, metavar='CLIPS',
                        help="hmp bench's goal cycles on CLIPS reaching clips, by either FK")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.goal_cycles:
        goal_cycles(args.goal_cycles)
        return
    if args.levels:
        levels(args.repeats)
        return
    human = HumanModel.from_urdf_string(HumanModel.default().to_urdf())
    states = np.random.default_rng(0).uniform(-np.pi, np.pi, (args.states, 66))
    ours, reference = human.joint_positions(states), human.pinocchio_joint_positions(states)
    print(f'max difference {np.abs(ours - reference).max():.2e} m over {args.states} states')
    medians = compare({'pinocchio (loop)': lambda: human.pinocchio_joint_positions(states),
                       'torch batched': lambda: human.joint_positions(states)}, repeats=5)
    report(f'forward kinematics of {args.states} states, {args.threads} thread(s)', medians,
           'pinocchio (loop)')


if __name__ == '__main__':
    main()
