"""Gauss-Newton / Levenberg-Marquardt for c(delta, x), fast enough for every cycle.

Nearly every term of the paper's cost is a weighted sum of squared
residuals: control ||delta||^2, the goals ||p - p*||^2, the robot's
smoothness ||D (x - x_0)||^2 and the margin form of the human-robot term
max(0, m - d)^2. For such a cost the Gauss-Newton model

    c(v + d) ~ c(v) + g^T d + 1/2 d^T H d,   H = D_0 + U^T U

is accurate, and its minimiser d = -(H + mu I)^-1 g reaches in one to three
steps what L-BFGS reaches in tens of evaluations. Here

* ``g`` is the exact gradient of the whole cost (every term, the
  exponential obstacle terms included), from one backward pass;
* ``D_0`` holds the terms that are linear in the variables, exactly:
  2 lambda_1 B^T B for delta (B = I, or the knot interpolation) and
  2 lambda_6 D^T D (+ the velocity term's 2 lambda_v D_1^T D_1) for the robot
  trajectory, each a small matrix times the identity over the coordinates;
* ``U`` has one row per nonlinear residual, scaled by sqrt(2 lambda):
  the human goal's rows are exact, from a batched pass (row 0 of the batch
  is the cost, rows 1..k each one goal coordinate, all differentiated by the
  same backward pass, so they cost about one rollout); the robot goal and the
  robot side of the human-robot rows come from Pinocchio's Jacobians; the
  human side of the human-robot rows (c_j sees the human as a rigid body
  moved by its base, see ``MotionProblem._human_points_for_joint``) takes
  the base translation's direct path (delta_k shifts every later key point
  by its base part) and leaves out the network's reaction: an approximation
  of H only, g stays exact, so the iteration still converges to a minimum
  of the true cost;
* the step solves (D_0 + mu I + U^T U) d = -g by the Woodbury identity: only
  an m x m system for m residual rows, whatever the number of variables;
  a robot block (the robot alone, the person held: :mod:`.robot_block`, in
  numpy, without autograd) solves the n x n system by Cholesky instead, since
  c_j's margin can have hundreds of rows for its 180 variables.

Online, a goal-only cycle can start from the goal rows an earlier cycle ended
with (carried rows: one plain rollout instead of a forward and backward
pass); probes in that rollout (``carried_probes``) correct them where the
network's sensitivity moved (:func:`_probe_directions`).

A step is kept when the cost evaluated at the new point (one plain rollout)
is lower, and mu shrinks; otherwise mu grows and the step is solved again.
Budgets: ``max_iterations`` linearisations, ``max_evaluations`` rollouts
and ``wall_time`` seconds (no pass is started that the measured pass times
say would overrun it, but for the first trial step of a solve that did not
start from carried rows). The point returned has always been evaluated, so
its cost and states are exact. The guard is that of :mod:`.solver`:
non-finite values return the fallback.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Dict, List, Mapping, Optional, Tuple

import torch

from .config import SolverConfig
from .robot_block import robot_block
from .solver import Evaluation, SolveResult, Variables

if TYPE_CHECKING:  # pragma: no cover
    from .problem import MotionProblem

MU_MIN = 1e-9
MU_MAX = 1e9
MAX_RETRIES = 10
MU_GROWTH = 8.0
MAX_DELTA_STEP = 0.05   # per iteration, m or rad per frame
HUMAN_BLOCK_PASSES = 3.5
# Share of a joint solve's remaining budget its robot block gets: the robot's steps
# need no network pass and converge within it (joint cost_ratio 1.00 in `hmp bench`);
# the rest stays for the person's block.
ROBOT_BLOCK_SHARE = 0.3


def knot_basis(horizon: int, knots: int, dtype=torch.float64) -> Optional[torch.Tensor]:
    """(T, K) linear interpolation from K knots spread over T steps (None: K = 0 or >= T)."""
    if knots == 0 or knots >= horizon:
        return None
    if knots < 2:
        raise ValueError(f'knots must be 0 or at least 2, got {knots}')
    t = torch.arange(horizon, dtype=dtype)[:, None]
    tau = torch.linspace(0, horizon - 1, knots, dtype=dtype)[None, :]
    spacing = (horizon - 1) / (knots - 1)
    return (1 - (t - tau).abs() / spacing).clamp_min(0)


@dataclass
class _Linearisation:
    cost: float
    grad: torch.Tensor        # (n,) float64, exact gradient in the solver's variables
    rows: torch.Tensor        # (m, n) float64, scaled residual Jacobian rows
    evaluation: Evaluation
    base_jacobian: Optional[torch.Tensor] = None   # (nz, T, 2): d human base xy / d z (FD mode)
    # rows^T rows (n, n), where formed (a robot block): the step then solves the
    # n x n system itself, whatever the number of rows.
    normal: Optional[torch.Tensor] = None


BASE_XY = (0, 1)
FD_STEP = 1e-3   # finite-difference step of the base-xy parameters (m per frame)


class _Layout:
    """The solver's flat variable vector: z (K, C) for delta, then x (T, nq).

    delta = B z on the C channels ``channels`` (all 66, or the base's x, y),
    zero on the others. With all channels the human goal's rows come from a
    batched backward pass; with the base's x, y (a few parameters) every
    human-side row comes from finite differences in the same batched pass,
    which captures the network's reaction to a push (a person pushed sideways
    keeps some of the push as momentum).
    """

    def __init__(self, problem: 'MotionProblem', basis: Optional[torch.Tensor],
                 channels: Tuple[int, ...]):
        self.basis = basis
        # delta = s * (B z) per channel with s = 1 / sqrt(c_c's channel weight), so
        # that c_c is lambda_1 ||B z||^2 in z whatever the weights (the prior's form).
        weights = problem.control_weights
        self.scale = None if weights is None else weights[list(channels)].rsqrt()
        self.horizon = problem.horizon
        self.channels = tuple(channels)
        self.finite_differences = len(self.channels) < 66
        self.nz = 0
        self.knots = self.horizon if basis is None else basis.shape[1]
        if problem.optimize_human:
            self.nz = self.knots * len(self.channels)
        self.nq = problem.robot.robot.nq if problem.optimize_robot else 0
        self.nx = self.horizon * self.nq
        self.n = self.nz + self.nx

    def delta(self, z: torch.Tensor) -> torch.Tensor:
        """(..., K, C) -> (..., T, 66)."""
        inner = z if self.basis is None else torch.einsum('tk,...kc->...tc',
                                                          self.basis.to(z.dtype), z)
        if self.scale is not None:
            inner = inner * self.scale.to(z.dtype)
        if len(self.channels) == 66:
            return inner
        out = torch.zeros(inner.shape[:-1] + (66,), dtype=z.dtype)
        out[..., list(self.channels)] = inner
        return out

    def z_from_delta(self, delta: torch.Tensor) -> torch.Tensor:
        picked = delta[:, list(self.channels)]
        if self.scale is not None:
            picked = picked / self.scale.to(picked.dtype)
        if self.basis is None:
            return picked.clone()
        b = self.basis.to(torch.float64)
        z = torch.linalg.lstsq(b, picked.to(torch.float64)).solution
        return z.to(delta.dtype)

    def z_rows(self, delta_rows: torch.Tensor) -> torch.Tensor:
        """(m, T, 66) rows in delta -> (m, K, C) rows in z (chain rule through B)."""
        picked = delta_rows[..., list(self.channels)]
        if self.scale is not None:
            picked = picked * self.scale.to(picked.dtype)
        if self.basis is None:
            return picked
        return torch.einsum('tk,mtc->mkc', self.basis.to(delta_rows.dtype), picked)

    def rows_in_delta_units(self, rows: torch.Tensor) -> torch.Tensor:
        """(m, n) rows over z -> the same over delta's own units (z's columns
        divided by their channel's s): what a solve hands on, so that the next
        one reads them right whatever its channel weights (they follow a gate)."""
        return self._rows_per_channel(rows, divide=True)

    def rows_in_z(self, rows: torch.Tensor) -> torch.Tensor:
        """The inverse of :meth:`rows_in_delta_units`, for this layout's s."""
        return self._rows_per_channel(rows, divide=False)

    def _rows_per_channel(self, rows: torch.Tensor, divide: bool) -> torch.Tensor:
        if self.scale is None or self.nz == 0:
            return rows
        s = self.scale.to(rows.dtype)
        out = rows.clone()
        block = out[:, :self.nz].reshape(rows.shape[0], self.knots, len(self.channels))
        block.div_(s) if divide else block.mul_(s)
        return out

    def largest_delta(self, dz: torch.Tensor) -> float:
        """The largest entry of delta's change for a change ``dz`` of z (flat): knots
        bound their interpolation, so the knots' values, in delta's units."""
        dz = dz.reshape(-1, len(self.channels))
        if self.scale is not None:
            dz = dz * self.scale.to(dz.dtype)
        return float(dz.abs().max())

    def flat(self, z: Optional[torch.Tensor], x: Optional[torch.Tensor]) -> torch.Tensor:
        parts = []
        if self.nz:
            parts.append(z.reshape(-1).to(torch.float64))
        if self.nx:
            parts.append(x.reshape(-1).to(torch.float64))
        return torch.cat(parts)

    def split(self, v: torch.Tensor) -> Tuple[Optional[torch.Tensor], Optional[torch.Tensor]]:
        z = v[:self.nz].reshape(self.knots, len(self.channels)) if self.nz else None
        x = v[self.nz:].reshape(self.horizon, self.nq) if self.nx else None
        return z, x

    def variables(self, z, x, dtype) -> Variables:
        out = {}
        if self.nz:
            out['delta'] = self.delta(z.to(dtype))
        if self.nx:
            out['x'] = x.to(dtype)
        return out


