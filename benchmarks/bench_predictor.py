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

    # The decoder's loops in the native kernel (hmp_ros/model/native, the default
    # where a C compiler builds it), compiled by TorchScript (the fallback), and
    # run by Python (hmp_ros/model/fused_decoder.py, _scripted). Batch rows as the
    # goal solve uses them: 1-2 for a start point, 5 for a trial batch, 3 goal
    # rows for a linearisation.
    from hmp_ros.model.fused_decoder import FusedDecoder
    from hmp_ros.model.native import build
    decoders = {'scripted': FusedDecoder(predictor.network, native=False),
                'python': FusedDecoder(predictor.network, script=False, native=False)}
    if predictor.decoder.native is not None:
        decoders = {'native': predictor.decoder, **decoders}
    else:
        print(f"native kernel unavailable: {build.unavailable_reason('gru_rollout')}")
    rollout = predictor.prepare(history)

    def decode(decoder, rows, grad):
        trials = torch.full((rows, args.horizon, 66), 1e-4)

        def run():
            rollout_decoder, predictor.decoder = predictor.decoder, decoder
            try:
                if grad:
                    d = trials.clone().requires_grad_(True)
                    rollout(d)[:, -1].sum().backward()
                else:
                    with torch.no_grad():
                        rollout(trials)
            finally:
                predictor.decoder = rollout_decoder
        return run

    cases = [(1, False), (2, False), (5, False), (3, True)]
    medians = compare({f'{name} {"fwd+bwd" if grad else "rollout"} x{rows}': decode(dec, rows, grad)
                       for rows, grad in cases for name, dec in decoders.items()}, repeats=21)
    report('decoder loops: native kernel, TorchScript and Python', medians, 'scripted rollout x5')


if __name__ == '__main__':
    main()
