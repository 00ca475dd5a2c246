"""bag_repair: rebuild a readable rosbag2 bag from what a killed recorder left on disk.

    ros2 run cp_estimator bag_repair BAG [--output OUT] [--force] [--compression C]

BAG is a bag directory (typically without metadata.yaml, its .mcap without summary or
footer, the last chunk possibly cut) or a bare .mcap. Every complete message is
recovered (bag_io's tolerant scan: truncated last chunk read up to the cut, damage in
the middle skipped to the next chunk) and written in log-time order into a new MCAP
with summary and a version-9 metadata.yaml, so rosbags, the mcap library, Foxglove and
``ros2 bag`` open it. The new chunks are compressed as the original's were (zstd, lz4 or
none, what the recorder's ``compression`` parameter chose; ``--compression`` to change it).

In place (default for a directory): the new file takes the original's place; the
original bytes are kept as ``<file>.mcap.damaged`` (and an old metadata.yaml as
``metadata.yaml.damaged``): nothing is deleted. For a bare .mcap the default output is
the directory ``<stem>_repaired`` beside it. ``--output OUT`` writes a new bag
directory OUT and leaves BAG untouched.

Prints one line per topic with the messages recovered, what was skipped, and a final
JSON line ``{"bag", "recovered": {topic: n}, "total", "problems"}``. Exit 0 on success
(also "intact, nothing to do"), 1 when nothing is recoverable or on I/O errors, 2 on
bad arguments.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from cp_estimator.bags import reader as bag_io


class RepairError(Exception):
    """One-line failure of the repair."""


def _rosbags_qos(profiles):
    from rosbags.rosbag2.metadata import parse_qos
    try:
        return parse_qos(profiles or [])
    except Exception:  # noqa: BLE001 - foreign / damaged QoS metadata: record without
        return []


def _definition(info: bag_io.TopicInfo) -> tuple[str, str]:
    """(msgdef, rihs01) of a topic for the new bag: the bag's own schema if it has one."""
    store = bag_io._typestore_for([info])
    msgdef = info.msgdef if info.schema_encoding in ('ros2msg', 'ros2idl') and info.msgdef \
        else store.generate_msgdef(info.type_name, ros_version=2)[0]
    rihs01 = info.type_description_hash or store.hash_rihs01(info.type_name)
    return msgdef, rihs01


def original_compression(bag: bag_io.Bag) -> str:
    """The recorder ``compression`` value of the bag's chunks (the most common one), 'none'
    for a bag without compressed chunks."""
    from cp_estimator.bags.writer import COMPRESSIONS
    seen = {}
    for scan in getattr(bag, 'scans', []):
        for ref in getattr(scan, 'chunks', []):
            seen[ref.compression] = seen.get(ref.compression, 0) + 1
    by_mcap = {v: k for k, v in COMPRESSIONS.items()}
    known = {c: n for c, n in seen.items() if c in by_mcap}
    return by_mcap[max(known, key=known.get)] if known else 'none'