class _Prior:
    """D_0 + mu I: block matrices M (small) times the identity over coordinates."""

    def __init__(self, layout: _Layout, problem: 'MotionProblem'):
        w = problem.config.weights
        self.layout = layout
        self.mz = None
        self.mx = None
        self._robot_matrix: Optional[torch.Tensor] = None
        if layout.nz:
            b = layout.basis if layout.basis is not None else None
            btb = torch.eye(layout.knots, dtype=torch.float64) if b is None else b.T @ b
            self.mz = 2 * w.control * btb
        if layout.nx:
            k = problem._K.to(torch.float64) if w.robot_smoothness > 0 else None
            if k is not None and problem.config.smoothness != 'free_end':
                # The printed K is indefinite: its second-difference part D^T D instead.
                from .costs import smoothness_matrix
                k = smoothness_matrix(layout.horizon, 'free_end', torch.float64)
            self.mx = (2 * w.robot_smoothness * k) if k is not None else \
                torch.zeros(layout.horizon, layout.horizon, dtype=torch.float64)
            if w.robot_velocity > 0:
                from .costs import velocity_matrix
                self.mx = self.mx + 2 * w.robot_velocity * velocity_matrix(layout.horizon)

    def inverse(self, damping: Tuple[float, float]
                ) -> Tuple[Optional[torch.Tensor], Optional[torch.Tensor]]:
        """(M + damping I)^-1 of each block (absolute damping per block)."""
        inv = []
        for m, d in zip((self.mz, self.mx), damping):
            if m is None:
                inv.append(None)
            else:
                inv.append(torch.linalg.inv(m + d * torch.eye(m.shape[0], dtype=m.dtype)))
        return inv[0], inv[1]

    def robot_matrix(self) -> torch.Tensor:
        """D_0's robot block over the flat x (T nq, T nq): M times the identity
        over the coordinates, formed once per solve."""
        if self._robot_matrix is None:
            eye = torch.eye(self.layout.nq, dtype=torch.float64)
            self._robot_matrix = torch.kron(self.mx, eye)
        return self._robot_matrix

    def scales(self) -> Tuple[float, float]:
        """Per block, the largest diagonal entry of D_0: mu is relative to it.

        Relative to the prior blocks only, not to U^T U: the robot goal's row
        alone has a diagonal entry 2 lambda_4 (about 2000) at the last step, and
        damping every robot coordinate by that would freeze the robot and hand
        all the avoidance to the human (whose delta can move cheaply).
        """
        out = []
        for m in (self.mz, self.mx):
            out.append(max(float(m.diagonal().max()), 1e-12) if m is not None else 1.0)
        return out[0], out[1]

    def apply_inverse(self, inv, v: torch.Tensor) -> torch.Tensor:
        """(D_0 + mu)^-1 applied to v (..., n)."""
        lay = self.layout
        iz, ix = inv
        lead = v.shape[:-1]
        parts = []
        if lay.nz:
            vz = v[..., :lay.nz].reshape(lead + (lay.knots, len(lay.channels)))
            parts.append(torch.einsum('ij,...jc->...ic', iz, vz).reshape(lead + (lay.nz,)))
        if lay.nx:
            vx = v[..., lay.nz:].reshape(lead + (lay.horizon, lay.nq))
            parts.append(torch.einsum('ij,...jc->...ic', ix, vx).reshape(lead + (lay.nx,)))
        return torch.cat(parts, dim=-1)


def _step(prior: _Prior, lin: _Linearisation, mu: float,
          max_robot_step: Optional[float] = None) -> torch.Tensor:
    """See :func:`_gauss_newton_step`; then the trust region (see below)."""
    d = _gauss_newton_step(prior, lin, mu)
    lay = prior.layout
    if lay.nz:
        # delta is a velocity correction (m or rad per frame): a step beyond
        # MAX_DELTA_STEP is far outside where the linearised network holds.
        biggest = lay.largest_delta(d[:lay.nz])
        if biggest > MAX_DELTA_STEP:
            d = d * (MAX_DELTA_STEP / biggest)
    if max_robot_step is None:
        return d
    largest = float(d[lay.nz:].abs().max()) if lay.nx else 0.0
    if lin.base_jacobian is not None and lay.nz:
        # The linear model's change of the human's base path, in metres.
        moved = torch.einsum('ftd,f->td', lin.base_jacobian, d[:lay.nz])
        largest = max(largest, float(moved.abs().max()))
    if largest > max_robot_step:
        d = d * (max_robot_step / largest)
    return d


