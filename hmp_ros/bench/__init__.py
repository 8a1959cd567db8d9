"""``hmp bench``: the online core's real-time figures, measured side by side in one run.

With the shipped model and an explicit number of torch threads (default 1):

* **predict**: prediction-only cycles (``OnlinePredictor.step``, optimisation
  off) for 1, 4 and 8 people: test-split walk clips streamed at 30 Hz, person
  p fed the same clip ``p * person_offset`` frames ahead; a cycle (one per
  frame once the first second is buffered) is the wall time of ``step`` for
  every person;
* **goal_cycle**: the reaching windows of the test split streamed at 30 Hz
  into an ``OnlinePredictor(optimise=True)`` with the default configuration
  (Gauss-Newton) and a per-cycle wall-time budget; each cycle's goal is the
  true wrist position at the end of the horizon (frame t + 30). Time =
  ``predict_time + solve_time``; the goal error is that of the published
  prediction (``Prediction.goal_error``);
* **reference**: a subsample of those cycles' problems rebuilt exactly and
  solved by L-BFGS to convergence from a cold start; ``cost_ratio`` = median
  of (online final cost / L-BFGS final cost), ``speedup`` = L-BFGS solve time
  / online solve time (medians);
* **joint_cycle**: the closed-loop crossing of
  :func:`hmp_ros.evaluation.closed_loop.run_closed_loop` on the shipped
  walking bags, with its own L-BFGS references;
* **loaded**: the goal cycles again beside one competing CPU-bound process
  that the benchmark starts (and stops) itself, alternating with the
  unloaded goal cycles clip by clip (:mod:`.load`);
* **limit_fraction**: the decoder rollout's FLOP rate against this CPU's
  matrix-vector throughput for the same matrices (:mod:`.limits`);
* **paper_size**: the predict and goal cycles of a randomly initialised
  3 x 1000 network on this CPU.

Without the shared data the goal cycles run on the shipped walking bags (goal
= the true wrist position 1 s ahead), as the report's notes say.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from .load import CompetingProcess  # noqa: F401  (part of this package's API)
from .report import format_table, targets

HORIZON = 30                 # frames predicted by a goal / predict cycle (the node's default)
JOINT_HORIZON = 60
PLAN_RATE_HZ = 10.0
ROBOT_URDF = 'robot_mobile_base.urdf'
ROBOT_FRAME = 'body'
PEOPLE = (1, 4, 8)
PAPER_NETWORK = (1000, 3)    # hidden, layers


class BenchError(ValueError):
    """Inputs the benchmark cannot run on (no clips, no reaching windows)."""


@dataclass
class BenchSettings:
    model: Path
    data: Optional[Path]                 # the shared data folder; None: the shipped bags
    data_note: str = ''                  # why ``data`` is None, for the notes
    clips: int = 30                      # reaching clips (goal) and walk clips (predict)
    cycles: int = 900                    # cycles per figure (spread over the clips)
    threads: int = 1
    budget: float = 0.025                # s per goal cycle's solve
    joint_budget: float = 0.08           # s per plan
    # Every n-th goal cycle gets an L-BFGS reference, run to convergence: capped at 100
    # iterations, 72 of 154 references stopped short (2026-12-18), and on 11 sampled
    # problems the converged cost was 0.87 x the capped one at the median (the capped ones
    # converged after 111-922 iterations, 3-29 s each); so fewer references, each converged.
    reference_every: int = 15
    reference_iterations: int = 1000
    # A plan's own problem (the robot alone, 180 variables, stiff hinges): L-BFGS
    # stopped at 100 iterations on most crossing plans and converged within about
    # 140-220 (docs/results/bench/robot_block); each iteration is a millisecond or two.
    joint_reference_iterations: int = 1000
    # The joint problem of delta and x beside a plan (details.reference_joint_person_free):
    # a side figure, each iteration a joint rollout; capped as before.
    person_free_reference_iterations: int = 100
    joint_clips: Optional[int] = None    # shipped walking bags (None: all)
    joint_references: int = 3            # plans per clip with an L-BFGS reference
    joint_max_frames: Optional[int] = None
    person_offset: int = 5               # frames between the people of a predict cycle
    limit_repeats: int = 30
    paper_predict_cycles: int = 60
    paper_goal_cycles: int = 20
    quick: bool = False
    config: Optional[Path] = None        # optimisation YAML (None: the shipped one)

    @classmethod
    def quick_defaults(cls) -> Dict[str, Any]:
        return {'clips': 2, 'cycles': 8, 'reference_every': 4, 'reference_iterations': 15,
                'joint_reference_iterations': 15, 'person_free_reference_iterations': 15,
                'joint_clips': 1, 'joint_references': 1, 'joint_max_frames': 150,
                'limit_repeats': 5, 'paper_predict_cycles': 3, 'paper_goal_cycles': 2}


def _log(message: str) -> None:
    print(f'[bench] {message}', file=sys.stderr, flush=True)


def machine_info() -> Dict[str, Any]:
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.lower().startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    import torch
    return {'cpu_model': model or platform.processor(), 'nproc': usable, 'git': _git_state(),
            'cpu_count': os.cpu_count(), 'torch': torch.__version__,
            'python': platform.python_version(),
            'loadavg_start': list(os.getloadavg()) if hasattr(os, 'getloadavg') else None}


def _git_state() -> Optional[Dict[str, Any]]:
    """The source tree's commit and locally modified files (None outside a checkout)."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=root, capture_output=True,
                                text=True, timeout=10)
        status = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'],
                                cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if commit.returncode != 0:
        return None
    return {'commit': commit.stdout.strip(),
            'modified': [line[3:] for line in status.stdout.splitlines() if line.strip()]}


