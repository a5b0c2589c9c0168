"""MCAP checksums on read (``mcap``'s records; rosbags writes every CRC as 0 and
:func:`pathsc_ros.bag_format.finish` fills them in). :func:`scan` yields the messages of each
chunk whose CRC holds and counts the chunks that fail, with the messages their indexes held:
a replay skips what is corrupt. The data section and summary CRCs are ``zlib.crc32``."""

import contextlib
import io
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import zstandard
from mcap import records as r
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError as LibraryError
from mcap.stream_reader import StreamReader, breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
_HEAD, _FOOTER, _DATA_END = 9, 29, 13  # a record's opcode and length; two records' sizes
_DAMAGE = (LibraryError, ValueError, struct.error, EOFError, zstandard.ZstdError, KeyError)
_R = TypeVar("_R", bound=r.McapRecord)


class McapError(ValueError):
    """A file that is not MCAP, or whose record structure is broken."""


@dataclass
class ScanReport:
    chunks: int = 0
    corrupt_chunks: int = 0  # chunks whose CRC or records failed
    corrupt_messages: int = 0  # the messages their indexes say they held
    unchecked_chunks: int = 0  # chunks written without a CRC (crc 0)
    data_section_ok: bool | None = None  # None: no data-section CRC


def _read(data: bytes, offset: int, kind: type[_R]) -> _R:
    opcode, length = struct.unpack_from("<BQ", data, offset)
    if offset + _HEAD + length > len(data):
        raise McapError(f"record 0x{opcode:02x} at {offset} runs past the end")
    return kind.read(ReadDataStream(io.BytesIO(data[offset + _HEAD : offset + _HEAD + length])))  # type: ignore[attr-defined]


def scan(path: Path, report: ScanReport) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, schema name, log time, data) of each message of each chunk whose CRC holds;
    chunks come from the summary's indexes if its CRC holds, else from the data section."""
    data = Path(path).read_bytes()
    if data[:8] != MAGIC or data[-8:] != MAGIC or len(data) < 16 + _FOOTER:
        raise McapError("not an MCAP file (magic bytes missing)")
    footer_at = len(data) - 8 - _FOOTER
    footer = _read(data, footer_at, r.Footer)
    end = (footer.summary_start or footer_at) - _DATA_END
    if end < 8 or data[end] != r.Opcode.DATA_END:
        raise McapError("no DataEnd record: the file was not closed")
    stored = _read(data, end, r.DataEnd).data_section_crc
    report.data_section_ok = None if stored == 0 else zlib.crc32(data[:end]) == stored
    summary = data[footer.summary_start : footer_at + _HEAD + 16]
    trusted = footer.summary_start and footer.summary_crc == zlib.crc32(summary) != 0
    section = summary[: footer_at - footer.summary_start] if trusted else data[8:end]
    declared: list[r.McapRecord] = []  # the section's records, up to one that does not parse
    with contextlib.suppress(*_DAMAGE):
        declared.extend(
            StreamReader(io.BytesIO(section), skip_magic=True, emit_chunks=True).records
        )
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}  # id: (topic, schema name)
    _declare(declared, schemas, channels)
    for chunk in [c for c in declared if isinstance(c, (r.ChunkIndex, r.Chunk))]:
        report.chunks += 1
        try:
            opened = (
                chunk
                if isinstance(chunk, r.Chunk)
                else _read(data, chunk.chunk_start_offset, r.Chunk)
            )
            report.unchecked_chunks += opened.uncompressed_crc == 0
            inner = breakup_chunk(opened, validate_crc=True)
            _declare(inner, schemas, channels)
            found = [m for m in inner if isinstance(m, r.Message)]
            messages = [(*channels[m.channel_id], m.log_time, m.data) for m in found]
        except _DAMAGE:  # the failed chunk's messages, counted from the indexes outside it
            report.corrupt_chunks += 1
            if isinstance(chunk, r.ChunkIndex):
                for offset in chunk.message_index_offsets.values():
                    with contextlib.suppress(*_DAMAGE):
                        report.corrupt_messages += len(_read(data, offset, r.MessageIndex).records)
            continue
        yield from messages


def _declare(found: list[r.McapRecord], schemas: dict[int, str], channels: dict) -> None:
    """Take in the schema and channel records among ``found``."""
    schemas.update({s.id: s.name for s in found if isinstance(s, r.Schema)})
    for c in found:
        if isinstance(c, r.Channel):
            channels[c.id] = (c.topic, schemas.get(c.schema_id, ""))
