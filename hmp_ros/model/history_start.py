r"""Where the decoder starts: the observed motion's last velocity and acceleration.

The network's own first step is the weak point on people it never saw: its
first velocity ``v̂_H = v + c_0`` (``v`` the last observed velocity, ``c_0``
the network's correction through the velocity skip) carries a bias per
person that put the first predicted frame at 1.4-3.1 x constant velocity's
error on five of the six held-out styles (``docs/results/loso/pw30_8000``),
in the joints as much as in the pelvis. The encoder shows the same bias on
the history: its one-step prediction of the last observed frame,
``v̂_{H-1}``, misses the observed velocity by ``e = v - v̂_{H-1}``.

So the decoder starts from the history instead::

    a      = v - v_prev                                  # last observed acceleration
    u_0    = v + α a + β (c_0 - c_{-1})                  # first velocity
    d_k    = ρ^k e     for k = 1 .. T-1                  # acceleration fed at step k

``c_{-1} = v̂_{H-1} - v_prev`` is the correction the network made one frame
earlier, so ``c_0 - c_{-1}`` is how its correction *changed*, without the
bias they share. ``d_k`` enters the decoder as an additive δ (the paper's
acceleration term, which the velocity skip carries on): the network's own
one-step miss, fed back and fading with ρ, where a persistent bias would
otherwise accumulate. δ of a solver is added on top, so Jacobians with
respect to δ are those of the plain decoder at the shifted point. With the
optimiser's ``delta_mode: velocity`` the same accelerations are fed as their
running sums, the velocity changes they amount to.

A tracker's jitter makes ``v`` and ``a`` mostly noise, which the network's
own start (trained on noisy histories) smooths away. :meth:`HistoryStart.trust`
therefore blends back to the network's start as the history's jitter (the
median over rotations of the RMS third difference) rises from
``clean_jitter`` to ``noisy_jitter``: clean capture has a median of 0.004
rad a frame, the training noise (0.005 rad) gives 0.023.

The defaults (α 0.5, β 0, ρ 0.45, all values) were picked on the six
leave-one-style-out folds, never on the test split: among the
configurations whose every held-out style is below constant velocity at
every horizon, the lowest mean at 1 s (``benchmarks/history_start_grid.py``,
``docs/results/history_start``, the model card). Only the base
(``parts: base``) left the first frame at 2.9 x. :data:`NETWORK_START` is
the plain network (``u_0 = v̂_H``, no ``d``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional, Tuple

import torch


# parts -> the state values [0, end) that start from the history: the base
# position (3), the base position and rotation (6), or all 66.
PARTS = {'base_position': 3, 'base': 6, 'all': 66}


@dataclass(frozen=True)
class HistoryStart:
    acceleration_gain: float = 0.5     # α: share of the last observed acceleration kept
    network_gain: float = 0.0          # β: share of the change of the network's correction
    residual_decay: float = 0.45       # ρ: per-step fade of the fed-back one-step error
    parts: str = 'all'                 # which state values start from the history (PARTS)
    # The history's jitter (median over rotations of the RMS third difference,
    # rad a frame) at or below which the start is the history's, and at or
    # above which it is the network's own (log-linear between); None: no gate.
    clean_jitter: Optional[float] = 0.008
    noisy_jitter: Optional[float] = 0.02
    enabled: bool = True               # False: the plain network (NETWORK_START)

    def __post_init__(self):
        for name in ('acceleration_gain', 'network_gain', 'residual_decay'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not 0.0 <= float(value) <= 1.0:
                raise ValueError(f'{name} must be a number in [0, 1], got {value!r}')
        gate = (self.clean_jitter, self.noisy_jitter)
        if gate != (None, None) and not (all(isinstance(g, (int, float)) and not isinstance(g, bool)
                                             for g in gate) and 0 < gate[0] < gate[1]):
            raise ValueError(f'clean_jitter and noisy_jitter must be both None or numbers with '
                             f'0 < clean_jitter < noisy_jitter, got {gate}')
        if self.parts not in PARTS:
            raise ValueError(f'parts must be one of {sorted(PARTS)}, got {self.parts!r}')
        if not isinstance(self.enabled, bool):
            raise ValueError(f'enabled must be a boolean, got {self.enabled!r}')

    def to_dict(self) -> dict:
        return asdict(self)

    def begin(self, history: torch.Tensor, velocities: torch.Tensor
              ) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
        """(B, H, 66) encoded history and the encoder's (B, H-1, 66) velocities ->
        the first velocity u_0 (B, 66) and the one-step error e (B, 66), or None
        where the plain network's start applies (disabled, or H < 3)."""
        if not self.enabled or history.shape[1] < 3:
            return velocities[:, -1], None
        v = history[:, -1] - history[:, -2]
        v_prev = history[:, -2] - history[:, -3]
        change = velocities[:, -1] - v - (velocities[:, -2] - v_prev)      # c_0 - c_{-1}
        first = v + self.acceleration_gain * (v - v_prev) + self.network_gain * change
        error = v - velocities[:, -2]
        end = PARTS[self.parts]
        if end < first.shape[-1]:
            # The other values keep the network's own start and get no feedback.
            first = torch.cat((first[:, :end], velocities[:, -1, end:]), dim=-1)
            error = torch.cat((error[:, :end], torch.zeros_like(error[:, end:])), dim=-1)
        trust = self.trust(history)[:, None]
        first = velocities[:, -1] + trust * (first - velocities[:, -1])
        return first, trust * error

    def trust(self, history: torch.Tensor) -> torch.Tensor:
        """(B, H, 66) -> (B,) in [0, 1]: how far the start is the history's.

        The last velocity and acceleration of a jittery tracker stream are mostly
        noise, which the network's own start smooths away; a clean capture's are
        the best first step there is. Jitter as :func:`.network.noise_level`
        measures it, over the whole history."""
        ones = history.new_ones(history.shape[0])
        if self.clean_jitter is None or history.shape[1] < 4:
            return ones
        third = torch.diff(history[..., 3:], n=3, dim=1)
        jitter = third.pow(2).mean(dim=1).sqrt().median(dim=-1).values
        low, high = math.log(self.clean_jitter), math.log(self.noisy_jitter)
        return ((high - torch.log(jitter + 1e-12)) / (high - low)).clamp(0.0, 1.0)

    def fed_back(self, error: Optional[torch.Tensor], horizon: int, delta_persists: bool
                 ) -> Optional[torch.Tensor]:
        """(B, 66) one-step error -> the (B, horizon, 66) δ that feeds it back, or None."""
        if error is None or self.residual_decay == 0.0 or horizon < 2:
            return None
        steps = torch.arange(horizon, dtype=error.dtype, device=error.device)
        fade = torch.where(steps > 0, float(self.residual_decay) ** steps, torch.zeros_like(steps))
        accelerations = error[:, None, :] * fade[None, :, None]
        # Velocity mode: δ_k is a one-step velocity change the skip does not carry,
        # so the running sum gives the same fed velocities.
        return accelerations if delta_persists else torch.cumsum(accelerations, dim=1)


NETWORK_START = HistoryStart(enabled=False)

# Command-line names (``--start``): the default start, or the plain network's.
STARTS = {'history': HistoryStart(), 'network': NETWORK_START}


def start_named(name: str) -> HistoryStart:
    if name not in STARTS:
        raise ValueError(f'start must be one of {", ".join(STARTS)}, got {name!r}')
    return STARTS[name]


def combined(offset: Optional[torch.Tensor], delta: Optional[torch.Tensor]
             ) -> Optional[torch.Tensor]:
    """δ of a caller plus the fed-back error (either may be None); broadcasts a
    single person's offset over a batch of δ."""
    if offset is None:
        return delta
    if delta is None:
        return offset
    return delta + offset[:, :delta.shape[1]].to(delta.dtype)
