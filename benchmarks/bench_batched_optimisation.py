"""Goal-informed prediction of N reaching windows: one batched L-BFGS
(hmp_ros.optim.batch) against one solve per window (hmp_ros.optim.experiments),
on the same windows, reporting time and how far apart the answers are."""

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hmp_ros.dataset import load_motions  # noqa: E402
from hmp_ros.evaluation.experiments import _optimise, reaching_windows  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros.optim.config import OptimizationConfig  # noqa: E402
from hmp_ros.optim.experiments import optimize_goal  # noqa: E402
from hmp_ros.resources import config_path  # noqa: E402
from hmp_ros.skeleton import KEY_POINT_INDEX  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--model', type=Path, default=Path('models/hmp_default.safetensors'))
    parser.add_argument('--data', type=Path,
                        default=Path('../shared/data/bandai-namco-2/raise-up-right-hand.tar.xz'))
    parser.add_argument('--windows', type=int, default=16)
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    predictor = MotionPredictor.from_checkpoint(args.model, dtype=torch.float64)
    config = OptimizationConfig.from_yaml(config_path('optimization.yaml'))
    motions = load_motions([args.data], split='test')
    windows = reaching_windows(motions)[:args.windows]
    index = np.array([KEY_POINT_INDEX[w.wrist] for w in windows])
    goals = np.stack([w.truth_points[-1, i] for w, i in zip(windows, index)])

    start = time.perf_counter()
    batched, _, _ = _optimise(predictor, windows, 30, config, goals, index)
    t_batched = time.perf_counter() - start

    start = time.perf_counter()
    single = []
    for window, i, goal in zip(windows, index, goals):
        history = torch.as_tensor(window.observed)
        states, _ = optimize_goal(lambda d, h=history: predictor.predict(h, 30, d),
                                  window.key_points_fn(), goal, int(i), 30, config,
                                  current_state=window.observed[-1], dtype=torch.float64)
        single.append(states.detach().numpy())
    t_single = time.perf_counter() - start

    wrist_gap = [np.linalg.norm(w.points(a)[-1, i] - w.points(b)[-1, i])
                 for w, a, b, i in zip(windows, batched, single, index)]
    print(f'{len(windows)} reaching windows, {args.threads} thread(s)')
    print(f'  one solve per window  {t_single:8.1f} s')
    print(f'  batched               {t_batched:8.1f} s   {t_single / t_batched:5.1f}x faster')
    print(f'  final wrist positions differ by {np.mean(wrist_gap) * 1000:.1f} mm on average '
          f'(max {np.max(wrist_gap) * 1000:.1f} mm)')


if __name__ == '__main__':
    main()
