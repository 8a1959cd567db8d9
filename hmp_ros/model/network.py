r"""The position-velocity recurrent encoder-decoder with control input δ.

After the seed paper's section "Human Model" (VRED with stacked GRU cells).
States are 66-D exp-map states (:mod:`hmp_ros.skeleton`); ``v_t = s_t -
s_{t-1}`` is the finite-difference velocity.

Per step the recurrent unit (``layers`` stacked GRU cells of ``hidden``
units, one ``torch.nn.GRU`` shared by encoder and decoder) reads

    x_t = ( (s_t[3:] - μ_s) / σ_s ,  (v_t - μ_v) / σ_v )      (63 + 66 = 129)

-- the base position ``s_t[0:3]`` is never fed, only its velocity -- and a
linear layer turns its top output into a velocity ``v̂ = σ_v y + μ_v`` (66,
de-normalised; with ``velocity_skip`` the fed velocity is added as well, so
the unit then predicts a change of velocity). The statistics μ, σ are those of
the training data (:mod:`hmp_ros.model.normalization`).

Encoder (observed frames ``s_0 .. s_{H-1}``, teacher-forced): inputs ``x_1 ..
x_{H-1}``; the output after ``x_t`` is the velocity ``v̂_{t+1}`` towards the
next frame. ``s_t + v̂_{t+1}`` for ``t = 1 .. H-2`` reconstructs the observed
frames ``2 .. H-1`` (part of the training loss); the last output ``v̂_H``
starts the prediction.

Decoder with control input δ of shape (B, T, 66) in exp-map state units;
prediction step ``k = 0 .. T-1`` produces state ``ŝ_k`` (frame ``H + k``)::

    u_k   = v̂_k + δ_k               # the fed (controlled) velocity
    ŝ_k   = ŝ_{k-1} + u_k           # residual connection; ŝ_{-1} = s_{H-1}
    input of the next step: x = ((ŝ_k[3:] - μ_s)/σ_s, (u_k - μ_v)/σ_v)
    v̂_{k+1} = network output after that input   (v̂_0 = encoder's v̂_H)

So δ_k moves ŝ_k directly and every later state through the fed-back
input; it never changes ``ŝ_0 .. ŝ_{k-1}``.

With ``velocity_skip`` the skip adds the fed velocity ``u_k`` (δ included)
to the next output: δ_k then repeats in every later velocity, the paper's
"additional acceleration term" (``delta_persists``, the default; the paper's
network without the skip persists δ through its learned velocity
continuity). ``delta_persists = False`` (the optimisation config's
``delta_mode: velocity``) makes the skip carry ``v̂_k`` instead: δ_k is then a
one-step velocity change the network reacts to. Measured (README): goals
are reached in far fewer solver steps with the acceleration term (the
online goal cycle's median goal error 1.1 cm against 5.6 cm with one
Gauss-Newton step a cycle, ``hmp bench``), while the velocity form bends
the rest of the body less (reaching body error 0.87 x the network's against
1.09 x). δ = 0 (training) is exactly the plain prediction. The decoder feeds back its own predictions.

With ``noise_level_input`` every encoder step also reads one number, the
observed history's noise level ``ν`` (:func:`noise_level`: the median over
the rotation channels of the RMS third difference in time, on a log scale),
and every decoder step reads 0 there, so that a network trained on
histories with and without sensor noise can tell a clean capture from a
jittery tracker stream. An option for experiments, off in the shipped
model: on held-out styles it forecast worse than without it (the model
card, "Telling the network how noisy its history is").
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import Optional, Tuple

import torch
from torch import nn

from ..skeleton import STATE_DIM
from .normalization import STATE_INPUT_DIM, VELOCITY_DIM, Normalization

INPUT_DIM = STATE_INPUT_DIM + VELOCITY_DIM  # 129

# noise_level: ν = (ln(m + floor) - centre) / spread for the median m of the
# channels' RMS third differences (rad per frame). Clean capture at 30 Hz has
# m of about e^-5 (walking) to e^-7 (slow elderly gait); the training noise of
# 0.005 rad gives about e^-3.7; a person held still has m = 0.
NOISE_LEVEL_FLOOR = 1e-4
NOISE_LEVEL_CENTRE = -5.0
NOISE_LEVEL_SPREAD = 1.5


def noise_level(history: torch.Tensor) -> torch.Tensor:
    """(B, H, 66) exp-map histories -> (B,) their noise level ν (see above).

    Third differences, because smooth motion has small ones and white noise
    large ones (20 x its variance); the median over channels, because a few
    channels (ankles and toes at a foot strike) have large ones in clean
    capture too. A history of fewer than 4 frames reads as noise-free.
    """
    if history.shape[1] < 4:
        m = history.new_zeros(history.shape[0])
    else:
        third = torch.diff(history[..., 3:].detach(), n=3, dim=1)
        m = third.pow(2).mean(dim=1).sqrt().median(dim=-1).values
    return (torch.log(m + NOISE_LEVEL_FLOOR) - NOISE_LEVEL_CENTRE) / NOISE_LEVEL_SPREAD


@dataclass
class NetworkConfig:
    hidden: int = 256
    layers: int = 3
    velocity_skip: bool = False
    noise_level_input: bool = False     # absent in older checkpoints: False

    def __post_init__(self):
        for name in ('hidden', 'layers'):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f'{name} must be a positive integer, got {value!r}')
        for name in ('velocity_skip', 'noise_level_input'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'{name} must be a boolean, got {getattr(self, name)!r}')

    @property
    def input_dim(self) -> int:
        return INPUT_DIM + (1 if self.noise_level_input else 0)

    def to_dict(self):
        return asdict(self)


def parse_size(text: str) -> Tuple[int, int]:
    """'3x256' -> (3, 256): a network size written LAYERSxHIDDEN."""
    match = re.fullmatch(r'([1-9][0-9]*)x([1-9][0-9]*)', text)
    if not match:
        raise ValueError(f'{text!r}: a network size is LAYERSxHIDDEN, e.g. 3x256')
    return int(match.group(1)), int(match.group(2))


class MotionNetwork(nn.Module):
    def __init__(self, config: NetworkConfig, normalization: Optional[Normalization] = None):
        super().__init__()
        self.config = config
        # How δ passes the velocity skip (module doc); set through
        # MotionPredictor.use_delta_mode, not stored in checkpoints.
        self.delta_persists = True
        self.gru = nn.GRU(config.input_dim, config.hidden, config.layers, batch_first=True)
        self.out = nn.Linear(config.hidden, VELOCITY_DIM)
        # Start near "keep the current velocity" / "no motion": small outputs.
        nn.init.uniform_(self.out.weight, -1e-3, 1e-3)
        nn.init.zeros_(self.out.bias)
        self.normalization = normalization or Normalization.identity()
        for name, value in self.normalization.tensors().items():
            # Not in the state dict: the checkpoint carries them in its config.
            self.register_buffer(name, value, persistent=False)

    # -- pieces -----------------------------------------------------------
    def _inputs(self, states: torch.Tensor, velocity: torch.Tensor,
                level: Optional[torch.Tensor] = None) -> torch.Tensor:
        """The GRU's inputs; ``level`` (B,): the encoder's noise level, None in
        the decoder (which reads 0 there). Unused without ``noise_level_input``."""
        parts = [(states[..., 3:] - self.state_mean) / self.state_std,
                 (velocity - self.velocity_mean) / self.velocity_std]
        if self.config.noise_level_input:
            shape = states.shape[:-1] + (1,)
            parts.append(states.new_zeros(shape) if level is None
                         else level.reshape((-1,) + (1,) * (len(shape) - 1)).expand(shape))
        return torch.cat(parts, dim=-1)

    def _velocity(self, output: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
        """The output velocity; ``previous`` is what the skip adds (module doc)."""
        v = self.out(output) * self.velocity_std + self.velocity_mean
        return v + previous if self.config.velocity_skip else v

    def encode(self, history: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """(B, H, 66) observed states -> velocities v̂_2..v̂_H (B, H-1, 66), GRU state."""
        if history.dim() != 3 or history.shape[-1] != STATE_DIM or history.shape[1] < 2:
            raise ValueError(f'history must be (B, H>=2, {STATE_DIM}), got {tuple(history.shape)}')
        velocity = history[:, 1:] - history[:, :-1]
        level = noise_level(history) if self.config.noise_level_input else None
        output, hidden = self.gru(self._inputs(history[:, 1:], velocity, level))
        return self._velocity(output, velocity), hidden

    def decode(self, last_state: torch.Tensor, first_velocity: torch.Tensor,
               hidden: torch.Tensor, horizon: int,
               delta: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Roll the decoder ``horizon`` steps from the encoder's result (see module doc)."""
        if delta is not None and (delta.dim() != 3 or delta.shape[1] < horizon
                                  or delta.shape[-1] != STATE_DIM):
            raise ValueError(f'delta must be (B, {horizon}, {STATE_DIM}), got {tuple(delta.shape)}')
        states = []
        state, velocity = last_state, first_velocity
        for k in range(horizon):
            fed = velocity if delta is None else velocity + delta[:, k]
            state = state + fed
            states.append(state)
            if k + 1 < horizon:
                output, hidden = self.gru(self._inputs(state, fed)[:, None], hidden)
                velocity = self._velocity(output[:, 0], fed if self.delta_persists else velocity)
        return torch.stack(states, dim=1)

    # -- whole passes -----------------------------------------------------
    def predict(self, history: torch.Tensor, horizon: int,
                delta: Optional[torch.Tensor] = None) -> torch.Tensor:
        """(B, H, 66) observed -> (B, horizon, 66) predicted frames H .. H+horizon-1."""
        velocities, hidden = self.encode(history)
        return self.decode(history[:, -1], velocities[:, -1], hidden, horizon, delta)

    def forward(self, window: torch.Tensor, observed: int) -> torch.Tensor:
        """Training pass over (B, L, 66) windows (δ = 0).

        Returns (B, L-2, 66): the teacher-forced reconstructions of frames
        2 .. observed-1 followed by the free-running prediction of frames
        observed .. L-1, i.e. the estimate of ``window[:, 2:]``.
        """
        history = window[:, :observed]
        velocities, hidden = self.encode(history)
        reconstruction = history[:, 1:-1] + velocities[:, :-1]
        prediction = self.decode(history[:, -1], velocities[:, -1], hidden,
                                 window.shape[1] - observed)
        return torch.cat((reconstruction, prediction), dim=1)