def _clips(settings: BenchSettings, rate: float):
    from . import data as bench_data

    if settings.data is not None:
        goal = bench_data.reaching_clips(settings.data, settings.clips, rate)
        walk = bench_data.walking_clips(settings.data, settings.clips, rate)
        if not goal:
            raise BenchError(f'{settings.data}: no reaching windows in the test split')
        source = f'test split of {settings.data}'
    else:
        goal = bench_data.shipped_clips(settings.clips)
        walk = list(goal)
        source = 'shipped walking bags (bags/)'
    joint = bench_data.shipped_clips(settings.joint_clips)
    if settings.joint_max_frames:
        joint = [dataclasses.replace(c, stamps_ns=c.stamps_ns[:settings.joint_max_frames],
                                     states=c.states[:settings.joint_max_frames]) for c in joint]
    if not goal or not walk or not joint:
        raise BenchError('no clips to stream: the shipped bags are missing from bags/')
    return goal, walk, joint, source


def _warm_up(predictor, clip, config, robot) -> None:
    """Untimed: the first solves of a process import parts of torch lazily."""
    from ..online import OnlinePredictor
    from ..robot_plan import JointPlanner
    from .cycles import goal_cycles

    OnlinePredictor(predictor).warm_up()
    goal_cycles(predictor, [dataclasses.replace(clip, first_cycle=0)], config, 3, HORIZON)
    online = OnlinePredictor(predictor, human=clip.human, config=config)
    planner = JointPlanner(online, robot, config=config, horizon=JOINT_HORIZON, frame=ROBOT_FRAME)
    for i in range(predictor.observed):
        online.add(int(clip.stamps_ns[i]), clip.states[i])
    stamp = int(clip.stamps_ns[predictor.observed - 1])
    planner.set_state(stamp, planner.configuration_from_pose((0.0, 2.0), 0.0))
    planner.set_goal((3.0, 2.0))
    planner.plan(stamp, 0.02)


def _paper_predictor(predictor):
    from ..model.predictor import MotionPredictor

    hidden, layers = PAPER_NETWORK
    return MotionPredictor.randomly_initialised(predictor, hidden, layers, seed=0)


