"""Reading rosbag2 MCAP bags for replay, tests and repair - tolerant of damage.

    from cp_estimator.bags.reader import open_bag, BagError
    with open_bag('bags/cp_20261213T094740Z') as bag:      # dir, or a bare .mcap
        for m in bag.messages([topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC]):
            m.topic, m.msgtype, m.log_time_ns, m.data      # data: CDR bytes
        bag.problems                                        # what was skipped, if anything
        for block in bag.columns(wanted):                   # the same messages, ~10x faster:
            block.topic, block.stamp_ns, block.xyz, block.data  # IMU stamp/vector parsed (numpy)

``open_bag(path, required=IMU_TOPICS, strict=False)`` accepts

* a rosbag2 bag directory (metadata.yaml + one or more .mcap, whoever wrote it),
* a directory without metadata.yaml (e.g. after a SIGKILL) or a bare ``.mcap`` file:
  the topics, types and counts are rebuilt from the MCAP itself.

The MCAP is read by a small reader of our own rather than rosbags' or mcap's, because
both stop at the first damaged byte: with a valid footer and summary it uses the
chunk index; otherwise it scans the records from the start, reads the messages of a
truncated last chunk up to the cut, and after damage in the middle resynchronises at
the next chunk. Every skipped part is listed in :attr:`Bag.problems` (and, with
``strict=True``, raised as :class:`BagCorruptError`). Chunks with a CRC that does not
match are skipped whole (their contents cannot be trusted).

Three layers, one module each (the public names are all importable from here):
``mcap_scan`` - the damage-tolerant MCAP scanner (records, chunks, resync, the errors);
``bag_columns`` - the columnar fast path (IMU stamp and linear_acceleration vector parsed
vectorised, ``MessageColumns``); this module - the rosbag2 directory/metadata layer
(``open_bag``, ``Bag``, topics, types, QoS) and the message merge over files and chunks.

Errors (all :class:`BagError`, one line each): :class:`BagNotFoundError`,
:class:`NotABagError`, :class:`BagCorruptError`, :class:`MissingTopicsError`,
:class:`TopicTypeError`.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

import numpy as np

from cp_msgs_py import topics

# The layers below, re-exported: bag_repair, the recorder and the tests import them from here.
from cp_estimator.bags.mcap_scan import (  # noqa: F401
    MCAP_MAGIC, OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK,
    OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS,
    OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END,
    BagError, BagNotFoundError, NotABagError, BagCorruptError, MissingTopicsError, TopicTypeError,
    McapScan, decode_chunk, _chunk_records, _fast_message_table, _MSG_DATA, _MSG_HEAD,
    _ChunkRef, _Channel)
from cp_estimator.bags.columns import (  # noqa: F401
    MessageColumns, imu_stamp_z_columns, imu_stamp_xyz_columns, _columns_of, _split_before,
    _as_columns, _object_array)

#: the topics replay cannot do without (default of ``open_bag(required=...)``).
IMU_TOPICS = (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)

# --- data ----------------------------------------------------------------------------------

class BagMessage(NamedTuple):
    """One message: topic, type ('pkg/msg/Name'), log time (ns), CDR bytes or a message."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: object


@dataclass
class TopicInfo:
    """A topic of the bag (all its MCAP channels together)."""

    name: str
    type_name: str
    count: int = 0
    offered_qos_profiles: list = field(default_factory=list)   # list of dicts (metadata v9)
    type_description_hash: str = ''
    msgdef: str = ''                                            # ros2msg schema text
    schema_encoding: str = ''
    channel_ids: list = field(default_factory=list)


# --- the bag -------------------------------------------------------------------------------

