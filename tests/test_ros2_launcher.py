"""The workspace's `ros2` launcher resolves and runs executables exactly as ros2run does.

These tests run scripts/ros2_launcher.py directly (not whatever `ros2` is on PATH), against a
fake ament prefix built in a temporary folder, so they hold on any machine.
"""
import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCHER = os.path.join(ROOT, "scripts", "ros2_launcher.py")


def make_prefix(tmp_path, name, package, executables):
    prefix = tmp_path / name
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / package).write_text("")
    lib = prefix / "lib" / package
    lib.mkdir(parents=True)
    for exe, body in executables.items():
        path = lib / exe
        path.write_text("#!/bin/sh\n" + body)
        path.chmod(0o755)
    return prefix


def launch(args, prefixes, **kwargs):
    env = dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(str(p) for p in prefixes))
    return subprocess.run([sys.executable, LAUNCHER] + args, env=env, capture_output=True,
                          text=True, timeout=30, **kwargs)


def test_run_forwards_arguments_and_exit_code(tmp_path):
    prefix = make_prefix(tmp_path, "a", "pkg", {"tool": 'echo "args:$*"; exit 7\n'})
    result = launch(["run", "pkg", "tool", "--ros-args", "-p", "x:=1"], [prefix])
    assert result.returncode == 7
    assert result.stdout.strip() == "args:--ros-args -p x:=1"


def test_first_prefix_with_the_package_wins(tmp_path):
    first = make_prefix(tmp_path, "first", "pkg", {"tool": "echo first\n"})
    second = make_prefix(tmp_path, "second", "pkg", {"tool": "echo second\n"})
    assert launch(["run", "pkg", "tool"], [first, second]).stdout.strip() == "first"
    assert launch(["run", "pkg", "tool"], [second, first]).stdout.strip() == "second"


def test_unknown_package_and_executable_are_reported(tmp_path):
    prefix = make_prefix(tmp_path, "a", "pkg", {"tool": "true\n"})
    missing_pkg = launch(["run", "nopkg", "tool"], [prefix])
    assert missing_pkg.returncode == 1 and "Package 'nopkg' not found" in missing_pkg.stderr
    missing_exe = launch(["run", "pkg", "nope"], [prefix])
    assert missing_exe.returncode == 1 and "No executable found" in missing_exe.stderr


def test_non_executable_files_are_not_run(tmp_path):
    prefix = make_prefix(tmp_path, "a", "pkg", {"tool": "true\n"})
    (prefix / "lib" / "pkg" / "tool").chmod(0o644)
    assert "No executable found" in launch(["run", "pkg", "tool"], [prefix]).stderr


def _as_a_shell_starts_it():
    """The signal state an interactive shell gives a command (default dispositions, nothing
    blocked). The test process may have SIGINT ignored or blocked by then (an in-process Dask
    cluster, DDS threads), and both are inherited through exec: bash cannot trap a signal
    that was ignored when it started."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_SETMASK, [])


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 43), (signal.SIGINT, 42)])
def test_signals_reach_the_executable(tmp_path, sig, code):
    ready = tmp_path / "ready"
    body = (f"trap 'exit 42' INT\ntrap 'exit 43' TERM\ntouch {ready}\n"
            "while true; do sleep 0.05; done\n")
    prefix = make_prefix(tmp_path, "a", "pkg", {"waiter": body})
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    proc = subprocess.Popen([sys.executable, LAUNCHER, "run", "pkg", "waiter"], env=env,
                            preexec_fn=_as_a_shell_starts_it)
    deadline = time.monotonic() + 20
    while not ready.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ready.exists(), "the executable never started"
    proc.send_signal(sig)
    assert proc.wait(timeout=10) == code


def test_other_verbs_say_a_full_install_is_needed(tmp_path):
    result = launch(["bag", "record"], [])
    assert result.returncode == 2
    assert "install ROS 2 Jazzy" in result.stderr
    assert "ros2 run cp_estimator recorder" in result.stderr   # what to use instead
    result = launch(["service", "list"], [])
    assert result.returncode == 2 and "install ROS 2 Jazzy" in result.stderr


def test_bag_verbs_are_listed_and_explain_themselves(tmp_path):
    result = launch(["bag", "play", "--help"], [])
    assert result.returncode == 0
    for option in ("--rate", "--loop", "--delay", "--topics"):
        assert option in result.stdout
    assert "ros2 bag info BAG" in launch(["--help"], []).stdout
    result = launch(["bag", "play", str(tmp_path)], [])
    assert result.returncode == 1 and len(result.stderr.strip().splitlines()) == 1


def test_pkg_prefix_and_executables(tmp_path):
    prefix = make_prefix(tmp_path, "a", "pkg", {"tool": "true\n", "other": "true\n"})
    assert launch(["pkg", "prefix", "pkg"], [prefix]).stdout.strip() == str(prefix)
    listing = launch(["pkg", "executables", "pkg"], [prefix]).stdout.split("\n")
    assert "pkg other" in listing and "pkg tool" in listing