def _gauss_newton_step(prior: _Prior, lin: _Linearisation, mu: float) -> torch.Tensor:
    """d = -(D_0 + mu S + U^T U)^-1 g by Woodbury (S: :meth:`_Prior.scales`).

    The trust region of :func:`_step`: the step is scaled down so that no robot
    coordinate, and (in the base-xy mode) no point of the human's base path
    by the linear model, moves further than ``max_robot_step`` (m or rad).
    The hinge of the human-robot term makes the model trustworthy only near
    the current trajectories; an unbounded first step out of a collision
    throws an agent into a far detour that later steps cannot undo.
    """
    if lin.normal is not None and prior.layout.nz == 0:
        # A robot block: many rows (one per pair inside c_j's margin), few variables.
        d0 = prior.robot_matrix()
        damping = mu * prior.scales()[1]
        h = d0 + damping * torch.eye(d0.shape[0], dtype=torch.float64) + lin.normal
        factor, info = torch.linalg.cholesky_ex(h)     # h is positive definite
        if int(info) == 0:
            return -torch.cholesky_solve(lin.grad[:, None], factor)[:, 0]
        return -torch.linalg.solve(h, lin.grad)
    inv = prior.inverse(tuple(mu * s for s in prior.scales()))
    y = prior.apply_inverse(inv, lin.grad)
    u = lin.rows
    if u.shape[0] == 0:
        d = -y
    else:
        w = prior.apply_inverse(inv, u)                       # rows: (D_0 + mu)^-1 u_i
        s = torch.eye(u.shape[0], dtype=u.dtype) + u @ w.T
        d = -(y - w.T @ torch.linalg.solve(s, u @ y))
    return d


def _linearise(problem: 'MotionProblem', layout: _Layout, z, x,
               prior: Optional[_Prior] = None) -> _Linearisation:
    """One batched forward and backward pass: cost, exact gradient, residual rows.

    Row 0 of the batch carries the whole cost (its backward pass gives the
    exact gradient). The other rows give the human-side Jacobian: one row per
    goal coordinate (backward pass) with all channels, one row per parameter
    (finite differences) with the base's x, y. A goal-only problem with its
    ``prior`` takes the cheaper :func:`_linearise_goal_only`.
    """
    if prior is not None and _goal_only(problem, layout):
        return _linearise_goal_only(problem, layout, prior, z)
    w = problem.config.weights
    dtype = problem.dtype
    human = problem.human
    variables: Dict[str, torch.Tensor] = {}
    states0 = None
    n_goal = n_fd = 0
    d_batch = states_b = None
    if layout.nz:
        delta = layout.delta(z.detach().to(dtype))
        has_goal = problem._human_goal is not None and w.goal > 0
        if layout.finite_differences:
            n_fd = layout.nz
            eye = torch.eye(n_fd, dtype=dtype).reshape(n_fd, layout.knots, len(layout.channels))
            extra = delta.unsqueeze(0) + layout.delta(FD_STEP * eye)
        else:
            n_goal = problem._human_goal.numel() if has_goal else 0
            extra = delta.unsqueeze(0).repeat(n_goal, 1, 1)
        d_batch = torch.cat((delta.unsqueeze(0), extra)).requires_grad_(True)
        states_b = _rollout_with_reference(human, d_batch).to(dtype)
        states0 = states_b[0]
        variables['delta'] = d_batch[0]
    x_leaf = None
    if layout.nx:
        x_leaf = x.detach().to(dtype).clone().requires_grad_(True)
        variables['x'] = x_leaf
    ev = problem.evaluate(variables, human_states=states0)
    seed = ev.total
    if n_goal:
        last = human.key_points_fn(states_b[1:, -1]).to(dtype)     # (n_goal, 9, 3)
        idx = torch.arange(n_goal)
        seed = seed + last[idx, human.goal_index, idx].sum()
    seed.backward()
    cost = float(ev.total.detach())

    grads, rows = [], []
    if layout.nz:
        grads.append(layout.z_rows(d_batch.grad[:1])[0].reshape(-1).to(torch.float64))
    if layout.nx:
        grads.append(x_leaf.grad.reshape(-1).to(torch.float64))
    grad = torch.cat(grads)

    fd_states = None
    if n_fd:
        with torch.no_grad():
            fd_states = ((states_b[1:] - states_b[:1]) / FD_STEP).to(torch.float64)  # (n_fd, T, 66)
    if layout.nz and problem._human_goal is not None and w.goal > 0:
        scale = math.sqrt(2 * w.goal)
        dims = problem._human_goal.numel()
        goal_rows = torch.zeros(dims, layout.n, dtype=torch.float64)
        if n_goal:
            j = layout.z_rows(d_batch.grad[1:1 + n_goal].to(torch.float64)) * scale
            goal_rows[:, :layout.nz] = j.reshape(n_goal, -1)
        else:
            with torch.no_grad():
                last = human.key_points_fn(states_b[:, -1]).to(torch.float64)[:, human.goal_index]
            goal_rows[:, :layout.nz] = scale * ((last[1:, :dims] - last[:1, :dims]) / FD_STEP).T
        rows.append(goal_rows)
    if problem.robot is not None:
        rows.extend(_robot_rows(problem, layout, ev, fd_states))
    u = torch.cat(rows) if rows else torch.zeros(0, layout.n, dtype=torch.float64)
    base_jacobian = None if fd_states is None else fd_states[..., :2]
    return _Linearisation(cost, grad, u, _detached(ev), base_jacobian)


def _linearise_block(block, x: torch.Tensor) -> _Linearisation:
    """:func:`_linearise` of a robot block (:mod:`.robot_block`): no autograd; the
    evaluation is formed once, for the point the solve returns."""
    cost, grad, rows, normal = block.linearise(x)
    return _Linearisation(cost, torch.from_numpy(grad), torch.from_numpy(rows), None,
                          normal=torch.from_numpy(normal))


def _linearise_goal_only(problem: 'MotionProblem', layout: _Layout, prior: _Prior,
                         z) -> _Linearisation:
    """:func:`_linearise` of a goal-only problem (control + goal): the goal rows
    from one batched pass, one row per goal coordinate, and the gradient from
    them. The cost is then quadratic in delta but for the goal point, so its
    gradient is the prior's term plus rows^T r (as :func:`_model_at` forms it):
    no batch row of its own and no backward pass through the kinematics of
    every step, only through the goal point's at the last one. The rows' own
    rollout evaluates the cost (they all hold the same delta)."""
    human = problem.human
    dtype = problem.dtype
    delta = layout.delta(z.detach().to(dtype))
    n_goal = problem._human_goal.numel()
    d_batch = delta.unsqueeze(0).repeat(n_goal, 1, 1).requires_grad_(True)
    states_b = _rollout_with_reference(human, d_batch).to(dtype)
    with torch.no_grad():
        ev = _detached(problem.evaluate({'delta': delta}, human_states=states_b[0].detach()))
    last = human.key_points_fn(states_b[:, -1]).to(dtype)     # (n_goal, 9, 3)
    idx = torch.arange(n_goal)
    last[idx, human.goal_index, idx].sum().backward()
    scale = math.sqrt(2 * problem.config.weights.goal)
    rows = torch.zeros(n_goal, layout.n, dtype=torch.float64)
    rows[:, :layout.nz] = (layout.z_rows(d_batch.grad.to(torch.float64)) * scale).reshape(n_goal, -1)
    model = _model_at(problem, layout, prior, rows, ev, layout.flat(z, None))
    if model is None:
        raise _Fallback('non-finite goal rows')
    return model


