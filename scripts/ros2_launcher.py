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
  ros2 bag info BAG                           what ros2bag prints: files, size, duration,
                                              start/end, messages, per-topic type/count/format
  ros2 bag play BAG [--rate R] [--loop] [--delay S] [--topics T ...]
                                              republishes the raw CDR of the recorded topics
                                              with their types and offered QoS
                                              (metadata.yaml offered_qos_profiles), paced by
                                              the log times (rosbags-based)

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
    "this workspace's ros2 launcher implements only 'run', 'pkg', 'topic list|info|echo' and "
    "'bag info|play'; "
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


# ---- bag (rosbags-based) ----------------------------------------------------------------------

def _human_size(n):
    """ros2bag's size format: 1.2 KiB, 3.4 MiB..."""
    units = ["B", "KiB", "MiB", "GiB", "TiB"]
    value, i = float(n), 0
    while value >= 1024 and i < len(units) - 1:
        value, i = value / 1024, i + 1
    return f"{value:.1f} {units[i]}" if i else f"{int(value)} B"


def _stamp_text(ns):
    t = ns / 1e9
    return time.strftime("%b %e %Y %H:%M:%S", time.localtime(t)) + f".{int(ns % 10**9 // 10**6):03d} ({t:.9f})"


class BagUsageError(Exception):
    pass


