import numpy as np

from hmp_ros.goal_error import end_of_horizon_goal_error


def test_the_goal_key_point_at_the_last_step_is_measured():
    points = np.zeros((4, 9, 3))
    points[-1, 2] = [1.0, 2.0, 3.0]
    points[0, 2] = [9.0, 9.0, 9.0]           # an earlier step does not count
    assert end_of_horizon_goal_error(points, 2, [1.0, 2.0, 5.0]) == 2.0
    # A base goal (x, y): the height is left out.
    assert end_of_horizon_goal_error(points, 2, np.array([4.0, 6.0])) == 5.0
    assert end_of_horizon_goal_error(points, 2, None) is None
