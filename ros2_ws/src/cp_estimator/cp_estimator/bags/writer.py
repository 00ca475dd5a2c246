"""Writing rosbag2 MCAP bags: compressed chunks (zstd / lz4 / none) that carry their CRC.

    from cp_estimator.bags.writer import writer_class
    with writer_class('zstd')(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(topic, type_name, msgdef=..., rihs01=...)
        w.write(conn, log_time_ns, cdr_bytes)

Used by the recorder, bag_repair and the tests/benchmarks that make bags. No rclpy needed.
"""
from __future__ import annotations

#: recorder ``compression`` values -> MCAP chunk compression strings (the MCAP spec's
#: well-known 'zstd' / 'lz4' (LZ4 frame format); '' = uncompressed).
COMPRESSIONS = {'zstd': 'zstd', 'lz4': 'lz4', 'none': ''}
#: zstd level of the chunks. Measured on 0.5 s chunks of simulated IMU CDR (2 topics at
#: 2 kHz + position): level 1 26.3x at 2.1 GB/s, level 3 (zstd's default) 26.0x at 1.9 GB/s,
#: lz4 18.4x at 3.4 GB/s: compressing costs < 0.1 % of a core at the contract's rates
#: whichever is chosen; level 1 (rosbag2's 'zstd_fast' preset is zstd's fastest too).
ZSTD_LEVEL = 1


def chunk_compressor(compression: str, level: int | None = None):
    """(MCAP compression string, bytes -> bytes) for a recorder ``compression`` value."""
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression {compression!r}: must be one of "
                         f"{', '.join(COMPRESSIONS)}")
    if compression == 'zstd':
        import zstandard
        # content size in the frame header: readers that size their buffer from it
        # (mcap's zstandard.decompress, Foxglove) need it
        cctx = zstandard.ZstdCompressor(level=ZSTD_LEVEL if level is None else level,
                                        write_content_size=True)
        return 'zstd', cctx.compress
    if compression == 'lz4':
        import lz4.frame
        return 'lz4', lambda data: lz4.frame.compress(data, content_checksum=False)
    return '', lambda data: data


def writer_class(compression: str = 'zstd', level: int | None = None):
    """rosbags' rosbag2 Writer whose MCAP chunks are compressed and carry their CRC.

    This is storage-level compression, as rosbag2's MCAP storage plugin does it (its
    ``compression`` storage option): each chunk is compressed, the metadata.yaml
    ``compression_format`` / ``compression_mode`` stay '' (those name rosbag2's own
    file/message compression, which wraps the whole file or each message and would keep
    mcap readers and Foxglove out). rosbags (AnyReader/Reader), the mcap library, Foxglove
    and bag_io read the chunks as they are. rosbags 0.11 itself writes only zstd at its
    default level and ``uncompressed_crc = 0`` (no check); with the CRC, readers detect a
    damaged chunk instead of returning bad bytes.
    """
    import struct
    import zlib
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionMode
    from rosbags.rosbag2.storage_mcap import McapWriter
    name, compress = chunk_compressor(compression, level)

    class CompressedMcapWriter(McapWriter):
        def __init__(self, path, mode):
            super().__init__(path, CompressionMode.NONE)
            self.compression, self.compressor = name, compress

        def close_chunk(self) -> None:
            crc = zlib.crc32(self.chunk.bio.getbuffer())
            start = self.bio.tell()
            super().close_chunk()
            end = self.bio.tell()
            self.bio.seek(start + 9 + 24)  # opcode, length, start, end, size -> crc
            self.bio.write(struct.pack('<I', crc))
            self.bio.seek(end)

    class CompressedWriter(Writer):
        STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: CompressedMcapWriter}

    CompressedWriter.chunk_compression = name
    return CompressedWriter