class Bag:
    """An opened bag: :attr:`topics`, :meth:`messages`, :attr:`problems`."""

    def __init__(self, path: Path, files: list[Path], metadata: dict | None,
                 full_scan: bool = False):
        self.path = path
        self.files = files
        self.metadata = metadata
        self.problems: list[str] = []
        self.strict = False
        self.scans: list[McapScan] = []
        for i, f in enumerate(files):
            if not f.exists():
                raise BagCorruptError(f'{path}: metadata.yaml lists {f.name}, which is missing')
            try:
                scan = McapScan(f, i, full_scan=full_scan)
            except OSError as exc:
                raise BagCorruptError(f'{f}: cannot read ({exc.strerror})') from None
            self.scans.append(scan)
            self.problems.extend(scan.problems)
        self.topics: dict[str, TopicInfo] = {}
        self._chan: dict[tuple, TopicInfo] = {}
        self._build_topics()

    def _build_topics(self):
        meta_topics = {}
        if self.metadata:
            for t in self.metadata.get('topics_with_message_count') or []:
                tm = t.get('topic_metadata', {})
                meta_topics[tm.get('name')] = tm
        for scan in self.scans:
            for cid, ch in scan.channels.items():
                schema = scan.schemas.get(ch.schema_id)
                type_name = schema[0] if schema else meta_topics.get(ch.topic, {}).get('type', '')
                info = self.topics.get(ch.topic)
                if info is None:
                    info = TopicInfo(ch.topic, type_name)
                    if schema:
                        info.msgdef = schema[2].decode('utf-8', 'replace')
                        info.schema_encoding = schema[1]
                    tm = meta_topics.get(ch.topic, {})
                    info.offered_qos_profiles = _qos_list(
                        ch.metadata.get('offered_qos_profiles', tm.get('offered_qos_profiles')))
                    info.type_description_hash = (ch.metadata.get('topic_type_hash')
                                                  or tm.get('type_description_hash', ''))
                    self.topics[ch.topic] = info
                info.channel_ids.append((scan.index, cid))
                info.count += (scan.counts or {}).get(cid, 0)
                self._chan[(scan.index, cid)] = info
        # topics the metadata lists without a channel in the file (no messages)
        for name, tm in meta_topics.items():
            if name and name not in self.topics:
                self.topics[name] = TopicInfo(name, tm.get('type', ''),
                                              offered_qos_profiles=_qos_list(
                                                  tm.get('offered_qos_profiles')),
                                              type_description_hash=tm.get(
                                                  'type_description_hash', ''))

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def damaged(self) -> bool:
        return bool(self.problems)

    def counts(self) -> dict:
        """{topic: messages} (as far as known before iterating)."""
        return {name: t.count for name, t in self.topics.items()}

    def check(self, required: Iterable[str] = IMU_TOPICS) -> None:
        """MissingTopicsError / TopicTypeError unless every required topic is usable."""
        required = [getattr(r, 'name', r) for r in required]
        missing = [r for r in required if r not in self.topics or not self.topics[r].count]
        if missing:
            have = ', '.join(sorted(n for n, t in self.topics.items() if t.count)) or 'none'
            raise MissingTopicsError(f'{self.path}: no messages on {", ".join(missing)} '
                                     f'(topics with messages: {have})')
        for r in required:
            self._check_type(r)

    def _check_type(self, name: str) -> None:
        want = topics.TOPIC_TYPES.get(name)
        have = self.topics[name].type_name if name in self.topics else None
        if want and have and have != want:
            raise TopicTypeError(f'{self.path}: {name} has type {have}, expected {want}')

    def messages(self, topics_wanted: Iterable[str] | None = None, raw: bool = True,
                 ) -> Iterator[BagMessage]:
        """Messages of the chosen topics (all if None) in log-time order.

        ``raw=True`` yields the CDR bytes, ``raw=False`` rosbags message objects.
        Damage met on the way (a chunk whose CRC or records are bad, found only when
        it is read) is appended to :attr:`problems`, or raised as
        :class:`BagCorruptError` if the bag was opened with ``strict=True``.
        """
        if topics_wanted is None:
            wanted = set(self.topics)
        else:
            wanted = {getattr(t, 'name', t) for t in topics_wanted}
            for t in wanted:
                if t in self.topics:
                    self._check_type(t)
        chan = {k: v for k, v in self._chan.items() if v.name in wanted}
        if not chan:
            return
        store = _typestore_for([self.topics[t] for t in wanted if t in self.topics]) \
            if not raw else None
        sources = []
        for scan in self.scans:
            for ref in scan.chunks:
                sources.append(self._chunk_source(scan, ref, chan))
            loose = sorted((m for m in scan.loose if (scan.index, m[2]) in chan),
                           key=lambda m: m[0])
            if loose:
                sources.append(iter([(m[0], scan.index, m[1], m[2], m[3]) for m in loose]))
        for log_time, fidx, _, cid, data in heapq.merge(*sources, key=lambda m: m[:3]):
            if data is None:
                continue  # a chunk's start-time sentinel
            info = chan[(fidx, cid)]
            if raw:
                payload = bytes(data)
            else:
                payload = store.deserialize_cdr(bytes(data), info.type_name)
            yield BagMessage(info.name, info.type_name, log_time, payload)

    def columns(self, topics_wanted: Iterable[str] | None = None,
                imu_topics: Iterable[str] = IMU_TOPICS,
                chunk_wanted=None) -> Iterator[MessageColumns]:
        """The messages of :meth:`messages` (same topics, order, damage handling and
        :attr:`problems`), as blocks of columns: :class:`MessageColumns`, about one chunk each.

        Messages of ``imu_topics`` (sensor_msgs/msg/Imu) come parsed - stamp and the
        linear_acceleration vector, as ``imu_stamp_xyz_cdr`` gives them, vectorised - the others
        as CDR bytes. About 10x faster than iterating :meth:`messages` and parsing each
        IMU message; memory: the columns of the chunks that overlap in time.
        """
        if topics_wanted is None:
            wanted = list(self.topics)
        else:
            wanted = list(dict.fromkeys(getattr(t, 'name', t) for t in topics_wanted))
            for t in wanted:
                if t in self.topics:
                    self._check_type(t)
        names = tuple(t for t in wanted if t in self.topics)
        tindex = {t: i for i, t in enumerate(names)}
        imu = {tindex[getattr(t, 'name', t)] for t in imu_topics
               if getattr(t, 'name', t) in tindex}
        chan = {k: tindex[v.name] for k, v in self._chan.items() if v.name in tindex}
        if not chan:
            return
        lookup = {}
        for (fidx, cid), ti in chan.items():
            lookup.setdefault(fidx, np.full(1 << 16, -1, np.int64))[cid] = ti
        refs = [(ref.start, scan.index, k, scan, ref)
                for k, (scan, ref) in enumerate((s, r) for s in self.scans for r in s.chunks)
                if chunk_wanted is None or chunk_wanted(ref.start, ref.end)]
        refs.sort(key=lambda r: r[:3])
        pending = []
        for scan in self.scans:
            loose = [m for m in scan.loose if (scan.index, m[2]) in chan]
            if loose:
                pending.append(self._loose_columns(scan, loose, lookup[scan.index], imu))
        for start, fidx, _, scan, ref in refs:
            # everything before this chunk's start is final (heapq.merge of messages())
            block, pending = _split_before(pending, start, fidx)
            if block is not None:
                yield _as_columns(names, block)
            rows = self._chunk_columns(scan, ref, lookup.get(scan.index), imu)
            if rows is None:
                continue
            # a chunk whose index start time is later than its first messages: like
            # messages(), those come out at once, when the merge reaches the chunk
            early, rest = _split_before([rows], start, fidx)
            if early is not None:
                yield _as_columns(names, early)
            pending = pending + rest
        block, _ = _split_before(pending, None, None)
        if block is not None:
            yield _as_columns(names, block)

    def _chunk_columns(self, scan, ref, lookup, imu):
        problems = []
        data, partial = _chunk_records(scan, ref, problems)
        table = None
        if data is not None and not partial:
            table = _fast_message_table(scan, ref, data)
            if table is not None:
                offsets, lengths, cids, log_times = table
                order = np.argsort(log_times, kind='stable')
                offsets, cids, log_times = offsets[order], cids[order], log_times[order]
                starts, dlens = offsets + _MSG_DATA, lengths[order] - _MSG_HEAD.size
        if data is not None and table is None:
            msgs, problems = decode_chunk(scan, ref, _data=(data, partial))
            n = len(msgs)
            offsets = np.fromiter((m[1] for m in msgs), np.int64, n)
            cids = np.fromiter((m[2] for m in msgs), np.int64, n)
            log_times = np.fromiter((m[0] for m in msgs), np.uint64, n)
            dlens = np.fromiter((len(m[3]) for m in msgs), np.int64, n)
            starts = offsets + _MSG_DATA
        for p in problems:
            if p not in self.problems:
                self.problems.append(p)
        if problems and self.strict:
            raise BagCorruptError(f'{self.path}: damaged: {problems[0]}')
        if data is None or lookup is None or not offsets.size:
            return None
        topic = lookup[cids]
        keep = topic >= 0
        if not keep.all():
            topic, offsets, log_times = topic[keep], offsets[keep], log_times[keep]
            starts, dlens = starts[keep], dlens[keep]
        if not topic.size:
            return None
        def raw_of(rows):
            return _object_array([bytes(data[a:a + n]) for a, n in
                                  zip(starts[rows].tolist(), dlens[rows].tolist())])
        return _columns_of(topic, log_times, scan.index, ref.offset + offsets, imu,
                           lambda rows: imu_stamp_xyz_columns(data, starts[rows], dlens[rows]),
                           raw_of)

    def _loose_columns(self, scan, loose, lookup, imu):
        loose = sorted(loose, key=lambda m: m[0])
        n = len(loose)
        topic = lookup[np.fromiter((m[2] for m in loose), np.int64, n)]
        log_times = np.fromiter((m[0] for m in loose), np.uint64, n)
        offsets = np.fromiter((m[1] for m in loose), np.int64, n)

        def parse(rows):
            stamp, xyz, ok = np.zeros(rows.size, np.int64), np.full((rows.size, 3), np.nan), \
                np.zeros(rows.size, bool)
            return stamp, xyz, ok
        return _columns_of(topic, log_times, scan.index, offsets, imu, parse,
                           lambda rows: _object_array([bytes(loose[i][3])
                                                       for i in rows.tolist()]))

    def _chunk_source(self, scan, ref, chan):
        # the sentinel carries the chunk's start time so that heapq.merge only decodes
        # a chunk when the merge reaches it (one chunk in memory per source, not all).
        yield (ref.start, scan.index, -1, -1, None)
        msgs, problems = decode_chunk(scan, ref)
        for p in problems:
            if p not in self.problems:
                self.problems.append(p)
        if problems and self.strict:
            raise BagCorruptError(f'{self.path}: damaged: {problems[0]}')
        for log_time, off, cid, data in msgs:
            if (scan.index, cid) in chan:
                yield (log_time, scan.index, ref.offset + off, cid, data)

    def close(self):
        for s in self.scans:
            s.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _qos_list(value) -> list:
    if not value:
        return []
    if isinstance(value, str):
        try:
            value = _safe_yaml(value)
        except Exception:  # noqa: BLE001 - foreign metadata: keep going without QoS
            return []
    return list(value) if isinstance(value, list) else []


