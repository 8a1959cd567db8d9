"""Test setup shared by all tests: import path and a private, local-only ROS graph.

ROS variables are set here, before any test module imports rclpy, because
the middleware reads them when a context is initialised.
"""

import os
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))
# importlib import mode puts no test folder on sys.path; the shared test
# helpers (shared_data, tiny_checkpoint) live in test/.
sys.path.insert(0, str(Path(__file__).resolve().parent))

# Discovery never leaves this machine, whatever the caller's shell says.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy; conflicts with the above
# A domain of our own so parallel runs (and a developer's live ROS graph on the
# default domain 0) do not see each other. 1..100 stays inside the range that
# ROS documents as safe on Linux (0..101, clear of the ephemeral ports).
os.environ['ROS_DOMAIN_ID'] = os.environ.get('HMP_TEST_ROS_DOMAIN_ID') or str(1 + os.getpid() % 100)
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
