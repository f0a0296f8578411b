"""Turning the remains of a killed recording into a valid, indexed bag with metadata.

A recorder killed with SIGKILL (or a power loss) leaves MCAP files without summary or footer
and no ``metadata.yaml``. Every record up to the last complete chunk (the last flush) is still
in the file. :func:`recover` reads those records in order, writes them into a new, finished
MCAP file that replaces the broken one (kept beside it as ``<file>.truncated``), and rebuilds
``metadata.yaml`` from the MCAP summaries, as rosbag2's ``ros2 bag reindex`` does.
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from llrr_sim.bag.errors import BagError, BagFormatError
from llrr_sim.bag.metadata import (
    METADATA_FILE,
    BagInfo,
    FileInfo,
    TopicInfo,
    read_metadata,
    write_metadata,
)
from llrr_sim.bag.qos import normalize_profiles
from llrr_sim.bag.reader import open_mcap
from llrr_sim.bag.writer import LIBRARY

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


def _salvage(broken: Path, out: Path) -> int:
    """Copy every complete record of ``broken`` into the finished MCAP ``out``; count messages."""
    messages = 0
    with open(broken, 'rb') as source, open(out, 'wb') as target:
        writer = Writer(target, compression=CompressionType.ZSTD)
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
        writer.finish()
        target.flush()
        os.fsync(target.fileno())
    return messages


def metadata_from_mcap(bag_dir: Path, paths: list[Path]) -> BagInfo:
    """Build the bag metadata from the summaries of finished MCAP files ``paths``."""
    files: list[FileInfo] = []
    topics: dict[str, TopicInfo] = {}
    for path in paths:
        stream, reader = open_mcap(path)
        with stream:
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None  # open_mcap checked
            stats = summary.statistics
            count = stats.message_count
            files.append(FileInfo(path=path.name,
                                  starting_time=stats.message_start_time if count else 0,
                                  duration=(stats.message_end_time - stats.message_start_time
                                            if count else 0),
                                  message_count=count))
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                topic = topics.setdefault(channel.topic, TopicInfo(
                    name=channel.topic, type=schema.name if schema else '',
                    serialization_format=channel.message_encoding,
                    offered_qos_profiles=normalize_profiles(
                        channel.metadata.get('offered_qos_profiles')),
                    type_description_hash=channel.metadata.get('topic_type_hash', '')))
                topic.message_count += stats.channel_message_counts.get(channel_id, 0)
    return BagInfo(files=files, topics=list(topics.values()))


def recover(bag_dir: Path | str) -> RecoveryReport:
    """Make ``bag_dir`` a valid bag again; finished files and metadata are left as they are.

    :raises BagError: if the directory does not exist, holds no MCAP file, or the repaired
        file cannot be written.
    :raises BagFormatError: if a file is not MCAP at all (wrong magic).
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f'bag directory {bag_dir} does not exist')
    paths = mcap_files(bag_dir)
    if not paths:
        raise BagError(f'{bag_dir} holds no .mcap file to recover')
    rewritten, recovered = [], 0
    for path in paths:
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
        info = metadata_from_mcap(bag_dir, paths)
        write_metadata(bag_dir, info)
    else:
        info = read_metadata(bag_dir)
    return RecoveryReport(rewritten=rewritten, messages_recovered=recovered, info=info)
