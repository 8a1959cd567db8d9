"""Key points of N states: batched torch FK against Pinocchio, one call each."""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.timing import compare, report  # noqa: E402
from hmp_ros.kinematics import HumanModel  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--states', type=int, default=3000)
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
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
