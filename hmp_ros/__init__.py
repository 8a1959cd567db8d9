"""hmp_ros core: human motion prediction with motion optimisation.

Plain Python / torch; never imports rclpy (the ROS nodes live in
``hmp_ros_nodes`` and the message conversions in ``msg_adapters``).
"""

__version__ = '0.1.0'
