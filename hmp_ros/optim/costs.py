"""The cost terms of the seed paper's section "Trajectory Optimization" (torch).

Every function returns a scalar tensor and is differentiated by autograd.
Shapes: ``points`` (T, P, 3) are P body points over the T predicted steps
(key points of the human, frames of the robot); ``start`` (P, 3) is where
they are now (the last observed step), if known.

Arc-length weighting (CHOMP): the paper writes ``Delta_H = ||p_{t+1} - p_t||``
with a sum over t = 1..T, which needs the undefined p_{T+1}. Here the
difference is taken backwards, ``Delta_t = ||p_t - p_{t-1}||`` with
p_0 = ``start``, so every predicted point is weighted by the length of the
step that reaches it; without ``start`` the first step is dropped.
"""

from __future__ import annotations

from typing import Callable, Optional

import torch

from hmp_ros.scene.primitives import safe_norm

SMOOTHNESS_VARIANTS = ('paper', 'free_end')
HUMAN_ROBOT_FORMS = ('paper', 'margin')


def _points(points: torch.Tensor, what: str = 'points') -> torch.Tensor:
    if points.dim() == 2:
        points = points[:, None]
    if points.dim() != 3 or points.shape[-1] != 3:
        raise ValueError(f'{what} must be (T, P, 3) or (T, 3), got {tuple(points.shape)}')
    return points


def _with_start(points: torch.Tensor, start: Optional[torch.Tensor]) -> torch.Tensor:
    """(T, P, 3) -> (T+1, P, 3) with ``start`` prepended, or unchanged."""
    if start is None:
        return points
    start = torch.as_tensor(start, dtype=points.dtype, device=points.device).reshape(1, -1, 3)
    if start.shape[1] != points.shape[1]:
        raise ValueError(f'start has {start.shape[1]} points, the trajectory {points.shape[1]}')
    return torch.cat((start, points), dim=0)


def arc_lengths(points: torch.Tensor, start: Optional[torch.Tensor] = None,
                planar: bool = False) -> torch.Tensor:
    """Step lengths (T, P) with ``start`` (else (T-1, P)), safe where a step is 0."""
    seq = _with_start(_points(points), start)
    steps = seq[1:] - seq[:-1]
    if planar:
        steps = steps[..., :2]
    return safe_norm(steps)


def control_cost(delta: torch.Tensor, channel_weights: Optional[torch.Tensor] = None
                 ) -> torch.Tensor:
    """Low-level term c_c = ||delta||^2 (sum of squares over steps and dofs), each
    channel of the last axis weighted by ``channel_weights`` (66,) if given."""
    if channel_weights is None:
        return (delta * delta).sum()
    return (delta * delta * channel_weights.to(delta.dtype)).sum()


def goal_cost(point: torch.Tensor, target) -> torch.Tensor:
    """c_g = ||p - p*||^2 of the final point (3,); a 2-value target compares x, y only."""
    target = torch.as_tensor(target, dtype=point.dtype, device=point.device).reshape(-1)
    if point.shape[-1] != 3 or target.numel() not in (2, 3):
        raise ValueError(f'goal_cost needs a 3-D point and a 2- or 3-D target, got '
                         f'{tuple(point.shape)} and {target.numel()} values')
    diff = point[..., :target.numel()] - target
    return (diff * diff).sum()


def obstacle_cost(points: torch.Tensor, sdf: Callable[[torch.Tensor], torch.Tensor],
                  alpha: float, start: Optional[torch.Tensor] = None,
                  radius: float = 0.0) -> torch.Tensor:
    """c_o = sum_t exp(-alpha (SDF(p_t) - radius)) Delta_t over all points.

    ``radius`` thickens the points into spheres (robot bodies). Used for the
    human (c_o) and the robot (c_Ro) alike.
    """
    points = _points(points)
    weights = arc_lengths(points, start)
    evaluated = points if start is not None else points[1:]
    potential = torch.exp(-alpha * (sdf(evaluated) - radius))
    return (potential * weights).sum()


def pairwise_distances(human: torch.Tensor, robot: torch.Tensor, planar: bool = False) -> torch.Tensor:
    """(T, P, 3), (T, K, 3) -> (T, P, K) distances at equal times (x, y only if planar)."""
    human, robot = _points(human, 'human points'), _points(robot, 'robot points')
    if human.shape[0] != robot.shape[0]:
        raise ValueError(f'human has {human.shape[0]} steps, robot {robot.shape[0]}')
    diff = human[:, :, None, :] - robot[:, None, :, :]
    if planar:
        diff = diff[..., :2]
    return safe_norm(diff)


