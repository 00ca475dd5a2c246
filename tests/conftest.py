"""Shared test setup: make the workspace sources importable without an install.

Unit tests import the science straight from ``ros2_ws/src`` so an edit is tested
at once; integration tests (marked ``ros``) use the colcon install through
``ros2 run``.
"""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ("cp_msgs_py", "cp_sim", "cp_estimator"):
    path = os.path.join(ROOT, "ros2_ws", "src", pkg)
    if path not in sys.path:
        sys.path.insert(0, path)

# Isolate DDS for every process a test starts: a domain of our own and localhost-only
# discovery, so tests never talk to another ROS graph on this machine (or to each other
# when two sessions run at once). Child processes inherit os.environ.
if "CP_TEST_DOMAIN_FIXED" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(1 + (os.getpid() * 7919 + int.from_bytes(os.urandom(2), "little")) % 200)
    os.environ["CP_TEST_DOMAIN_FIXED"] = "1"
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: starts ROS 2 processes (ros2 run) on an isolated DDS domain")
