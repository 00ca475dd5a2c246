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
# pytest keeps the test modules it rewrote (their asserts) in __pycache__ only where Python may
# write bytecode: allow it in this process (PYTHONDONTWRITEBYTECODE=1 in the environment cost
# every run seconds of rewriting); processes started from here keep the environment's setting.
sys.dont_write_bytecode = False


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: starts ROS 2 processes (ros2 run) on an isolated DDS domain")


# --- order and graph jobs ---------------------------------------------------------------
# The modules that start ROS graphs run after the others, in this order; the graph runs that
# some of them share (ros_helpers.background_fixture) start in the background as soon as the tests
# are collected, each on a DDS domain of its own, and overlap the unit tests. The fleet's load
# test runs last, once those jobs are done (it measures loss under a fixed load).
GRAPH_MODULES = ("test_bag_repair", "test_compression", "test_recorder", "test_bridge_pass_node",
                 "test_faults_params", "test_fleet", "test_faults_graph", "test_ros2_bag",
                 "test_realism_live", "test_real_vehicle_live", "test_graph", "test_fleet_live")


def _module_rank(item):
    name = item.module.__name__.rsplit(".", 1)[-1] if getattr(item, "module", None) else ""
    return GRAPH_MODULES.index(name) + 1 if name in GRAPH_MODULES else 0


def pytest_collection_modifyitems(session, config, items):
    order = {id(item): i for i, item in enumerate(items)}
    items.sort(key=lambda item: (_module_rank(item), order[id(item)]))


def pytest_collection_finish(session):
    import ros_helpers
    if session.config.option.collectonly:
        return
    workers = int(os.environ.get("CP_TEST_BACKGROUND", "2"))
    names = []
    for item in session.items:
        for name in getattr(item, "fixturenames", ()):
            if name in ros_helpers._JOBS and name not in names:
                names.append(name)
    factory = session.config._tmp_path_factory
    ros_helpers.start_background(names, lambda name: factory.mktemp(name), workers)


def pytest_sessionfinish(session, exitstatus):
    import ros_helpers
    ros_helpers.stop_background()