def human_robot_cost(human: torch.Tensor, robot: torch.Tensor, alpha: float = 1.0,
                     human_start: Optional[torch.Tensor] = None,
                     robot_start: Optional[torch.Tensor] = None, planar: bool = False,
                     form: str = 'paper', margin: Optional[float] = None) -> torch.Tensor:
    """Human-robot term c_j over all pairs of human and robot points.

    ``form='paper'``: sum_t exp(-alpha ||p_t - x_t||) Delta_H Delta_R, the
    seed's term. The product of the two arc lengths makes a standing agent
    (Delta = 0) cost nothing, however close: the optimiser can even lower it
    by slowing one agent down next to the other.

    ``form='margin'``: sum_t max(0, margin - ||p_t - x_t||)^2, a squared hinge
    on the distance below a safety ``margin`` (metres): zero when clear,
    smooth at the margin, and the same whatever the agents' speeds.
    """
    dist = pairwise_distances(human, robot, planar)
    if form == 'paper':
        dh = arc_lengths(human, human_start)  # (T or T-1, P)
        dr = arc_lengths(robot, robot_start)  # (T or T-1, K)
        n = min(dh.shape[0], dr.shape[0])  # align on the last n steps
        return (torch.exp(-alpha * dist[-n:]) * dh[-n:, :, None] * dr[-n:, None, :]).sum()
    if form == 'margin':
        if margin is None or not margin > 0:
            raise ValueError(f"form='margin' needs a positive margin, got {margin!r}")
        gap = (margin - dist).clamp_min(0)
        return (gap * gap).sum()
    raise ValueError(f'form must be one of {HUMAN_ROBOT_FORMS}, got {form!r}')


def smoothness_matrix(n: int, variant: str = 'paper', dtype=torch.float64, device=None) -> torch.Tensor:
    """The n x n finite-difference matrix K of the robot smoothness term.

    ``'paper'``: K exactly as printed in the seed: the banded (1, -4, 6, -4, 1)
    matrix whose last diagonal entry is 1. As printed it is indefinite (its
    smallest eigenvalue tends to about -1.42), so x^T K x alone is unbounded
    below; it only works while other terms (the robot goal) dominate the end.

    ``'free_end'``: D^T D for second differences D with the two steps before
    the trajectory held fixed and a free end: the sum of squared
    accelerations. It differs from the printed K only in the last two rows
    (diagonal ..., 6, 5, 1; last off-diagonals -2) and is positive semi-definite.
    """
    if n < 1:
        raise ValueError(f'n must be positive, got {n}')
    def band(offset: int) -> torch.Tensor:
        m = torch.zeros(n, n, dtype=dtype, device=device)
        i = torch.arange(max(n - abs(offset), 0), device=device)
        m[i + max(-offset, 0), i + max(offset, 0)] = 1.0
        return m

    if variant == 'paper':
        k = 6 * band(0) - 4 * (band(1) + band(-1)) + band(2) + band(-2)
        k[-1, -1] = 1.0
        return k
    if variant == 'free_end':
        # Rows t = 0..n-1 of D: x_t - 2 x_{t-1} + x_{t-2}, the x before 0 fixed (0 here).
        d = band(0) - 2 * band(-1) + band(-2)
        return d.T @ d
    raise ValueError(f'variant must be one of {SMOOTHNESS_VARIANTS}, got {variant!r}')


def smoothness_cost(x: torch.Tensor, start: Optional[torch.Tensor] = None,
                    variant: str = 'paper', matrix: Optional[torch.Tensor] = None) -> torch.Tensor:
    """c_smooth = sum over coordinates of (x - x0)^T K (x - x0), x (T, n).

    K's first rows assume the steps before the trajectory are zero; taking x
    relative to the current robot state ``start`` turns that into "the robot
    starts at rest where it is" instead of pulling it towards the origin.
    """
    if x.dim() != 2:
        raise ValueError(f'x must be (T, n), got {tuple(x.shape)}')
    if start is not None:
        x = x - torch.as_tensor(start, dtype=x.dtype, device=x.device).reshape(1, -1)
    k = matrix if matrix is not None else smoothness_matrix(x.shape[0], variant, x.dtype, x.device)
    return (x * (k @ x)).sum()


def velocity_matrix(n: int, dtype=torch.float64, device=None) -> torch.Tensor:
    """D1^T D1 for first differences with the step before the trajectory held fixed."""
    d = torch.eye(n, dtype=dtype, device=device)
    if n > 1:
        d[torch.arange(1, n), torch.arange(n - 1)] = -1.0
    return d.T @ d


def velocity_cost(x: torch.Tensor, start: Optional[torch.Tensor] = None) -> torch.Tensor:
    """c_v = sum_t |x_t - x_{t-1}|^2 with x_{-1} = ``start`` (0 if None): the robot's
    kinetic energy per step, which makes a long detour cost what it should."""
    if x.dim() != 2:
        raise ValueError(f'x must be (T, n), got {tuple(x.shape)}')
    prev = torch.zeros_like(x[:1]) if start is None else \
        torch.as_tensor(start, dtype=x.dtype, device=x.device).reshape(1, -1)
    steps = x - torch.cat((prev, x[:-1]), dim=0)
    return (steps * steps).sum()


def speed_limit_cost(x: torch.Tensor, start: Optional[torch.Tensor], limit: torch.Tensor
                     ) -> torch.Tensor:
    """sum_t sum_j max(0, |x_tj - x_{t-1,j}| - limit_j)^2: a squared hinge on each
    coordinate's step beyond its limit (per step, e.g. the URDF velocity limit
    times the step time); ``start`` is x_{-1}."""
    if x.dim() != 2:
        raise ValueError(f'x must be (T, n), got {tuple(x.shape)}')
    prev = torch.zeros_like(x[:1]) if start is None else \
        torch.as_tensor(start, dtype=x.dtype, device=x.device).reshape(1, -1)
    steps = x - torch.cat((prev, x[:-1]), dim=0)
    limit = torch.as_tensor(limit, dtype=x.dtype, device=x.device).reshape(1, -1)
    excess = (steps.abs() - limit).clamp_min(0)
    return (excess * excess).sum()
