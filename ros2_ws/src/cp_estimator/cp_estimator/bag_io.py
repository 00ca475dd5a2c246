"""Reading rosbag2 MCAP bags for replay, tests and repair - tolerant of damage.

    from cp_estimator.bag_io import open_bag, BagError
    with open_bag('bags/cp_20261213T094740Z') as bag:      # dir, or a bare .mcap
        for m in bag.messages([topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC]):
            m.topic, m.msgtype, m.log_time_ns, m.data      # data: CDR bytes
        bag.problems                                        # what was skipped, if anything
        for block in bag.columns(wanted):                   # the same messages, ~10x faster:
            block.topic, block.stamp_ns, block.z, block.data  # IMU stamp/z parsed (numpy)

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

Errors (all :class:`BagError`, one line each): :class:`BagNotFoundError`,
:class:`NotABagError`, :class:`BagCorruptError`, :class:`MissingTopicsError`,
:class:`TopicTypeError`.
"""
from __future__ import annotations

import heapq
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

import numpy as np

from cp_msgs_py import topics
from cp_msgs_py import imu as _imu
from cp_msgs_py.imu import imu_stamp_z_cdr

# offset of linear_acceleration.z after the Header's 8-aligned end (cp_msgs_py.imu layout)
_IMU_LIN_ACC_Z = _imu._LIN_ACC + 16

