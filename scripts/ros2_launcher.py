#!/usr/bin/env python3
"""A small `ros2` command for machines without ros2cli (ROS 2 from PyPI wheels).

Installed into .venv/bin/ros2 by scripts/bootstrap.sh only when no real `ros2` is on PATH.
It implements the verbs this product needs, with the behaviour of ros2cli:

  ros2 run [--prefix CMD] PKG EXE [args...]   resolution as ros2run: the package's prefix from
                                              the ament index `packages` resource along
                                              AMENT_PREFIX_PATH, then an executable file named
                                              EXE under PREFIX/lib/PKG/
  ros2 pkg prefix PKG | list | executables [PKG]
  ros2 topic list [-t] | info TOPIC | echo TOPIC [TYPE] [--once] [--timeout S]

`run` replaces itself with the executable (exec), so arguments, signals (SIGINT, SIGTERM…) and
the exit code reach the node unchanged. Any other verb needs a full ROS 2 install.
"""
import argparse
import importlib
import os
import shlex
import sys
import time

MSG_PREFIX = "ros2:"
FULL_INSTALL_HINT = (
    "this workspace's ros2 launcher implements only 'run', 'pkg' and 'topic list|info|echo'; "
    "for '{verb}' install ROS 2 Jazzy (ros2cli) and source /opt/ros/jazzy/setup.bash"
)


# ---- ament index (as ament_index_python does it) ----------------------------------------------