def _typestore_for(infos):
    """The Jazzy typestore, plus any type of the bag it does not know (from the schema)."""
    from cp_msgs_py import bag as cp_bag
    store = cp_bag.typestore()
    unknown = [i for i in infos if i.type_name not in store.fielddefs]
    if unknown:
        from rosbags.typesys import get_types_from_msg
        for info in unknown:
            if info.schema_encoding != 'ros2msg' or not info.msgdef:
                raise BagError(f'{info.name}: type {info.type_name} unknown and the bag has no '
                               'ros2msg definition for it; read it with raw=True')
            types = {}
            sep = '=' * 80 + '\n'
            parts = info.msgdef.split(sep)
            types.update(get_types_from_msg(parts[0], info.type_name))
            for part in parts[1:]:
                head, _, body = part.partition('\n')
                name = head.replace('MSG: ', '').strip()
                if '/msg/' not in name:
                    name = name.replace('/', '/msg/')
                types.update(get_types_from_msg(body, name))
            store.register(types)
    return store


def _safe_yaml(text: str):
    # PyYAML's libyaml safe loader: ruamel's pure-Python one (what rosbags uses) took 0.5 s of
    # a replay to read the demo bag's metadata.yaml and its 15 QoS strings, PyYAML's own
    # Python safe_load 51 ms, this 6 ms
    import yaml
    if not hasattr(yaml, 'CSafeLoader'):   # PyYAML built without libyaml
        return yaml.safe_load(text)
    loader = yaml.CSafeLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _load_metadata(path: Path) -> dict:
    try:
        doc = _safe_yaml(path.read_text('utf-8'))
        info = doc['rosbag2_bagfile_information']
        if not isinstance(info, dict):
            raise TypeError
        return info
    except Exception as exc:  # noqa: BLE001 - any YAML/shape problem
        raise NotABagError(f'{path}: not a rosbag2 metadata.yaml ({type(exc).__name__})') \
            from None