MCAP_MAGIC = b'\x89MCAP0\r\n'
#: the topics replay cannot do without (default of ``open_bag(required=...)``).
IMU_TOPICS = (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 7, 8, 9, 10
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 11, 12, 13, 14, 15
_KNOWN_OPS = set(range(1, 16))
_CHUNK_HEAD = struct.Struct('<QQQI')   # start, end, uncompressed size, uncompressed crc
_MSG_HEAD = struct.Struct('<HIQQ')     # channel, sequence, log time, publish time
_REC_HEAD = struct.Struct('<BQ')


# --- errors --------------------------------------------------------------------------------

class BagError(Exception):
    """A bag that cannot be read as asked; ``str(exc)`` is one line for the user."""


class BagNotFoundError(BagError):
    """The path does not exist."""


class NotABagError(BagError):
    """The path exists but is no rosbag2 bag / MCAP file."""


class BagCorruptError(BagError):
    """The MCAP is truncated or damaged (beyond what tolerant reading accepts)."""


class MissingTopicsError(BagError):
    """A required topic is absent from the bag or has no messages."""


class TopicTypeError(BagError):
    """A topic has another message type than the contract says."""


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


@dataclass
class _Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class _ChunkRef:
    file: int
    offset: int            # file offset of the chunk record
    data_offset: int       # file offset of the (compressed) records
    data_len: int          # bytes of records present in the file
    full_len: int          # bytes of records the header promises
    compression: str
    uncompressed_size: int
    crc: int
    start: int
    end: int

    @property
    def complete(self) -> bool:
        return self.data_len == self.full_len


# --- low-level parsing ---------------------------------------------------------------------

def _string(buf, pos):
    (n,) = struct.unpack_from('<I', buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError('string beyond record')
    return bytes(buf[pos:pos + n]).decode('utf-8'), pos + n


def _map(buf, pos):
    (n,) = struct.unpack_from('<I', buf, pos)
    pos += 4
    end = pos + n
    if end > len(buf):
        raise ValueError('map beyond record')
    out = {}
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


def _parse_schema(rec):
    (sid,) = struct.unpack_from('<H', rec, 0)
    name, pos = _string(rec, 2)
    enc, pos = _string(rec, pos)
    (n,) = struct.unpack_from('<I', rec, pos)
    data = bytes(rec[pos + 4:pos + 4 + n])
    if len(data) != n:
        raise ValueError('schema data beyond record')
    return sid, (name, enc, data)


def _parse_channel(rec):
    cid, sid = struct.unpack_from('<HH', rec, 0)
    topic, pos = _string(rec, 4)
    enc, pos = _string(rec, pos)
    meta, _ = _map(rec, pos)
    return _Channel(cid, sid, topic, enc, meta)


def _decompress(data, compression: str, size: int, partial: bool):
    if compression == '':
        return data
    if compression == 'zstd':
        from backports import zstd
        if partial:
            d = zstd.ZstdDecompressor()
            return d.decompress(bytes(data))
        return zstd.decompress(bytes(data))
    if compression == 'lz4':
        import lz4.frame
        if partial:
            d = lz4.frame.LZ4FrameDecompressor()
            return d.decompress(bytes(data))
        return lz4.frame.decompress(bytes(data))
    raise ValueError(f'unsupported chunk compression {compression!r}')


# --- the scanner ---------------------------------------------------------------------------

class McapScan:
    """What one MCAP file holds: schemas, channels, chunks, loose messages, problems."""

    def __init__(self, path: Path, index: int = 0, full_scan: bool = False):
        self.path = path
        self.index = index
        self.schemas: dict[int, tuple] = {}
        self.channels: dict[int, _Channel] = {}
        self.chunks: list[_ChunkRef] = []
        self.loose: list[tuple] = []          # (log time, file offset, channel id, data)
        self.counts: dict[int, int] | None = None
        self.rosbag2_metadata: str | None = None
        self.problems: list[str] = []
        self.has_summary = False
        self.profile = ''
        self.library = ''
        self._f = open(path, 'rb')
        self.size = path.stat().st_size
        head = self._f.read(8)
        if head != MCAP_MAGIC:
            self._f.close()
            if MCAP_MAGIC.startswith(head):  # also empty: killed before the first flush
                raise BagCorruptError(f'{path}: truncated MCAP ({self.size} bytes, no records)')
            raise NotABagError(f'{path}: not an MCAP file (no MCAP magic at the start)')
        if full_scan or not self._read_summary():
            self._scan()

    def close(self):
        self._f.close()

    def _read(self, offset: int, n: int) -> bytes:
        self._f.seek(offset)
        return self._f.read(n)

    # -- fast path: footer + summary --------------------------------------------------------
    def _read_summary(self) -> bool:
        if self.size < 8 + 8 + 9 + 20:
            return False
        tail = self._read(self.size - 8 - 29, 37)
        if tail[-8:] != MCAP_MAGIC or tail[0] != OP_FOOTER:
            return False
        _, length = _REC_HEAD.unpack_from(tail, 0)
        summary_start, _summary_offset_start, _crc = struct.unpack_from('<QQI', tail, 9)
        if length != 20 or summary_start == 0 or summary_start >= self.size:
            return False
        summary = self._read(summary_start, self.size - 8 - 29 - summary_start)
        try:
            pos = 0
            chunk_index = []
            while pos < len(summary):
                op, n = _REC_HEAD.unpack_from(summary, pos)
                rec = memoryview(summary)[pos + 9:pos + 9 + n]
                if len(rec) != n:
                    return False
                if op == OP_SCHEMA:
                    sid, s = _parse_schema(rec)
                    self.schemas[sid] = s
                elif op == OP_CHANNEL:
                    ch = _parse_channel(rec)
                    self.channels[ch.id] = ch
                elif op == OP_CHUNK_INDEX:
                    start, end, coff, clen = struct.unpack_from('<QQQQ', rec, 0)
                    (n_idx,) = struct.unpack_from('<I', rec, 32)  # map<u16, u64>: skip
                    p = 36 + n_idx + 8  # + message index length
                    comp, p = _string(rec, p)
                    csize, usize = struct.unpack_from('<QQ', rec, p)
                    chunk_index.append((start, end, coff, clen, comp, csize, usize))
                elif op == OP_STATISTICS:
                    (n_chan_bytes,) = struct.unpack_from('<I', rec, 42)
                    counts = {}
                    for i in range(n_chan_bytes // 10):
                        cid, cnt = struct.unpack_from('<HQ', rec, 46 + 10 * i)
                        counts[cid] = cnt
                    self.counts = counts
                pos += 9 + n
        except (struct.error, ValueError, UnicodeDecodeError):
            return False
        if self.counts is None or not self.channels:
            return False
        if not chunk_index and any(self.counts.values()):
            return False  # unchunked file: messages are found by a scan
        for start, end, coff, clen, comp, csize, usize in chunk_index:
            head = self._read(coff, 9 + 32)
            if len(head) < 41 or head[0] != OP_CHUNK:
                self.problems.append(f'{self.path.name}: chunk index points to no chunk at '
                                     f'offset {coff}; skipped')
                continue
            _, _, _, crc = _CHUNK_HEAD.unpack_from(head, 9)
            data_offset = coff + 9 + 28 + 4 + len(comp.encode()) + 8
            self.chunks.append(_ChunkRef(self.index, coff, data_offset, csize, csize, comp,
                                         usize, crc, start, end))
        self.has_summary = True
        return True

    # -- slow path: sequential scan ---------------------------------------------------------
    def _scan(self):
        self.schemas.clear()
        self.channels.clear()
        self.chunks.clear()
        self.counts = {}
        f, size = self._f, self.size
        pos = 8
        in_summary = False
        while pos < size:
            f.seek(pos)
            head = f.read(9)
            if len(head) < 9:
                self.problems.append(f'{self.path.name}: truncated record header at offset '
                                     f'{pos} ({size - pos} bytes at the end ignored)')
                break
            op, n = _REC_HEAD.unpack(head)
            end = pos + 9 + n
            if op not in _KNOWN_OPS and op < 0x80:
                nxt = self._skip_damage(pos, f'damaged data at offset {pos} (invalid record '
                                             f'opcode 0x{op:02x})')
                if nxt is None:
                    break
                pos = nxt
                continue
            if end > size:
                if op == OP_CHUNK and self._chunk_header(pos, n) is not None:
                    self._add_chunk(pos, n, truncated=True)
                elif not in_summary and op != OP_FOOTER:
                    nxt = self._skip_damage(pos, f'damaged or truncated record (opcode 0x{op:02x}) '
                                                 f'at offset {pos}')
                    if nxt is not None:
                        pos = nxt
                        continue
                else:
                    self.problems.append(f'{self.path.name}: truncated record (opcode 0x{op:02x}) '
                                         f'at offset {pos}: file ends {end - size} bytes short')
                break
            if op == OP_FOOTER:
                break
            if op == OP_DATA_END:
                in_summary = True
            elif op == OP_HEADER:
                rec = self._read(pos + 9, n)
                try:
                    self.profile, p = _string(rec, 0)
                    self.library, _ = _string(rec, p)
                except (ValueError, struct.error, UnicodeDecodeError):
                    pass
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._register(op, self._read(pos + 9, n), pos)
            elif op == OP_MESSAGE and not in_summary:
                rec = self._read(pos + 9, n)
                if n >= _MSG_HEAD.size:
                    cid, _, log_time, _ = _MSG_HEAD.unpack_from(rec, 0)
                    self.loose.append((log_time, pos, cid, rec[_MSG_HEAD.size:]))
                    self.counts[cid] = self.counts.get(cid, 0) + 1
            elif op == OP_CHUNK and not in_summary:
                if not self._add_chunk(pos, n, truncated=False):
                    nxt = self._skip_damage(pos, f'damaged chunk at offset {pos}', resumed='offset')
                    if nxt is None:
                        break
                    pos = nxt
                    continue
            elif op == OP_METADATA:
                try:
                    rec = self._read(pos + 9, n)
                    name, p = _string(rec, 0)
                    meta, _ = _map(rec, p)
                    if name == 'rosbag2' and 'serialized_metadata' in meta:
                        self.rosbag2_metadata = meta['serialized_metadata']
                except (ValueError, struct.error, UnicodeDecodeError):
                    pass
            pos = end

    def _register(self, op, rec, where) -> bool:
        try:
            if op == OP_SCHEMA:
                sid, s = _parse_schema(rec)
                self.schemas.setdefault(sid, s)
            else:
                ch = _parse_channel(rec)
                self.channels.setdefault(ch.id, ch)
            return True
        except (ValueError, struct.error, UnicodeDecodeError):
            self.problems.append(f'{self.path.name}: unreadable schema/channel record at '
                                 f'offset {where}')
            return False

    def _chunk_header(self, pos: int, n: int):
        """(_ChunkRef fields) of a chunk record at pos, or None if implausible."""
        head = self._read(pos + 9, min(n, 28 + 4 + 64 + 8))
        if len(head) < 28 + 4:
            return None
        start, end, usize, crc = _CHUNK_HEAD.unpack_from(head, 0)
        (clen,) = struct.unpack_from('<I', head, 28)
        if clen > 16 or len(head) < 32 + clen + 8:
            return None
        try:
            comp = head[32:32 + clen].decode('ascii')
        except UnicodeDecodeError:
            return None
        if comp not in ('', 'zstd', 'lz4'):
            return None
        (rlen,) = struct.unpack_from('<Q', head, 32 + clen)
        if 28 + 4 + clen + 8 + rlen != n or start > end or usize > 1 << 36:
            return None
        if comp == '' and usize != rlen:
            return None
        return start, end, usize, crc, comp, pos + 9 + 32 + clen + 8, rlen

    def _add_chunk(self, pos: int, n: int, truncated: bool) -> bool:
        h = self._chunk_header(pos, n)
        if h is None:
            if truncated:
                self.problems.append(f'{self.path.name}: truncated chunk at offset {pos} with '
                                     f'an unreadable header; {self.size - pos} bytes ignored')
                return True
            return False
        start, end, usize, crc, comp, data_offset, rlen = h
        present = min(rlen, self.size - data_offset) if truncated else rlen
        ref = _ChunkRef(self.index, pos, data_offset, max(present, 0), rlen, comp, usize, crc,
                        start, end)
        # the scan decodes each chunk once: schemas/channels may live inside chunks
        # (rosbags puts them there) and the counts need the messages.
        msgs, problems = decode_chunk(self, ref, register=True)
        self.problems.extend(problems)
        if truncated:
            self.problems.append(f'{self.path.name}: last chunk (offset {pos}) truncated: '
                                 f'{present} of {rlen} bytes present, {len(msgs)} complete '
                                 f'messages recovered from it')
        for _, _, cid, _ in msgs:
            self.counts[cid] = self.counts.get(cid, 0) + 1
        if msgs:
            ref.start = min(m[0] for m in msgs)
            ref.end = max(m[0] for m in msgs)
            self.chunks.append(ref)
        return True

    def _skip_damage(self, pos: int, what: str, resumed: str = 'the chunk at offset') -> int | None:
        """After damage at pos: find the next chunk, note what was skipped; its offset or None."""
        nxt = self._resync(pos + 1)
        self.problems.append(f'{self.path.name}: {what}; skipped {((nxt or self.size) - pos)} bytes'
                             + (f', resumed at {resumed} {nxt}' if nxt else ' to the end'))
        return nxt

    def _resync(self, pos: int) -> int | None:
        """Offset of the next plausible chunk record after pos, or None."""
        f, size = self._f, self.size
        block = 1 << 20
        while pos < size:
            f.seek(pos)
            buf = f.read(block + 64)
            i = buf.find(b'\x06')
            while i != -1 and i < block:
                cand = pos + i
                if cand + 9 <= size:
                    (n,) = struct.unpack_from('<Q', buf, i + 1) if i + 9 <= len(buf) else (0,)
                    if 0 < n and cand + 9 + n <= size and self._chunk_header(cand, n):
                        return cand
                i = buf.find(b'\x06', i + 1)
            pos += block
        return None


def _chunk_records(scan: McapScan, ref: _ChunkRef, problems: list):
    """(decompressed records of a chunk, partial), or (None, partial) after a problem."""
    name = scan.path.name
    raw = scan._read(ref.data_offset, ref.data_len)
    if len(raw) < ref.data_len:
        ref.data_len = len(raw)
    partial = not ref.complete
    try:
        data = _decompress(raw, ref.compression, ref.uncompressed_size, partial)
    except Exception as exc:  # noqa: BLE001 - any codec error means a damaged chunk
        problems.append(f'{name}: chunk at offset {ref.offset}: cannot decompress ({exc}); '
                        f'skipped')
        return None, partial
    if not partial and ref.crc and zlib.crc32(data) != ref.crc:
        problems.append(f'{name}: chunk at offset {ref.offset}: CRC mismatch; skipped '
                        f'(its messages cannot be trusted)')
        return None, partial
    return data, partial


def decode_chunk(scan: McapScan, ref: _ChunkRef, register: bool = False, _data=None):
    """Messages of one chunk sorted by log time: [(log time, offset, channel, data)], problems."""
    problems = []
    name = scan.path.name
    if _data is None:
        data, partial = _chunk_records(scan, ref, problems)
        if data is None:
            return [], problems
    else:
        data, partial = _data
    mv = memoryview(data)
    msgs = []
    pos, size = 0, len(mv)
    while pos < size:
        if pos + 9 > size:
            if not partial:
                problems.append(f'{name}: chunk at offset {ref.offset}: damaged record at '
                                f'{pos}; rest of the chunk skipped')
            break
        op, n = _REC_HEAD.unpack_from(mv, pos)
        end = pos + 9 + n
        if end > size:
            if not partial:
                problems.append(f'{name}: chunk at offset {ref.offset}: record beyond the chunk '
                                f'at {pos}; rest of the chunk skipped')
            break
        if op == OP_MESSAGE:
            if n < _MSG_HEAD.size:
                problems.append(f'{name}: chunk at offset {ref.offset}: damaged message at {pos}; '
                                'rest of the chunk skipped')
                break
            cid, _, log_time, _ = _MSG_HEAD.unpack_from(mv, pos + 9)
            if cid not in scan.channels:
                problems.append(f'{name}: chunk at offset {ref.offset}: message on unknown '
                                f'channel {cid} at {pos}; rest of the chunk skipped')
                break
            msgs.append((log_time, pos, cid, mv[pos + 9 + _MSG_HEAD.size:end]))
        elif op in (OP_SCHEMA, OP_CHANNEL):
            if register and not scan._register(op, mv[pos + 9:end], ref.offset):
                break
        elif op not in _KNOWN_OPS and op < 0x80:
            problems.append(f'{name}: chunk at offset {ref.offset}: invalid record at {pos}; '
                            'rest of the chunk skipped')
            break
        pos = end
    msgs.sort(key=lambda m: m[0])
    return msgs, problems


# --- the columnar fast path ----------------------------------------------------------------
#
# Replay needs two numbers of each of ~8000 IMU messages per second of data. Walking the
# records of a chunk in Python, one struct.unpack per record, costs ~1 us a record; so does
# every per-message step after it. The columnar path instead takes the record offsets the
# writer put in the chunk's MCAP message index records, verifies *all* of them against the
# decompressed chunk with numpy (each is a message record, the records tile the chunk
# without gap or overlap, channels known) and gathers the IMU stamp and
# linear_acceleration.z with fancy indexing; the few records between indexed messages
# (schema, channel) are walked one by one. Any doubt - no index, an index that does not
# match the records, damage, a truncated chunk - and the chunk goes through decode_chunk,
# the reference walker, instead: the result is the same either way.

_IDX_PAIR = np.dtype([('log_time', '<u8'), ('offset', '<u8')])
_MSG_DATA = 9 + _MSG_HEAD.size   # record start -> message data


def _at(data, dtype: str) -> np.ndarray:
    """A view of data where element i is the ``dtype`` value at byte offset i (unaligned)."""
    width = np.dtype(dtype).itemsize
    n = max(len(data) - width + 1, 0)
    return np.ndarray((n,), dtype=dtype, buffer=data, offset=0, strides=(1,))


def _message_index_offsets(scan: McapScan, ref: _ChunkRef):
    """Record offsets (sorted, unique) the message index records after a chunk give, or None."""
    if not ref.complete:
        return None
    pos = ref.data_offset + ref.full_len
    parts = []
    while pos + 9 <= scan.size:
        head = scan._read(pos, 9 + 6)
        if len(head) < 15 or head[0] != OP_MESSAGE_INDEX:
            break
        (n,) = struct.unpack_from('<Q', head, 1)
        (nbytes,) = struct.unpack_from('<I', head, 11)
        if n != 6 + nbytes or nbytes % 16 or pos + 9 + n > scan.size:
            return None
        if nbytes:
            parts.append(np.frombuffer(scan._read(pos + 15, nbytes), _IDX_PAIR)['offset'])
        pos += 9 + n
    if not parts:
        return None
    offsets = np.sort(np.concatenate(parts)).astype(np.int64)
    if offsets.size > 1 and not (np.diff(offsets) > 0).all():
        return None
    return offsets


def _walk_gap(mv, pos: int, stop: int, channels) -> list | None:
    """Message records in [pos, stop) walked one by one, or None unless clean and exact."""
    out = []
    while pos < stop:
        if pos + 9 > stop:
            return None
        op, n = _REC_HEAD.unpack_from(mv, pos)
        end = pos + 9 + n
        if end > stop:
            return None
        if op == OP_MESSAGE:
            if n < _MSG_HEAD.size:
                return None
            cid, _, log_time, _ = _MSG_HEAD.unpack_from(mv, pos + 9)
            if cid not in channels:
                return None
            out.append((pos, n, cid, log_time))
        elif op not in _KNOWN_OPS and op < 0x80:
            return None
        pos = end
    return out


def _fast_message_table(scan: McapScan, ref: _ChunkRef, data):
    """(offsets, lengths, channel ids, log times) of every message record of a chunk, in
    record order, verified against the records - or None (then decode_chunk decides)."""
    offsets = _message_index_offsets(scan, ref)
    size = len(data)
    if offsets is None or offsets[0] < 0 or offsets[-1] + _MSG_DATA > size:
        return None
    if not (np.frombuffer(data, np.uint8)[offsets] == OP_MESSAGE).all():
        return None
    lengths = _at(data, '<u8')[offsets + 1]
    if (lengths < _MSG_HEAD.size).any() or (lengths > size).any():
        return None
    lengths = lengths.astype(np.int64)
    ends = offsets + 9 + lengths
    if ends[-1] > size:
        return None
    cids = _at(data, '<u2')[offsets + 9].astype(np.int64)
    known = np.zeros(1 << 16, bool)
    known[list(scan.channels)] = True
    if not known[cids].all():
        return None
    log_times = _at(data, '<u8')[offsets + 15]
    # the records must tile the chunk: each message ends where the next indexed one starts,
    # any gap (schema/channel records, unindexed messages) is walked record by record.
    gaps = np.flatnonzero(ends[:-1] != offsets[1:])
    spans = [(0, int(offsets[0]))] if offsets[0] else []
    for i in gaps:
        if ends[i] > offsets[i + 1]:
            return None
        spans.append((int(ends[i]), int(offsets[i + 1])))
    if ends[-1] < size:
        spans.append((int(ends[-1]), size))
    extra = []
    if spans:
        mv = memoryview(data)
        for a, b in spans:
            found = _walk_gap(mv, a, b, scan.channels)
            if found is None:
                return None
            extra.extend(found)
    if extra:
        e = np.array([x[:3] for x in extra], dtype=np.int64).reshape(-1, 3)
        offsets = np.concatenate([offsets, e[:, 0]])
        order = np.argsort(offsets, kind='stable')
        offsets = offsets[order]
        lengths = np.concatenate([lengths, e[:, 1]])[order]
        cids = np.concatenate([cids, e[:, 2]])[order]
        log_times = np.concatenate([log_times, np.array([x[3] for x in extra], np.uint64)])[order]
    return offsets, lengths, cids, log_times


def imu_stamp_z_columns(data, starts: np.ndarray, lengths: np.ndarray):
    """Vectorised ``imu_stamp_z_cdr`` of Imu messages at ``data[start:start + length]``.

    Returns (stamp_ns int64, z float64, ok bool); rows that are not plain little-endian
    CDR with room for the fields (``ok`` False) are left for the per-message parser.
    """
    n = starts.size
    stamp = np.zeros(n, np.int64)
    z = np.full(n, np.nan)
    ok = lengths >= 16
    rows = np.flatnonzero(ok)
    if not rows.size:
        return stamp, z, ok
    s = starts[rows]
    good = _at(data, '>u2')[s] == 0x0001          # CDR_LE (8-byte alignment)
    frame_len = _at(data, '<u4')[s + 12].astype(np.int64)
    z_off = 4 + (12 + frame_len + 7) // 8 * 8 + _IMU_LIN_ACC_Z
    good &= z_off + 8 <= lengths[rows]
    ok[rows] = good
    rows, s, z_off = rows[good], s[good], z_off[good]
    sec = _at(data, '<i4')[s + 4].astype(np.int64)
    stamp[rows] = sec * 1_000_000_000 + _at(data, '<u4')[s + 8].astype(np.int64)
    z[rows] = _at(data, '<f8')[s + z_off]
    return stamp, z, ok


class MessageColumns(NamedTuple):
    """A block of messages as columns, rows in :meth:`Bag.messages` order.

    ``topic`` indexes ``topics``. IMU rows with ``parsed`` True carry ``stamp_ns`` and
    ``z`` (linear_acceleration.z as sent, what ``imu_stamp_z_cdr`` gives) and no data;
    every other row (other topics, IMU messages the vectorised parser left alone) carries
    its CDR bytes in ``data``.
    """

    topics: tuple
    topic: np.ndarray          # int64 index into topics
    log_time_ns: np.ndarray    # uint64 (as in the MCAP)
    stamp_ns: np.ndarray       # int64 (parsed rows)
    z: np.ndarray              # float64 (parsed rows)
    parsed: np.ndarray         # bool
    data: np.ndarray           # object: bytes, or None for parsed rows

    @property
    def rows(self) -> int:
        """Messages in the block."""
        return int(self.topic.size)


def _object_array(items: list) -> np.ndarray:
    out = np.empty(len(items), object)
    out[:] = items
    return out


def _columns_of(topic, log_times, fidx, offsets, imu, parse_imu, raw_of):
    """Column dict of one source's rows (in its order): IMU rows parsed, others as bytes."""
    n = topic.size
    stamp = np.zeros(n, np.int64)
    z = np.full(n, np.nan)
    parsed = np.zeros(n, bool)
    data = np.empty(n, object)
    is_imu = np.isin(topic, list(imu)) if imu else np.zeros(n, bool)
    rows = np.flatnonzero(is_imu)
    if rows.size:
        s, v, ok = parse_imu(rows)
        stamp[rows], z[rows], parsed[rows] = s, v, ok
        odd = rows[~ok]
        for i, raw in zip(odd.tolist(), raw_of(odd)):   # irregular: the per-message parser
            try:
                stamp[i], z[i] = imu_stamp_z_cdr(raw)
                parsed[i] = True
            except (struct.error, ValueError, OverflowError):
                data[i] = raw
    rows = np.flatnonzero(~is_imu)
    if rows.size:
        data[rows] = raw_of(rows)
    return {'lt': log_times, 'fidx': np.full(n, fidx, np.int64), 'off': offsets,
            'topic': topic, 'stamp': stamp, 'z': z, 'parsed': parsed, 'data': data}


_COLS = ('lt', 'fidx', 'off', 'topic', 'stamp', 'z', 'parsed', 'data')


def _split_before(parts, start, fidx):
    """(rows with merge key < (start, fidx, -1) sorted by key or None, the other rows)."""
    parts = [p for p in parts if p['lt'].size]
    if not parts:
        return None, []
    cat = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts])
                                            for k in _COLS}
    lt = cat['lt']
    if start is None:
        before = np.ones(lt.size, bool)
    else:
        before = (lt < start) | ((lt == start) & (cat['fidx'] < fidx))
    if not before.any():
        return None, [cat]
    if before.all():
        taken, rest = cat, []
    else:
        taken = {k: v[before] for k, v in cat.items()}
        rest = [{k: v[~before] for k, v in cat.items()}]
    order = np.lexsort((taken['off'], taken['fidx'], taken['lt']))
    if not (order[1:] > order[:-1]).all():
        taken = {k: v[order] for k, v in taken.items()}
    return taken, rest


