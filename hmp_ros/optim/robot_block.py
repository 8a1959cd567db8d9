"""The robot block of a plan (the person held) as numpy residuals: cost, exact
gradient and Gauss-Newton rows without autograd.

Why: with the person held, c_R + c_j is a function of the robot trajectory x
alone (T x nq, 180 numbers for the mobile base over 60 steps), and every one
of its terms is a quadratic form of x - x_now (smoothness, velocity), a
squared residual of the tracked frame's positions (the robot goal, the
margin form of c_j, the speed hinge) or, with a scene, the exponential
obstacle potential along the frame's path. Through
:meth:`MotionProblem.evaluate` and autograd a linearisation of it took about
4 ms and a trial evaluation 2.6 ms on the reference 2-core VM, nearly all of it
the dispatch of small torch operations; a plan at 10 Hz then had room for
about six iterations and did not converge (``docs/results/bench``). Here the
frame positions and Jacobians of the whole trajectory come from one call of
:meth:`RobotModel.positions_and_jacobians` and the terms are a few numpy
operations each, in float64.

The values are those of :meth:`MotionProblem.evaluate` (the person's terms at
the held prediction are a constant, taken from it once) and the gradient its
autograd gradient (both tested to float rounding). The rows are those of the
generic path (``gauss_newton._robot_rows``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Optional, Tuple

import numpy as np
import torch

from . import costs

if TYPE_CHECKING:  # pragma: no cover
    from .problem import MotionProblem

# The person's terms of MotionProblem.evaluate: constant while the person is held.
PERSON_TERMS = ('control', 'goal', 'obstacle')


class RobotBlockCost:
    """c(x) of a :class:`MotionProblem` that optimises the robot alone."""

    @staticmethod
    def applies(problem: 'MotionProblem') -> bool:
        """Whether ``problem`` is a robot block this class evaluates: the robot
        optimised, the person held (or absent), c_j in its margin form (or off)."""
        if not problem.optimize_robot or problem.optimize_human:
            return False
        w = problem.config.weights
        return w.human_robot == 0 or problem.config.human_robot.form == 'margin'

    def __init__(self, problem: 'MotionProblem'):
        if not self.applies(problem):
            raise ValueError('not a robot block: the robot alone must be optimised, '
                             "with c_j in its 'margin' form or off")
        self.problem = problem
        w, cfg = problem.config.weights, problem.config
        task = problem.robot
        self.robot = task.robot
        self.frame = task.frame_index
        self.horizon = problem.horizon
        self.nq = self.robot.nq
        self.start = np.asarray(task.start, dtype=np.float64)
        # Quadratic forms of e = x - x_now per coordinate: smoothness e^T K e, velocity e^T V e.
        k = problem._K.to(torch.float64).numpy()
        self.smooth = w.robot_smoothness * 0.5 * (k + k.T) if w.robot_smoothness > 0 else None
        self.velocity = w.robot_velocity * costs.velocity_matrix(self.horizon).numpy() \
            if w.robot_velocity > 0 else None
        self.w_goal = w.robot_goal
        self.goal = None if problem._robot_goal is None or w.robot_goal <= 0 else \
            problem._robot_goal.to(torch.float64).numpy()
        self.w_speed = w.robot_speed
        self.step_limit = None if problem._step_limit is None or w.robot_speed <= 0 else \
            problem._step_limit.to(torch.float64).numpy()
        self.w_joint = w.human_robot
        self.joint_points = None
        self.planar_dims = 2 if cfg.human_robot.planar else 3
        with torch.no_grad():
            # One evaluation by the problem itself: the person's constant terms and
            # (if c_j is on) the points c_j sees, as evaluate forms them.
            x0 = torch.as_tensor(np.repeat(self.start[None], self.horizon, 0), dtype=problem.dtype)
            ev = problem.evaluate({'x': x0})
        self.constant = float(sum(getattr(w, k) * float(ev.terms[k])
                                  for k in PERSON_TERMS if k in ev.terms))
        if w.human_robot > 0 and 'joint_points' in ev.aux:
            self.joint_points = ev.aux['joint_points'].to(torch.float64).numpy()[
                ..., :self.planar_dims]                                     # (T, P, dims)
            self.margin = problem.human_robot_margin()
        self.scene = problem.scene if problem.scene is not None and w.robot_obstacle > 0 else None
        if self.scene is not None:
            self.w_obstacle = w.robot_obstacle
            self.alpha = cfg.alpha
            self.radius = task.radius
            # In the problem's dtype, as evaluate has it: a potential that overflows
            # there (alpha x penetration past ~88 in float32) trips the solver's guard.
            self.dtype = problem.dtype
            self.start_point = problem._robot_start_point

    # ------------------------------------------------------------------ values
    def value(self, x) -> np.ndarray:
        """Costs of trajectories ``x`` (..., T, nq) -> (...)."""
        x = _array(x)
        lead = x.shape[:-2]
        x = x.reshape((-1, self.horizon, self.nq))
        points = self.robot.positions(x)[:, :, self.frame]                  # (B, T, 3)
        total = np.full(len(x), self.constant)
        e = x - self.start
        for matrix in (self.smooth, self.velocity):
            if matrix is not None:
                total += (e * np.matmul(matrix, e)).sum((-1, -2))
        if self.goal is not None:
            res = points[:, -1, :self.goal.size] - self.goal
            total += self.w_goal * (res * res).sum(-1)
        if self.step_limit is not None:
            excess = np.maximum(np.abs(_steps(e)) - self.step_limit, 0.0)
            total += self.w_speed * (excess * excess).sum((-1, -2))
        if self.joint_points is not None:
            diff = self.joint_points[None] - points[:, :, None, :self.planar_dims]
            gap = np.maximum(self.margin - np.linalg.norm(diff, axis=-1), 0.0)
            total += self.w_joint * (gap * gap).sum((-1, -2))
        if self.scene is not None:
            with torch.no_grad():
                for b in range(len(x)):
                    total[b] += self.w_obstacle * float(self._obstacle(
                        torch.from_numpy(points[b]).to(self.dtype)))
        return total.reshape(lead)

    def linearise(self, x) -> Tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """At one trajectory ``x`` (T, nq): (cost, exact gradient (T nq,), rows (m, T nq),
        rows^T rows (T nq, T nq)), the rows scaled by sqrt(2 lambda) so that a squared
        term is 1/2 |its scaled residuals|^2. ``rows^T rows`` is formed from the rows'
        structure (each touches one or two steps), not by a product of the rows."""
        x = _array(x).reshape(self.horizon, self.nq)
        T, nq = self.horizon, self.nq
        pos, jac = self.robot.positions_and_jacobians(x)
        points, jac = pos[:, self.frame], jac[:, self.frame]                # (T, 3), (T, 3, nq)
        e = x - self.start
        cost = self.constant
        grad = np.zeros((T, nq))
        rows = []
        normal = np.zeros((T, nq, T, nq))       # rows^T rows, by steps
        steps_t = np.arange(T)
        for matrix in (self.smooth, self.velocity):
            if matrix is not None:
                me = matrix @ e
                cost += float((e * me).sum())
                grad += 2.0 * me
        if self.goal is not None:
            dims = self.goal.size
            res = points[-1, :dims] - self.goal
            cost += self.w_goal * float(res @ res)
            grad[-1] += 2.0 * self.w_goal * jac[-1, :dims].T @ res
            r = np.zeros((dims, T, nq))
            r[:, -1] = math.sqrt(2.0 * self.w_goal) * jac[-1, :dims]
            rows.append(r.reshape(dims, -1))
            normal[-1, :, -1, :] += r[:, -1].T @ r[:, -1]
        if self.step_limit is not None:
            steps = _steps(e)
            excess = np.abs(steps) - self.step_limit
            t_idx, c_idx = np.nonzero(excess > 0)
            if len(t_idx):
                ex = excess[t_idx, c_idx]
                sign = np.sign(steps[t_idx, c_idx])
                cost += self.w_speed * float(ex @ ex)
                g = 2.0 * self.w_speed * ex * sign
                np.add.at(grad, (t_idx, c_idx), g)
                later = t_idx > 0
                np.add.at(grad, (t_idx[later] - 1, c_idx[later]), -g[later])
                s = math.sqrt(2.0 * self.w_speed)
                r = np.zeros((len(t_idx), T, nq))
                m = np.arange(len(t_idx))
                r[m, t_idx, c_idx] = s * sign
                r[m[later], t_idx[later] - 1, c_idx[later]] = -s * sign[later]
                rows.append(r.reshape(len(t_idx), -1))
                # each row is s sign (e_t - e_{t-1}) on coordinate c
                np.add.at(normal, (t_idx, c_idx, t_idx, c_idx), s * s)
                tl, cl = t_idx[later], c_idx[later]
                np.add.at(normal, (tl - 1, cl, tl - 1, cl), s * s)
                np.add.at(normal, (tl, cl, tl - 1, cl), -s * s)
                np.add.at(normal, (tl - 1, cl, tl, cl), -s * s)
        if self.joint_points is not None:
            dims = self.planar_dims
            diff = self.joint_points - points[:, None, :dims]                # (T, P, dims)
            dist = np.linalg.norm(diff, axis=-1)
            gap = np.maximum(self.margin - dist, 0.0)
            cost += self.w_joint * float((gap * gap).sum())
            # The gradient from every pair inside the margin (as autograd through
            # safe_norm gives it: 0 only at distance 0); rows where the normal is
            # well defined (as the generic rows).
            t_idx, p_idx = np.nonzero((dist < self.margin) & (dist > 0))
            if len(t_idx):
                unit = diff[t_idx, p_idx] / dist[t_idx, p_idx, None]         # (m, dims)
                # d gap / d p_robot = unit (from the robot towards the person)
                drow = np.einsum('md,mdq->mq', unit, jac[t_idx, :dims])      # (m, nq)
                np.add.at(grad, t_idx, 2.0 * self.w_joint * gap[t_idx, p_idx, None] * drow)
                keep = dist[t_idx, p_idx] > 1e-9
                m = int(keep.sum())
                r = np.zeros((m, T, nq))
                kept = math.sqrt(2.0 * self.w_joint) * drow[keep]             # (m, nq)
                r[np.arange(m), t_idx[keep]] = kept
                rows.append(r.reshape(m, -1))
                outer = np.zeros((T, nq, nq))
                np.add.at(outer, t_idx[keep], kept[:, :, None] * kept[:, None, :])
                normal[steps_t, :, steps_t, :] += outer
        if self.scene is not None:
            p = torch.from_numpy(points.copy()).to(self.dtype).requires_grad_(True)
            value = self._obstacle(p)
            value.backward()
            cost += self.w_obstacle * float(value.detach())
            grad += self.w_obstacle * np.einsum('td,tdq->tq', p.grad.double().numpy(), jac)
        u = np.concatenate(rows) if rows else np.zeros((0, T * nq))
        return cost, grad.reshape(-1), u, normal.reshape(T * nq, T * nq)

    def _obstacle(self, points: torch.Tensor) -> torch.Tensor:
        return costs.obstacle_cost(points, self.scene.sdf, self.alpha, self.start_point,
                                   self.radius)


def _array(x) -> np.ndarray:
    if torch.is_tensor(x):
        x = x.detach().cpu().to(torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


def _steps(e: np.ndarray) -> np.ndarray:
    """x_t - x_{t-1} along the time axis (-2) with x_{-1} = x_now (e_{-1} = 0)."""
    out = e.copy()
    out[..., 1:, :] -= e[..., :-1, :]
    return out


def robot_block(problem: 'MotionProblem') -> Optional[RobotBlockCost]:
    """The numpy robot block of ``problem``, or None where it does not apply."""
    return RobotBlockCost(problem) if RobotBlockCost.applies(problem) else None
