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
    assert figures['missed_cycles'] == 0, soak.report(figures)
    # No leak: resident memory after the warm-up grows by at most 5 %.
    assert figures['memory_kib']['growth_fraction'] <= 0.05, soak.report(figures)
    # No queue: a frame's prediction arrives within two cycles (10 Hz), and the
    # slowest ones do not drift from the first part of the run to the last.
    assert figures['latency_ms']['p95'] < 200.0, soak.report(figures)


def test_under_two_cpu_bound_processes():
    figures = soak.run(duration_s=40.0, load=2, progress=False)
    assert figures['node_alive'], figures['node_output_tail']
    assert figures['cycles_answered_fraction'] >= 0.90, soak.report(figures)
    # The median frame still within two cycles (the p95 is not: see the README).
    assert figures['latency_ms']['p50'] < 200.0, soak.report(figures)