def _robot_rows(problem: 'MotionProblem', layout: _Layout, ev: Evaluation,
                fd_states: Optional[torch.Tensor]):
    """Rows of the robot goal and of the margin human-robot residuals."""
    w, cfg = problem.config.weights, problem.config
    task = problem.robot
    out = []
    x = ev.aux['x'].detach().to(torch.float64)
    robot_points = ev.aux['robot_points'].detach().to(torch.float64)       # (T, 3)
    jac = None
    if layout.nx:
        _, jac = task.robot.positions_and_jacobians(x.numpy())
        jac = torch.from_numpy(jac[:, task.frame_index])                  # (T, 3, nq)
    T = layout.horizon
    if layout.nx and problem._robot_goal is not None and w.robot_goal > 0:
        dims = problem._robot_goal.numel()
        r = torch.zeros(dims, layout.n, dtype=torch.float64)
        block = r[:, layout.nz:].view(dims, T, layout.nq)
        block[:, -1] = math.sqrt(2 * w.robot_goal) * jac[-1, :dims]
        out.append(r)
    if layout.nx and w.robot_speed > 0 and problem._step_limit is not None:
        # r = s (|x_t - x_{t-1}| - limit) where positive: rows on x_t and x_{t-1}.
        prev = torch.cat((problem._robot_start.to(torch.float64)[None], x[:-1]), 0)
        steps = x - prev
        limit = problem._step_limit.to(torch.float64)[None]
        active = torch.nonzero(steps.abs() > limit)
        if len(active):
            m = len(active)
            s = math.sqrt(2 * w.robot_speed)
            sign = torch.sign(steps[active[:, 0], active[:, 1]])
            r = torch.zeros(m, layout.n, dtype=torch.float64)
            block = r[:, layout.nz:].view(m, T, layout.nq)
            block[torch.arange(m), active[:, 0], active[:, 1]] = s * sign
            later = active[:, 0] > 0
            idx = torch.nonzero(later)[:, 0]
            block[idx, active[idx, 0] - 1, active[idx, 1]] = -s * sign[idx]
            out.append(r)
    hr = cfg.human_robot
    if 'joint_points' in ev.aux and w.human_robot > 0 and hr.form == 'margin':
        points = ev.aux['joint_points'].detach().to(torch.float64)         # (T, P, 3)
        dims = 2 if hr.planar else 3
        diff = points[..., :dims] - robot_points[:, None, :dims]          # (T, P, dims)
        dist = diff.norm(dim=-1)
        margin = problem.human_robot_margin()
        active = torch.nonzero((dist < margin) & (dist > 1e-9))
        if len(active):
            s = math.sqrt(2 * w.human_robot)
            t_idx, p_idx = active[:, 0], active[:, 1]
            normal = diff[t_idx, p_idx] / dist[t_idx, p_idx, None]         # (m, dims)
            m = len(active)
            r = torch.zeros(m, layout.n, dtype=torch.float64)
            if layout.nx:
                # r = s (margin - |p_h - p_r|): dr/dp_r = s n
                block = r[:, layout.nz:].view(m, T, layout.nq)
                block[torch.arange(m), t_idx] = s * torch.einsum('md,mdq->mq', normal,
                                                                 jac[t_idx, :dims])
            if layout.nz and fd_states is not None and problem.config.human_robot.human_points == 'rigid':
                # dr/dp_h = -s n; the rigid body moves with the base: its Jacobian
                # from the finite differences (n_fd, T, 66) of the base translation.
                base = fd_states[:, t_idx, :dims]                            # (n_fd, m, dims)
                r[:, :layout.nz] = (-s * torch.einsum('md,fmd->mf', normal, base))
            elif layout.nz:
                # dr/dp_h = -s n; the key point's base part moves with delta_k for k <= t
                # (the direct path; the network's reaction is left out of H).
                rows_delta = torch.zeros(m, T, 66, dtype=torch.float64)
                steps = torch.arange(T)[None, :] <= t_idx[:, None]          # (m, T)
                rows_delta[..., :dims] = (-s * normal)[:, None, :] * steps[..., None]
                r[:, :layout.nz] = layout.z_rows(rows_delta).reshape(m, -1)
            out.append(r)
    return out


def _detached(ev: Evaluation) -> Evaluation:
    return Evaluation(ev.total.detach(), {k: v.detach() for k, v in ev.terms.items()},
                      {k: v.detach() if torch.is_tensor(v) else v for k, v in ev.aux.items()})


def _terms(ev: Evaluation) -> Dict[str, float]:
    return {k: float(v) for k, v in ev.terms.items()}


BASE_XY_KNOTS = 6   # knots of the base-xy delta when delta_knots is 0


def _channels(config: SolverConfig) -> Tuple[int, ...]:
    return BASE_XY if config.delta_channels == 'base_xy' else tuple(range(66))


def _solve_layout(problem: 'MotionProblem', config: SolverConfig) -> _Layout:
    channels = _channels(config)
    knots = config.delta_knots
    if len(channels) < 66 and knots == 0:
        knots = BASE_XY_KNOTS
    basis = knot_basis(problem.horizon, knots) if problem.optimize_human else None
    return _Layout(problem, basis, channels)


def is_goal_only(problem: 'MotionProblem', config: SolverConfig = SolverConfig()) -> bool:
    """Whether a solve of ``problem`` with ``config`` is goal-only (control + one
    human goal): the problems whose goal rows carry from cycle to cycle."""
    return _goal_only(problem, _solve_layout(problem, config))


def goal_rows_at(problem: 'MotionProblem', delta: torch.Tensor,
                 config: SolverConfig = SolverConfig()) -> Optional[torch.Tensor]:
    """The exact goal rows at ``delta`` (one batched forward and backward pass)
    in the layout a solve of ``problem`` with ``config`` uses, for its
    ``goal_rows`` argument; None unless the problem is goal-only.

    The preparation phase of a real-time iteration: run after a cycle's
    result is out, at its solution, it gives the next cycle fresh rows (one
    frame's history behind) so that the next cycle need not linearise.
    """
    layout = _solve_layout(problem, config)
    if not _goal_only(problem, layout):
        return None
    z = layout.z_from_delta(torch.as_tensor(delta).detach().to(problem.dtype))
    try:      # non-finite rows raise _Fallback (_model_at)
        rows = _linearise_goal_only(problem, layout, _Prior(layout, problem), z).rows
    except _Fallback:
        return None
    return layout.rows_in_delta_units(rows)


