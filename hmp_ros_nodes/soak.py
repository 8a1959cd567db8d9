"""Soak and load runs of a live ``predictor_node`` with the robot in the loop.

    python -m hmp_ros_nodes.soak --duration 600 --out docs/results/soak          # the soak
    python -m hmp_ros_nodes.soak --duration 60 --load 2 --out docs/results/load  # under load

The node runs in its own process with the shipped network and plans the mobile
base at ``plan_rate_hz``. A probe plays the shipped test-split walks (never
trained on) at 30 Hz, one after another with a 2 s pause between people, and a
simulated robot follows the newest plan between two goals on either side of
the person's path. Optional CPU-bound processes (``--load N``: busy loops,
started here) compete for the cores. Recorded:

* the node's resident memory (``/proc``) every 2 s, and its growth from the
  end of the warm-up to the end;
* missed cycles: compute ticks (at the node's cycle rate) while the person was
  being played in which no prediction was published;
* latency: from a frame's stamp (the probe's wall clock when it sent it) to
  the arrival of the first prediction of that frame, p50 / p95 / p99 / max, overall
  and in the first and the last minute, from the end of the warm-up on (the
  whole run's too);
* plan latency: from the stamp of the newest frame a plan was made from to the
  plan's arrival.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry

from hmp_ros.bag_io import read_human_bag
from hmp_ros.sample_bags import shipped_walking_bags
from msg_adapters.path import path_to_arrays
from msg_adapters.robot import StampedPose, pose_to_odometry, pose_to_pose_stamped

from .harness import (NodeProcess, Probe, diagnostic_values, latest_diagnostics, percentile,
                      run_probe_context, trajectory_stamp_ns)

WARM_UP_S = 10.0
PAUSE_S = 2.0           # between two people (longer than the node's max_gap)
MEMORY_EVERY_S = 2.0


BUSY_LOOP = 'while True: pass'   # one CPU-bound competitor


def _rss_kib(pid: int) -> Optional[int]:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _latency_stats(values_ms: List[float]) -> Dict[str, float]:
    return {'n': len(values_ms), 'p50': percentile(values_ms, 50), 'p95': percentile(values_ms, 95),
            'p99': percentile(values_ms, 99), 'max': float(max(values_ms)) if values_ms else float('nan')}


def run(duration_s: float = 60.0, load: int = 0, rate_hz: float = 10.0,
        plan_rate_hz: float = 10.0, params: Optional[Dict[str, object]] = None,
        progress: bool = True) -> Dict[str, object]:
    """One soak (or load) run; returns the figures (see the module doc)."""
    walks = [read_human_bag(p).states for p in shipped_walking_bags()]
    busy: List[subprocess.Popen] = []
    node = NodeProcess('hmp_ros_nodes.predictor_node',
                       dict({'rate_hz': rate_hz, 'plan_rate_hz': plan_rate_hz}, **(params or {})))
    context = run_probe_context()
    probe = Probe(context, 'hmp_soak_probe').spin_in_background()
    memory, sent, playing = [], [], []
    try:
        node.start()
        probe.wait_for_predictor(node)
        # Processes of their own, not forks: this one runs DDS threads, and a
        # forked child would inherit them (and pytest's signal handlers) half-copied.
        busy += [subprocess.Popen([sys.executable, '-c', BUSY_LOOP]) for _ in range(load)]
        start = time.monotonic()
        next_memory = start
        clip, frame = 0, 0
        robot = None
        goal_index = 0
        goal_sent_at = 0.0
        segment_start = time.monotonic_ns()
        next_frame = time.monotonic()
        last_report = start
        while time.monotonic() - start < duration_s:
            now = time.monotonic()
            if now >= next_memory:
                memory.append((now - start, _rss_kib(node.pid)))
                next_memory += MEMORY_EVERY_S
            if progress and now - last_report >= 30:
                last_report = now
                print(f'soak: {now - start:.0f} / {duration_s:.0f} s, {len(sent)} frames, '
                      f'{probe.count("trajectory")} predictions', file=sys.stderr, flush=True)
            states = walks[clip]
            if frame == 0:
                # A new person: the robot waits on one side of the walk, its goal on the other.
                base = states[len(states) // 2, :2]
                heading = states[-1, :2] - states[0, :2]
                side = np.array([-heading[1], heading[0]]) / max(np.linalg.norm(heading), 1e-6)
                goals = [base + 2.5 * side, base - 2.5 * side]
                robot = np.array([*goals[1], np.arctan2(*(goals[0] - goals[1])[::-1])])
                goal_index = 0
                segment_start = time.monotonic_ns()
            stamp = time.time_ns()
            probe.publish_state(stamp, states[frame])
            sent.append((stamp, time.monotonic_ns()))
            # Ideal tracking: the robot is where the newest plan puts it now.
            plan = probe.latest('plan', segment_start)
            if plan is not None:
                _, stamps, positions, yaws = path_to_arrays(plan.msg)
                k = int(np.clip(np.searchsorted(stamps, stamp), 0, len(stamps) - 1))
                robot = np.array([positions[k, 0], positions[k, 1], yaws[k]])
            if np.linalg.norm(robot[:2] - goals[goal_index]) < 0.3:
                goal_index = 1 - goal_index
            probe.odom_pub.publish(pose_to_odometry(Odometry, StampedPose(
                probe.get_clock().now().nanoseconds, 'world',
                np.array([robot[0], robot[1], 0.0]), float(robot[2]))))
            if now - goal_sent_at > 1.0:
                goal_sent_at = now
                probe.robot_goal_pub.publish(pose_to_pose_stamped(PoseStamped, StampedPose(
                    0, 'world', np.array([*goals[goal_index], 0.0]), 0.0)))
            frame += 1
            next_frame += 1 / 30
            if frame == len(states):
                playing.append((segment_start, time.monotonic_ns()))
                frame, clip = 0, (clip + 1) % len(walks)
                next_frame += PAUSE_S
            time.sleep(max(0.0, next_frame - time.monotonic()))
        if frame:
            playing.append((segment_start, time.monotonic_ns()))
        time.sleep(1.0)
        alive = node.alive()
        diagnostics = latest_diagnostics(probe) or {}
    finally:
        for p in busy:
            p.kill()
        for p in busy:
            p.wait(timeout=5.0)
        node.stop()
        probe.shutdown()
        context.try_shutdown()
    return _figures(duration_s, load, rate_hz, start, sent, playing, memory, probe, alive,
                    diagnostics, node.output)


def _figures(duration_s, load, rate_hz, start, sent, playing, memory, probe, alive,
             diagnostics, output) -> Dict[str, object]:
    start_ns = int(start * 1e9)
    sent_at = {stamp: at for stamp, at in sent}
    trajectories = probe.received('trajectory')
    arrivals = [r.monotonic_ns for r in trajectories if trajectory_stamp_ns(r.msg) in sent_at]
    latency = _first_answer_latencies(trajectories, sent_at, start_ns)
    # Plan latency: from the stamp of the newest frame a plan was made from (its
    # first pose's) to the plan's arrival.
    plan_latency = [v for v, t in _first_answer_latencies(probe.received('plan'), sent_at,
                                                          start_ns) if t >= WARM_UP_S]
    # Missed cycles: ticks of the node's cycle, one person playing (after the
    # first second of each, which only fills the history), without a prediction.
    period_ns = int(1e9 / rate_hz)
    arrivals = np.sort(np.asarray(arrivals, dtype=np.int64))
    ticks = missed = 0
    for begin, end in playing:
        begin = max(begin + 1_500_000_000, start_ns + int(WARM_UP_S * 1e9))
        for t in range(begin, end - period_ns, period_ns):
            ticks += 1
            i = np.searchsorted(arrivals, t)
            if i >= len(arrivals) or arrivals[i] >= t + 2 * period_ns:
                missed += 1         # nothing published within two cycles of this tick
    cycle_ms, solve_ms = _cycle_times(probe)
    after = [kib for t, kib in memory if t >= WARM_UP_S and kib is not None]
    # Latency from the end of the warm-up on, as memory and missed cycles: the
    # node's first seconds (lazy imports, the first person's first plans) are start-up.
    lat = [v for v, t in latency if t >= WARM_UP_S]
    first = [v for v, t in latency if WARM_UP_S <= t < WARM_UP_S + 60.0]
    last = [v for v, t in latency if t >= max(duration_s - 60.0, WARM_UP_S)]
    return {
        'duration_s': duration_s, 'load_processes': load, 'rate_hz': rate_hz,
        'node_alive': alive, 'frames_sent': len(sent), 'predictions': len(trajectories),
        'frames_answered_fraction': len({trajectory_stamp_ns(r.msg) for r in trajectories}
                                        & set(sent_at)) / max(len(sent), 1),
        'cycles': ticks, 'missed_cycles': missed,
        'cycles_answered_fraction': 1.0 - missed / max(ticks, 1),
        'memory_kib': {'after_warm_up': after[0] if after else None,
                       'end': after[-1] if after else None,
                       'max': max(after) if after else None,
                       'growth_fraction': (after[-1] - after[0]) / after[0] if after else None,
                       'samples': memory},
        'latency_ms': _latency_stats(lat),
        'latency_with_warm_up_ms': _latency_stats([v for v, _ in latency]),
        'latency_first_minute_ms': _latency_stats(first),
        'latency_last_minute_ms': _latency_stats(last),
        'plan_latency_ms': _latency_stats(plan_latency),
        # (seconds into the run the frame was sent, latency ms) of every answered frame
        'latency_samples': [(round(t, 3), round(v, 1)) for v, t in latency],
        # The node's own account: wall time of its compute ticks and of the joint solves.
        'cycle_time_ms': _latency_stats(cycle_ms), 'plan_solve_time_ms': _latency_stats(solve_ms),
        'diagnostics': diagnostics,
        'node_output_tail': output[-3000:],
    }


def _first_answer_latencies(received, sent_at: Dict[int, int], start_ns: int):
    """(latency ms, seconds into the run the frame was sent) of each sent frame's
    first answer among ``received`` (messages stamped with the frame's stamp).

    A frame counts once, at its first answer: when the person pauses, plans for
    the moving robot re-publish the person's prediction of the same newest
    frame, which is no queue. Stamp to arrival on one wall clock (probe and
    node share the machine)."""
    out, seen = [], set()
    for r in received:
        stamp = trajectory_stamp_ns(r.msg)
        if stamp in sent_at and stamp not in seen:
            seen.add(stamp)
            out.append(((r.wall_ns - stamp) / 1e6, (sent_at[stamp] - start_ns) / 1e9))
    return out


def _cycle_times(probe: Probe):
    """Per-tick wall times and joint-solve times the node reported in /diagnostics
    (each tick once: its diagnostics may be published more than once)."""
    cycles, solves = {}, {}
    for received in probe.received('diagnostics'):
        values = diagnostic_values(received.msg) or {}
        if 'cycles' in values and 'last_cycle_time_ms' in values:
            cycles[int(values['cycles'])] = float(values['last_cycle_time_ms'])
        plan = diagnostic_values(received.msg, 'hmp_predictor: robot plan') or {}
        if 'plan_stamp_ns' in plan:
            solves[int(plan['plan_stamp_ns'])] = float(plan['plan_solve_time_ms'])
    return [v for k, v in sorted(cycles.items()) if k > 0], list(solves.values())


def report(figures: Dict[str, object]) -> str:
    mem, lat = figures['memory_kib'], figures['latency_ms']
    first, last = figures['latency_first_minute_ms'], figures['latency_last_minute_ms']
    rows = [
        ('duration', f"{figures['duration_s']:.0f} s, {figures['load_processes']} CPU-bound "
                     f"processes beside"),
        ('node alive at the end', str(figures['node_alive'])),
        ('frames sent / answered', f"{figures['frames_sent']} / "
                                   f"{figures['frames_answered_fraction']:.1%}"),
        ('cycles / missed', f"{figures['cycles']} / {figures['missed_cycles']} "
                            f"({figures['cycles_answered_fraction']:.1%} answered)"),
        ('resident memory after warm-up / end', f"{mem['after_warm_up']} / {mem['end']} KiB "
                                                f"({mem['growth_fraction']:+.1%})"
         if mem['after_warm_up'] else 'n/a'),
        ('latency p50 / p95 / p99 / max', f"{lat['p50']:.0f} / {lat['p95']:.0f} / "
                                          f"{lat['p99']:.0f} / {lat['max']:.0f} ms"),
        ('latency p99, first / last minute', f"{first['p99']:.0f} / {last['p99']:.0f} ms"),
    ]
    whole = figures.get('latency_with_warm_up_ms')
    if whole and whole['n']:
        rows.append(('latency p95 / p99 with the warm-up', f"{whole['p95']:.0f} / "
                                                          f"{whole['p99']:.0f} ms"))
    plan = figures.get('plan_latency_ms')
    if plan and plan['n']:
        rows.append(('plan latency (newest frame stamp to plan) p50 / p95 / p99 / max',
                     f"{plan['p50']:.0f} / {plan['p95']:.0f} / {plan['p99']:.0f} / "
                     f"{plan['max']:.0f} ms"))
    cycle, solve = figures.get('cycle_time_ms'), figures.get('plan_solve_time_ms')
    if cycle and cycle['n']:
        rows.append(('node tick p50 / p95 (joint solve p50 / p95)',
                     f"{cycle['p50']:.0f} / {cycle['p95']:.0f} ms "
                     f"({solve['p50']:.0f} / {solve['p95']:.0f} ms)" if solve['n']
                     else f"{cycle['p50']:.0f} / {cycle['p95']:.0f} ms"))
    return '\n'.join(['| figure | value |', '|---|---|'] + [f'| {a} | {b} |' for a, b in rows])


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='seconds (600)')
    parser.add_argument('--load', type=int, default=0, help='CPU-bound processes beside (0)')
    parser.add_argument('--rate', type=float, default=10.0, help='prediction rate_hz (10)')
    parser.add_argument('--plan-rate', type=float, default=10.0, help='plan_rate_hz (10)')
    parser.add_argument('--out', type=Path, default=None, help='directory for soak.json')
    args = parser.parse_args(argv)
    if args.duration <= WARM_UP_S:
        parser.error(f'--duration must be longer than the {WARM_UP_S:g} s warm-up')
    figures = run(args.duration, args.load, args.rate, args.plan_rate)
    text = report(figures)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'soak.json').write_text(json.dumps(figures, indent=1))
        (args.out / 'README.md').write_text(
            '# Soak run\n\n`python -m hmp_ros_nodes.soak ' + ' '.join(sys.argv[1:] if argv is None
                                                                     else argv)
            + '`\n\n' + text + '\n')
    return 0 if figures['node_alive'] else 1


if __name__ == '__main__':
    sys.exit(main())