def ament_prefixes():
    return [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def package_prefix(package_name):
    """First prefix on AMENT_PREFIX_PATH whose ament index registers the package."""
    for prefix in ament_prefixes():
        marker = os.path.join(prefix, "share", "ament_index", "resource_index", "packages",
                              package_name)
        if os.path.isfile(marker):
            return prefix
    return None


def all_packages():
    found = {}
    for prefix in ament_prefixes():
        index = os.path.join(prefix, "share", "ament_index", "resource_index", "packages")
        if os.path.isdir(index):
            for name in os.listdir(index):
                if not name.startswith("."):
                    found.setdefault(name, prefix)
    return found


def executable_paths(package_name, prefix):
    """Executable files under PREFIX/lib/PKG (walks sub-folders, skips dot folders) like ros2run."""
    base = os.path.join(prefix, "lib", package_name)
    paths = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.access(path, os.X_OK):
                paths.append(path)
    return paths


def fail(message, code=1):
    print(f"{MSG_PREFIX} {message}", file=sys.stderr)
    return code


# ---- verbs ------------------------------------------------------------------------------------

def verb_run(argv):
    parser = argparse.ArgumentParser(
        prog="ros2 run", description="Run a package specific executable")
    parser.add_argument("--prefix", help="Prefix command, which should go before the executable "
                        "(quote it if it has spaces, e.g. --prefix 'gdb -ex run --args')")
    parser.add_argument("package_name", help="Name of the ROS package")
    parser.add_argument("executable_name", help="Name of the executable")
    parser.add_argument("argv", nargs=argparse.REMAINDER, help="Pass arbitrary arguments")
    args = parser.parse_args(argv)
    prefix = package_prefix(args.package_name)
    if prefix is None:
        return fail(f"Package '{args.package_name}' not found")
    matches = [p for p in executable_paths(args.package_name, prefix)
               if os.path.basename(p) == args.executable_name]
    if not matches:
        return fail("No executable found")
    if len(matches) > 1:
        return fail("Multiple executables found:\n" + "\n".join(f"- {m}" for m in matches))
    cmd = [matches[0]] + args.argv
    if args.prefix:
        cmd = shlex.split(args.prefix) + cmd
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvp(cmd[0], cmd)
    except OSError as exc:
        return fail(f"cannot execute {cmd[0]}: {exc}")


def verb_pkg(argv):
    parser = argparse.ArgumentParser(prog="ros2 pkg", description="Various package related sub-commands")
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prefix", help="Output the prefix path of a package")
    p.add_argument("package_name")
    sub.add_parser("list", help="Output a list of available packages")
    e = sub.add_parser("executables", help="Output a list of package specific executables")
    e.add_argument("package_name", nargs="?")
    args = parser.parse_args(argv)
    if args.cmd == "prefix":
        prefix = package_prefix(args.package_name)
        if prefix is None:
            return fail("Package not found")
        print(prefix)
    elif args.cmd == "list":
        for name in sorted(all_packages()):
            print(name)
    else:
        packages = all_packages()
        names = [args.package_name] if args.package_name else sorted(packages)
        for name in names:
            if name not in packages:
                return fail("Package not found")
            for path in executable_paths(name, packages[name]):
                print(name, os.path.basename(path))
    return 0


def message_class(type_name):
    """'std_msgs/msg/Float64' -> the rclpy message class."""
    parts = type_name.split("/")
    if len(parts) != 3:
        raise ValueError(f"'{type_name}' is not a message type (expected pkg/msg/Name)")
    module = importlib.import_module(f"{parts[0]}.{parts[1]}")
    return getattr(module, parts[2])


def to_yaml(msg, indent=0):
    """Render a message the way `ros2 topic echo` does (YAML, nested by field)."""
    return "\n".join(_yaml_lines(msg, indent))


def _is_message(item):
    return hasattr(item, "get_fields_and_field_types")


def _yaml_lines(msg, indent):
    pad = "  " * indent
    lines = []
    for field in msg.get_fields_and_field_types():
        item = getattr(msg, field)
        if _is_message(item):
            lines.append(f"{pad}{field}:")
            lines.extend(_yaml_lines(item, indent + 1))
        elif _is_sequence(item) and len(item) and _is_message(item[0]):
            lines.append(f"{pad}{field}:")
            for element in item:
                body = _yaml_lines(element, indent + 1)
                body[0] = f"{pad}- {body[0].lstrip()}"
                lines.extend(body)
        else:
            lines.append(f"{pad}{field}: {_scalar(item)}")
    return lines


def _is_sequence(item):
    return not isinstance(item, (str, bytes)) and hasattr(item, "__len__")


def _scalar(item):
    if isinstance(item, str):
        return repr(item) if item == "" or item.strip() != item or ":" in item else item
    if _is_sequence(item):
        return "[" + ", ".join(_scalar(x) for x in list(item)) + "]"
    if isinstance(item, bool):
        return "true" if item else "false"
    if hasattr(item, "item"):  # numpy scalar
        item = item.item()
    return str(item)


def _with_node(fn):
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node("_ros2cli_launcher_%d" % os.getpid(), start_parameter_services=False)
    try:
        return fn(rclpy, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _discover(rclpy, node, wait_s, topic=None, settle_s=1.0, max_s=10.0):
    """Spin so DDS discovery fills the graph cache (ros2cli's daemon does this for it): at
    least `wait_s`, then on while new topics keep appearing (quiet for `settle_s`, at most
    `max_s`) - a loaded machine discovers slowly. Returns early once `topic` is known."""
    start = time.monotonic()
    names, changed = {}, start
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)
        now = time.monotonic()
        current = dict(node.get_topic_names_and_types())
        if current.keys() != names.keys():
            names, changed = current, now
        if topic is not None and topic in names:
            break
        if now - start >= wait_s and (now - changed >= settle_s or now - start >= max_s):
            break
    return names


def verb_topic(argv):
    parser = argparse.ArgumentParser(prog="ros2 topic", description="Various topic related sub-commands")
    sub = parser.add_subparsers(dest="cmd", required=True)
    lst = sub.add_parser("list", help="Output a list of available topics")
    lst.add_argument("-t", "--show-types", action="store_true")
    lst.add_argument("--spin-time", type=float, default=2.0,
                     help="discovery wait (s); goes on while new topics keep appearing")
    info = sub.add_parser("info", help="Print information about a topic")
    info.add_argument("topic_name")
    info.add_argument("-v", "--verbose", action="store_true")
    echo = sub.add_parser("echo", help="Output messages from a topic")
    echo.add_argument("topic_name")
    echo.add_argument("message_type", nargs="?", help="e.g. std_msgs/msg/Float64 (else discovered)")
    echo.add_argument("--once", action="store_true", help="Print the first message received and exit")
    echo.add_argument("--timeout", type=float, default=None,
                      help="exit non-zero if nothing arrives within this many seconds")
    args = parser.parse_args(argv)

    if args.cmd == "list":
        def run_list(rclpy, node):
            names = _discover(rclpy, node, args.spin_time)
            for name in sorted(names):
                types = ", ".join(names[name])
                print(f"{name} [{types}]" if args.show_types else name)
            return 0
        return _with_node(run_list)

    if args.cmd == "info":
        def run_info(rclpy, node):
            names = _discover(rclpy, node, 3.0, args.topic_name)
            if args.topic_name not in names:
                return fail(f"Unknown topic '{args.topic_name}'")
            print(f"Type: {', '.join(names[args.topic_name])}")
            pubs = node.get_publishers_info_by_topic(args.topic_name)
            subs = node.get_subscriptions_info_by_topic(args.topic_name)
            print(f"Publisher count: {len(pubs)}")
            print(f"Subscription count: {len([s for s in subs if not s.node_name.startswith('_ros2cli')])}")
            if args.verbose:
                for kind, infos in (("Publisher", pubs), ("Subscription", subs)):
                    for i in infos:
                        q = i.qos_profile
                        print(f"\n{kind}: node {i.node_namespace.rstrip('/')}/{i.node_name}\n"
                              f"  Reliability: {q.reliability.name}\n  History: {q.history.name} "
                              f"depth {q.depth}\n  Durability: {q.durability.name}")
            return 0
        return _with_node(run_info)

    def run_echo(rclpy, node):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        type_name = args.message_type
        if type_name is None:
            names = _discover(rclpy, node, 5.0, args.topic_name)
            if args.topic_name not in names:
                return fail(f"Could not determine the type for the passed topic "
                            f"'{args.topic_name}' (not advertised yet); give the type explicitly")
            type_name = names[args.topic_name][0]
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            return fail(f"The message type '{type_name}' is invalid: {exc}")
        # Match the publishers' offer as ros2 topic echo does: latched topics need
        # transient_local to see the last sample, best-effort publishers need best-effort.
        pubs = node.get_publishers_info_by_topic(args.topic_name)
        qos = QoSProfile(depth=100)
        if pubs and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
        if any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        received = []

        def callback(msg):
            print(to_yaml(msg))
            print("---", flush=True)
            received.append(1)

        node.create_subscription(cls, args.topic_name, callback, qos)
        start = time.monotonic()
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            if args.once and received:
                return 0
            if args.timeout is not None and not received and time.monotonic() - start > args.timeout:
                return fail(f"no message on '{args.topic_name}' within {args.timeout} s")
        return 0

    return _with_node(run_echo)


VERBS = {"run": verb_run, "pkg": verb_pkg, "topic": verb_topic}


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else 2
    verb = argv[0]
    if verb not in VERBS:
        return fail(FULL_INSTALL_HINT.format(verb=verb), code=2)
    return VERBS[verb](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