def _as_columns(names, d):
    return MessageColumns(names, d['topic'], d['lt'], d['stamp'], d['z'], d['parsed'], d['data'])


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
                imu_topics: Iterable[str] = IMU_TOPICS) -> Iterator[MessageColumns]:
        """The messages of :meth:`messages` (same topics, order, damage handling and
        :attr:`problems`), as blocks of columns: :class:`MessageColumns`, about one chunk each.

        Messages of ``imu_topics`` (sensor_msgs/msg/Imu) come parsed - stamp and
        linear_acceleration.z, as ``imu_stamp_z_cdr`` gives them, vectorised - the others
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
                for k, (scan, ref) in enumerate((s, r) for s in self.scans for r in s.chunks)]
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
                           lambda rows: imu_stamp_z_columns(data, starts[rows], dlens[rows]),
                           raw_of)

    def _loose_columns(self, scan, loose, lookup, imu):
        loose = sorted(loose, key=lambda m: m[0])
        n = len(loose)
        topic = lookup[np.fromiter((m[2] for m in loose), np.int64, n)]
        log_times = np.fromiter((m[0] for m in loose), np.uint64, n)
        offsets = np.fromiter((m[1] for m in loose), np.int64, n)

        def parse(rows):
            stamp, z, ok = np.zeros(rows.size, np.int64), np.full(rows.size, np.nan), \
                np.zeros(rows.size, bool)
            return stamp, z, ok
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
        from ruamel.yaml import YAML
        try:
            value = YAML(typ='safe').load(value)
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


def _load_metadata(path: Path) -> dict:
    from ruamel.yaml import YAML
    try:
        doc = YAML(typ='safe').load(path.read_text('utf-8'))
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
    """rosbags' rosbag2 Writer whose MCAP chunks carry their CRC.

    rosbags 0.11 writes ``uncompressed_crc = 0`` (no check); with the CRC, readers
    (rosbags, mcap, bag_io) detect a damaged chunk instead of returning bad bytes.
    """
    import struct
    import zlib
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.storage_mcap import McapWriter

    class CrcMcapWriter(McapWriter):
        def close_chunk(self) -> None:
            crc = zlib.crc32(self.chunk.bio.getbuffer())
            start = self.bio.tell()
            super().close_chunk()
            end = self.bio.tell()
            self.bio.seek(start + 9 + 24)  # opcode, length, start, end, size -> crc
            self.bio.write(struct.pack('<I', crc))
            self.bio.seek(end)

    class CrcWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: CrcMcapWriter}

    return CrcWriter


def read_messages(path, topics_wanted=IMU_TOPICS, raw: bool = True, **kw):
    """Shorthand: open, iterate the chosen topics in time order, close."""
    with open_bag(path, required=topics_wanted, **kw) as bag:
        yield from bag.messages(topics_wanted, raw=raw)
