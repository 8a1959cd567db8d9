"""Prediction API of the motion network for the optimiser and the nodes.

    predictor = MotionPredictor.from_checkpoint('models/hmp_default.safetensors')
    future = predictor.predict(history, horizon=45)            # δ = 0
    future = predictor.predict(history, 45, delta=delta)       # δ requires_grad ok

``history`` is (B, H, 66) exp-map states (one row per person, continuous in
time, ``H >= observed`` frames at the model rate, normally 30 at 30 Hz); the
last ``observed`` frames are used (the length the network was trained on).
The result is (B, horizon, 66): frames H .. H+horizon-1, continuing the
caller's exp-maps on their branch (:mod:`hmp_ros.model.continuity`).
``horizon`` may exceed the training horizon. δ has the shape of the result
and acts as described in :mod:`hmp_ros.model.network` (δ_k changes step k
and all later steps). Gradients flow to δ only; the history is data.

Per call the encoder runs once over the history (one fused GRU pass) and the
decoder loop then runs ``horizon`` steps (:class:`~.fused_decoder.FusedDecoder`,
the same function as the network's own decoder with less work per step);
without a δ that requires grad the whole call runs under ``torch.inference_mode``.

A solver that rolls out many δ for one history encodes it once::

    rollout = predictor.prepare(history)      # one person's (H, 66) history
    states = rollout(delta)                   # (T, 66) or a batch (B, T, 66)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional, Tuple, Union

import numpy as np
import torch

from .. import state as state_layout
from ..optim.config import DELTA_MODES
from ..skeleton import STATE_DIM
from .checkpoint import Checkpoint, ModelSpec, load_checkpoint
from .continuity import apply_branch, branch_offsets, canonical_windows
from .fused_decoder import FusedDecoder
from .history_start import HistoryStart, combined
from .network import MotionNetwork, NetworkConfig

ArrayLike = Union[np.ndarray, torch.Tensor]


class MotionPredictor:
    def __init__(self, network: MotionNetwork, spec: ModelSpec, device='cpu',
                 dtype: torch.dtype = torch.float32, source: Optional[Path] = None,
                 start: Optional[HistoryStart] = None):
        self.spec = spec
        # How the decoder starts from the history (:mod:`.history_start`).
        self.start = HistoryStart() if start is None else start
        self.device = torch.device(device)
        self.dtype = dtype
        self.source = source
        self.network = network.to(device=self.device, dtype=dtype).eval()
        for p in self.network.parameters():
            p.requires_grad_(False)
        self.decoder = FusedDecoder(self.network)

    @classmethod
    def from_checkpoint(cls, path, device='cpu', dtype: torch.dtype = torch.float32,
                        start: Optional[HistoryStart] = None) -> 'MotionPredictor':
        checkpoint: Checkpoint = load_checkpoint(path)
        return cls(checkpoint.network(), checkpoint.spec, device, dtype, checkpoint.path, start)

    @classmethod
    def randomly_initialised(cls, like: 'MotionPredictor', hidden: int, layers: int,
                             seed: int = 0) -> 'MotionPredictor':
        """A ``layers`` x ``hidden`` network with random weights (``seed``) and the
        rest of ``like``'s specification (normalisation, rate, lengths): for
        timing a size without training it. The global RNG is left as it was."""
        spec = dataclasses.replace(like.spec, network=NetworkConfig(
            hidden=hidden, layers=layers, velocity_skip=like.spec.network.velocity_skip,
            noise_level_input=like.spec.network.noise_level_input))
        state = torch.random.get_rng_state()
        torch.manual_seed(seed)
        try:
            network = spec.build()
        finally:
            torch.random.set_rng_state(state)
        return cls(network, spec, device=like.device, dtype=like.dtype, start=like.start)

    # -- properties -------------------------------------------------------
    def use_delta_mode(self, mode: str) -> None:
        """How δ passes the network's velocity skip: 'acceleration' (the paper's
        additional acceleration term, the default) or 'velocity' (a one-step
        velocity change); see :mod:`hmp_ros.model.network`."""
        if mode not in DELTA_MODES:
            raise ValueError(f'delta mode must be one of {DELTA_MODES}, got {mode!r}')
        self.network.delta_persists = self.decoder.delta_persists = mode == 'acceleration'

    @property
    def rate(self) -> float:
        return self.spec.rate

    @property
    def observed(self) -> int:
        """Frames of history the network reads (the training length)."""
        return self.spec.observed

    @property
    def predicted(self) -> int:
        """Prediction horizon the network was trained on (longer is allowed)."""
        return self.spec.predicted

    # -- prediction -------------------------------------------------------
    def _prepare(self, history: ArrayLike):
        if torch.is_tensor(history):
            array = history.detach().cpu().to(torch.float64).numpy()
        else:
            array = np.asarray(history, dtype=np.float64)
        single = array.ndim == 2
        if single:
            array = array[None]
        if array.ndim != 3 or array.shape[-1] != STATE_DIM:
            raise ValueError(f'history must be (B, H, {STATE_DIM}) exp-map states, '
                             f'got shape {tuple(array.shape)}')
        if array.shape[1] < self.observed:
            raise ValueError(f'history has {array.shape[1]} frames; the network needs at '
                             f'least {self.observed} ({self.observed / self.rate:.2f} s at '
                             f'{self.rate:g} Hz)')
        if array.shape[0] < 1:
            raise ValueError('history holds no person (batch size 0)')
        if not np.all(np.isfinite(array)):
            raise ValueError('history contains non-finite values')
        window = array[:, -self.observed:]
        canon = canonical_windows(window)
        k = branch_offsets(window[:, -1], canon[:, -1])
        tensor = torch.as_tensor(canon, dtype=self.dtype, device=self.device)
        return tensor, torch.as_tensor(k, device=self.device), single

    def predict(self, history: ArrayLike, horizon: int,
                delta: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B, H, 66) exp-map history -> (B, horizon, 66) exp-map prediction."""
        if not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f'horizon must be a positive integer, got {horizon!r}')
        horizon = int(horizon)
        tensor, k, single = self._prepare(history)
        if delta is not None:
            delta = torch.as_tensor(delta)
            if single and delta.dim() == 2:
                delta = delta[None]
            expected = (tensor.shape[0], horizon, STATE_DIM)
            if tuple(delta.shape) != expected:
                raise ValueError(f'delta must have shape {expected}, got {tuple(delta.shape)}')
            delta = delta.to(device=self.device, dtype=self.dtype)
        grad = delta is not None and delta.requires_grad
        with torch.no_grad():
            first, hidden, error = self._encode(tensor)
        # Outside no_grad: a δ that requires grad keeps its graph.
        delta = combined(self.start.fed_back(error, horizon, self.decoder.delta_persists), delta)
        if grad:
            out = self.decoder.decode(tensor[:, -1], first, hidden, horizon, delta)
        else:
            with torch.inference_mode():
                out = self.decoder.decode(tensor[:, -1], first, hidden, horizon, delta)
        out = apply_branch(out, k)
        return out[0] if single else out

    def _encode(self, tensor: torch.Tensor):
        """Canonical (B, H, 66) histories -> the decoder's first velocity, the GRU
        state and the one-step error to feed back (None: none)."""
        velocities, hidden = self.network.encode(tensor)
        first, error = self.start.begin(tensor, velocities)
        return first, hidden, error

    def prepare(self, history: ArrayLike) -> 'PreparedRollout':
        """Encode one person's (H, 66) exp-map history once for many rollouts."""
        return PreparedRollout(self, history)

    def predict_urdf(self, history_urdf: np.ndarray, horizon: int) -> np.ndarray:
        """(B, H, 66) URDF joint values -> (B, horizon, 66) URDF joint values (δ = 0)."""
        history_urdf = np.asarray(history_urdf, dtype=np.float64)
        if history_urdf.ndim not in (2, 3) or history_urdf.shape[-1] != STATE_DIM:
            raise ValueError(f'history must be (B, H, {STATE_DIM}) URDF states, '
                             f'got shape {history_urdf.shape}')
        expmap = state_layout.urdf_to_expmap(history_urdf, time_axis=history_urdf.ndim - 2)
        future = self.predict(expmap, horizon).cpu().to(torch.float64).numpy()
        return state_layout.expmap_to_urdf(future)