def solve_gauss_newton(problem: 'MotionProblem', init: Mapping[str, torch.Tensor],
                       fallback: Mapping[str, torch.Tensor],
                       config: SolverConfig = SolverConfig(),
                       goal_rows: Optional[torch.Tensor] = None,
                       goal_point: Optional[torch.Tensor] = None) -> SolveResult:
    """Minimise ``problem`` from ``init``; see the module docstring.

    ``goal_rows``: the previous cycle's :attr:`SolveResult.goal_rows`. Where
    ``config.carries_goal_rows()`` a goal-only solve then starts from them (one
    plain rollout at ``init``) instead of a linearisation; if that first step
    does not lower the cost, the solve linearises as usual. ``goal_point``
    (with ``goal_rows`` and ``config.speculative_step``): where the goal key
    point of ``init`` is expected (the previous solution's, carried on). The
    first trial steps are then taken from that expectation in the same
    batched rollout that evaluates ``init``, a speculative step: kept if it
    lowers the true cost there, else the step is taken again from the true
    goal point (a rollout more). Off by default: near convergence the
    expectation's error is as large as the residual it stands for (measured
    on the bench's reaching clips: cycles 9 ms faster at the median, the
    published goal error 2.6 x as large).
    """
    if problem.optimize_human and problem.optimize_robot:
        return _solve_blocks(problem, init, fallback, config)
    start = time.perf_counter()
    dtype = problem.dtype
    layout = _solve_layout(problem, config)
    prior = _Prior(layout, problem)
    goal_only = _goal_only(problem, layout)
    # The robot alone (the person held): its cost, gradient and rows in numpy.
    block = robot_block(problem) if layout.nz == 0 and config.robot_block else None
    carried = None
    if goal_only and config.carries_goal_rows() and goal_rows is not None \
            and tuple(goal_rows.shape) == (problem._human_goal.numel(), layout.n) \
            and bool(torch.isfinite(goal_rows).all()):
        carried = layout.rows_in_z(goal_rows.to(torch.float64))
    # Probes widen the start point's batch (a few ms on a 2-core CPU): only where
    # the budget has room for them (solver.carried_probes_min_budget).
    probes = config.carried_probes if config.wall_time is None \
        or config.wall_time >= config.carried_probes_min_budget else 0
    speculated = None
    if carried is not None and goal_point is not None and config.speculative_step:
        point = torch.as_tensor(goal_point, dtype=torch.float64).reshape(-1)
        if point.numel() == problem._human_goal.numel() and bool(torch.isfinite(point).all()):
            speculated = point
    z = layout.z_from_delta(init['delta'].to(dtype)) if layout.nz else None
    x = init['x'].to(dtype) if layout.nx else None
    max_evals = config.max_evaluations or int(math.ceil(2.5 * config.max_iterations)) + 1
    mu = config.damping
    evaluations = iterations = 0
    status, reason = None, ''
    cost_initial = math.nan
    best_v = best_ev = None
    best_cost = math.inf
    model_rows = None      # goal rows at best_v (goal-only problems)
    linearisations = 0
    t_lin = t_eval = 0.0   # measured durations of a linearisation and of an evaluation
    picked = 1.0           # a robot block: the damping factor of the trial kept

    def over_budget(extra: float) -> bool:
        return (config.wall_time is not None
                and time.perf_counter() - start + extra > config.wall_time)

    batched_trials = layout.nx == 0 and problem.human is not None and problem.human.batched

    def trial_steps(model: _Linearisation, damping: float, carried: bool = False
                    ) -> List[torch.Tensor]:
        if block is not None:
            return [_step(prior, model, damping * m, config.max_robot_step)
                    for m in BLOCK_DAMPINGS]
        d = _step(prior, model, damping, config.max_robot_step)
        if not batched_trials:
            return [d]
        scales, dampings = TRIAL_SETS[config.carried_trial_steps if carried
                                      else config.trial_steps]
        return [s * d for s in scales] + \
            [_step(prior, model, damping * m, config.max_robot_step) for m in dampings]

    def evaluate(v0: torch.Tensor, model: _Linearisation, damping: float, carried: bool = False
                 ) -> Tuple[torch.Tensor, torch.Tensor, Evaluation, float]:
        """The best of the trial steps from ``v0`` (:data:`TRIAL_SCALES` of the
        damped step, and the same step damped :data:`TRIAL_DAMPING` times more)
        in one batched rollout, or the damped step alone:
        (point, step taken, evaluation, cost). ``carried``: a model of carried
        goal rows (``solver.carried_trial_steps`` candidates)."""
        nonlocal t_eval, evaluations
        t0 = time.perf_counter()
        steps = trial_steps(model, damping, carried)
        d = steps[0]
        if block is not None:       # the numpy robot block: costs only (evaluation: None)
            found = [None] * len(steps)
            costs_found = [float(c) for c in block.value(
                torch.stack([layout.split(v0 + step)[1] for step in steps]))]
        else:
            with torch.no_grad():
                if len(steps) == 1:
                    zz, xx = layout.split(v0 + d)
                    found = [_detached(problem.evaluate(layout.variables(zz, xx, dtype)))]
                else:
                    found = _evaluate_batch(problem, layout, [v0 + step for step in steps],
                                            dtype)
            costs_found = [float(ev.total) for ev in found]
        t_eval = time.perf_counter() - t0
        evaluations += 1
        finite = [i for i, c in enumerate(costs_found) if math.isfinite(c)]
        i = min(finite, key=lambda j: costs_found[j]) if finite else 0
        if block is not None:
            nonlocal picked
            picked = BLOCK_DAMPINGS[i]
        return v0 + steps[i], steps[i], found[i], costs_found[i]

    v = layout.flat(z, x)
    try:
        while True:
            if iterations >= config.max_iterations:
                status, reason = 'max_iterations', f'iteration budget of {config.max_iterations} reached'
                break
            if evaluations >= max_evals:
                status, reason = 'max_evaluations', f'evaluation budget of {max_evals} reached'
                break
            if best_v is not None and over_budget(t_lin + t_eval):
                status, reason = 'time_budget', f'wall-time budget of {config.wall_time:g} s reached'
                break
            t0 = time.perf_counter()
            zz, xx = layout.split(v)
            from_carried = carried is not None
            speculative = None
            if from_carried and speculated is not None and batched_trials:
                lin, speculative = _speculative_carried_step(
                    problem, layout, prior, v, carried, speculated,
                    lambda model: trial_steps(model, mu, carried=True), dtype)
                t_eval = time.perf_counter() - t0
                carried = None
            elif from_carried:
                lin = _carried_linearisation(problem, layout, prior, zz, v, carried, probes)
                t_eval = time.perf_counter() - t0
                carried = None
            else:
                lin = _linearise_block(block, xx) if block is not None else \
                    _linearise(problem, layout, zz, xx, prior)
                t_lin = time.perf_counter() - t0
                linearisations += 1
            evaluations += 1
            if not math.isfinite(lin.cost) or not torch.isfinite(lin.grad).all() \
                    or not torch.isfinite(lin.rows).all():
                raise _Fallback(f'non-finite cost or gradient at evaluation {evaluations}')
            if best_v is None:
                cost_initial = lin.cost
                best_v, best_ev, best_cost = v, lin.evaluation, lin.cost
            if goal_only:
                model_rows = lin.rows
            accepted = False
            if speculative is not None:
                trial, d, ev, value = speculative
                if math.isfinite(value) and value < lin.cost:
                    accepted = True
                    v, best_v, best_ev, best_cost = trial, trial, ev, value
                    mu = max(mu / 3, MU_MIN)
            # A carried model gets one try: if its step fails, linearise exactly.
            waited = False      # the carried trial left out for the budget
            for attempt in range(0 if accepted else 1 if from_carried else MAX_RETRIES):
                # A solve gets its first trial step whatever the clock says, but for one
                # from carried rows under carried_first_trial 'within_budget': its start
                # point is the previous solution on this cycle's data, publishable as it is.
                first = iterations == 0 and attempt == 0 and not (
                    from_carried and config.carried_first_trial == 'within_budget')
                if evaluations >= max_evals or (over_budget(t_eval) and not first):
                    waited = from_carried and evaluations < max_evals
                    break
                trial, d, ev, value = evaluate(v, lin, mu, from_carried)
                if math.isfinite(value) and value < lin.cost:
                    accepted = True
                    v, best_v, best_ev, best_cost = trial, trial, ev, value
                    mu = max(mu * picked / 3, MU_MIN)
                    break
                if mu >= MU_MAX:
                    break       # a retry would try the same candidates again
                mu = min(mu * (BLOCK_DAMPINGS[-1] if block is not None else 1.0) * MU_GROWTH,
                         MU_MAX)
            if waited:
                # The rows stay those of the start point, for the next cycle.
                status, reason = 'time_budget', f'wall-time budget of {config.wall_time:g} s ' \
                    'left no room for the carried step'
                break
            if from_carried and not accepted:
                # Not carried on: the next solve linearises (if this one cannot).
                model_rows = None
                continue
            iterations += 1
            if accepted and goal_only:
                model_rows = _broyden(problem, lin.rows, d, lin.evaluation, best_ev)
                # Cheap further steps on the same linearisation: the goal rows are
                # corrected along each step taken (Broyden), the rest of the model
                # is exact; each step costs one rollout, not a backward pass.
                for _ in range(config.secant_steps):
                    if evaluations >= max_evals or over_budget(t_eval):
                        break
                    model = _model_at(problem, layout, prior, model_rows, best_ev, best_v)
                    if model is None:
                        break
                    trial, step, ev, value = evaluate(v, model, mu, from_carried)
                    if not (math.isfinite(value) and value < best_cost):
                        break
                    small = best_cost - value <= config.tolerance_cost * max(best_cost, 1e-12)
                    model_rows = _broyden(problem, model_rows, step, best_ev, ev)
                    v, best_v, best_ev, best_cost = trial, trial, ev, value
                    if small:
                        break
            if not accepted:
                if evaluations >= max_evals:
                    status, reason = 'max_evaluations', f'evaluation budget of {max_evals} reached'
                elif over_budget(t_eval):
                    status, reason = 'time_budget', f'wall-time budget of {config.wall_time:g} s reached'
                else:
                    status, reason = 'stalled', 'no damped step lowers the cost'
                break
            if lin.cost - best_cost <= config.tolerance_cost * max(lin.cost, 1e-12):
                status, reason = 'converged', 'relative cost decrease below tolerance'
                break
    except _Fallback as err:
        status, reason = 'fallback', str(err)

    if status == 'fallback' or best_v is None:
        return _fallback_result(problem, fallback, iterations, evaluations, start, cost_initial,
                                reason or 'no evaluation')
    zz, xx = layout.split(best_v)
    values = {k: t.detach().clone() for k, t in layout.variables(zz, xx, dtype).items()}
    if block is not None:      # the terms and trajectories of the point returned
        with torch.no_grad():
            best_ev = _detached(problem.evaluate(values))
        best_cost = float(best_ev.total)
    if model_rows is not None:
        model_rows = layout.rows_in_delta_units(model_rows) \
            if bool(torch.isfinite(model_rows).all()) else None
    return SolveResult(status, iterations, evaluations, time.perf_counter() - start, cost_initial,
                       best_cost, False, reason, values, _terms(best_ev), best_ev.aux,
                       model_rows, linearisations)