def write_bag(bag: bag_io.Bag, out: Path, compression: str | None = None) -> dict:
    """All readable messages of bag into a new bag directory out; {topic: count}.

    compression: 'zstd', 'lz4' or 'none' for the new chunks; None = as the original's."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2.errors import WriterError
    from cp_estimator.bags.writer import writer_class
    if compression is None:
        compression = original_compression(bag)
    writer = writer_class(compression)(out, version=9, storage_plugin=StoragePlugin.MCAP)
    try:
        writer.open()
    except (WriterError, OSError) as exc:
        raise RepairError(f'{out}: cannot create ({exc})') from None
    conns = {}
    counts = {}
    try:
        for name, info in bag.topics.items():
            if not info.count or not info.type_name:
                continue
            msgdef, rihs01 = _definition(info)
            conns[name] = writer.add_connection(
                name, info.type_name, msgdef=msgdef, rihs01=rihs01,
                offered_qos_profiles=_rosbags_qos(info.offered_qos_profiles))
            counts[name] = 0
        for m in bag.messages(list(conns), raw=True):
            writer.write(conns[m.topic], m.log_time_ns, m.data)
            counts[m.topic] += 1
        writer.set_custom_data('repaired_by', 'cp_estimator bag_repair')
        writer.close()
    except OSError as exc:
        _abort(writer)
        raise RepairError(f'{out}: write failed ({exc.strerror or exc}); the original '
                          'files are untouched') from None
    except BaseException:
        _abort(writer)
        raise
    return counts


def _abort(writer) -> None:
    """Close a failed writer; closing flushes, which fails again on a full disk."""
    try:
        writer.abort()
    except OSError:
        pass


def repair(path: Path, output: Path | None = None, force: bool = False,
           compression: str | None = None) -> dict:
    """Repair path; returns {'bag', 'recovered', 'total', 'problems', 'action'}."""
    if not path.exists():
        raise RepairError(f'{path}: no such file or directory')
    try:
        bag = bag_io.open_bag(path, required=(), full_scan=True)
    except bag_io.BagError as exc:
        raise RepairError(f'nothing recoverable: {exc}') from None
    with bag:
        _check_inside(path, bag)
        intact = (path.is_dir() and (path / 'metadata.yaml').is_file() and not bag.problems
                  and all(s.has_summary or _has_footer(s.path) for s in bag.scans))
        if intact and not force and output is None:
            counts = {n: t.count for n, t in bag.topics.items() if t.count}
            return dict(bag=str(path), recovered=counts, total=sum(counts.values()),
                        problems=[], action='intact, nothing to repair')
        if output is not None:
            counts = write_bag(bag, output, compression)
            result_path = output
        else:
            bag_dir = path if path.is_dir() else path.with_name(path.stem + '_repaired')
            if path.is_file():
                counts = write_bag(bag, bag_dir, compression)
            else:
                tmp_root = path / f'.repair-{os.getpid()}'
                if tmp_root.exists():
                    shutil.rmtree(tmp_root)
                tmp_root.mkdir()
                try:
                    counts = write_bag(bag, tmp_root / path.name, compression)
                    _swap_in(path, tmp_root / path.name, [s.path for s in bag.scans])
                finally:
                    shutil.rmtree(tmp_root, ignore_errors=True)
            result_path = bag_dir
        problems = list(bag.problems)
    return dict(bag=str(result_path), recovered=counts, total=sum(counts.values()),
                problems=problems, action='repaired')


def _check_inside(path: Path, bag: bag_io.Bag) -> None:
    """RepairError if the bag's files (named by its metadata.yaml) leave its directory.

    A repair renames the originals to *.damaged: a metadata.yaml listing '../x.mcap' or
    '/abs/x.mcap' must never make it touch (or read) a file elsewhere.
    """
    if not path.is_dir():
        return
    root = path.resolve()
    for scan in bag.scans:
        f = scan.path
        if f.is_symlink() or f.resolve().parent != root:
            raise RepairError(f'{path}: metadata.yaml names {f}, outside the bag directory '
                              '(or a symlink); refusing to read or move it')


def _has_footer(p: Path) -> bool:
    with open(p, 'rb') as f:
        f.seek(max(0, p.stat().st_size - 8))
        return f.read(8) == bag_io.MCAP_MAGIC


def _swap_in(bag_dir: Path, new_dir: Path, old_files: list[Path]) -> None:
    """Move the new bag's files into bag_dir; originals kept as *.damaged."""
    new_mcap = next(new_dir.glob('*.mcap'))
    target = bag_dir / new_mcap.name
    for old in old_files + [bag_dir / 'metadata.yaml']:
        if old.exists():
            backup = old.with_name(old.name + '.damaged')
            n = 1
            while backup.exists():
                backup = old.with_name(f'{old.name}.damaged{n}')
                n += 1
            old.rename(backup)
    if target.exists():  # a file of that name not part of the bag: keep it too
        target.rename(target.with_name(target.name + '.old'))
    new_mcap.rename(target)
    (new_dir / 'metadata.yaml').rename(bag_dir / 'metadata.yaml')


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr and exit status 2."""

    def error(self, message):
        sys.stderr.write(f'bag_repair: error: {message} (see bag_repair --help)\n')
        raise SystemExit(2)


def main(argv=None) -> int:
    ap = _Parser(
        prog='bag_repair',
        description='Rebuild a readable rosbag2 MCAP bag (metadata.yaml + indexed .mcap) from '
                    'what a killed recorder left on disk.')
    ap.add_argument('bag', help='bag directory or .mcap file')
    ap.add_argument('--output', '-o', help='write the repaired bag to this new directory '
                                           '(default: in place, originals kept as *.damaged)')
    ap.add_argument('--force', action='store_true', help='rewrite even an intact bag')
    ap.add_argument('--compression', choices=('zstd', 'lz4', 'none'),
                    help="MCAP chunk compression of the repaired bag (default: the original's)")
    argv = sys.argv[1:] if argv is None else argv
    try:
        from rclpy.utilities import remove_ros_args
        argv = remove_ros_args(['bag_repair'] + list(argv))[1:]
    except ImportError:
        pass
    except Exception as exc:  # noqa: BLE001 - rcl refuses a malformed --ros-args part
        print(f'bag_repair: error: {str(exc).splitlines()[0].split(", at ")[0]}',
              file=sys.stderr)
        return 2
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error already reported (2)
        return int(exc.code or 0)
    path = Path(args.bag).expanduser()
    output = Path(args.output).expanduser() if args.output else None
    if output is not None and output.exists():
        print(f'bag_repair: error: --output {output}: exists already, not overwriting',
              file=sys.stderr)
        return 1
    try:
        result = repair(path, output, args.force, args.compression)
    except RepairError as exc:
        print(f'bag_repair: error: {exc}', file=sys.stderr)
        return 1
    print(f"{result['bag']}: {result['action']}")
    for name, n in result['recovered'].items():
        print(f'  {name}: {n} messages')
    for p in result['problems']:
        print(f'  skipped: {p}')
    print(json.dumps(result), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
