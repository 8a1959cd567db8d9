"""The network's decoder rollout with the per-step work cut to the GRU cells.

:meth:`MotionNetwork.decode` calls ``nn.GRU`` once per predicted step and
normalises, concatenates and de-normalises around it. For the online solver
the rollout (forward and backward) runs several times per cycle, so the
per-step overhead of those small ops dominates on a CPU. This module computes
exactly the same function (see the module docstring of
:mod:`hmp_ros.model.network`) with the constant work hoisted out of the loop:

* the input normalisation is folded into the first layer's input weights:
  ``W_ih1 x + b = W_s s[3:] + W_u u + b'`` with the statistics divided into
  ``W_s``, ``W_u`` and subtracted into ``b'``;
* the output de-normalisation is folded into the output layer
  (``v̂ = W_o' h + b_o'``);
* each step is then one concatenation, three GRU cells, one ``addmm`` for
  the output and two additions; the states are one cumulative sum of the fed
  velocities after the loop;
* with a δ that requires grad, the whole rollout is one autograd node
  (:class:`_Rollout`) whose backward pass is a hand-written loop over the
  steps, instead of a dozen autograd nodes per GRU cell; the weights are
  stored in both layouts so that every product is row-major.

Why it matters: at batch 1 a step is bound by streaming the 4.4 MB of
weights from memory (they do not fit a core's L2 cache), so a rollout costs
about the same for batch 1 and batch 8, and the number of sequential passes
per cycle, not their batch, sets the cycle time.

The result equals :meth:`MotionNetwork.decode` to float rounding (tested),
and autograd through it gives the gradients with respect to δ.
"""

from __future__ import annotations

import os
import warnings
from typing import List, Optional, Tuple

import torch

from ..skeleton import STATE_DIM
from .native.rollout import NativeRollout
from .network import MotionNetwork


