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


@pytest.fixture(scope='session')
def walker_crossing(key_points):
    """A person walking 1.2 m/s along +x for 4 s (a constant-velocity rollout) and a
    mobile base whose straight line meets them at mid-horizon.

    Returns a dict: roll, s0 (the current state), horizon, base (the
    unoptimised key points), robot, robot_start (x, y, yaw), robot_goal (x, y),
    human_goal (the last pelvis x, y).
    """
    from hmp_ros.optim.experiments import crossing_robot_task
    from hmp_ros.optim.rollouts import ConstantVelocityRollout
    from hmp_ros.resources import config_path
    from hmp_ros.robot.model import RobotModel
    from hmp_ros.skeleton import KEY_POINT_INDEX

    pelvis = KEY_POINT_INDEX['pelvis']
    horizon = 120
    s0 = np.zeros(66)
    s0[2] = 0.79
    s0[5] = np.pi / 2
    v = np.zeros(66)
    v[0] = 0.04
    roll = ConstantVelocityRollout(s0, v)
    with torch.no_grad():
        base = key_points(roll(torch.zeros(horizon, 66))).double().numpy()
    robot = RobotModel.from_urdf(config_path('robot_mobile_base.urdf'), ['body'])
    start_xy, goal_xy = crossing_robot_task(base[:, pelvis], horizon, length=3.0)
    heading = np.arctan2(*(goal_xy - start_xy)[::-1])
    return {'roll': roll, 's0': s0, 'horizon': horizon, 'base': base, 'robot': robot,
            'robot_start': np.array([start_xy[0], start_xy[1], heading]),
            'robot_goal': goal_xy, 'human_goal': base[-1, pelvis, :2]}