class _Fallback(Exception):
    pass


# Trial steps tried at once (one batched rollout: its cost is set by the
# network's weights, hardly by the batch): shares of the damped step, for a
# model that overshoots, and the step damped this many times more (towards
# the gradient), for a model whose direction is off (a carried one, say).
TRIAL_SCALES = (1.0, 0.5, 0.25)
TRIAL_DAMPING = (1e3, 1e6)
# solver.trial_steps -> (scales of the damped step, further dampings) of a trial batch.
# Each candidate is a batch row, and with the native rollout a row costs about
# its share of a pass (hmp_ros/model/native), so fewer rows are a shorter pass.
TRIAL_SETS = {5: (TRIAL_SCALES, TRIAL_DAMPING), 3: ((1.0, 0.5), (1e3,)), 1: ((1.0,), ())}
# A robot block's trials (numpy, a fraction of a millisecond each): the step at these
# multiples of the current damping, the next damping from the one kept. Its terms
# are near-quadratic but for the stiff hinges (c_j's margin, the speed limit), so
# the best damping moves by orders of magnitude between iterations.
BLOCK_DAMPINGS = (1e-3, 1.0, 1e3)


def _evaluate_batch(problem: 'MotionProblem', layout: _Layout, points, dtype) -> list:
    """Evaluations of human-only points from one batched rollout."""
    deltas = []
    for point in points:
        zz, _ = layout.split(point)
        deltas.append(layout.delta(zz.to(dtype)))
    # The network's own prediction rides in the same pass if the task lacks it.
    states = _rollout_with_reference(problem.human, torch.stack(deltas)).to(dtype)
    points = problem.human.key_points_fn(states)           # one kinematics pass for all
    return [_detached(problem.evaluate({'delta': d}, human_states=s, human_key_points=p))
            for d, s, p in zip(deltas, states, points)]


def _goal_only(problem: 'MotionProblem', layout: _Layout) -> bool:
    """Whether the cost is control + human goal alone (the rows then hold all of it)."""
    w = problem.config.weights
    return (layout.nz > 0 and layout.nx == 0 and not layout.finite_differences
            and problem.robot is None and problem._human_goal is not None and w.goal > 0
            and (problem.scene is None or w.obstacle == 0))


def _goal_point(problem: 'MotionProblem', ev: Evaluation) -> torch.Tensor:
    dims = problem._human_goal.numel()
    return ev.aux['key_points'][-1, problem.human.goal_index, :dims].to(torch.float64)


def _broyden(problem: 'MotionProblem', rows: torch.Tensor, step: torch.Tensor,
             before: Evaluation, after: Evaluation) -> torch.Tensor:
    """Goal rows corrected (rank one) to reproduce the goal point's actual change
    from ``before`` to ``after`` = before + ``step``: the rows at ``after``."""
    size = float(step @ step)
    if not size > 0:
        return rows
    scale = math.sqrt(2 * problem.config.weights.goal)
    change = scale * (_goal_point(problem, after) - _goal_point(problem, before))
    return rows + torch.outer(change - rows @ step, step) / size


