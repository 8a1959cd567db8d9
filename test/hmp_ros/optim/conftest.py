"""Real, small differentiable rollouts for the optimiser tests (no trained network).

``TinyGRURollout`` has the network's structure (see hmp_ros.model.network):
a GRU encodes the history, and each decoder step feeds the previous velocity
plus delta_k, adds it to the state and predicts the next velocity through a
residual. Its weights are fixed random numbers from a seed; the residual is
the change of the GRU's read-out, so the velocity stays bounded (a trained
network's corrections average out similarly).
"""

import numpy as np
import pytest
import torch

from hmp_ros.kinematics import HumanModel
from hmp_ros.skeleton import DEFAULT_BASE_HEIGHT, STATE_DIM

torch.set_num_threads(1)


class TinyGRURollout:
    def __init__(self, history, hidden: int = 24, seed: int = 0, dtype=torch.float64):
        gen = torch.Generator().manual_seed(seed)
        self.cell = torch.nn.GRUCell(2 * STATE_DIM - 3, hidden).to(dtype)
        self.out = torch.nn.Linear(hidden, STATE_DIM).to(dtype)
        with torch.no_grad():
            for p in list(self.cell.parameters()) + list(self.out.parameters()):
                p.copy_(torch.randn(p.shape, generator=gen, dtype=dtype) * 0.3)
            self.out.weight.mul_(0.005)  # small learned velocity corrections
            self.out.bias.zero_()
        for p in list(self.cell.parameters()) + list(self.out.parameters()):
            p.requires_grad_(False)
        self.dtype = dtype
        self.calls = 0
        self.set_history(history)

    def _step(self, state, velocity, h):
        # the base position is not fed (as in the paper)
        return self.cell(torch.cat((state[3:], velocity))[None], h)

    def set_history(self, history):
        hist = torch.as_tensor(np.asarray(history), dtype=self.dtype)
        h = torch.zeros(1, self.cell.hidden_size, dtype=self.dtype)
        for t in range(1, hist.shape[0]):
            h = self._step(hist[t], hist[t] - hist[t - 1], h)
        self.history = hist
        self.h0 = h
        self.v0 = hist[-1] - hist[-2]

    def __call__(self, delta):
        self.calls += 1
        state, velocity, h = self.history[-1], self.v0, self.h0
        read = self.out(h)[0]
        out = []
        for k in range(delta.shape[0]):
            fed = velocity + delta[k].to(self.dtype)
            state = state + fed
            out.append(state)
            h = self._step(state, fed, h)
            new_read = self.out(h)[0]
            velocity = fed + (new_read - read)
            read = new_read
        return torch.stack(out)


def walking_history(frames: int = 10, speed: float = 0.04, heading: float = 0.0):
    """Exp-map states of a person gliding along +x at ``speed`` m/frame."""
    hist = np.zeros((frames, STATE_DIM))
    hist[:, 0] = np.arange(frames) * speed * np.cos(heading)
    hist[:, 1] = np.arange(frames) * speed * np.sin(heading)
    hist[:, 2] = DEFAULT_BASE_HEIGHT
    hist[:, 5] = np.pi / 2 + heading  # face the walking direction (the model faces -y at rest)
    return hist


@pytest.fixture(scope='session')
def human():
    return HumanModel.default()


@pytest.fixture(scope='session')
def key_points(human):
    return lambda states: human.torch_key_points(states)


@pytest.fixture
def standing_gru():
    hist = walking_history(speed=0.0)
    return TinyGRURollout(hist), hist


@pytest.fixture
def walking_gru():
    hist = walking_history(speed=0.03)
    return TinyGRURollout(hist), hist


@pytest.fixture(scope='session')
def make_gru():
    """The TinyGRURollout class (tests import nothing from conftest)."""
    return TinyGRURollout


@pytest.fixture(scope='session')
def make_history():
    return walking_history
