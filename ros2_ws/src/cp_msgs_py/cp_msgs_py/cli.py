"""Command-line front of the product's nodes: ROS arguments checked before rclpy starts.

Every node's `main` calls `check_ros_args` first, so a malformed `--ros-args` rule, a missing or
malformed `--params-file` or a stray argument gives one line on stderr and exit code 2 instead
of a traceback from rcl, and `--help` prints the node's parameter table.
"""
from __future__ import annotations

import sys
from typing import Optional, Sequence

EXIT_BAD_ARGUMENT = 2


def check_ros_args(argv: Optional[Sequence[str]], node_name: str, usage: str) -> Optional[int]:
    """None when the node may start; else the exit code (0 after --help)."""
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if argv is None else argv)
    try:
        extra = remove_ros_args(argv)[1:]
    except Exception as exc:  # rcl refuses a malformed -p rule or params file
        print(f"{node_name}: error: {str(exc).split(', at ')[0]}", file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    if "--params-file" in argv:
        path = argv[argv.index("--params-file") + 1] if argv.index("--params-file") + 1 < len(argv) else ""
        problem = _params_file_problem(path)
        if problem:
            print(f"{node_name}: error: --params-file {path!r}: {problem}", file=sys.stderr)
            return EXIT_BAD_ARGUMENT
    if extra:
        if extra[0] in ("-h", "--help"):
            print_quietly(usage)
            return 0
        # a bad argument gets the usage (DESIGN.md); the parameter table is behind --help
        print(usage.splitlines()[0], file=sys.stderr)
        print(f"{node_name}: error: unexpected argument {extra[0]!r} (parameters go after "
              f"--ros-args, e.g. --ros-args -p name:=value; --help lists them)", file=sys.stderr)
        return EXIT_BAD_ARGUMENT
    return None


def print_quietly(text: str) -> None:
    """Print to stdout; a reader that has gone (`--help | head -2`) ends it without a traceback."""
    import os

    try:
        print(text, flush=True)
    except BrokenPipeError:
        # keep Python's exit-time flush of stdout from raising again (Python docs, signal)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def read_yaml(path: str):
    """The data of a YAML file, read with safe_load only; ValueError with a short reason
    ('no such file', 'not valid YAML (ScannerError)', ...) for the caller to prefix."""
    import os

    import yaml

    if not path or not os.path.isfile(path):
        raise ValueError("no such file")
    try:
        with open(path, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise ValueError(f"not valid YAML ({exc.__class__.__name__})") from None
    except OSError as exc:
        raise ValueError(exc.strerror) from None


def _params_file_problem(path: str) -> Optional[str]:
    try:
        data = read_yaml(path)
    except ValueError as exc:
        return str(exc)
    if not isinstance(data, dict) or not all(
            isinstance(v, dict) and isinstance(v.get("ros__parameters"), dict) for v in data.values()):
        return "expected 'NODE_NAME: ros__parameters: {...}'"
    return None


def usage_from_table(command: str, rows) -> str:
    """Usage text: `rows` of (name, default, description)."""
    lines = [f"usage: {command} [--ros-args --params-file FILE -p NAME:=VALUE ...]", "", "parameters (default; meaning):"]
    lines += [f"  {name} = {default!r}; {description}" for name, default, description in rows]
    return "\n".join(lines)