class PreparedRollout:
    """One person's history, encoded once; rollouts for any δ (or batch of δ).

    ``rollout(delta)`` with delta (T, 66) returns (T, 66) states; with a
    batch (B, T, 66) it returns (B, T, 66), every row continuing the same
    history with its own δ. Gradients flow to δ. ``rollout.predict(T)`` is
    the plain prediction (δ = 0).
    """

    def __init__(self, predictor: MotionPredictor, history: ArrayLike,
                 companions: Optional[ArrayLike] = None):
        tensor, k, single = predictor._prepare(history)
        if tensor.shape[0] != 1:
            raise ValueError(f'prepare() takes one person\'s history, got a batch of {tensor.shape[0]}')
        self.predictor = predictor
        self.dtype = predictor.dtype
        if companions is not None:
            # Other histories (e.g. earlier frames still owed a prediction) ride in
            # the same encoder pass, and later in the same decoder pass
            # (rollout_with_companions): a step is bound by streaming the weights.
            others, k_others, _ = predictor._prepare(companions)
            tensor, k = torch.cat((tensor, others)), torch.cat((k, k_others))
        with torch.inference_mode():
            first, hidden, error = predictor._encode(tensor)
        # clone(): plain tensors (not inference-mode ones) so autograd may use them.
        self._all = (tensor[:, -1].clone(), first.clone(), hidden.clone(), k)
        self._error = None if error is None else error.clone()
        self.last_state = self._all[0][:1]
        self.first_velocity = self._all[1][:1]
        self.hidden = self._all[2][:, :1].contiguous()
        self.branch = k[:1]

    def _fed_back(self, rows: slice | torch.Tensor, horizon: int) -> Optional[torch.Tensor]:
        """The fed-back one-step error of the given encoded rows as δ (None: none)."""
        if self._error is None:
            return None
        return self.predictor.start.fed_back(self._error[rows], horizon,
                                             self.predictor.decoder.delta_persists)

    def __call__(self, delta: torch.Tensor) -> torch.Tensor:
        delta = torch.as_tensor(delta)
        single = delta.dim() == 2
        batch = delta[None] if single else delta
        if batch.dim() != 3 or batch.shape[-1] != STATE_DIM:
            raise ValueError(f'delta must be (T, {STATE_DIM}) or (B, T, {STATE_DIM}), '
                             f'got {tuple(delta.shape)}')
        batch = batch.to(device=self.predictor.device, dtype=self.dtype)
        batch = combined(self._fed_back(slice(0, 1), int(batch.shape[1])), batch)
        out = self.predictor.decoder.decode(self.last_state, self.first_velocity, self.hidden,
                                            int(batch.shape[1]), batch)
        out = apply_branch(out, self.branch.expand(out.shape[0], -1))
        return out[0] if single else out

    def predict(self, horizon: int) -> torch.Tensor:
        """(horizon, 66): the network's own prediction (δ = 0)."""
        with torch.inference_mode():
            out = self.predictor.decoder.decode(self.last_state, self.first_velocity, self.hidden,
                                                int(horizon), self._fed_back(slice(0, 1), int(horizon)))
        return apply_branch(out, self.branch)[0].clone()

    @property
    def companions(self) -> int:
        """Histories encoded beside this person's (``companions`` of the constructor)."""
        return int(self._all[0].shape[0] - 1)

    def rollout_with_companions(self, delta: torch.Tensor, companion_delta: torch.Tensor
                                ) -> Tuple[torch.Tensor, torch.Tensor]:
        """``self(delta)`` for a batch (B, T, 66) and, in the same decoder pass, the
        companion histories continued with ``companion_delta`` (C', T, 66): row i
        continues companion ``i % companions`` (so several δ per companion fit one
        call). Returns ((B, T, 66), (C', T, 66)); gradients flow to ``delta``."""
        count = self.companions
        delta = torch.as_tensor(delta).to(device=self.predictor.device, dtype=self.dtype)
        others = torch.as_tensor(companion_delta).to(device=self.predictor.device,
                                                     dtype=self.dtype).detach()
        if delta.dim() != 3 or others.dim() != 3 or delta.shape[1:] != others.shape[1:] \
                or delta.shape[-1] != STATE_DIM:
            raise ValueError(f'delta and companion_delta must be (B, T, {STATE_DIM}) and '
                             f'(C, T, {STATE_DIM}), got {tuple(delta.shape)} and '
                             f'{tuple(others.shape)}')
        if count == 0 or others.shape[0] % count:
            raise ValueError(f'companion_delta needs a multiple of the {count} companion '
                             f'histories in rows, got {others.shape[0]}')
        last_state, first_velocity, hidden, branch = self._all
        rows = torch.cat((torch.zeros(delta.shape[0], dtype=torch.long),
                          1 + torch.arange(others.shape[0]) % count))
        both = combined(self._fed_back(rows, int(delta.shape[1])), torch.cat((delta, others)))
        out = self.predictor.decoder.decode(last_state[rows], first_velocity[rows],
                                            hidden[:, rows].contiguous(), int(delta.shape[1]),
                                            both)
        out = apply_branch(out, branch[rows])
        return out[:delta.shape[0]], out[delta.shape[0]:]