class FusedDecoder:
    """Precomputed weights of a :class:`MotionNetwork` for fast rollouts.

    Build it once per network (and dtype/device); it holds no graph state.
    The network's parameters must not change afterwards (call again if they do).
    """

    def __init__(self, network: MotionNetwork, script: bool = True, native: bool = True):
        gru = network.gru
        # The loops, compiled by TorchScript unless ``script`` is False (see _scripted).
        self._forward_fn, self._backward_fn = loops(script)
        self.layers = gru.num_layers
        self.hidden = gru.hidden_size
        self.velocity_skip = bool(network.config.velocity_skip)
        self.delta_persists = network.delta_persists   # read at every call (network module doc)
        with torch.no_grad():
            state_std = network.state_std
            state_mean = network.state_mean
            vel_std = network.velocity_std
            vel_mean = network.velocity_mean
            w_ih0 = gru.weight_ih_l0
            n_state = state_mean.shape[0]            # 63: s[3:]
            w_s = w_ih0[:, :n_state] / state_std     # acts on s[3:]
            # acts on the fed velocity u; a noise-level column after it reads 0
            # in the decoder (network module doc), so it drops out here.
            w_u = w_ih0[:, n_state:n_state + STATE_DIM] / vel_std
            b_ih0 = gru.bias_ih_l0 - w_s @ state_mean - w_u @ vel_mean
            # Layer-0 input weights on (full 66-D state, fed velocity): zeros for the
            # base position, which the network never reads.
            w_in = torch.zeros(w_ih0.shape[0], 2 * STATE_DIM, dtype=w_ih0.dtype, device=w_ih0.device)
            w_in[:, 3:STATE_DIM] = w_s
            w_in[:, STATE_DIM:] = w_u
            w_ih = [w_in] + [getattr(gru, f'weight_ih_l{i}').detach() for i in range(1, self.layers)]
            w_hh = [getattr(gru, f'weight_hh_l{i}').detach() for i in range(self.layers)]
            # Both layouts, each contiguous: x @ W^T in the forward pass and
            # g @ W in the backward pass are then plain row-major products
            # (a transposed view is markedly slower in MKL's small GEMMs).
            self.w_ih = [w.contiguous() for w in w_ih]
            self.w_hh = [w.contiguous() for w in w_hh]
            self.w_ih_t = [w.t().contiguous() for w in w_ih]
            self.w_hh_t = [w.t().contiguous() for w in w_hh]
            self.b_ih = [b_ih0.contiguous()] + [getattr(gru, f'bias_ih_l{i}').detach()
                                                for i in range(1, self.layers)]
            self.b_hh = [getattr(gru, f'bias_hh_l{i}').detach() for i in range(self.layers)]
            # Output v̂ = (W h + b) σ_v + μ_v, folded.
            w_out = network.out.weight * vel_std[:, None]
            self.w_out = w_out.contiguous()                                         # (66, H)
            self.w_out_t = w_out.t().contiguous()                                   # (H, 66)
            self.b_out = (network.out.bias * vel_std + vel_mean).contiguous()         # (66,)
        # Rollouts of float32 CPU inputs (forward, and backward through _Rollout) run
        # in the C kernel where it builds (hmp_ros.model.native): the same loops
        # without the per-operation overhead. None: the torch loops for everything.
        self.native = NativeRollout.create(self) if native else None

    def decode(self, last_state: torch.Tensor, first_velocity: torch.Tensor, hidden: torch.Tensor,
               horizon: int, delta: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Same as :meth:`MotionNetwork.decode`: (B, 66), (B, 66), (L, B, H) -> (B, T, 66).

        Gradients flow to ``delta`` only (the encoder's outputs are data). With a
        ``delta`` that requires grad the whole rollout is one autograd node
        whose backward pass is a hand-written loop (:class:`_Rollout`).
        """
        if delta is not None and (delta.dim() != 3 or delta.shape[1] < horizon
                                  or delta.shape[-1] != STATE_DIM):
            raise ValueError(f'delta must be (B, {horizon}, {STATE_DIM}), got {tuple(delta.shape)}')
        if horizon < 1:
            raise ValueError(f'horizon must be positive, got {horizon}')
        last_state, first_velocity, hidden = (t.detach() for t in (last_state, first_velocity, hidden))
        if delta is not None and delta.shape[0] != last_state.shape[0]:
            b = delta.shape[0]
            last_state = last_state.expand(b, -1)
            first_velocity = first_velocity.expand(b, -1)
            hidden = hidden.expand(-1, b, -1)
        if delta is not None and torch.is_grad_enabled() and delta.requires_grad:
            return _Rollout.apply(delta[:, :horizon], last_state, first_velocity, hidden, self)
        step_delta = None if delta is None else delta[:, :horizon]
        if self.native is not None and NativeRollout.fits(last_state, first_velocity,
                                                          hidden, step_delta):
            return self.native(last_state, first_velocity, hidden, horizon, step_delta,
                               self.delta_persists)
        with torch.no_grad():
            states, _ = self._forward(last_state, first_velocity, hidden, horizon, step_delta, False)
        return states

    def _forward(self, last_state, first_velocity, hidden, horizon, delta, keep: bool):
        """The rollout loop (:func:`_forward_loop`); with ``keep`` also what the
        backward pass needs: per layer, the lists over steps of h_prev, [r, z], n
        and W_hn h + b_hn."""
        return self._forward_fn(last_state, first_velocity, hidden, horizon, delta, keep,
                                self.w_ih_t, self.w_hh_t, self.b_ih, self.b_hh, self.w_out_t,
                                self.b_out, self.hidden, self.velocity_skip, self.delta_persists)

    def _backward(self, grad_states: torch.Tensor, saved) -> torch.Tensor:
        """d loss / d delta (B, T, 66) from d loss / d states (:func:`_backward_loop`)."""
        return self._backward_fn(grad_states, saved, self.w_ih, self.w_hh, self.w_out,
                                 self.hidden, self.velocity_skip, self.delta_persists)


def _forward_loop(last_state: torch.Tensor, first_velocity: torch.Tensor, hidden: torch.Tensor,
                  horizon: int, delta: Optional[torch.Tensor], keep: bool,
                  w_ih_t: List[torch.Tensor], w_hh_t: List[torch.Tensor],
                  b_ih: List[torch.Tensor], b_hh: List[torch.Tensor],
                  w_out_t: torch.Tensor, b_out: torch.Tensor, n_h: int,
                  velocity_skip: bool, delta_persists: bool
                  ) -> Tuple[torch.Tensor, List[List[List[torch.Tensor]]]]:
    """The rollout: (B, T, 66) states, and with ``keep`` per layer [h_prev, rz, n,
    gh_n], each a list over steps 1 .. T-1."""
    layers = len(w_ih_t)
    h = [hidden[i].contiguous() for i in range(layers)]
    saved: List[List[List[torch.Tensor]]] = [[[], [], [], []] for _ in range(layers)]
    velocity = first_velocity
    fed = velocity
    if delta is not None:
        fed = velocity + delta[:, 0]
    state = last_state + fed
    fed_list = [fed]
    for k in range(1, horizon):
        x = torch.cat((state, fed), dim=-1)
        for i in range(layers):
            inp = x if i == 0 else h[i - 1]
            gi = torch.addmm(b_ih[i], inp, w_ih_t[i])
            gh = torch.addmm(b_hh[i], h[i], w_hh_t[i])
            rz = torch.sigmoid(gi[:, :2 * n_h] + gh[:, :2 * n_h])
            gh_n = gh[:, 2 * n_h:]
            n = torch.tanh(torch.addcmul(gi[:, 2 * n_h:], rz[:, :n_h], gh_n))
            if keep:
                saved[i][0].append(h[i])
                saved[i][1].append(rz)
                saved[i][2].append(n)
                saved[i][3].append(gh_n)
            h[i] = torch.lerp(n, h[i], rz[:, n_h:])
        if velocity_skip:
            if delta_persists:
                velocity = torch.addmm(b_out, h[layers - 1], w_out_t) + fed
            else:
                velocity = torch.addmm(b_out, h[layers - 1], w_out_t) + velocity
        else:
            velocity = torch.addmm(b_out, h[layers - 1], w_out_t)
        fed = velocity
        if delta is not None:
            fed = velocity + delta[:, k]
        state = state + fed
        fed_list.append(fed)
    fed_all = torch.stack(fed_list, dim=1)             # (B, T, 66)
    return last_state[:, None] + torch.cumsum(fed_all, dim=1), saved


def _backward_loop(grad_states: torch.Tensor, saved: List[List[List[torch.Tensor]]],
                   w_ih: List[torch.Tensor], w_hh: List[torch.Tensor], w_out: torch.Tensor,
                   n_h: int, velocity_skip: bool, delta_persists: bool) -> torch.Tensor:
    """d loss / d delta (B, T, 66) from d loss / d states, by reverse-mode through the loop.

    Adjoints: ``g_s`` of the state s_k, ``g_u`` of the fed velocity u_k,
    ``g_v`` of the network's velocity v_k (s_k = s_{k-1} + u_k; u_k = v_k +
    delta_k; v_k = h_k W_out^T + b, plus u_{k-1} or v_{k-1} with the skip;
    step k's GRU input is (s_{k-1}, u_{k-1})), ``carry_h[i]`` of layer i's
    hidden state.

    A GRU cell's local derivatives do not depend on the adjoints, so they are
    formed for all steps at once before the loop, from the forward pass's
    saved (h_prev, [r, z], n, W_hn h + b_hn): ``a`` = (1 - z)(1 - n^2) takes
    the adjoint g of h' = (1 - z) n + z h_prev to the candidate's
    pre-activation; ``p_r`` = (W_hn h + b_hn) r (1 - r) takes that on to r's;
    ``p_z`` = (h_prev - n) z (1 - z) takes g to z's; g z goes straight to
    h_prev. The loop then makes nine small operations per cell instead of
    twenty, which at these sizes is most of the backward pass's time.
    """
    layers = len(w_ih)
    horizon = grad_states.shape[1]
    dim = grad_states.shape[2]        # the state's 66 (a module constant cannot be scripted)
    skip_u = velocity_skip and delta_persists
    skip_v = velocity_skip and not delta_persists
    fa: List[torch.Tensor] = []
    fr: List[torch.Tensor] = []
    fz: List[torch.Tensor] = []
    r_all: List[torch.Tensor] = []
    z_all: List[torch.Tensor] = []
    w_hh_rz: List[torch.Tensor] = []
    w_hh_n: List[torch.Tensor] = []
    for i in range(layers):
        w_hh_rz.append(w_hh[i][:2 * n_h])
        w_hh_n.append(w_hh[i][2 * n_h:])
        if horizon > 1:
            h_prev = torch.stack(saved[i][0])
            rz = torch.stack(saved[i][1])
            n = torch.stack(saved[i][2])
            gh_n = torch.stack(saved[i][3])
            r = rz[:, :, :n_h]
            z = rz[:, :, n_h:]
            fa.append((1 - z) * (1 - n * n))
            fr.append(gh_n * r * (1 - r))
            fz.append((h_prev - n) * z * (1 - z))
            r_all.append(r.contiguous())
            z_all.append(z.contiguous())
    grad_delta = torch.empty_like(grad_states)
    d_gi = torch.empty(grad_states.shape[0], 3 * n_h, dtype=grad_states.dtype,
                       device=grad_states.device)
    carry_s = torch.zeros_like(grad_states[:, 0])
    carry_u = torch.zeros_like(carry_s)
    carry_v = torch.zeros_like(carry_s)
    carry_h: List[torch.Tensor] = [carry_s for _ in range(layers)]   # none before the last step
    for k in range(horizon - 1, -1, -1):
        g_s = grad_states[:, k] + carry_s
        g_u = g_s + carry_u
        grad_delta[:, k] = g_u
        if k == 0:
            break
        g_v = g_u
        if skip_v:
            g_v = g_u + carry_v
        g_next = g_v @ w_out      # v_k = h3_k W_out^T + b (+ the skip)
        for i in range(layers - 1, -1, -1):
            g = g_next
            if k < horizon - 1:
                g = g_next + carry_h[i]
            d_an = torch.mul(g, fa[i][k - 1], out=d_gi[:, 2 * n_h:])
            torch.mul(d_an, fr[i][k - 1], out=d_gi[:, :n_h])
            torch.mul(g, fz[i][k - 1], out=d_gi[:, n_h:2 * n_h])
            carry = torch.addmm(g * z_all[i][k - 1], d_gi[:, :2 * n_h], w_hh_rz[i])
            carry_h[i] = torch.addmm(carry, d_an * r_all[i][k - 1], w_hh_n[i])
            g_next = d_gi @ w_ih[i]
        # g_next is now d loss / d x_k, x_k = (s_{k-1}, u_{k-1}).
        carry_s = g_s + g_next[:, :dim]
        carry_u = g_next[:, dim:]
        if skip_u:
            carry_u = carry_u + g_v
        carry_v = g_v      # read by the step before only with skip_v
    return grad_delta


def _scripted(fn):
    """``fn`` compiled by TorchScript, or ``fn`` itself where that is not possible.

    Why: at batch 1-8 a rollout step is a dozen small operations, and the
    Python interpreter between them is about a quarter of a rollout's time;
    TorchScript runs the same loop without it (``benchmarks/bench_predictor.py``
    has the side-by-side figure). Scripting is deprecated in favour of
    ``torch.compile``, which here took over a minute to compile per input
    shape, so its warning is silenced, and any failure (a torch without
    TorchScript, or ``HMP_NO_TORCHSCRIPT=1`` in the environment) falls back
    to the same function run by Python, which computes the same values (tested).
    """
    if os.environ.get('HMP_NO_TORCHSCRIPT', '') not in ('', '0'):
        return fn
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            return torch.jit.script(fn)
    except Exception:     # noqa: BLE001 - any failure to compile means: run it in Python
        return fn


_SCRIPTED = {}


def loops(script: bool = True):
    """(forward, backward) loop functions: scripted once per process, or plain Python."""
    if not script:
        return _forward_loop, _backward_loop
    if not _SCRIPTED:
        _SCRIPTED['loops'] = (_scripted(_forward_loop), _scripted(_backward_loop))
    return _SCRIPTED['loops']


class _Rollout(torch.autograd.Function):
    """The decoder rollout as one autograd node: delta (B, T, 66) -> states (B, T, 66)."""

    @staticmethod
    def forward(ctx, delta, last_state, first_velocity, hidden, decoder: 'FusedDecoder'):
        ctx.native = decoder.native is not None and NativeRollout.fits(
            delta, last_state, first_velocity, hidden)
        if ctx.native:
            states, saved = decoder.native.forward(last_state, first_velocity, hidden,
                                                   delta.shape[1], delta, decoder.delta_persists,
                                                   True)
        else:
            states, saved = decoder._forward(last_state, first_velocity, hidden, delta.shape[1],
                                             delta, True)
        ctx.decoder = decoder
        ctx.saved = saved
        return states

    @staticmethod
    def backward(ctx, grad_states):
        if ctx.native:
            grad = ctx.decoder.native.backward(grad_states, ctx.saved, ctx.decoder.delta_persists)
        else:
            grad = ctx.decoder._backward(grad_states.contiguous(), ctx.saved)
        return grad, None, None, None, None