def _bag_summary(path):
    """{files, size, storage, distro, start_ns, end_ns, count, topics: [(name, type, count,
    format, qos)]} of a rosbag2 directory (metadata.yaml) or a bare .mcap."""
    from pathlib import Path
    p = Path(path).expanduser()
    if not p.exists():
        raise BagUsageError(f"'{path}': no such file or directory")
    if p.is_dir():
        # what ros2bag prints comes from metadata.yaml, as there
        from ruamel.yaml import YAML
        meta_path = p / "metadata.yaml"
        if not meta_path.is_file():
            raise BagUsageError(f"'{path}': no metadata.yaml (a killed recording: run "
                                "`ros2 run cp_estimator bag_repair` on it)")
        try:
            meta = YAML(typ="safe").load(meta_path.read_text())["rosbag2_bagfile_information"]
            files = [str(f) for f in meta.get("relative_file_paths") or []]
            start = int(meta["starting_time"]["nanoseconds_since_epoch"])
            duration = int(meta["duration"]["nanoseconds"])
            rows = []
            for t in meta.get("topics_with_message_count") or []:
                tm = t["topic_metadata"]
                rows.append((tm["name"], tm["type"], int(t["message_count"]),
                             tm.get("serialization_format", "cdr"), tm.get("offered_qos_profiles")))
        except Exception as exc:  # noqa: BLE001 - any YAML / shape problem: one line
            raise BagUsageError(f"'{path}': not a rosbag2 metadata.yaml ({type(exc).__name__}: {exc})") from None
        size = sum((p / f).stat().st_size for f in files if (p / f).is_file()) + meta_path.stat().st_size
        return dict(files=files, size=size, storage=meta.get("storage_identifier", ""),
                    distro=meta.get("ros_distro", ""), start_ns=start, end_ns=start + duration,
                    count=int(meta.get("message_count", 0)), topics=rows)
    from mcap.reader import make_reader
    try:
        with open(p, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as exc:  # noqa: BLE001
        raise BagUsageError(f"'{path}': not a readable MCAP file ({str(exc).splitlines()[0]})") from None
    if summary is None or summary.statistics is None:
        raise BagUsageError(f"'{path}': MCAP file without summary (run bag_repair on it)")
    st = summary.statistics
    rows = []
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        rows.append((ch.topic, schema.name if schema else "", st.channel_message_counts.get(cid, 0),
                     ch.message_encoding, []))
    return dict(files=[p.name], size=p.stat().st_size, storage="mcap", distro="", start_ns=st.message_start_time,
                end_ns=st.message_end_time, count=st.message_count, topics=rows)


def bag_info(path):
    s = _bag_summary(path)
    duration = max(0, s["end_ns"] - s["start_ns"]) / 1e9 if s["count"] else 0.0
    pad = " " * 19
    lines = ["", "Files:             " + ("\n" + pad).join(s["files"]),
             f"Bag size:          {_human_size(s['size'])}",
             f"Storage id:        {s['storage']}",
             f"ROS Distro:        {s['distro']}",
             f"Duration:          {duration:.9f}s"]
    if s["count"]:
        lines += [f"Start:             {_stamp_text(s['start_ns'])}",
                  f"End:               {_stamp_text(s['end_ns'])}"]
    lines.append(f"Messages:          {s['count']}")
    rows = [f"Topic: {n} | Type: {t} | Count: {c} | Serialization Format: {fmt}"
            for n, t, c, fmt, _ in s["topics"]]
    lines.append("Topic information: " + ("\n" + pad).join(rows))
    lines += ["Service:           0", "Service information: "]
    return "\n".join(lines)


def _rclpy_qos(profiles, topic):
    """The QoS to offer for a recorded topic: the recorded offered QoS (as rosbag2 play
    adapts it: reliable / transient_local only when every recorded publisher offered it),
    else the contract's QoS for a contract topic, else the rclpy default (depth 10)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if profiles:
        rel = [p.reliability.name for p in profiles]
        dur = [p.durability.name for p in profiles]
        depth = max(int(p.depth) for p in profiles) or 10
        history = profiles[0].history.name
        return QoSProfile(
            history=HistoryPolicy.KEEP_ALL if history == "KEEP_ALL" else HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE if all(r == "RELIABLE" for r in rel)
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if all(d == "TRANSIENT_LOCAL" for d in dur)
            else DurabilityPolicy.VOLATILE)
    try:
        from cp_msgs_py import qos as cp_qos
        return cp_qos.profile_for(topic)
    except (ImportError, KeyError):
        return QoSProfile(depth=10)


def bag_play(args):
    import rclpy
    from pathlib import Path
    from rosbags.rosbag2 import Reader

    p = Path(args.bag).expanduser()
    if not (p / "metadata.yaml").is_file():
        return fail(f"'{args.bag}': not a bag directory with metadata.yaml "
                    "(a killed recording: run `ros2 run cp_estimator bag_repair` first)")
    if args.rate <= 0:
        return fail(f"--rate {args.rate}: must be > 0")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # noqa: BLE001
        return fail(f"'{args.bag}': cannot open the bag ({str(exc).splitlines()[0]})")
    conns = [c for c in reader.connections if not args.topics or c.topic in args.topics]
    if not conns:
        reader.close()
        return fail(f"'{args.bag}': no topic to play")

    def run(rclpy, node):
        pubs, by_id = {}, {}
        for c in conns:
            if c.topic not in pubs:
                try:
                    cls = message_class(c.msgtype)
                except (ImportError, AttributeError, ValueError):
                    print(f"{MSG_PREFIX} {c.topic}: type {c.msgtype} not importable, not played",
                          file=sys.stderr)
                    continue
                pubs[c.topic] = node.create_publisher(cls, c.topic, _rclpy_qos(
                    list(c.ext.offered_qos_profiles), c.topic))
            if c.topic in pubs:
                by_id[c.id] = pubs[c.topic].publish
        played = [0]   # counted as published, so Ctrl-C anywhere still reports it

        def play_all():
            while True:
                if args.delay > 0:
                    time.sleep(args.delay)
                t0_wall, t0_log = None, None
                for conn, t_ns, raw in reader.messages(connections=conns):
                    publish = by_id.get(conn.id)
                    if publish is None:
                        continue
                    if t0_wall is None:
                        t0_wall, t0_log = time.monotonic(), t_ns
                    due = t0_wall + (t_ns - t0_log) / 1e9 / args.rate
                    ahead = due - time.monotonic()
                    if ahead > 0.002:  # sleep in steps of >= 2 ms: batches at 4 kHz
                        time.sleep(ahead)
                    try:
                        publish(bytes(raw))
                    except Exception:  # noqa: BLE001 - Ctrl-C shut the context down: stop
                        if rclpy.ok():
                            raise
                        return
                    played[0] += 1
                if not args.loop or not rclpy.ok():
                    return

        try:
            play_all()
        except KeyboardInterrupt:   # Ctrl-C while sleeping between messages
            pass
        if rclpy.ok():
            # what was published reliably reaches the subscribers before the process goes
            from rclpy.duration import Duration
            for pub in pubs.values():
                pub.wait_for_all_acked(Duration(seconds=5.0))
        print(f"{MSG_PREFIX} played {played[0]} messages of {len(pubs)} topics from {args.bag}",
              file=sys.stderr)
        return 0

    try:
        return _with_node(run)
    finally:
        reader.close()


def verb_bag(argv):
    if argv and argv[0] not in ("info", "play", "-h", "--help"):
        hint = FULL_INSTALL_HINT.format(verb=f"bag {argv[0]}")
        if argv[0] == "record":
            hint += " (to record the product's topics: ros2 run cp_estimator recorder)"
        return fail(hint, code=2)
    parser = argparse.ArgumentParser(prog="ros2 bag", description="Various rosbag related sub-commands")
    sub = parser.add_subparsers(dest="cmd", required=True)
    info = sub.add_parser("info", help="Print information about a bag to the screen")
    info.add_argument("bag", help="bag directory (metadata.yaml) or a .mcap file")
    play = sub.add_parser("play", help="Play back ROS data from a bag")
    play.add_argument("bag", help="bag directory (metadata.yaml + .mcap)")
    play.add_argument("-r", "--rate", type=float, default=1.0,
                      help="rate at which to play back messages (default 1.0)")
    play.add_argument("-l", "--loop", action="store_true", help="enables loop playback")
    play.add_argument("-d", "--delay", type=float, default=0.0,
                      help="sleep duration before play (each loop), in s (default 0)")
    play.add_argument("--topics", nargs="+", help="topics to replay (default: all)")
    args = parser.parse_args(argv)
    if args.cmd == "info":
        try:
            print(bag_info(args.bag))
        except BagUsageError as exc:
            return fail(str(exc))
        return 0
    return bag_play(args)


VERBS = {"run": verb_run, "pkg": verb_pkg, "topic": verb_topic, "bag": verb_bag}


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
