"""Prediction latency of the network: one person and a batch, 1 s ahead."""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.timing import compare, report  # noqa: E402
from hmp_ros.model.predictor import MotionPredictor  # noqa: E402
from hmp_ros import state as state_layout  # noqa: E402
from hmp_ros.synth import synthesize  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--model', type=Path, default=Path('models/hmp_default.safetensors'))
    parser.add_argument('--horizon', type=int, default=30)
    parser.add_argument('--people', type=int, default=8)
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    predictor = MotionPredictor.from_checkpoint(args.model)
    history = state_layout.urdf_to_expmap(synthesize(2, seed=0), time_axis=0)[-30:]
    batch = np.repeat(history[None], args.people, axis=0)
    delta = torch.zeros(1, args.horizon, 66, requires_grad=True)

    def with_gradient():
        predictor.predict(history[None], args.horizon, delta).sum().backward()

    medians = compare({
        'one person': lambda: predictor.predict(history, args.horizon),
        f'{args.people} people (batch)': lambda: predictor.predict(batch, args.horizon),
        'one person + gradient wrt delta': with_gradient,
    }, repeats=15)
    report(f'{args.model.name}: {args.horizon} frames ahead, {args.threads} thread(s); '
           f'real time at 30 Hz needs < 33 ms', medians, 'one person')

    # The decoder's loops compiled by TorchScript (the default) against the same
    # loops run by Python (hmp_ros/model/fused_decoder.py, _scripted).
    from hmp_ros.model.fused_decoder import FusedDecoder
    decoders = {'scripted': predictor.decoder,
                'python': FusedDecoder(predictor.network, script=False)}
    rollout = predictor.prepare(history)
    trials = torch.full((5, args.horizon, 66), 1e-4)

    def decode(decoder, grad):
        def run():
            rollout_decoder, predictor.decoder = predictor.decoder, decoder
            try:
                if grad:
                    d = trials[:4].clone().requires_grad_(True)
                    rollout(d)[:, -1].sum().backward()
                else:
                    with torch.no_grad():
                        rollout(trials)
            finally:
                predictor.decoder = rollout_decoder
        return run

    medians = compare({f'{name}{" fwd+bwd x4" if grad else " rollout x5"}': decode(dec, grad)
                       for grad in (False, True) for name, dec in decoders.items()}, repeats=21)
    report('decoder loops: TorchScript against Python', medians, 'python rollout x5')


if __name__ == '__main__':
    main()
