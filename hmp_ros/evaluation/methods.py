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
    """The shipped checkpoint, from the source tree or an installed share dir."""
    here = Path(__file__).resolve()
    candidates = [here.parents[2] / 'models' / DEFAULT_MODEL]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('hmp_ros')) / 'models' / DEFAULT_MODEL)
    except Exception:  # noqa: BLE001 - no ament index outside a ROS install
        pass
    import sys
    candidates.append(Path(sys.prefix) / 'share' / 'hmp_ros' / 'models' / DEFAULT_MODEL)
    return next((c for c in candidates if c.exists()), None)


def network_forecaster(checkpoint: Path, batch: int = 256, device: str = 'cpu') -> Forecaster:
    from ..model.predictor import MotionPredictor

    predictor = MotionPredictor.from_checkpoint(checkpoint, device=device)

    def forecast(observed: np.ndarray, horizon: int) -> np.ndarray:
        out = []
        for start in range(0, len(observed), batch):
            history = torch.from_numpy(np.ascontiguousarray(observed[start:start + batch]))
            with torch.no_grad():
                out.append(predictor.predict(history, horizon).detach().cpu().double().numpy())
        return np.concatenate(out, axis=0)

    forecast.predictor = predictor  # the optimising experiments need the model itself
    return forecast


def forecasters(checkpoint: Optional[Path]) -> Dict[str, Forecaster]:
    methods: Dict[str, Forecaster] = {
        'zero_velocity': baselines.zero_velocity,
        'constant_velocity': baselines.constant_velocity,
    }
    if checkpoint is not None:
        methods['network'] = network_forecaster(checkpoint)
    return methods