def _model_at(problem: 'MotionProblem', layout: _Layout, prior: _Prior, rows: torch.Tensor,
              ev: Evaluation, v: torch.Tensor,
              point: Optional[torch.Tensor] = None) -> Optional[_Linearisation]:
    """The Gauss-Newton model of a goal-only problem at ``v`` (evaluated in ``ev``)
    from goal rows there: the control term is exact (linear), the goal term's
    gradient is rows^T r, r from the goal point of ``ev`` (or ``point``, an
    expected one, with ``ev`` None)."""
    scale = math.sqrt(2 * problem.config.weights.goal)
    z, _ = layout.split(v)
    control = torch.einsum('ij,jc->ic', prior.mz, z.to(torch.float64)).reshape(-1)
    target = problem._human_goal.reshape(-1).to(torch.float64)
    at = _goal_point(problem, ev) if point is None else point
    grad = control + rows.T @ (scale * (at - target))
    if not (torch.isfinite(grad).all() and torch.isfinite(rows).all()):
        return None
    return _Linearisation(math.nan if ev is None else float(ev.total), grad, rows, ev)


def _speculative_carried_step(problem: 'MotionProblem', layout: _Layout, prior: _Prior,
                              v: torch.Tensor, rows: torch.Tensor, point: torch.Tensor,
                              steps_of, dtype):
    """The carried model at ``v`` and, from the same batched rollout, the best of
    the trial steps taken from the expected goal point ``point``:
    (model, (point, step, evaluation, cost)); the second is None when no
    step could be formed. ``steps_of(model)`` gives the trial steps."""
    expected = _model_at(problem, layout, prior, rows, None, v, point)
    steps = [] if expected is None else steps_of(expected)
    with torch.no_grad():
        found = _evaluate_batch(problem, layout, [v] + [v + s for s in steps], dtype)
    model = _model_at(problem, layout, prior, rows, found[0], v)
    if model is None:
        raise _Fallback('non-finite carried goal model')
    if not steps:
        return model, None
    costs = [float(ev.total) for ev in found[1:]]
    finite = [i for i, c in enumerate(costs) if math.isfinite(c)]
    if not finite:
        return model, None
    i = min(finite, key=lambda j: costs[j])
    return model, (v + steps[i], steps[i], found[1 + i], costs[i])


def _rollout_with_reference(human, batch: torch.Tensor) -> torch.Tensor:
    """``human.batch_rollout(batch)`` (B, T, 66; row 0 the current delta), filling in
    what the task still lacks from the same batched pass (a batch row costs far
    less than a rollout of its own: the weights, not the batch, bound a step):

    * ``human.reference_states``, the network's own prediction (delta = 0): row 0
      when delta is zero, else one more zero row, unless the rollout adds and
      stores that row itself (``stores_reference``, OffLimbFromNetwork);
    * ``human.companion_states``: the rows of ``human.companion_deltas``, for the
      companion histories of the rollout (e.g. frames still owed an answer).
    """
    if not human.batched:
        return human.batch_rollout(batch)
    # A blending rollout (OffLimbFromNetwork) adds and stores its own zero row; one
    # more here would roll the same row out twice.
    need_reference = human.reference_states is None \
        and not getattr(human.rollout, 'stores_reference', False)
    need_companions = human.companion_deltas is not None and human.companion_states is None \
        and hasattr(human.rollout, 'rollout_with_companions')
    if not (need_reference or need_companions):
        return human.batch_rollout(batch)
    rows, reference_row = batch, 0
    if need_reference and bool(batch[0].detach().any()):
        rows, reference_row = torch.cat((batch, torch.zeros_like(batch[:1]))), batch.shape[0]
    if need_companions:
        states, companions = human.rollout.rollout_with_companions(rows, human.companion_deltas)
        human.companion_states = companions.detach().clone()
    else:
        states = human.batch_rollout(rows)
    if need_reference and human.reference_states is None:
        human.reference_states = states[reference_row].detach().clone()
    return states[:batch.shape[0]]


def _carried_linearisation(problem: 'MotionProblem', layout: _Layout, prior: _Prior, z,
                           v: torch.Tensor, rows: torch.Tensor,
                           probes: int = 0) -> _Linearisation:
    """The model at ``v`` from carried goal rows: one plain rollout (batched with
    the network's own prediction when the task lacks it), no backward pass.

    With ``probes`` (``solver.carried_probes``, the number of time profiles) the
    same batched rollout also evaluates ``v`` moved along each of the
    directions of :func:`_probe_directions`, and the rows are corrected (least
    change) to reproduce the goal point's measured change along every one of
    them: on their span the model is then exact to the probes' secant. The
    batch rows cost far less than a pass of their own (the weights bound a
    step, not the batch).
    """
    delta = layout.delta(z.detach().to(problem.dtype))
    directions, length = (None, 0.0) if probes <= 0 else \
        _probe_directions(problem, layout, rows, v, probes)
    batch = delta.unsqueeze(0)
    if directions is not None:
        # Goal-only: v is z alone, so the probes' z are rows of (k, K, C).
        probed_z = (v + length * directions).reshape(-1, layout.knots, len(layout.channels))
        batch = torch.cat((batch, layout.delta(probed_z.to(problem.dtype))))
    with torch.no_grad():
        states = _rollout_with_reference(problem.human, batch)
        ev = _detached(problem.evaluate({'delta': delta},
                                        human_states=states[0].to(problem.dtype)))
        if directions is not None:
            rows = _probed_rows(problem, rows, directions, length, ev, states[1:])
    model = _model_at(problem, layout, prior, rows, ev, v)
    if model is None:
        raise _Fallback('non-finite carried goal model')
    return model


# How far a probe moves the goal point by the carried rows' prediction (m): about
# the goal error a carried cycle starts from, so that the secant spans the step to
# come; far above the float32 rollout's rounding (about 1e-6 m).
PROBE_MOVE = 0.01


def _probe_directions(problem: 'MotionProblem', layout: _Layout, rows: torch.Tensor,
                      v: torch.Tensor, profiles: int) -> Tuple[Optional[torch.Tensor], float]:
    """(k, n) orthonormal probe directions and their common length.

    The directions span ``v`` and the carried rows times each time profile
    (t / T)^p, p = 0 .. ``profiles`` - 1, over delta's steps. The step of a
    goal-only model lies in span(v, rows); the network's sensitivity to delta
    changes from one cycle to the next mostly in how it is spread over the
    horizon's steps (measured: the shifted rows of the previous frame have a
    cosine of 0.94-0.98 with the new ones, the kinematic part of the rows does
    not change), which the profiles let the probes follow.

    The length is the one at which the most sensitive direction moves the goal
    point by :data:`PROBE_MOVE` by the rows' prediction, capped so that no entry
    of delta moves by more than :data:`MAX_DELTA_STEP`: one length for all, so
    that the directions the goal point hardly sees stay near ``v`` too, where
    their secant is the tangent. (None, 0) when the span is empty.
    """
    columns = [rows[i] for i in range(rows.shape[0])]
    if profiles > 1:
        t = torch.linspace(0, 1, layout.knots, dtype=torch.float64)
        for power in range(1, profiles):
            weight = (t ** power).repeat_interleave(len(layout.channels))
            columns += [rows[i] * weight for i in range(rows.shape[0])]
    if bool(v.abs().max() > 0):
        columns.append(v)
    basis, triangle = torch.linalg.qr(torch.stack(columns, dim=1))
    size = triangle.diagonal().abs()
    keep = size > 1e-9 * float(size.max())
    if not bool(keep.any()):
        return None, 0.0
    directions = basis[:, keep].T.contiguous()                 # (k, n)
    scale = math.sqrt(2 * problem.config.weights.goal)
    sensitivity = float(torch.linalg.matrix_norm(rows, ord=2)) / scale   # m per unit
    cap = MAX_DELTA_STEP / max(layout.largest_delta(directions), 1e-12)
    length = min(PROBE_MOVE / sensitivity, cap) if sensitivity > 0 else cap
    return directions, length


