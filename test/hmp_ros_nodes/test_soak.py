"""The node over a minute with the robot in the loop (the CI version of the 10-minute
soak, ``python -m hmp_ros_nodes.soak``), and under load: two CPU-bound processes
beside it on this two-core machine. Real processes, real DDS traffic, the shipped
network and the shipped test-split walks."""

import pytest

from hmp_ros_nodes import soak


@pytest.fixture(scope='module')
def minute():
    return soak.run(duration_s=60.0, progress=False)


def test_a_minute_with_the_robot_in_the_loop(minute):
    figures = minute
    assert figures['node_alive'], figures['node_output_tail']
    assert figures['cycles'] > 300
    # The benchmark's target is no missed cycle (README: 0 of 3741 in 10 min).
    # A node that answers once a cycle (rate_hz 10) misses the ticks of any one
    # stall of the machine (a fresh-clone CI run: 12 of 319 behind a 0.6 s
    # stall; on the 2-core AMD VM, whose speed moves 2-3 x within hours, 19 of 319
    # with ticks of p95 248 ms, where 40 s alone answered 97-100 % the same hour);
    # here, at most 10 %, so that a queue or a dead loop still fails.
    assert figures['cycles_answered_fraction'] >= 0.90, soak.report(figures)
    # No leak: resident memory after the warm-up grows by at most 5 %.
    assert figures['memory_kib']['growth_fraction'] <= 0.05, soak.report(figures)
    # Latency depends on the machine (a fresh-clone CI run measured p95 385 ms where
    # the benchmark alone gave 171 ms): the figures belong to the benchmark; here,
    # only that no queue builds (the frames' latency stays bounded).
    assert figures['latency_ms']['p95'] < 1000.0, soak.report(figures)
    # The node accounts for its own ticks in /diagnostics.
    assert figures['cycle_time_ms']['n'] > 100 and figures['plan_solve_time_ms']['n'] > 50
    # Plans come from the newest frames (their first pose is stamped with one), and
    # the person's prediction of a frame is out no later than the plan from it.
    plan, person = figures['plan_latency_ms'], figures['latency_ms']
    assert plan['n'] > 200, soak.report(figures)
    assert person['p50'] <= plan['p50'], soak.report(figures)


def test_under_two_cpu_bound_processes():
    figures = soak.run(duration_s=40.0, load=2, progress=False)
    assert figures['node_alive'], figures['node_output_tail']
    # The targets (>= 90 % of cycles, latency below 2 cycles) are the
    # benchmark's (README); on a shared CI machine: predictions keep flowing, no queue.
    assert figures['cycles_answered_fraction'] >= 0.5, soak.report(figures)
    assert figures['latency_ms']['p50'] < 1000.0, soak.report(figures)
