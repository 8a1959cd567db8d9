"""L-BFGS over named variables (delta, and x for the robot) with budgets and a guard.

:func:`solve` minimises ``objective(variables) -> Evaluation`` with
``torch.optim.LBFGS`` (strong-Wolfe line search by default) under an
iteration, evaluation and wall-time budget. Each evaluation runs the
objective (and so the rollout) exactly once, forward and backward; the
solution's evaluation is kept, so the result needs no extra rollout.

Guard: a non-finite cost or gradient at any evaluation, or a final cost
above the initial one (divergence), returns the ``fallback`` variables
instead (the unoptimised prediction: delta = 0, the robot's straight line or
previous plan) with ``fell_back=True`` and the reason.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional

import torch

from .config import WARM_START_ALIGNMENTS, SolverConfig

Variables = Dict[str, torch.Tensor]


@dataclass
class Evaluation:
    """What an objective returns: the total cost (scalar tensor), its terms
    (unweighted, for reporting) and any tensors worth keeping (e.g. states)."""

    total: torch.Tensor
    terms: Dict[str, torch.Tensor] = field(default_factory=dict)
    aux: Dict[str, torch.Tensor] = field(default_factory=dict)


@dataclass
class SolveResult:
    status: str            # converged | stalled | max_iterations | max_evaluations | time_budget | fallback
                           # (| deferred: an online cold start left to the preparation phase)
    iterations: int
    evaluations: int
    wall_time: float       # seconds, the whole call
    cost_initial: float
    cost_final: float      # at the returned variables
    fell_back: bool
    reason: str
    variables: Variables   # detached solution (or the fallback)
    terms: Dict[str, float] = field(default_factory=dict)
    aux: Dict[str, torch.Tensor] = field(default_factory=dict)
    # Gauss-Newton, goal-only problems: the goal rows (the residual's Jacobian, scaled
    # by sqrt(2 lambda_2), over delta in its own units) at the returned variables, for
    # the next cycle's solve (``goal_rows=``).
    goal_rows: Optional[torch.Tensor] = None
    linearisations: int = 0   # Gauss-Newton: backward passes (a carried model needs none)

    @property
    def no_progress(self) -> bool:
        """A budget ran out before the first iteration: the variables are just the
        start point (treat like a fallback). Gauss-Newton always completes its first
        step; a step it rejects leaves the start point, whose cost it did evaluate."""
        budget = self.status in ('time_budget', 'max_evaluations', 'max_iterations')
        return not self.fell_back and budget and self.iterations == 0

    @property
    def failed(self) -> bool:
        """Fell back (non-finite values, an error) or made no progress."""
        return self.fell_back or self.no_progress

    def summary(self) -> Dict[str, Any]:
        """JSON-friendly fields (no tensors)."""
        return {'status': self.status, 'iterations': self.iterations, 'evaluations': self.evaluations,
                'no_progress': self.no_progress,
                'wall_time': self.wall_time, 'cost_initial': self.cost_initial,
                'cost_final': self.cost_final, 'fell_back': self.fell_back, 'reason': self.reason,
                'linearisations': self.linearisations,
                'terms': dict(self.terms)}


class _Stop(Exception):
    """Raised inside the closure to end the optimisation early."""

    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status, self.reason = status, reason


@dataclass
class _Record:
    values: Variables
    total: float
    evaluation: Evaluation


def _detached(ev: Evaluation) -> Evaluation:
    return Evaluation(ev.total.detach(), {k: v.detach() for k, v in ev.terms.items()},
                      {k: v.detach() if torch.is_tensor(v) else v for k, v in ev.aux.items()})


def _as_evaluation(out) -> Evaluation:
    if isinstance(out, Evaluation):
        return out
    if torch.is_tensor(out):
        return Evaluation(out)
    raise TypeError(f'objective must return an Evaluation or a scalar tensor, got {type(out).__name__}')


def _terms(ev: Evaluation) -> Dict[str, float]:
    return {k: float(v) for k, v in ev.terms.items()}


def solve(objective: Callable[[Variables], Any], init: Mapping[str, torch.Tensor],
          fallback: Optional[Mapping[str, torch.Tensor]] = None,
          config: SolverConfig = SolverConfig()) -> SolveResult:
    """Minimise ``objective`` from ``init``; see the module docstring.

    ``fallback`` defaults to ``init``. Budgets come from ``config``:
    ``max_iterations`` (L-BFGS iterations), ``max_evaluations`` (objective
    calls, line searches included) and ``wall_time`` (seconds; a new
    evaluation is not started when the mean evaluation time would overrun it).
    """
    start = time.perf_counter()
    if not init:
        raise ValueError('nothing to optimise: init is empty')
    fallback = dict(init if fallback is None else fallback)
    if set(fallback) != set(init):
        raise ValueError(f'fallback variables {sorted(fallback)} differ from init {sorted(init)}')
    max_evals = config.max_evaluations or int(math.ceil(2.5 * config.max_iterations))
    params = {k: v.detach().clone().requires_grad_(True) for k, v in init.items()}
    names = list(params)
    optimizer = torch.optim.LBFGS(
        [params[k] for k in names], lr=config.lr, max_iter=config.max_iterations,
        max_eval=max_evals + 1,  # the closure enforces the budget itself
        tolerance_grad=config.tolerance_grad, tolerance_change=config.tolerance_change,
        history_size=config.history_size, line_search_fn=config.line_search)

    records: List[_Record] = []   # recent evaluations, to find the final iterate's
    best: List[Optional[_Record]] = [None]
    count = [0]
    first_value = [math.nan]  # the initial cost, even when it is not finite

    def closure():
        n = count[0]
        if n >= max_evals:
            raise _Stop('max_evaluations', f'evaluation budget of {max_evals} reached')
        if config.wall_time is not None and n > 0:
            elapsed = time.perf_counter() - start
            if elapsed + elapsed / n > config.wall_time:
                raise _Stop('time_budget', f'wall-time budget of {config.wall_time:g} s reached')
        optimizer.zero_grad()
        ev = _as_evaluation(objective(params))
        total = ev.total
        if total.dim() != 0:
            raise ValueError(f'objective must return a scalar cost, got shape {tuple(total.shape)}')
        value = float(total.detach())
        if n == 0:
            first_value[0] = value
        if not math.isfinite(value):
            raise _Stop('fallback', f'non-finite cost ({value}) at evaluation {n + 1}')
        total.backward()
        for k in names:
            g = params[k].grad
            if g is not None and not torch.isfinite(g).all():
                raise _Stop('fallback', f'non-finite gradient of {k!r} at evaluation {n + 1}')
        count[0] = n + 1
        rec = _Record({k: params[k].detach().clone() for k in names}, value, _detached(ev))
        records.append(rec)
        del records[:-40]  # a line search takes at most 25 evaluations
        if best[0] is None or value < best[0].total:
            best[0] = rec
        return total

    status, reason = None, ''
    try:
        optimizer.step(closure)
    except _Stop as stop:
        status, reason = stop.status, stop.reason
    state = optimizer.state[optimizer.param_groups[0]['params'][0]]
    iterations = int(state.get('n_iter', 0))
    if status in ('time_budget', 'max_evaluations'):
        iterations = max(iterations - 1, 0)   # stopped inside an iteration: not completed
    cost_initial = first_value[0]
    if not records and status is None:  # pragma: no cover - LBFGS always evaluates once
        status, reason = 'fallback', 'no evaluation'

    chosen: Optional[_Record] = None
    if status is None:
        # L-BFGS ended by itself: its final iterate was evaluated in the last line search.
        current = {k: params[k].detach() for k in names}
        for rec in reversed(records):
            if all(torch.equal(rec.values[k], current[k]) for k in names):
                chosen = rec
                break
        if chosen is None:
            with torch.no_grad():
                ev = _detached(_as_evaluation(objective(params)))
            count[0] += 1
            chosen = _Record({k: v.clone() for k, v in current.items()}, float(ev.total), ev)
        status = 'max_iterations' if iterations >= config.max_iterations else 'converged'
        reason = {'max_iterations': f'iteration budget of {config.max_iterations} reached',
                  'converged': 'tolerance reached'}[status]
        if not math.isfinite(chosen.total):
            status, reason, chosen = 'fallback', f'non-finite final cost ({chosen.total})', None
        elif chosen.total > cost_initial:
            status, reason, chosen = ('fallback', f'diverged: final cost {chosen.total:.6g} above '
                                      f'initial {cost_initial:.6g}', None)
    elif status != 'fallback':
        # A budget stopped it, possibly mid line search: take the best point evaluated.
        chosen = best[0]

    if chosen is None:
        values = {k: v.detach().clone() for k, v in fallback.items()}
        with torch.no_grad():
            try:
                ev = _detached(_as_evaluation(objective(values)))
                cost_final = float(ev.total)
            except (RuntimeError, ValueError):  # the fallback must be returned regardless
                ev, cost_final = Evaluation(torch.tensor(math.nan)), math.nan
        return SolveResult('fallback', iterations, count[0], time.perf_counter() - start,
                           cost_initial, cost_final, True, reason, values, _terms(ev), ev.aux)
    return SolveResult(status, iterations, count[0], time.perf_counter() - start, cost_initial,
                       chosen.total, False, reason, chosen.values, _terms(chosen.evaluation),
                       chosen.evaluation.aux)


def _check_alignment(alignment: str) -> None:
    if alignment not in WARM_START_ALIGNMENTS:
        raise ValueError(f'alignment must be one of {WARM_START_ALIGNMENTS}, got {alignment!r}')


def _same_lag(steps: int, horizon: int) -> torch.Tensor:
    """For each step of a ``horizon``-step problem, the step of a ``steps``-step
    one as many steps before its end (the first where there is none)."""
    return (torch.arange(horizon) - (horizon - steps)).clamp(0, steps - 1)


class WarmStart:
    """The previous cycle's solution, shifted to seed the next one.

    After a cycle the world has moved ``shift`` steps on. With the alignment
    ``'time'`` step t of the new problem is step t + shift of the old solution;
    delta is padded with zeros (no correction: the network's own prediction),
    the robot trajectory with its last configuration (standing at the end of
    the plan). With ``'lag'`` delta's step t (and its goal rows' block t) is
    the old step with as many steps to the horizon's end, whatever the shift:
    a goal at the horizon's end is reached through the steps between, and the
    network's sensitivity to a correction depends on how far it is from the
    end more than on when it is (``SolverConfig.warm_start_alignment``,
    measured in ``docs/results/bench/warm_start_alignment/``). The robot
    trajectory, a plan in time, is shifted in time either way.
    """

    def __init__(self, shift: int = 1):
        if shift < 0:
            raise ValueError(f'shift must not be negative, got {shift}')
        self.shift = shift
        self._previous: Optional[Variables] = None
        # The goal rows (Gauss-Newton) the solution ended with: (m, T * C) over
        # delta's steps, carried into the next cycle by :meth:`initial_goal_rows`.
        self.goal_rows: Optional[torch.Tensor] = None
        self.goal_rows_age = 0   # cycles since the rows came from a linearisation
        self.goal_track: Optional[torch.Tensor] = None   # (T, dims) of the goal key point

    def update(self, variables: Mapping[str, torch.Tensor],
               goal_rows: Optional[torch.Tensor] = None, linearised: bool = True,
               goal_track: Optional[torch.Tensor] = None) -> None:
        """Remember a solution (e.g. ``result.variables``, ``result.goal_rows``;
        ``linearised``: whether that solve linearised, ``result.linearisations > 0``;
        ``goal_track``: (T, dims) the goal key point along the solution)."""
        self._previous = {k: v.detach().clone() for k, v in variables.items()}
        self.goal_rows = None if goal_rows is None else goal_rows.detach()
        self.goal_rows_age = 0 if linearised else self.goal_rows_age + 1
        self.goal_track = None if goal_track is None else \
            torch.as_tensor(goal_track).detach().to(torch.float64).clone()

    def initial_goal_point(self, shift: Optional[int] = None) -> Optional[torch.Tensor]:
        """Where the goal key point of :meth:`initial`'s solution is expected: the
        old solution's last point carried on at its last velocity for ``shift``
        frames (its horizon's end moved on as much). None without a track."""
        track = self.goal_track
        if track is None or track.dim() != 2 or track.shape[0] < 2:
            return None
        shift = self.shift if shift is None else int(shift)
        return track[-1] + shift * (track[-1] - track[-2])

    def set_goal_rows(self, rows: torch.Tensor) -> None:
        """Exact goal rows at the remembered solution (a preparation phase): fresh."""
        self.goal_rows = rows.detach()
        self.goal_rows_age = 0

    def reset(self) -> None:
        self._previous = None
        self.goal_rows = None
        self.goal_track = None
        self.goal_rows_age = 0

    @property
    def available(self) -> bool:
        return self._previous is not None

    def initial_goal_rows(self, horizon: int, shift: Optional[int] = None,
                          max_age: Optional[int] = None,
                          alignment: str = 'time') -> Optional[torch.Tensor]:
        """The goal rows for the shifted solution of :meth:`initial`, or None without
        rows, for another layout, when nothing of the old horizon is left, or when
        ``max_age`` cycles in a row have already been carried.

        ``alignment`` (see the class): ``'lag'``: column block t is the old block
        with as many steps to the horizon's end (block t when the horizon is
        unchanged; the first block where the new horizon reaches further back);
        ``'time'``: block t is the old block t + shift, the one of the step it
        now seeds, the last block repeated where the old horizon ends.
        """
        _check_alignment(alignment)
        rows = self.goal_rows
        if rows is None or self._previous is None or 'delta' not in self._previous:
            return None
        if max_age is not None and self.goal_rows_age >= max_age:
            return None
        steps, channels = self._previous['delta'].shape
        if rows.dim() != 2 or rows.shape[1] != steps * channels:   # e.g. rows over knots
            return None
        shift = self.shift if shift is None else int(shift)
        if shift >= steps:
            return None
        blocks = rows.reshape(rows.shape[0], steps, -1)
        if alignment == 'lag':
            return blocks[:, _same_lag(steps, horizon)].reshape(rows.shape[0], -1).clone()
        blocks = blocks[:, shift:shift + horizon]
        missing = horizon - blocks.shape[1]
        if missing > 0:
            blocks = torch.cat((blocks, blocks[:, -1:].expand(-1, missing, -1)), dim=1)
        return blocks.reshape(rows.shape[0], -1).clone()

    def initial(self, horizon: int, robot_state: Optional[torch.Tensor] = None,
                shift: Optional[int] = None, alignment: str = 'time') -> Optional[Variables]:
        """Shifted previous solution for a problem of ``horizon`` steps, or None.

        ``robot_state`` (nq,), if given, pads x where the previous plan has no
        step left (when the shift exceeds its length). ``shift`` overrides
        :attr:`shift` for this call. ``alignment``: delta's, see the class.
        """
        _check_alignment(alignment)
        if self._previous is None:
            return None
        shift = self.shift if shift is None else int(shift)
        out = {}
        for name, prev in self._previous.items():
            if name == 'delta' and alignment == 'lag':
                # A solution older than its horizon is stale: no correction, as with 'time'.
                out[name] = prev[_same_lag(prev.shape[0], horizon)].clone() \
                    if shift < prev.shape[0] else torch.zeros((horizon,) + tuple(prev.shape[1:]),
                                                              dtype=prev.dtype)
                continue
            rest = prev[shift:shift + horizon]
            missing = horizon - rest.shape[0]
            if missing > 0:
                if name == 'x':
                    if rest.shape[0] > 0:
                        last = rest[-1:]
                    elif robot_state is not None:
                        last = torch.as_tensor(robot_state, dtype=prev.dtype).reshape(1, -1)
                    else:
                        last = prev[-1:]
                    pad = last.expand(missing, -1)
                else:
                    pad = torch.zeros((missing,) + tuple(prev.shape[1:]), dtype=prev.dtype)
                rest = torch.cat((rest, pad), dim=0)
            out[name] = rest.clone()
        return out
