"""The decoder rollout of a :class:`~hmp_ros.model.fused_decoder.FusedDecoder`, and its
backward pass, in the native kernel ``gru_rollout.c``.

At the online solver's batch sizes a rollout run as torch operations is
mostly per-operation overhead, and the goal solve runs several a cycle
(forward only for the carried step's start point and trials; forward and
backward for an exact linearisation). :class:`NativeRollout` runs each loop
as one C call; values and gradients equal the torch loops' to float rounding
(tested). float32 on the CPU only; :meth:`fits` says whether inputs can
take this path.
"""

from __future__ import annotations

import ctypes
from typing import List, Optional

import torch

from . import build

_FLOAT_P = ctypes.POINTER(ctypes.c_float)
LIBRARY = 'gru_rollout'


def _library() -> Optional[ctypes.CDLL]:
    lib = build.load(LIBRARY)
    if lib is not None and not getattr(lib, '_hmp_typed', False):
        lib.hmp_pack_panels.argtypes = [_FLOAT_P, ctypes.c_int, ctypes.c_int, _FLOAT_P]
        lib.hmp_pack_panels.restype = None
        lib.hmp_rollout_workspace.argtypes = [ctypes.c_int] * 4
        lib.hmp_rollout_workspace.restype = ctypes.c_size_t
        lib.hmp_rollout.argtypes = ([ctypes.c_int] * 5 + [_FLOAT_P] * 4
                                    + [ctypes.POINTER(_FLOAT_P)] * 4
                                    + [_FLOAT_P, _FLOAT_P, ctypes.c_int, ctypes.c_int,
                                       _FLOAT_P, _FLOAT_P, _FLOAT_P])
        lib.hmp_rollout.restype = ctypes.c_int
        lib.hmp_rollout_keep.argtypes = [ctypes.c_int] * 4
        lib.hmp_rollout_keep.restype = ctypes.c_size_t
        lib.hmp_backward_workspace.argtypes = [ctypes.c_int] * 4
        lib.hmp_backward_workspace.restype = ctypes.c_size_t
        lib.hmp_rollout_backward.argtypes = ([ctypes.c_int] * 5 + [_FLOAT_P] * 2
                                             + [ctypes.POINTER(_FLOAT_P)] * 2
                                             + [_FLOAT_P, ctypes.c_int, ctypes.c_int,
                                                _FLOAT_P, _FLOAT_P])
        lib.hmp_rollout_backward.restype = ctypes.c_int
        lib._hmp_typed = True
    return lib


def _ptr(t: torch.Tensor):
    return ctypes.cast(t.data_ptr(), _FLOAT_P)


def _pointers(tensors: List[torch.Tensor]):
    return (_FLOAT_P * len(tensors))(*[_ptr(t) for t in tensors])


