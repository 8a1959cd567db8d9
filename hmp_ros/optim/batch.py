"""Many human-only problems solved as one: the evaluation's fast path.

The experiments optimise one prediction per test window, and each window's
problem (lambda_1 c_c + lambda_2 c_g [+ lambda_3 c_o]) is independent. The
network rollout dominates the cost and its price barely depends on the
batch size, so the windows are stacked and their costs summed: the sum is
minimal exactly where every window's cost is, one rollout serves all
windows per evaluation, and L-BFGS runs once. The guard then checks every
window on its own and puts back delta = 0 where a window got worse or
non-finite.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence

import numpy as np
import torch

from hmp_ros.scene.primitives import Scene

from . import costs
from .config import OptimizationConfig
from .off_limb import blend_states
from .problem import goal_reach
from .solver import Evaluation, solve

BatchRollout = Callable[[torch.Tensor], torch.Tensor]      # (B, T, 66) -> (B, T, 66)
BatchKeyPoints = Callable[[torch.Tensor], torch.Tensor]    # (B, T, 66) -> (B, T, 9, 3)


@dataclass
class BatchResult:
    states: torch.Tensor       # (B, T, 66) optimised (or fallback) states
    key_points: torch.Tensor   # (B, T, 9, 3)
    delta: torch.Tensor        # (B, T, 66)
    fell_back: np.ndarray      # (B,) bool: window reverted to delta = 0
    iterations: int
    evaluations: int
    wall_time: float
    status: str


class BatchHumanProblem:
    """Goal (and optionally obstacle) problems of B windows, summed."""

    def __init__(self, config: OptimizationConfig, rollout: BatchRollout,
                 key_points_fn: BatchKeyPoints, horizon: int, goals, goal_index: Sequence[int],
                 start_points=None, scenes: Optional[Sequence[Optional[Scene]]] = None,
                 dtype: torch.dtype = torch.float64, base_travel=None):
        self.config = config
        self.rollout = rollout
        self.key_points_fn = key_points_fn
        self.horizon = int(horizon)
        self.dtype = dtype
        self.goals = torch.as_tensor(np.asarray(goals, dtype=np.float64), dtype=dtype)
        if self.goals.dim() != 2 or self.goals.shape[1] not in (2, 3):
            raise ValueError(f'goals must be (B, 2) or (B, 3), got {tuple(self.goals.shape)}')
        self.batch = self.goals.shape[0]
        self.goal_index = torch.as_tensor(np.asarray(goal_index, dtype=np.int64))
        if self.goal_index.shape != (self.batch,):
            raise ValueError(f'goal_index must have {self.batch} entries')
        # c_c's channel weights of each window (B, 1, 66), or None when all are 1.
        # ``base_travel`` (B,): each window's observed base travel (HumanTask).
        travel = [None] * self.batch if base_travel is None else [float(t) for t in base_travel]
        if len(travel) != self.batch:
            raise ValueError(f'{len(travel)} base travels for {self.batch} windows')
        reach = [None] * self.batch if start_points is None else [
            goal_reach(g, p) for g, p in zip(np.asarray(goals, dtype=np.float64),
                                            np.asarray(start_points, dtype=np.float64))]
        weights = [config.control_channel_weights(int(i), t, r)
                   for i, t, r in zip(self.goal_index, travel, reach)]
        self._control_weights = _per_window(weights)
        # (B, 1, 66) share of each state channel from the rollout with delta, the rest
        # from the network's own prediction (off_limb_states), or None when all are 1.
        self._state_mask = _per_window([config.off_limb_state_mask(int(i), t, r)
                                        for i, t, r in zip(self.goal_index, travel, reach)])
        # (B, 1, 66) share of those channels held at the network's first frame
        # (standing_lower_body), or None.
        self._state_hold = _per_window([config.lower_body_hold(int(i), t, r)
                                        for i, t, r in zip(self.goal_index, travel, reach)], 0.0)
        self._reference: Optional[torch.Tensor] = None
        self.start_points = None if start_points is None else torch.as_tensor(
            np.asarray(start_points, dtype=np.float64), dtype=dtype)
        self.scenes = list(scenes) if scenes is not None else None
        if self.scenes is not None and len(self.scenes) != self.batch:
            raise ValueError(f'{len(self.scenes)} scenes for {self.batch} windows')

    def per_window(self, delta: torch.Tensor):
        """Per-window weighted costs (B,), states and key points."""
        w = self.config.weights
        states = self.rollout(delta).to(self.dtype)
        if self._state_mask is not None:
            if self._reference is None:
                with torch.no_grad():
                    self._reference = self.rollout(torch.zeros_like(delta)).to(self.dtype).detach()
            states = blend_states(states, self._reference, self._state_mask, self._state_hold)
        points = self.key_points_fn(states).to(self.dtype)
        rows = torch.arange(self.batch)
        final = points[rows, -1, self.goal_index][:, :self.goals.shape[1]]
        squares = delta * delta
        if self._control_weights is not None:
            squares = squares * self._control_weights.to(squares.dtype)
        cost = w.control * squares.sum(dim=(1, 2)) \
            + w.goal * ((final - self.goals) ** 2).sum(dim=1)
        if self.scenes is not None and w.obstacle > 0:
            obstacle = []
            for b, scene in enumerate(self.scenes):
                if scene is None or not len(scene):
                    obstacle.append(torch.zeros((), dtype=self.dtype))
                    continue
                start = None if self.start_points is None else self.start_points[b]
                obstacle.append(costs.obstacle_cost(points[b], scene.sdf, self.config.alpha, start))
            cost = cost + w.obstacle * torch.stack(obstacle)
        return cost, states, points

    def solve(self, init: Optional[torch.Tensor] = None) -> BatchResult:
        zero = torch.zeros(self.batch, self.horizon, 66, dtype=self.dtype)
        start = zero if init is None else init.detach().to(self.dtype)

        def objective(variables):
            cost, states, points = self.per_window(variables['delta'])
            return Evaluation(cost.sum(), {}, {'states': states, 'key_points': points})

        result = solve(objective, {'delta': start}, {'delta': zero}, self.config.solver)
        delta = result.variables['delta'].detach()
        with torch.no_grad():
            cost, states, points = self.per_window(delta)
            base_cost, base_states, base_points = self.per_window(zero)
        worse = ~torch.isfinite(cost) | (cost > base_cost) | \
            ~torch.isfinite(points).reshape(self.batch, -1).all(dim=1)
        keep = ~worse
        states = torch.where(keep[:, None, None], states, base_states)
        points = torch.where(keep[:, None, None, None], points, base_points)
        delta = torch.where(keep[:, None, None], delta, zero)
        return BatchResult(states, points, delta, worse.numpy(), result.iterations,
                           result.evaluations, result.wall_time, result.status)


def _per_window(rows: Sequence[Optional[torch.Tensor]], fill: float = 1.0) -> Optional[torch.Tensor]:
    """(B, 1, 66) of per-window (66,) rows (None: all ``fill``), or None if every one is."""
    if all(r is None for r in rows):
        return None
    return torch.stack([torch.full((66,), fill, dtype=torch.float64) if r is None else r
                        for r in rows])[:, None]


def batch_key_points(offsets: np.ndarray) -> BatchKeyPoints:
    """Key points of B subjects with (B, 20, 3) segment offsets, in one call."""
    from hmp_ros.kinematics import forward_kinematics, key_points_from_positions

    table = torch.as_tensor(np.asarray(offsets, dtype=np.float64))[:, None]

    def key_points(states: torch.Tensor) -> torch.Tensor:
        return key_points_from_positions(forward_kinematics(states, table.to(states.dtype), 'expmap'))

    return key_points


def chunks(count: int, size: int) -> List[slice]:
    return [slice(i, min(i + size, count)) for i in range(0, count, size)]
