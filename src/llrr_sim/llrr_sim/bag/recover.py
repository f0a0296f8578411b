"""Turning the remains of a killed recording into a valid, indexed bag with metadata.

A recorder killed with SIGKILL (or a power loss) leaves MCAP files without summary or footer
and no ``metadata.yaml``. Every record up to the last complete chunk (the last flush) is still
in the file. :func:`recover` reads those records in order, writes them into a new, finished
MCAP file that replaces the broken one (kept beside it as ``<file>.truncated``), and rebuilds
``metadata.yaml`` from the MCAP summaries, as rosbag2's ``ros2 bag reindex`` does. The new
file keeps the chunk compression of the broken one (that of its first complete chunk;
uncompressed if it has none).
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from llrr_sim.bag.errors import BagError, BagFormatError
from llrr_sim.bag.metadata import METADATA_FILE, BagInfo, read_metadata, write_metadata
from llrr_sim.bag.reader import is_mcap_file, metadata_from_mcap, open_mcap
from llrr_sim.bag.writer import COMPRESSIONS, LIBRARY

_INDEX = re.compile(r'_(\d+)\.mcap$')


@dataclass
class RecoveryReport:
    """What :func:`recover` did: files rewritten, messages saved, the resulting metadata."""

    rewritten: list[str]
    messages_recovered: int
    info: BagInfo


def mcap_files(bag_dir: Path) -> list[Path]:
    """Return the bag's ``*.mcap`` files in split order (``_0``, ``_1``, ..., then others)."""
    def order(path: Path) -> tuple[int, str]:
        match = _INDEX.search(path.name)
        return (int(match.group(1)) if match else 1 << 30, path.name)

    return sorted(Path(bag_dir).glob('*.mcap'), key=order)


def chunk_compression(path: Path) -> str:
    """Return the compression of the first complete chunk of MCAP ``path`` (``none`` if none).

    :returns: ``none``, ``zstd`` or ``lz4`` (as :data:`llrr_sim.bag.writer.COMPRESSIONS`).
    """
    with open(path, 'rb') as source:
        try:
            for record in StreamReader(source, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    return record.compression or 'none'
        except (McapError, EOFError, struct.error, ValueError, KeyError):
            pass  # the file ends before or inside its first chunk
    return 'none'


def _salvage(broken: Path, out: Path) -> int:
    """Copy every complete record of ``broken`` into the finished MCAP ``out``; count messages.

    ``out`` has the chunk compression of ``broken`` (:func:`chunk_compression`).
    """
    messages = 0
    compression: CompressionType = COMPRESSIONS.get(chunk_compression(broken),
                                                    CompressionType.ZSTD)
    with open(broken, 'rb') as source, open(out, 'wb') as target:
        writer = Writer(target, compression=compression)
        writer.start(profile='ros2', library=LIBRARY)
        schemas: dict[int, int] = {0: 0}
        channels: dict[int, int] = {}
        try:
            for record in StreamReader(source, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = writer.register_schema(record.name, record.encoding,
                                                                record.data)
                elif isinstance(record, Channel):
                    channels[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schemas[record.schema_id],
                        record.metadata)
                elif isinstance(record, Message) and record.channel_id in channels:
                    writer.add_message(channels[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                    messages += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, record.metadata)
        except (McapError, EOFError, struct.error, ValueError, KeyError):
            pass  # the file ends inside a record: everything before it is saved
        writer.finish()  # type: ignore[no-untyped-call]
        target.flush()
        os.fsync(target.fileno())
    return messages


def recover(bag: Path | str) -> RecoveryReport:
    """Make a bag valid again; finished files and metadata are left as they are.

    :param bag: the bag directory, or one of its ``.mcap`` files: then only that file is
        repaired, and ``metadata.yaml`` of its directory is rebuilt from all the files there.
    :raises BagError: if the bag does not exist, holds no MCAP file, or the repaired
        file cannot be written.
    :raises BagFormatError: if a file is not MCAP at all (wrong magic).
    """
    bag = Path(bag)
    single = is_mcap_file(bag)
    bag_dir = bag.parent if single else bag
    if single and not bag.is_file():
        raise BagError(f'bag file {bag} does not exist')
    if not bag_dir.is_dir():
        raise BagError(f'bag directory {bag_dir} does not exist')
    paths = mcap_files(bag_dir)
    if not paths:
        raise BagError(f'{bag_dir} holds no .mcap file to recover')
    rewritten, recovered = [], 0
    for path in [bag] if single else paths:
        try:
            stream, _ = open_mcap(path)
            stream.close()
            continue
        except BagFormatError:
            pass
        with open(path, 'rb') as head:
            if path.stat().st_size and head.read(8) != b'\x89MCAP0\r\n':
                raise BagFormatError(f'{path}: not an MCAP file')
        fixed = path.with_name(path.name + '.recovering')
        try:
            recovered += _salvage(path, fixed)
            os.replace(path, path.with_name(path.name + '.truncated'))
            os.replace(fixed, path)
        except OSError as exc:
            fixed.unlink(missing_ok=True)
            raise BagError(f'cannot write the recovered {fixed}: {exc.strerror or exc} '
                           '(free some space or copy the bag elsewhere)') from None
        rewritten.append(path.name)
    if rewritten or not (bag_dir / METADATA_FILE).is_file():
        info = metadata_from_mcap(paths)
        write_metadata(bag_dir, info)
    else:
        info = read_metadata(bag_dir)
    return RecoveryReport(rewritten=rewritten, messages_recovered=recovered, info=info)
