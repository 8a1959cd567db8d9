"""The forecasting experiment: 1 s observed, the next second predicted."""

from __future__ import annotations

from typing import Callable, Dict, List, Mapping, Sequence

import numpy as np
import torch

from ..dataset import Motion, make_windows
from .metrics import horizon_errors, horizon_frames, key_point_distances

# Forecast: observed (W, H, 66) exp-map states, horizon -> (W, horizon, 66).
Forecaster = Callable[[np.ndarray, int], np.ndarray]

HORIZONS_MS = (125, 250, 375, 500, 625, 750, 875, 1000)


def key_points_of(motions: Sequence[Motion], motion_index: np.ndarray, states: np.ndarray
                  ) -> np.ndarray:
    """(W, T, 66) exp-map states of windows of ``motions`` -> (W, T, 9, 3)."""
    out = np.empty(states.shape[:2] + (9, 3))
    for m in np.unique(motion_index):
        rows = np.flatnonzero(motion_index == m)
        with torch.no_grad():
            out[rows] = motions[m].model.torch_key_points(
                torch.from_numpy(states[rows].astype(np.float64)), 'expmap').numpy()
    return out


def run_forecast(motions: Sequence[Motion], methods: Mapping[str, Forecaster],
                 observed: int = 30, predicted: int = 30, stride: int = 10,
                 horizons_ms: Sequence[float] = HORIZONS_MS, rate: float = 30.0) -> Dict:
    if not motions:
        raise ValueError('no motions to evaluate')
    frames = horizon_frames(horizons_ms, rate)
    if frames.max() > predicted:
        raise ValueError(f'horizon {max(horizons_ms)} ms needs {frames.max()} predicted frames')
    windows, index = make_windows(motions, observed, predicted, stride, return_index=True,
                                  dtype=np.float64)
    if len(windows) == 0:
        raise ValueError(f'no clip is long enough for {observed} + {predicted} frames')
    past, future = windows[:, :observed], windows[:, observed:]
    truth = key_points_of(motions, index[:, 0], future)
    results: Dict[str, Dict[str, List[float]]] = {}
    for name, forecast in methods.items():
        prediction = np.asarray(forecast(past, predicted), dtype=np.float64)
        if prediction.shape != future.shape:
            raise ValueError(f'method {name} returned {prediction.shape}, expected {future.shape}')
        points = key_points_of(motions, index[:, 0], prediction)
        results[name] = horizon_errors(key_point_distances(points, truth), frames)
    used = sorted({motions[i].name for i in np.unique(index[:, 0])})
    return {'experiment': 'forecast', 'horizons_ms': [float(h) for h in horizons_ms],
            'n_windows': int(len(windows)), 'files': used, 'methods': results}