class NativeRollout:
    """Packed float32 weights of one decoder and the C rollout over them.

    Build with :meth:`create` (None where the kernel is unavailable or the
    decoder is not float32 on the CPU). The decoder's weights must not change
    afterwards, as for the decoder itself.
    """

    def __init__(self, lib: ctypes.CDLL, decoder):
        self._lib = lib
        self.layers = int(decoder.layers)
        self.hidden = int(decoder.hidden)
        self.dim = int(decoder.w_out.shape[0])
        self._keep = []                   # packed weights, biases: the C side holds pointers
        self._w_ih = _pointers([self._pack(w) for w in decoder.w_ih])
        self._w_hh = _pointers([self._pack(w) for w in decoder.w_hh])
        self._b_ih = _pointers([self._held(b) for b in decoder.b_ih])
        self._b_hh = _pointers([self._held(b) for b in decoder.b_hh])
        self._w_out = _ptr(self._pack(decoder.w_out))
        self._b_out = _ptr(self._held(decoder.b_out))
        # The backward pass's products are with the transposed weights.
        self._w_ih_t = _pointers([self._pack(w) for w in decoder.w_ih_t])
        self._w_hh_t = _pointers([self._pack(w) for w in decoder.w_hh_t])
        self._w_out_t = _ptr(self._pack(decoder.w_out_t))
        self.velocity_skip = bool(decoder.velocity_skip)

    @classmethod
    def create(cls, decoder) -> Optional['NativeRollout']:
        weights = list(decoder.w_ih) + list(decoder.w_hh) + [decoder.w_out]
        if any(w.dtype != torch.float32 or w.device.type != 'cpu' for w in weights):
            return None
        if decoder.w_ih[0].shape[1] != 2 * decoder.w_out.shape[0]:
            return None           # the kernel's first layer reads (state, fed velocity)
        lib = _library()
        return None if lib is None else cls(lib, decoder)

    def _held(self, t: torch.Tensor) -> torch.Tensor:
        t = t.detach().to(torch.float32).contiguous()
        self._keep.append(t)
        return t

    def _pack(self, w: torch.Tensor) -> torch.Tensor:
        w = w.detach().to(torch.float32).contiguous()     # read only while packing
        n_out, n_in = w.shape
        out = torch.empty(((n_out + 15) // 16) * 16 * n_in, dtype=torch.float32)
        self._lib.hmp_pack_panels(_ptr(w), n_out, n_in, _ptr(out))
        self._keep.append(out)
        return out

    @staticmethod
    def fits(*tensors: Optional[torch.Tensor]) -> bool:
        """Whether these inputs can take the native path (float32 on the CPU)."""
        return all(t is None or (t.dtype == torch.float32 and t.device.type == 'cpu')
                   for t in tensors)

    def __call__(self, last_state: torch.Tensor, first_velocity: torch.Tensor,
                 hidden: torch.Tensor, horizon: int, delta: Optional[torch.Tensor],
                 delta_persists: bool) -> torch.Tensor:
        """(B, 66), (B, 66), (L, B, H), T, (B, >= T, 66) or None -> (B, T, 66) states."""
        return self.forward(last_state, first_velocity, hidden, horizon, delta,
                            delta_persists, False)[0]

    def forward(self, last_state: torch.Tensor, first_velocity: torch.Tensor,
                hidden: torch.Tensor, horizon: int, delta: Optional[torch.Tensor],
                delta_persists: bool, keep: bool):
        """(states (B, T, 66), what :meth:`backward` needs or None without ``keep``)."""
        batch = last_state.shape[0]
        last_state = last_state.detach().contiguous()
        first_velocity = first_velocity.detach().contiguous()
        hidden = hidden.detach().contiguous()
        if tuple(hidden.shape) != (self.layers, batch, self.hidden) \
                or tuple(first_velocity.shape) != (batch, self.dim) \
                or last_state.shape[1] != self.dim:
            raise ValueError(f'native rollout: shapes {tuple(last_state.shape)}, '
                             f'{tuple(first_velocity.shape)}, {tuple(hidden.shape)} do not fit '
                             f'{self.layers} x {self.hidden} and {self.dim} states')
        if delta is not None:
            delta = delta.detach()[:, :horizon].contiguous()
        states = torch.empty(batch, horizon, self.dim, dtype=torch.float32)
        size = self._lib.hmp_rollout_workspace(batch, self.layers, self.hidden, self.dim)
        workspace = torch.empty((size + 3) // 4, dtype=torch.float32)
        kept = None
        if keep:
            kept = torch.empty(max(1, self._lib.hmp_rollout_keep(batch, horizon, self.layers,
                                                                 self.hidden)), dtype=torch.float32)
        rc = self._lib.hmp_rollout(batch, horizon, self.layers, self.hidden, self.dim,
                                   _ptr(last_state), _ptr(first_velocity), _ptr(hidden),
                                   None if delta is None else _ptr(delta),
                                   self._w_ih, self._w_hh, self._b_ih, self._b_hh,
                                   self._w_out, self._b_out, int(self.velocity_skip),
                                   int(bool(delta_persists)), _ptr(states), _ptr(workspace),
                                   None if kept is None else _ptr(kept))
        if rc != 0:
            raise RuntimeError(f'native rollout failed ({rc})')
        return states, kept

    def backward(self, grad_states: torch.Tensor, kept: torch.Tensor,
                 delta_persists: bool) -> torch.Tensor:
        """d loss / d delta (B, T, 66) from d loss / d states (B, T, 66) of a
        :meth:`forward` with ``keep`` (its ``kept``)."""
        grad_states = grad_states.detach().to(torch.float32).contiguous()
        batch, horizon, dim = grad_states.shape
        if dim != self.dim or kept.numel() < self._lib.hmp_rollout_keep(batch, horizon,
                                                                         self.layers, self.hidden):
            raise ValueError(f'native backward: grad_states {tuple(grad_states.shape)} do not '
                             'fit the kept forward pass')
        grad_delta = torch.empty_like(grad_states)
        size = self._lib.hmp_backward_workspace(batch, self.layers, self.hidden, self.dim)
        workspace = torch.empty(size, dtype=torch.float32)
        rc = self._lib.hmp_rollout_backward(batch, horizon, self.layers, self.hidden, self.dim,
                                            _ptr(grad_states), _ptr(kept), self._w_ih_t,
                                            self._w_hh_t, self._w_out_t, int(self.velocity_skip),
                                            int(bool(delta_persists)), _ptr(grad_delta),
                                            _ptr(workspace))
        if rc != 0:
            raise RuntimeError(f'native backward failed ({rc})')
        return grad_delta
