"""A rollout whose states off a hand goal's limb stay the network's own.

In the paper, delta is an input of the network, so a delta that bends the
arm toward a hand goal also changes what the network predicts for the rest
of the body: it reacts to the arm it is fed. On the held-out styles'
reaching windows that reaction is mostly error. With delta on the limb
alone (``off_limb_control``) the pelvis and knees of a person standing drift
by several centimetres, and the other hand goes up or down with the raised
one (README, "Reaching with the goal's limb"). The goal informs the limb,
not the rest, so for a person standing with the goal in reach
(:meth:`OptimizationConfig.off_limb_share`) the channels off the limb are
taken from the network's own prediction (delta = 0):

    states(delta) = reference + mask * (rollout(delta) - reference)

``mask`` (66,) is :meth:`OptimizationConfig.off_limb_state_mask`: 1 on the
limb's rotations, 1 - share elsewhere. The limb's own states still come from
the network with delta as its input, as in the paper, and the goal key point
is the forward kinematics of the blended states, so every cost and every
solver sees one consistent prediction.

With ``standing_lower_body: held`` (:meth:`OptimizationConfig.lower_body_hold`)
the base and the legs of the reference are held at its first frame for the
whole horizon under the same share: a hand goal within reach needs no step,
and for people it never saw the network moves a standing person's legs
(README, "Goal-informed reaching").
"""

from __future__ import annotations

from typing import Optional

import torch

from hmp_ros.skeleton import STATE_DIM


def blend_states(states: torch.Tensor, reference: torch.Tensor, mask: torch.Tensor,
                 hold: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``anchor + mask * (states - anchor)``: the share ``mask`` (66,), or
    broadcastable, of each channel from ``states``, the rest from the anchor.
    The anchor is ``reference`` (T, 66) or (B, T, 66), with the share ``hold``
    of each channel (``OptimizationConfig.lower_body_hold``, None: none) held
    at reference's first frame for the whole horizon."""
    mask = torch.as_tensor(mask).to(device=states.device, dtype=states.dtype)
    anchor = reference
    if hold is not None:
        hold = torch.as_tensor(hold).to(device=states.device, dtype=states.dtype)
        anchor = reference + hold * (reference[..., :1, :] - reference)
    return anchor + mask * (states - anchor)


def _share(values, name: str) -> torch.Tensor:
    values = torch.as_tensor(values, dtype=torch.float64).reshape(-1)
    if values.numel() != STATE_DIM:
        raise ValueError(f'{name} must have {STATE_DIM} values, got {values.numel()}')
    if not bool(((values >= 0) & (values <= 1)).all()):
        raise ValueError(f'{name} values must be in [0, 1]')
    return values


class OffLimbFromNetwork:
    """``rollout`` (T, 66) or, if ``batched``, (B, T, 66) delta -> states, with
    the channels off ``mask`` blended toward the network's own prediction.

    ``task``: the :class:`~.problem.HumanTask` whose ``reference_states``
    (rollout(0)) are the reference; when it has none yet, the first call
    computes them in the same batch (one zero row more) and stores them there.
    """

    # The network's own prediction (the blend's anchor, which may differ from a
    # blended row of delta = 0: standing_lower_body held) is stored by this
    # rollout itself: callers add no zero row for it.
    stores_reference = True

    def __init__(self, rollout, mask: torch.Tensor, task, batched: bool = False,
                 hold: Optional[torch.Tensor] = None):
        self.mask = _share(mask, 'mask')
        self.hold = None if hold is None else _share(hold, 'hold')
        self.network_rollout = rollout
        self.task = task
        self.batched = bool(batched)
        if hasattr(rollout, 'rollout_with_companions'):
            self.rollout_with_companions = self._with_companions

    def _reference(self, like: torch.Tensor) -> Optional[torch.Tensor]:
        known = self.task.reference_states
        return None if known is None else known.to(device=like.device, dtype=like.dtype)

    def _blend(self, raw: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
        return blend_states(raw, reference, self.mask, self.hold)

    def _raw_with_reference(self, delta: torch.Tensor, run):
        """``run(rows)`` on ``delta``'s rows, with a zero row more while the
        reference is unknown: (states of ``delta``'s rows, reference)."""
        rows = delta if delta.dim() == 3 else delta.unsqueeze(0)
        reference = self._reference(rows)
        if reference is None:
            out = run(torch.cat((rows, torch.zeros_like(rows[:1]))))
            states, rest = out if isinstance(out, tuple) else (out, None)
            reference = states[-1].detach().clone()
            self.task.reference_states = reference.clone()
            states = states[:-1]
        else:
            out = run(rows)
            states, rest = out if isinstance(out, tuple) else (out, None)
        return states, reference.to(states.dtype), rest

    def __call__(self, delta: torch.Tensor) -> torch.Tensor:
        if delta.dim() == 3 and not self.batched:
            raise ValueError('this rollout takes one (T, 66) delta at a time')
        if delta.dim() not in (2, 3) or delta.shape[-1] != STATE_DIM:
            raise ValueError(f'delta must be (T, {STATE_DIM}) or (B, T, {STATE_DIM}), '
                             f'got {tuple(delta.shape)}')
        if self.batched:
            states, reference, _ = self._raw_with_reference(delta, self.network_rollout)
            states = self._blend(states, reference)
            return states if delta.dim() == 3 else states[0]
        reference = self._reference(delta)
        if reference is None:
            with torch.no_grad():
                reference = self.network_rollout(torch.zeros_like(delta)).detach().clone()
            self.task.reference_states = reference.clone()
        raw = self.network_rollout(delta)
        return self._blend(raw, reference.to(raw.dtype))

    def _with_companions(self, rows: torch.Tensor, companions: torch.Tensor):
        """The inner rollout's ``rollout_with_companions``: ``rows`` blended, the
        companion rows (other histories, e.g. frames still owed an answer) as
        the network gives them."""
        states, reference, rest = self._raw_with_reference(
            rows, lambda r: self.network_rollout.rollout_with_companions(r, companions))
        return self._blend(states, reference), rest