def _clean(value):
    """JSON-safe: numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def run_bench(settings: BenchSettings, progress: Callable[[str], None] = _log) -> Dict[str, Any]:
    """Run every part of the benchmark; returns the report (see the module doc)."""
    import torch

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(settings.threads)
    try:
        return _run(settings, progress)
    finally:
        torch.set_num_threads(previous_threads)


def _run(settings: BenchSettings, progress) -> Dict[str, Any]:
    from .. import state as state_layout
    from ..model.predictor import MotionPredictor
    from ..optim.config import OptimizationConfig
    from ..resources import config_path
    from ..robot.model import RobotModel
    from . import cycles, limits
    from .load import goal_cycles_beside_load
    from .report import cost_ratios, median, percentiles, ratio

    started = time.perf_counter()
    machine = machine_info()
    s = settings
    predictor = MotionPredictor.from_checkpoint(s.model)
    rate = predictor.rate
    goal_clips, walk_clips, joint_clips, source = _clips(s, rate)
    progress(f'{len(goal_clips)} goal clips, {len(walk_clips)} walk clips ({source}), '
             f'{len(joint_clips)} joint clips; {s.threads} torch thread(s)')
    base = OptimizationConfig.from_yaml(s.config) if s.config else OptimizationConfig.default()
    goal_config = base.with_solver(wall_time=s.budget)
    reference = cycles.reference_config(base, s.reference_iterations)
    robot = RobotModel.from_urdf(config_path(ROBOT_URDF), [ROBOT_FRAME])
    _warm_up(predictor, goal_clips[0], goal_config, robot)

    # -- prediction only
    predict = {}
    for people in PEOPLE:
        predict[people] = cycles.predict_cycles(predictor, walk_clips, people, s.cycles,
                                                s.person_offset, HORIZON, progress)
    # -- goal cycles, unloaded and beside a competing process, clip by clip
    goal, loaded, competitors = goal_cycles_beside_load(
        predictor, goal_clips, goal_config, s.cycles, HORIZON, s.reference_every, progress)
    # -- joint cycles
    joint = cycles.joint_cycles(predictor, joint_clips, base, robot, ROBOT_FRAME, JOINT_HORIZON,
                                PLAN_RATE_HZ, s.joint_budget, s.joint_references,
                                progress=progress)
    # -- references (after every timed cycle)
    goal_refs = []
    for n, problem in enumerate(goal.problems):
        goal_refs.append(cycles.solve_goal_reference(predictor, problem, reference))
        progress(f'reference goal {n + 1}/{len(goal.problems)}: L-BFGS {goal_refs[-1]["ms"]:.0f} ms, '
                 f'{goal_refs[-1]["iterations"]} iterations')
    joint_refs, joint_refs_free = [], []
    joint_reference = cycles.reference_config(base, s.joint_reference_iterations)
    person_free_reference = cycles.reference_config(base, s.person_free_reference_iterations)
    for n, problem in enumerate(joint.problems):
        joint_refs.append(cycles.solve_joint_reference(predictor, robot, problem, joint_reference,
                                                       ROBOT_FRAME))
        # The person pushed by c_j too: a lower bound the plan's rule (the robot yields)
        # does not seek, kept beside the plan's own problem.
        joint_refs_free.append(cycles.solve_joint_reference(predictor, robot, problem,
                                                            person_free_reference,
                                                            ROBOT_FRAME, person_free=True))
        progress(f'reference joint {n + 1}/{len(joint.problems)}: L-BFGS '
                 f'{joint_refs[-1]["ms"]:.0f} ms, {joint_refs[-1]["iterations"]} iterations '
                 f'(person free: {joint_refs_free[-1]["ms"]:.0f} ms)')
    # -- the machine's limit
    clip = walk_clips[0]
    history = state_layout.urdf_to_expmap(clip.states[:predictor.observed], time_axis=0)
    progress('limit_fraction: timing the rollout and the matrix-vector products')
    limit = limits.limit_fraction(predictor, history, HORIZON, s.limit_repeats)
    # -- the paper-size network
    progress('paper size: randomly initialised %d x %d network' % PAPER_NETWORK[::-1])
    paper_predictor = _paper_predictor(predictor)
    paper_predict = cycles.predict_cycles(paper_predictor, walk_clips[:1], 1,
                                          s.paper_predict_cycles, s.person_offset, HORIZON)
    # A few clips, about five warm-started cycles each.
    paper_clips = goal_clips[:max(1, math.ceil(s.paper_goal_cycles / 5))]
    paper_goal = cycles.goal_cycles(paper_predictor, paper_clips, goal_config,
                                    s.paper_goal_cycles, HORIZON, label='paper goal')

    # -- the report
    goal_solve = percentiles(goal.solve_ms)
    joint_solve = percentiles(joint.solve_ms)
    goal_ratios = cost_ratios([(p.gn_cost, r['cost']) for p, r in zip(goal.problems, goal_refs)])
    joint_ratios = cost_ratios([(p.gn_cost, r['cost']) for p, r in zip(joint.problems, joint_refs)])
    reference_goal_ms = median([r['ms'] for r in goal_refs])
    reference_joint_ms = median([r['ms'] for r in joint_refs])
    goal_pct, loaded_pct = percentiles(goal.cycle_ms), percentiles(loaded.cycle_ms)
    report: Dict[str, Any] = {
        'device': 'cpu',
        'threads': s.threads,
        'predict': {str(p): percentiles(run.cycle_ms) for p, run in predict.items()},
        'goal_cycle': {**goal_pct, 'goal_error_m_median': median(goal.goal_error),
                       'cost_ratio': median(goal_ratios)},
        'joint_cycle': {**percentiles(joint.cycle_ms), 'collisions': joint.collisions,
                        'cost_ratio': median(joint_ratios)},
        'reference': {'goal_ms': reference_goal_ms, 'joint_ms': reference_joint_ms},
        'speedup': {'goal': ratio(reference_goal_ms, goal_solve['p50']),
                    'joint': ratio(reference_joint_ms, joint_solve['p50'])},
        'loaded': {'goal_cycle': loaded_pct},
        'limit_fraction': limit['limit_fraction'],
    }
    paper_solve = percentiles(paper_goal.solve_ms)
    report['paper_size'] = {
        'network': '%d x %d' % PAPER_NETWORK[::-1], 'device': 'cpu', 'weights': 'random (seed 0)',
        'predict': percentiles(paper_predict.cycle_ms), 'predict_cycles': len(paper_predict.cycle_ms),
        'goal_solve': paper_solve, 'goal_cycle': percentiles(paper_goal.cycle_ms),
        'goal_cycles': len(paper_goal.cycle_ms), 'goal_clips': paper_goal.clips,
        'goal_solve_iterations_median': median(paper_goal.iterations),
        'goal_error_m_median': median(paper_goal.goal_error),
    }
    machine['loadavg_end'] = list(os.getloadavg()) if hasattr(os, 'getloadavg') else None
    report['details'] = {
        'machine': machine,
        'model': str(s.model),
        'data': source,
        'settings': {k: v for k, v in dataclasses.asdict(s).items()},
        'counts': {
            **{f'predict_{p}': len(run.cycle_ms) for p, run in predict.items()},
            'predict_clips': predict[PEOPLE[0]].clips,
            'goal_cycles': len(goal.cycle_ms), 'goal_clips': goal.clips,
            'goal_references': len(goal_refs), 'goal_cost_ratios': len(goal_ratios),
            'loaded_cycles': len(loaded.cycle_ms),
            'joint_cycles': len(joint.cycle_ms), 'joint_clips': joint.clips,
            'joint_references': len(joint_refs), 'joint_cost_ratios': len(joint_ratios),
        },
        'predict_sequential_ms': {str(p): percentiles(run.sequential_ms)
                                  for p, run in predict.items()},
        'goal_solver': base.solver.method,
        'goal_solve_ms': goal_solve,
        'goal_predict_ms': percentiles(goal.predict_ms),
        'goal_cycle_max_ms': max(goal.cycle_ms) if goal.cycle_ms else None,
        'goal_network_error_m_median': median(goal.network_goal_error),
        'goal_status': dict(goal.status),
        'goal_iterations_median': median(goal.iterations),
        # Cycles whose solve needed no backward pass (it started from the goal rows
        # the previous cycle ended with and their step lowered the cost).
        'goal_cycles_without_linearisation': (sum(1 for n in goal.linearisations if n == 0)
                                              / max(1, len(goal.linearisations))),
        # The preparation phase after a cycle's publication (not in its cycle time):
        # how often it ran, its time, and the compute of a frame with it (cycle + it).
        'goal_preparations': len(goal.prepare_ms),
        'goal_prepare_ms': percentiles(goal.prepare_ms),
        'goal_compute_per_frame_ms': {**percentiles(goal.compute_ms),
                                      'mean': (sum(goal.compute_ms) / len(goal.compute_ms)
                                               if goal.compute_ms else None)},
        'goal_fell_back': goal.fell_back, 'goal_not_optimised': goal.not_optimised,
        'goal_warm_started': goal.warm_started,
        'goal_cost_ratio_p95': percentiles(goal_ratios)['p95'],
        'reference_goal': {
            'ms': percentiles([r['ms'] for r in goal_refs]),
            'iterations_median': median([r['iterations'] for r in goal_refs]),
            'status': dict(_count(r['status'] for r in goal_refs)),
            'goal_error_m_median': median([r['goal_error'] for r in goal_refs]),
            'network_mismatch_max': max((r['network_mismatch'] for r in goal_refs), default=None),
        },
        'loaded_p95_ratio': ratio(loaded_pct['p95'], goal_pct['p95']),
        # One competing process per loaded clip; a CPU share near 1 means it ran
        # through its clips (CPU seconds / the loaded clips' wall seconds).
        'competing_processes': len(competitors),
        'competing_pids': [c['pid'] for c in competitors],
        'competing_cpu_s': sum(c['cpu_s'] for c in competitors),
        'loaded_wall_s': sum(c['wall_s'] for c in competitors),
        'loaded_solve_ms': percentiles(loaded.solve_ms),
        'loaded_goal_error_m_median': median(loaded.goal_error),
        'joint_solve_ms': joint_solve,
        'joint_status': dict(joint.status),
        'joint_min_distance_m': min(joint.min_distance) if joint.min_distance else None,
        'joint_clips_with_collision': joint.clips_with_collision,
        'joint_stops': joint.stops, 'joint_not_clear': joint.not_clear,
        'reference_joint': {
            'ms': percentiles([r['ms'] for r in joint_refs]),
            'iterations_median': median([r['iterations'] for r in joint_refs]),
            'status': dict(_count(r['status'] for r in joint_refs)),
            'network_mismatch_max': max((r['network_mismatch'] for r in joint_refs), default=None),
            'person_held': sum(bool(r['person_held']) for r in joint_refs),
        },
        'reference_joint_person_free': {
            'ms': percentiles([r['ms'] for r in joint_refs_free]),
            'iterations_median': median([r['iterations'] for r in joint_refs_free]),
            'cost_ratio': median(cost_ratios([(p.gn_cost, r['cost']) for p, r
                                              in zip(joint.problems, joint_refs_free)])),
            'speedup': ratio(median([r['ms'] for r in joint_refs_free]), joint_solve['p50']),
        },
        'cost_pairs': {
            'goal': [[p.gn_cost, r['cost']] for p, r in zip(goal.problems, goal_refs)],
            'joint': [[p.gn_cost, r['cost']] for p, r in zip(joint.problems, joint_refs)],
            'joint_person_free': [[p.gn_cost, r['cost']]
                                  for p, r in zip(joint.problems, joint_refs_free)],
        },
        'limit': limit,
        'wall_time_s': time.perf_counter() - started,
    }
    report['notes'] = _notes(s, report, source, goal_clips)
    report['targets'] = targets(report)
    return _clean(report)


def _count(items):
    from collections import Counter
    return Counter(items)


def _notes(s: BenchSettings, report, source, goal_clips) -> List[str]:
    d = report['details']
    c = d['counts']
    m = d['machine']
    lim = d['limit']
    per_clip = math.ceil(s.cycles / max(1, len(goal_clips)))
    notes = [
        f"device: this CPU ({m['cpu_model']}, {m['nproc']} usable cores), no GPU; "
        f"torch.set_num_threads({s.threads}); load average at the start "
        f"{', '.join(f'{x:.2f}' for x in m['loadavg_start'] or [])} (other processes on the "
        f"machine were not controlled)",
        f'model: {s.model}',
    ]
    if s.data is None:
        notes.append(f'data: {s.data_note or "no shared data"}: goal cycles ran on the shipped '
                     f'walking bags with the goal = the true rWrist position 1 s (30 frames) '
                     f'ahead, not on reaching windows; predict cycles on the same bags')
    else:
        notes.append(f'data: {source}: {c["goal_clips"]} reaching windows (raise-up-*, '
                     f'evenly spread), {c["predict_clips"]} walk clips')
    notes += [
        f"predict: 1/4/8 person ids fed the same walk clip, person p {s.person_offset} x p "
        f"frames ahead, at 30 Hz with the clip's stamps; a cycle (one per frame once the first "
        f"second is buffered) = the wall time of one OnlinePredictor.predict_people (optimise "
        f"off: every person's whole prediction in one batched pass); cycles {c['predict_1']} / "
        f"{c['predict_4']} / {c['predict_8']} from {c['predict_clips']} clips; "
        f"details.predict_sequential_ms: OnlinePredictor.step for one person after another",
        f"goal_cycle: {s.config or 'OptimizationConfig.default()'} (solver {d['goal_solver']}) "
        f"with wall_time {s.budget:g} s per cycle, warm-started as online; per-cycle time = "
        f"predict_time + solve_time (frame in to prediction out); after each cycle the "
        f"solver's preparation phase (OnlinePredictor.prepare: fresh goal rows when the "
        f"carried ones are due, one forward and backward pass) ran "
        f"{d['goal_preparations']} times, not in the cycle time: "
        f"details.goal_prepare_ms, and details.goal_compute_per_frame_ms (cycle + "
        f"preparation); goal = the true goal key point (the raising wrist) at "
        f"frame t + 30, the end of the horizon; goal error of the published prediction "
        f"(Prediction.goal_error); cycles from the reaching window's cycle (its observed "
        f"second ends at the raise onset) while frame t + 30 exists, at most {per_clip} per "
        f"clip: {c['goal_cycles']} cycles from {c['goal_clips']} clips",
        f"reference: every {s.reference_every}th goal cycle's problem ({c['goal_references']}) "
        f"and {s.joint_references} plans per joint clip from the crossing ({c['joint_references']}) "
        f"rebuilt as OnlinePredictor._solve / JointPlanner.plan build them (same history, "
        f"rollout and costs; the network predictions match to "
        f"{d['reference_goal']['network_mismatch_max'] or 0:.1e} / "
        f"{d['reference_joint']['network_mismatch_max'] or 0:.1e}) and solved by L-BFGS "
        f"(max_iterations {s.reference_iterations}, for a plan {s.joint_reference_iterations}; "
        f"no wall time) from a cold start, after "
        f"all timed cycles ({_converged(d['reference_goal']['status'])} of "
        f"{c['goal_references']} goal references converged, "
        f"{_converged(d['reference_joint']['status'])} of {c['joint_references']} plans'); "
        f"a plan's problem is its robot's trajectory against the person as "
        f"the plan held them ({d['reference_joint']['person_held']} of "
        f"{c['joint_references']}: human_robot.human_share 0, the robot yields), and "
        f"details.reference_joint_person_free has the joint problem of delta and x (the person "
        f"pushed by c_j too, a lower bound the plan does not seek; max_iterations "
        f"{s.person_free_reference_iterations}): cost_ratio "
        f"{_f(d['reference_joint_person_free']['cost_ratio'])}, speedup "
        f"{_f(d['reference_joint_person_free']['speedup'])}",
        f"cost_ratio: median over those problems of (the online cycle's final cost, warm-started "
        f"and budgeted: Prediction.solver['cost_final'] / RobotPlan.solver['cost_final']) / "
        f"(L-BFGS final cost)",
        f"speedup: goal = reference.goal_ms (median L-BFGS time, building the problem + solve, "
        f"as solve_time) / the p50 of the goal cycles' solve_time "
        f"({_f(d['goal_solve_ms']['p50'])} ms); joint = reference.joint_ms (median L-BFGS "
        f"solve) / the p50 of plan.solve_time ({_f(d['joint_solve_ms']['p50'])} ms)",
        f"joint_cycle: run_closed_loop crossing on {c['joint_clips']} shipped walking bags, "
        f"robot config/{ROBOT_URDF} frame '{ROBOT_FRAME}', JointPlanner horizon {JOINT_HORIZON}, "
        f"planning at {PLAN_RATE_HZ:g} Hz, budget {s.joint_budget:g} s; time = plan.solve_time + "
        f"plan.predict_time over {c['joint_cycles']} plans; collisions = closed-loop "
        f"collision_frames summed",
        f"loaded: the goal cycles again ({c['loaded_cycles']}) with ONE competing CPU-bound "
        f"process ({sys.executable} -c '{CompetingProcess.CODE}') started and killed by the "
        f"bench for each loaded clip ({d['competing_processes']}, "
        f"{_f(d['competing_cpu_s'])} CPU s over {_f(d['loaded_wall_s'])} s of loaded clips); loaded and unloaded alternate clip by clip "
        f"(hmp_ros/bench/load.py), so the ratio compares the same minutes of the machine",
        f"limit_fraction: {lim['flops']['total'] / 1e6:.1f} MFLOP per {HORIZON}-step rollout "
        f"forward + backward ({lim['flops']['steps']} recurrent steps x "
        f"{lim['flops']['weights_per_step']} weights x 2 FLOP, forward and backward each; a "
        f"training-style count with backward = 2 x forward would be "
        f"{lim['flops']['total_if_backward_2x'] / 1e6:.1f} MFLOP) in "
        f"{lim['rollout_ms']:.2f} ms = {lim['achieved_gflops']:.2f} GFLOP/s against "
        f"{lim['measured_gflops']:.2f} GFLOP/s measured for the same matrices streamed as "
        f"batch-1 products ({lim['measured_gflops_batch8']:.2f} GFLOP/s at batch 8); floor "
        f"{lim['floor_ms']:.2f} ms ({lim['dtype']})",
        f"paper_size: a randomly initialised 3 x 1000 network (the shipped model's normalisation) "
        f"on this CPU (no GPU), labelled 'cpu': {report['paper_size']['predict_cycles']} "
        f"predict cycles, {report['paper_size']['goal_cycles']} goal cycles from "
        f"{report['paper_size']['goal_clips']} reaching clips with the same budget",
        'targets: the figures of issue 8 (goal p95 <= 33 ms, goal error median <= 3 cm, '
        'cost_ratio <= 1.1, joint p95 <= 100 ms with no collisions, speedup >= 10, loaded p95 '
        '<= 2 x unloaded, 8 people p95 <= 100 ms); see "targets"',
    ]
    if s.quick:
        notes.append('--quick: a smoke configuration (few clips and cycles, the reference '
                     f'L-BFGS capped at {s.reference_iterations} iterations, one shortened '
                     'joint clip); its figures are not the benchmark')
    return notes


def _converged(status: Dict[str, int]) -> int:
    return int(status.get('converged', 0))


def _f(value) -> str:
    return '-' if value is None else f'{value:.1f}'


def write_report(report: Dict[str, Any], out: Path) -> Tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'bench.json'
    path.write_text(json.dumps(report, indent=2, allow_nan=False) + '\n')
    table = out / 'bench.txt'
    table.write_text(format_table(report) + '\n')
    return path, table
