"""Reading rosbag2 MCAP bags (ours and those of real rosbag2): metadata, schemas, messages.

A bag is given as its directory (``metadata.yaml`` lists the files) or, as ``ros2 bag info``
accepts, as one of its ``.mcap`` files; a single file is read on its own, with metadata built
from its MCAP summary.
"""

from __future__ import annotations

import heapq
import itertools
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from llrr_sim.bag.errors import BagError, BagFormatError
from llrr_sim.bag.metadata import BagInfo, FileInfo, TopicInfo, read_metadata
from llrr_sim.bag.qos import normalize_profiles

MCAP_SUFFIX = '.mcap'


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, CDR bytes and times (ns since the epoch)."""

    topic: str
    type: str
    data: bytes
    log_time: int
    publish_time: int
    #: The publisher's sequence number (the recorder stores DDS's), 0 when not recorded.
    sequence: int = 0


def open_mcap(path: Path) -> tuple[IO[bytes], SeekingReader]:
    """Open an MCAP file and check it has a readable summary (it was finished).

    :raises BagFormatError: if it is not MCAP, truncated, or was never finished.
    """
    stream = open(path, 'rb')  # noqa: SIM115 (returned to the caller)
    try:
        reader = SeekingReader(stream, validate_crcs=True)
        reader.get_header()
        if reader.get_summary() is None:
            raise BagFormatError(f'{path}: MCAP file has no summary')
    except (McapError, ValueError, KeyError, EOFError, OSError, struct.error,
            BagFormatError) as exc:  # struct.error: mcap unpacking a record cut short
        stream.close()
        raise BagFormatError(f'{path}: not a complete MCAP file ({exc}); if the recorder was '
                             f'killed, run: llrr bag recover {path.parent}') from None
    return stream, reader


def metadata_from_summaries(files: list[tuple[Path, SeekingReader]]) -> BagInfo:
    """Build the bag metadata from the summaries of finished MCAP files, as ``ros2 bag reindex``.

    :param files: each file's path and its reader from :func:`open_mcap`.
    """
    infos: list[FileInfo] = []
    topics: dict[str, TopicInfo] = {}
    distro = ''
    for path, reader in files:
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # open_mcap checked
        stats = summary.statistics
        count = stats.message_count
        infos.append(FileInfo(path=path.name,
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
        for record in reader.iter_metadata():
            if record.name == 'rosbag2':
                distro = distro or record.metadata.get('ROS_DISTRO', '')
    info = BagInfo(files=infos, topics=list(topics.values()))
    if distro:
        info.ros_distro = distro
    return info


def metadata_from_mcap(paths: list[Path]) -> BagInfo:
    """Return :func:`metadata_from_summaries` of the finished MCAP files ``paths``.

    :raises BagFormatError: if a file is not a finished MCAP file.
    """
    opened: list[tuple[IO[bytes], SeekingReader]] = []
    try:
        for path in paths:
            opened.append(open_mcap(path))
        return metadata_from_summaries([(p, r) for p, (_, r) in zip(paths, opened, strict=True)])
    finally:
        for stream, _ in opened:
            stream.close()


def is_mcap_file(path: Path | str) -> bool:
    """Whether ``path`` names one MCAP file of a bag rather than a bag directory."""
    return Path(path).suffix == MCAP_SUFFIX and not Path(path).is_dir()


class BagReader:
    """A rosbag2 MCAP bag opened for reading; use as a context manager.

    :param bag: the bag directory, or one ``.mcap`` file read on its own.
    :raises BagError: if the directory, its metadata or a listed file is missing.
    :raises BagFormatError: if the metadata or an MCAP file is invalid or truncated.
    """

    def __init__(self, bag: Path | str) -> None:
        bag = Path(bag)
        single = is_mcap_file(bag)
        if single and not bag.is_file():
            raise BagError(f'bag file {bag} does not exist')
        #: The bag's directory (the file's directory for a single ``.mcap`` file).
        self.bag_dir = bag.parent if single else bag
        #: What was opened: the bag directory or the single file.
        self.path = bag
        self._open: list[tuple[IO[bytes], SeekingReader]] = []
        try:
            self._open_files(single)
        except BaseException:
            self.close()
            raise
        self.definitions: dict[str, tuple[str, str]] = {}
        for _, reader in self._open:
            summary = reader.get_summary()
            for schema in summary.schemas.values() if summary else ():
                self.definitions.setdefault(
                    schema.name, (schema.encoding, schema.data.decode('utf-8', 'replace')))

    def _open_files(self, single: bool) -> None:
        if single:
            self._open.append(open_mcap(self.path))
            self.paths = [self.path]
            self.info: BagInfo = metadata_from_summaries([(self.path, self._open[0][1])])
        else:
            self.info = read_metadata(self.bag_dir)
            self.paths = [self.bag_dir / Path(f.path).name for f in self.info.files]
        if self.info.storage_identifier != 'mcap':
            raise BagFormatError(f'{self.bag_dir}: storage {self.info.storage_identifier!r} '
                                 'is not supported (only mcap)')
        if self.info.compression_mode not in ('', 'none'):
            raise BagFormatError(f'{self.bag_dir}: rosbag2 file/message compression '
                                 f'{self.info.compression_mode!r} is not supported')
        self.topics: dict[str, TopicInfo] = {t.name: t for t in self.info.topics}
        for path in [] if single else self.paths:
            if not path.is_file():
                raise BagError(f'{self.bag_dir}: file {path.name} listed in metadata.yaml '
                               'does not exist')
            self._open.append(open_mcap(path))

    def messages(self, topics: Iterable[str] | None = None, start_time: int | None = None,
                 ordered: bool = True) -> Iterator[BagMessage]:
        """Yield messages of ``topics`` (default all) from ``start_time``.

        :param ordered: in log-time order; else in file order, which is faster (for a caller
            that sorts the messages itself).

        :raises BagFormatError: if a file turns out to be corrupt while reading.
        """
        wanted = None if topics is None else list(topics)

        def one_file(reader: SeekingReader, path: Path) -> Iterator[BagMessage]:
            try:
                for schema, channel, message in reader.iter_messages(
                        topics=wanted, start_time=start_time, log_time_order=ordered):
                    yield BagMessage(channel.topic, schema.name if schema else '',
                                     message.data, message.log_time, message.publish_time,
                                     message.sequence)
            except (McapError, ValueError, KeyError, EOFError, struct.error) as exc:
                raise BagFormatError(f'{path}: corrupt MCAP data ({exc})') from None

        streams = [one_file(reader, Path(stream.name))
                   for stream, reader in self._open]
        if ordered:
            yield from heapq.merge(*streams, key=lambda m: m.log_time)
        else:
            yield from itertools.chain(*streams)

    def close(self) -> None:
        """Close all files."""
        for stream, _ in self._open:
            stream.close()
        self._open = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
