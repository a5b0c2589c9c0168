"""MCAP checksums, verified chunk by chunk on read.

rosbags (0.11) writes every CRC field of an MCAP file as 0, which the format reads as "not
computed"; our bags are rewritten with every checksum by :func:`pathsc_ros.bag_format.finish`.
The three checksums the format defines (https://mcap.dev/spec):

* each Chunk's ``uncompressed_crc``: CRC-32 of the chunk's records after decompression;
* DataEnd's ``data_section_crc``: CRC-32 of every byte from the file's start (magic and header
  included, as the reference writers count it) up to the DataEnd record;
* the Footer's ``summary_crc``: CRC-32 from the summary's start through the Footer's
  ``summary_offset_start`` field.

:func:`scan` walks a file's records and yields the messages of every chunk whose CRC holds,
reporting the chunks that fail (and the messages their index says they held) instead of
raising, so a replay skips what is corrupt and counts it. Only the byte layout of records is
handled here; rosbags owns the rosbag2 metadata and the sqlite3 storage.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from backports import zstd

MAGIC = b"\x89MCAP0\r\n"
_FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _CHUNK_INDEX, _DATA_END = 0x07, 0x08, 0x0F
_RECORD = struct.Struct("<BQ")  # opcode, content length
_CHUNK_HEAD = struct.Struct("<QQQI")  # start time, end time, uncompressed size, uncompressed crc
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_FOOTER_BODY = struct.Struct("<QQI")  # summary start, summary offset start, summary crc


class McapError(ValueError):
    """A file that is not MCAP, or whose record structure is broken."""


@dataclass(frozen=True)
class Channel:
    id: int
    topic: str
    msgtype: str  # the name of its schema: pkg/msg/Name for ROS 2 ("" without a schema)


@dataclass(frozen=True)
class Message:
    channel: Channel
    log_time: int
    data: bytes


@dataclass
class ScanReport:
    """What :func:`scan` found besides the good messages."""

    chunks: int = 0
    corrupt_chunks: list[int] = field(default_factory=list)  # file offsets of failed chunks
    corrupt_messages: int = 0  # messages the failed chunks held, from their message index
    unchecked_chunks: int = 0  # chunks written without a CRC (crc 0)
    data_section_ok: bool | None = None  # None: the file carries no data-section CRC


@dataclass(frozen=True)
class _Record:
    opcode: int
    start: int  # offset of the opcode byte
    body: memoryview


def _records(data: memoryview, start: int, end: int) -> Iterator[_Record]:
    offset = start
    while offset < end:
        if offset + _RECORD.size > end:
            raise McapError(f"record header at {offset} runs past the end ({end})")
        opcode, length = _RECORD.unpack_from(data, offset)
        body_start = offset + _RECORD.size
        if body_start + length > end:
            raise McapError(f"record 0x{opcode:02x} at {offset} runs past the end ({end})")
        yield _Record(opcode, offset, data[body_start : body_start + length])
        offset = body_start + length


def _string(body: memoryview, offset: int) -> tuple[str, int]:
    (length,) = struct.unpack_from("<I", body, offset)
    end = offset + 4 + length
    if end > len(body):
        raise McapError("a string runs past its record")
    return bytes(body[offset + 4 : end]).decode(), end


def _chunk_records(body: memoryview) -> tuple[int, int, memoryview]:
    """(offset of the crc field in the body, stored crc, compressed records)."""
    _, _, _, crc = _CHUNK_HEAD.unpack_from(body, 0)
    compression, offset = _string(body, _CHUNK_HEAD.size)
    (size,) = struct.unpack_from("<Q", body, offset)
    records = body[offset + 8 : offset + 8 + size]
    if len(records) != size:
        raise McapError("a chunk's records run past the chunk")
    return (
        _CHUNK_HEAD.size - 4,
        crc,
        records
        if compression == ""
        else _decompress(compression, records, _CHUNK_HEAD.unpack_from(body, 0)[2]),
    )


def _decompress(compression: str, records: memoryview, size: int) -> memoryview:
    try:
        if compression != "zstd":  # what rosbags writes (or no compression)
            raise McapError(f"unsupported chunk compression {compression!r}")
        raw = zstd.decompress(bytes(records))
    except (zstd.ZstdError, RuntimeError) as error:
        raise McapError(f"a chunk does not decompress: {error}") from error
    if len(raw) != size:
        raise McapError(f"a chunk decompresses to {len(raw)} bytes, not {size}")
    return memoryview(raw)


def _layout(data: memoryview) -> tuple[int, int]:
    """(offset of the DataEnd record, offset of the Footer record)."""
    if bytes(data[:8]) != MAGIC or bytes(data[-8:]) != MAGIC:
        raise McapError("not an MCAP file (magic bytes missing)")
    footer = len(data) - 8 - _RECORD.size - _FOOTER_BODY.size
    opcode, _ = _RECORD.unpack_from(data, footer)
    if opcode != _FOOTER:
        raise McapError("no footer before the closing magic")
    summary_start = _FOOTER_BODY.unpack_from(data, footer + _RECORD.size)[0]
    end = summary_start or footer
    for record in _records(data, 8, end):
        if record.opcode == _DATA_END:
            return record.start, footer
    raise McapError("no DataEnd record: the file was not closed")


def scan(path: Path, report: ScanReport) -> Iterator[Message]:
    """The messages of every chunk whose CRC holds, chunk by chunk in file order; ``report``
    collects the chunks that fail and how many messages they held.

    Chunks are found through the summary's chunk indexes when the summary's CRC holds, so a
    damaged record header inside the data cannot derail the walk; otherwise by walking the
    records. Raises :class:`McapError` when the file's structure leaves no way to find them.
    """
    data = memoryview(Path(path).read_bytes())
    data_end, footer = _layout(data)
    (stored,) = struct.unpack_from("<I", data, data_end + _RECORD.size)
    report.data_section_ok = None if stored == 0 else zlib.crc32(data[:data_end]) == stored
    schemas: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    summary = _trusted_summary(data, footer)
    indexes: list[tuple[int, int, list[int]]]
    if summary is None:  # walk the data section (a broken record header ends the walk)
        walked = list(_declare(_records(data, 8, data_end), schemas, channels))
        indexes = [(r.start, -1, []) for r in walked if r.opcode == _CHUNK]
    else:
        for _ in _declare(_records(data, summary, footer), schemas, channels):
            pass
        indexes = [
            _chunk_index(r.body)
            for r in _records(data, summary, footer)
            if r.opcode == _CHUNK_INDEX
        ]
    for start, length, message_indexes in indexes:
        report.chunks += 1
        try:
            (record,) = _records(data, start, start + _record_length(data, start, length))
            if record.opcode != _CHUNK:
                raise McapError(f"no chunk at {start}")
            _, crc, records = _chunk_records(record.body)
            if crc == 0:
                report.unchecked_chunks += 1
            elif zlib.crc32(records) != crc:
                raise McapError("chunk checksum mismatch")
            inner = list(_declare(_records(records, 0, len(records)), schemas, channels))
            messages = [_message(r.body, channels) for r in inner if r.opcode == _MESSAGE]
        except (McapError, struct.error):
            report.corrupt_chunks.append(start)
            report.corrupt_messages += _indexed_messages(data, message_indexes)
            continue
        yield from messages


def _record_length(data: memoryview, start: int, indexed: int) -> int:
    """The record's full length, checked against its chunk index when there is one."""
    if start + _RECORD.size > len(data):
        raise McapError(f"a chunk index points past the file ({start})")
    _, length = _RECORD.unpack_from(data, start)
    if indexed >= 0 and _RECORD.size + length != indexed:
        raise McapError(f"the chunk at {start} is not as long as its index says")
    return _RECORD.size + length


