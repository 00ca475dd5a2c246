"""The damage-tolerant MCAP scanner under `bag_io` (no rosbag2 layer, no message parsing).

`McapScan` reads one .mcap: with a valid footer and summary it uses the chunk index; otherwise
it scans the records from the start, reads the messages of a truncated last chunk up to the
cut, and after damage in the middle resynchronises at the next chunk (`problems` names every
skipped part). `decode_chunk` gives a chunk's messages; `_fast_message_table` finds them from
the chunk's message index without walking the records (the columnar fast path's input).
The errors of the whole bag layer (`BagError` and its kinds) live here, the lowest module.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MCAP_MAGIC = b'\x89MCAP0\r\n'

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 7, 8, 9, 10
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 11, 12, 13, 14, 15
_KNOWN_OPS = set(range(1, 16))
_CHUNK_HEAD = struct.Struct('<QQQI')   # start, end, uncompressed size, uncompressed crc
_EMPTY_CHUNK_START = (1 << 63) - 1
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
        # zstandard (pinned) decodes ~7x faster than backports.zstd (3.1 vs 0.45 GB/s measured)
        import zstandard
        if partial:   # a truncated chunk: as much as its frame gives
            return zstandard.ZstdDecompressor().decompressobj().decompress(bytes(data))
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=max(size, 1))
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
        # a chunk without messages (rosbags closes one holding only a late channel record)
        # carries start = INT64_MAX, end = 0: a chunk all the same, not damage
        empty = (start, end) == (_EMPTY_CHUNK_START, 0)
        if 28 + 4 + clen + 8 + rlen != n or (start > end and not empty) or usize > 1 << 36:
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


# --- sampling a chunk: its first message of some channels -----------------------------------
#
# Replay's zone read (bags/zone_scan.py) needs where the vehicle is about once a chunk, not
# every IMU record of an hour: the message index records after a chunk give each channel's
# first (log time, record offset); only the chunk's head up to that record is decompressed
# (zstd / lz4 as streams: about one 128 KiB block of a 1.4 MB recorder chunk, whose records
# are in time order). os.pread: no seek, no buffer refill for these small reads.

def _index_firsts(scan: McapScan, ref: _ChunkRef, cids) -> dict | None:
    """{channel: (log time, record offset)} of the first index entry of each wanted channel
    present in the chunk's message index records; None when the chunk has no index."""
    if not ref.complete:
        return None
    pos = ref.data_offset + ref.full_len
    found, seen = {}, False
    import os
    fd = scan._f.fileno()
    while pos + 15 <= scan.size:
        head = os.pread(fd, 9 + 6 + 16, pos)
        if len(head) < 15 or head[0] != OP_MESSAGE_INDEX:
            break
        (n,) = struct.unpack_from('<Q', head, 1)
        cid, nbytes = struct.unpack_from('<HI', head, 9)
        if n != 6 + nbytes or nbytes % 16 or pos + 9 + n > scan.size:
            return None
        seen = True
        if cid in cids and nbytes and len(head) >= 31:
            found[cid] = struct.unpack_from('<QQ', head, 15)
        pos += 9 + n
    return found if seen else None


def _chunk_head(scan: McapScan, ref: _ChunkRef, size: int) -> bytes:
    """The first ``size`` bytes (at least, where the chunk has them) of a chunk's decompressed
    records: the compressed bytes are read and decoded piece by piece until there are enough."""
    import os
    fd = scan._f.fileno()
    if ref.compression == '':
        return os.pread(fd, min(size, ref.data_len), ref.data_offset)
    if ref.compression == 'zstd':
        import zstandard
        dec = zstandard.ZstdDecompressor().decompressobj()
    else:
        import lz4.frame
        dec = lz4.frame.LZ4FrameDecompressor()
    out, pos, end, piece = [], ref.data_offset, ref.data_offset + ref.data_len, 2048
    have = 0
    while have < size and pos < end:
        raw = os.pread(fd, min(piece, end - pos), pos)
        if not raw:
            break
        pos += len(raw)
        got = dec.decompress(raw)
        out.append(got)
        have += len(got)
        piece *= 2
    return b''.join(out)


def first_messages(scan: McapScan, ref: _ChunkRef, cids) -> dict | None:
    """{channel: (log time, message data)} of each wanted channel's first indexed message in
    the chunk; None when the chunk cannot be sampled this way (no message index, damage)."""
    if ref.start > ref.end:
        return {}       # a chunk without messages (a late channel record): nothing to sample
    firsts = _index_firsts(scan, ref, cids)
    if firsts is None:
        return None
    if not firsts:
        return {}
    want = max(off for _, off in firsts.values()) + 9
    head = _chunk_head(scan, ref, want + 4096)
    out = {}
    for cid, (log_time, off) in firsts.items():
        if off + 9 > len(head) or head[off] != OP_MESSAGE:
            return None
        (n,) = struct.unpack_from('<Q', head, off + 1)
        if off + 9 + n > len(head):
            head = _chunk_head(scan, ref, off + 9 + n)
            if off + 9 + n > len(head):
                return None
        got_cid, _, got_log, _ = _MSG_HEAD.unpack_from(head, off + 9)
        if got_cid != cid or got_log != log_time:
            return None
        out[cid] = (log_time, bytes(head[off + _MSG_DATA:off + 9 + n]))
    return out