def _probed_rows(problem: 'MotionProblem', rows: torch.Tensor, directions: torch.Tensor,
                 length: float, at: Evaluation, probed: torch.Tensor) -> torch.Tensor:
    """``rows`` corrected so that rows @ q_i is the measured secant of the goal
    point along each probe direction q_i (``at``: the evaluation at v, ``probed``:
    the states at v + h q_i): rows + (D - rows Q^T) Q, the least change that does it."""
    human = problem.human
    dims = problem._human_goal.numel()
    last = human.key_points_fn(probed[:, -1]).to(torch.float64)       # (k, 9, 3)
    change = last[:, human.goal_index, :dims] - _goal_point(problem, at)
    secants = math.sqrt(2 * problem.config.weights.goal) * change / length   # (k, dims)
    if not bool(torch.isfinite(secants).all()):
        return rows
    return rows + (secants.T - rows @ directions.T) @ directions


def _solve_blocks(problem: 'MotionProblem', init: Mapping[str, torch.Tensor],
                  fallback: Mapping[str, torch.Tensor], config: SolverConfig) -> SolveResult:
    """Joint human-robot problems by blocks, the robot first.

    Each round first solves the robot's trajectory with the person held at the
    current prediction (c_R + c_j: no network pass, Pinocchio Jacobians, cheap
    and well conditioned), then one block of the person's delta with the robot
    held: c_H + ``human_share`` x c_j. With ``human_robot.human_share`` = 1
    this is block-coordinate descent on c_H + c_R + c_j (every block lowers
    it; the rounds converge to a stationary point). The default, 0, is the
    rule that the robot yields: the person is predicted as the network and
    their own goals say, and the robot alone makes the room (measured on the
    crossing: with share 1 the person, pushed by the robot's term, missed
    their goal by 0.57 m and the body error at 4 s was 5.8 x the plain one).
    """
    start = time.perf_counter()
    delta = init['delta'].detach().to(problem.dtype)
    x = init['x'].detach().to(problem.dtype)
    share = problem.config.human_robot.human_share
    evaluations = iterations = 0
    cost_initial = math.nan
    result = None
    status, reason = 'converged', 'joint rounds converged'
    human_block = None
    for round_ in range(config.joint_rounds):
        remaining = None if config.wall_time is None else \
            config.wall_time - (time.perf_counter() - start)
        if remaining is not None and remaining <= 0 and result is not None:
            status, reason = 'time_budget', f'wall-time budget of {config.wall_time:g} s reached'
            break
        with torch.no_grad():
            if result is not None and human_block is not None:
                states = result.aux['states']
            elif problem.human.reference_states is not None and not bool(delta.any()):
                states = problem.human.reference_states.to(problem.dtype)   # rollout(0), known
            else:
                states = problem.human.rollout(delta).detach()
                evaluations += 1
        if math.isnan(cost_initial):
            with torch.no_grad():
                cost_initial = float(problem.evaluate({'delta': delta, 'x': x},
                                                      human_states=states).total)
        robot_problem = problem.block(human_states=states)
        sub = dataclasses.replace(config, wall_time=None if remaining is None else remaining * ROBOT_BLOCK_SHARE)
        robot = solve_gauss_newton(robot_problem, {'x': x}, {'x': fallback['x']}, sub)
        iterations += robot.iterations
        if robot.fell_back:
            return _fallback_result(problem, fallback, iterations, evaluations, start, cost_initial,
                                    f'robot block: {robot.reason}')
        x = robot.variables['x']
        with torch.no_grad():
            full = problem.evaluate({'delta': delta, 'x': x}, human_states=states)
        previous = result
        result = _combined(full, delta, x)
        if previous is not None and previous.cost_final - result.cost_final <= \
                config.tolerance_cost * max(previous.cost_final, 1e-12):
            break
        remaining = None if config.wall_time is None else \
            config.wall_time - (time.perf_counter() - start)
        if remaining is not None and remaining <= 0:
            status, reason = 'time_budget', f'wall-time budget of {config.wall_time:g} s reached'
            break
        if not _human_block_needed(problem, full, delta, share):
            break
        # A human block costs a linearisation (forward and backward pass) and a
        # trial rollout: about HUMAN_BLOCK_PASSES rollouts.
        rollout_s = getattr(problem.human, 'rollout_seconds', None)
        if remaining is not None and rollout_s is not None \
                and remaining < HUMAN_BLOCK_PASSES * rollout_s:
            status, reason = 'time_budget', 'no time left for a human block'
            break
        human_block = problem.block(robot_x=x, human_robot_share=share)
        sub = dataclasses.replace(config, wall_time=remaining)
        human = solve_gauss_newton(human_block, {'delta': delta}, {'delta': delta}, sub)
        iterations += human.iterations
        evaluations += human.evaluations
        if not human.fell_back:
            delta = human.variables['delta']
            with torch.no_grad():
                result = _combined(problem.evaluate({'delta': delta, 'x': x},
                                                    human_states=human.aux['states']), delta, x)
    if result is None:
        return _fallback_result(problem, fallback, iterations, evaluations, start, cost_initial,
                                'no round completed')
    if not math.isfinite(result.cost_final):
        return _fallback_result(problem, fallback, iterations, evaluations, start, cost_initial,
                                'non-finite final cost')
    result.status, result.reason = status, reason
    result.iterations, result.evaluations = iterations, evaluations
    result.wall_time = time.perf_counter() - start
    result.cost_initial = cost_initial
    return result


def _human_block_needed(problem: 'MotionProblem', ev: Evaluation, delta: torch.Tensor,
                        share: float) -> bool:
    """Whether a human block can lower the cost: it acts through c_j (if the robot
    did not clear the person and the person has a share of it), the person's
    goal or obstacles, or a delta to relax."""
    w = problem.config.weights
    if share > 0 and float(ev.terms.get('human_robot', torch.zeros(()))) > 0:
        return True
    if problem._human_goal is not None and w.goal > 0:
        return True
    if problem.scene is not None and w.obstacle > 0:
        return True
    return bool(delta.any())


def _combined(ev: Evaluation, delta: torch.Tensor, x: torch.Tensor) -> SolveResult:
    ev = _detached(ev)
    return SolveResult('converged', 0, 0, 0.0, math.nan, float(ev.total), False, '',
                       {'delta': delta.detach().clone(), 'x': x.detach().clone()},
                       _terms(ev), ev.aux)


def _fallback_result(problem, fallback, iterations, evaluations, start, cost_initial, reason):
    values = {k: t.detach().clone() for k, t in fallback.items()}
    with torch.no_grad():
        try:
            ev = _detached(problem.evaluate(values))
            cost_final = float(ev.total)
        except (RuntimeError, ValueError):
            ev, cost_final = Evaluation(torch.tensor(math.nan)), math.nan
    return SolveResult('fallback', iterations, evaluations, time.perf_counter() - start,
                       cost_initial, cost_final, True, reason, values, _terms(ev), ev.aux)
