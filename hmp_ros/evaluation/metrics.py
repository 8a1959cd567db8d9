"""Errors of predicted key points against ground truth, per horizon."""

from __future__ import annotations

from typing import Dict, Sequence

import numpy as np

from ..skeleton import KEY_POINT_INDEX


def horizon_frames(horizons_ms: Sequence[float], rate: float) -> np.ndarray:
    """Nearest frame to each horizon (1-based: frame k is k / rate seconds ahead)."""
    frames = np.floor(np.asarray(horizons_ms, dtype=np.float64) * rate / 1000.0 + 0.5)
    frames = frames.astype(np.int64)
    if (frames < 1).any():
        raise ValueError(f'horizons {list(horizons_ms)} ms are shorter than one frame at {rate} Hz')
    return frames


def key_point_distances(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(W, T, 9, 3) x2 -> (W, T, 9) Euclidean distances in metres."""
    if predicted.shape != truth.shape:
        raise ValueError(f'shape mismatch: {predicted.shape} vs {truth.shape}')
    return np.linalg.norm(predicted - truth, axis=-1)


def horizon_errors(distances: np.ndarray, frames: np.ndarray, wrist='rWrist',
                   rows=('body', 'wrist')) -> Dict[str, list]:
    """Body (sum over the 9 key joints of the mean distance) and wrist rows.

    ``distances`` is (W, T, 9) over predicted frames; ``frames`` 1-based.
    ``wrist`` names the goal-directed wrist, or is an array giving its key
    point index per window (reaching with either hand).
    """
    if distances.shape[1] < frames.max():
        raise ValueError(f'prediction of {distances.shape[1]} frames is shorter than '
                         f'the horizon of {frames.max()} frames')
    at = distances[:, frames - 1]                    # (W, H, 9)
    out = {}
    if 'body' in rows:
        out['body'] = at.mean(axis=0).sum(axis=-1).tolist()
    if 'wrist' in rows:
        index = (np.full(len(at), KEY_POINT_INDEX[wrist]) if isinstance(wrist, str)
                 else np.asarray(wrist))
        out['wrist'] = at[np.arange(len(at)), :, index].mean(axis=0).tolist()
    return out
