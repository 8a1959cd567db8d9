"""Forecasters by name: the baselines and the trained network."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, Optional

import numpy as np
import torch

from . import baselines
from .forecast import Forecaster

DEFAULT_MODEL = 'hmp_default.safetensors'


def default_model_path() -> Optional[Path]:
    """The shipped checkpoint (source tree or installed share dir), if any."""
    from ..resources import models_path

    try:
        return models_path(DEFAULT_MODEL)
    except FileNotFoundError:
        return None


def network_forecaster(checkpoint: Path, batch: int = 256, device: str = 'cpu',
                       start='history') -> Forecaster:
    """``start``: how the decoder starts, a name of
    :data:`hmp_ros.model.history_start.STARTS` or a ``HistoryStart``."""
    from ..model.history_start import start_named
    from ..model.predictor import MotionPredictor

    predictor = MotionPredictor.from_checkpoint(
        checkpoint, device=device, start=start_named(start) if isinstance(start, str) else start)

    def forecast(observed: np.ndarray, horizon: int) -> np.ndarray:
        out = []
        for start in range(0, len(observed), batch):
            history = torch.from_numpy(np.ascontiguousarray(observed[start:start + batch]))
            with torch.no_grad():
                out.append(predictor.predict(history, horizon).detach().cpu().double().numpy())
        return np.concatenate(out, axis=0)

    return forecast


def forecasters(checkpoint: Optional[Path], start: str = 'history') -> Dict[str, Forecaster]:
    methods: Dict[str, Forecaster] = {
        'zero_velocity': baselines.zero_velocity,
        'constant_velocity': baselines.constant_velocity,
    }
    if checkpoint is not None:
        methods['network'] = network_forecaster(checkpoint, start=start)
    return methods