def _declare(
    records: Iterator[_Record], schemas: dict[int, str], channels: dict[int, Channel]
) -> Iterator[_Record]:
    """Take in schema and channel records; pass on chunks and messages."""
    for record in records:
        body = record.body
        if record.opcode == _SCHEMA:
            (schema_id,) = struct.unpack_from("<H", body, 0)
            schemas[schema_id], _ = _string(body, 2)
        elif record.opcode == _CHANNEL:
            channel_id, schema_id = struct.unpack_from("<HH", body, 0)
            topic, _ = _string(body, 4)
            channels[channel_id] = Channel(channel_id, topic, schemas.get(schema_id, ""))
        elif record.opcode in (_CHUNK, _MESSAGE):
            yield record


def _trusted_summary(data: memoryview, footer: int) -> int | None:
    """Where the summary starts, if it is there and its CRC holds."""
    summary_start, _, crc = _FOOTER_BODY.unpack_from(data, footer + _RECORD.size)
    if not summary_start or not crc:
        return None
    covered = data[summary_start : footer + _RECORD.size + 16]
    return summary_start if zlib.crc32(covered) == crc else None


def _chunk_index(body: memoryview) -> tuple[int, int, list[int]]:
    """(chunk start, chunk length, offsets of its message index records)."""
    _, _, start, length, map_length = struct.unpack_from("<QQQQI", body, 0)
    entries = body[36 : 36 + map_length]
    offsets = [struct.unpack_from("<HQ", entries, i)[1] for i in range(0, map_length, 10)]
    return start, length, offsets


def _indexed_messages(data: memoryview, offsets: list[int]) -> int:
    """How many messages the message index records at ``offsets`` list (a failed chunk's
    count, from records outside it)."""
    count = 0
    for offset in offsets:
        try:
            opcode, _ = _RECORD.unpack_from(data, offset)
            (length,) = struct.unpack_from("<I", data, offset + _RECORD.size + 2)
        except struct.error:
            continue
        if opcode == _MESSAGE_INDEX:
            count += length // 16
    return count


def _message(body: memoryview, channels: dict[int, Channel]) -> Message:
    channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body, 0)
    if channel_id not in channels:
        raise McapError(f"a message on channel {channel_id}, which no record declared")
    return Message(channels[channel_id], log_time, bytes(body[_MESSAGE_HEAD.size :]))