def open_bag(path, required: Iterable[str] = IMU_TOPICS, strict: bool = False,
             full_scan: bool = False) -> Bag:
    """Open a bag directory or a bare .mcap; see the module docstring.

    :param required: topics that must have messages of the contract type (``()`` for none).
    :param strict: raise :class:`BagCorruptError` on any damage instead of skipping it.
    :param full_scan: ignore the MCAP summary and scan every record (repair, checks).
    """
    p = Path(path).expanduser()
    if not p.exists():
        raise BagNotFoundError(f'{p}: no such file or directory')
    metadata = None
    meta_problem = None
    if p.is_dir():
        meta = p / 'metadata.yaml'
        if meta.is_file():
            try:
                metadata = _load_metadata(meta)
            except NotABagError as exc:
                if not any(p.glob('*.mcap')):
                    raise
                meta_problem = f'{exc}; topics rebuilt from the .mcap files'
        if metadata is not None:
            storage = metadata.get('storage_identifier', 'mcap')
            if storage != 'mcap':
                raise NotABagError(f'{p}: storage {storage!r} not supported (MCAP bags only)')
            if metadata.get('compression_mode'):
                raise NotABagError(f'{p}: compressed bag files '
                                   f'({metadata.get("compression_format")}) not supported')
            rel = metadata.get('relative_file_paths') or []
            files = [p / str(r) for r in rel]
            root = p.resolve()
            for r, f in zip(rel, files):
                # a bag names its own files: never follow one out of the bag directory
                if Path(str(r)).is_absolute() or f.resolve().parent != root:
                    raise NotABagError(f'{p}: metadata.yaml lists {r!r}, which is outside the '
                                       f'bag directory')
            if not files:
                raise NotABagError(f'{p}: metadata.yaml lists no files')
        else:
            files = sorted(p.glob('*.mcap'))
            if not files:
                raise NotABagError(f'{p}: not a bag (no metadata.yaml and no .mcap file)')
    elif p.is_file():
        files = [p]
    else:
        raise NotABagError(f'{p}: not a file or directory')
    try:
        bag = Bag(p, files, metadata, full_scan=full_scan)
    except NotABagError as exc:
        if p.is_dir() and metadata is not None:
            raise BagCorruptError(str(exc)) from None
        raise
    if p.is_dir() and meta_problem:
        bag.problems.insert(0, meta_problem)
    bag.strict = strict
    if strict and bag.problems:
        bag.close()
        raise BagCorruptError(f'{p}: damaged: {bag.problems[0]}'
                              + (f' (+{len(bag.problems) - 1} more)' if len(bag.problems) > 1
                                 else ''))
    if not bag.topics or (bag.message_count == 0 and bag.problems):
        bag.close()
        what = bag.problems[0] if bag.problems else 'no channels'
        raise BagCorruptError(f'{p}: no readable messages ({what})')
    try:
        bag.check(required)
    except BagError:
        bag.close()
        raise
    return bag


def crc_writer_class():
    """rosbags' rosbag2 Writer whose MCAP chunks carry their CRC, uncompressed
    (``bag_writer.writer_class('none')``: one writer for the recorder, bag_repair and tests).

    rosbags 0.11 writes ``uncompressed_crc = 0`` (no check); with the CRC, readers
    (rosbags, mcap, bag_io) detect a damaged chunk instead of returning bad bytes.
    """
    from cp_estimator.bags.writer import writer_class
    return writer_class('none')


def read_messages(path, topics_wanted=IMU_TOPICS, raw: bool = True, **kw):
    """Shorthand: open, iterate the chosen topics in time order, close."""
    with open_bag(path, required=topics_wanted, **kw) as bag:
        yield from bag.messages(topics_wanted, raw=raw)
