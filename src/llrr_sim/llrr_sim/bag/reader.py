"""Reading rosbag2 MCAP bags (ours and those of real rosbag2): metadata, schemas, messages."""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from llrr_sim.bag.errors import BagError, BagFormatError
from llrr_sim.bag.metadata import BagInfo, TopicInfo, read_metadata


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, CDR bytes and times (ns since the epoch)."""

    topic: str
    type: str
    data: bytes
    log_time: int
    publish_time: int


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
    except (McapError, ValueError, KeyError, EOFError, OSError, BagFormatError) as exc:
        stream.close()
        raise BagFormatError(f'{path}: not a complete MCAP file ({exc}); if the recorder was '
                             f'killed, run: llrr bag recover {path.parent}') from None
    return stream, reader


class BagReader:
    """A rosbag2 MCAP bag directory opened for reading; use as a context manager.

    :raises BagError: if the directory, its metadata or a listed file is missing.
    :raises BagFormatError: if the metadata or an MCAP file is invalid or truncated.
    """

    def __init__(self, bag_dir: Path | str) -> None:
        self.bag_dir = Path(bag_dir)
        self.info: BagInfo = read_metadata(self.bag_dir)
        if self.info.storage_identifier != 'mcap':
            raise BagFormatError(f'{self.bag_dir}: storage {self.info.storage_identifier!r} '
                                 'is not supported (only mcap)')
        if self.info.compression_mode not in ('', 'none'):
            raise BagFormatError(f'{self.bag_dir}: rosbag2 file/message compression '
                                 f'{self.info.compression_mode!r} is not supported')
        self.topics: dict[str, TopicInfo] = {t.name: t for t in self.info.topics}
        self._open: list[tuple[IO[bytes], SeekingReader]] = []
        try:
            for file in self.info.files:
                path = self.bag_dir / Path(file.path).name
                if not path.is_file():
                    raise BagError(f'{self.bag_dir}: file {file.path} listed in metadata.yaml '
                                   'does not exist')
                self._open.append(open_mcap(path))
        except BaseException:
            self.close()
            raise
        self.definitions: dict[str, tuple[str, str]] = {}
        for _, reader in self._open:
            summary = reader.get_summary()
            for schema in summary.schemas.values() if summary else ():
                self.definitions.setdefault(
                    schema.name, (schema.encoding, schema.data.decode('utf-8', 'replace')))

    def messages(self, topics: Iterable[str] | None = None,
                 start_time: int | None = None) -> Iterator[BagMessage]:
        """Yield messages of ``topics`` (default all) in log-time order from ``start_time``.

        :raises BagFormatError: if a file turns out to be corrupt while reading.
        """
        wanted = None if topics is None else list(topics)

        def one_file(reader: SeekingReader, path: Path) -> Iterator[BagMessage]:
            try:
                for schema, channel, message in reader.iter_messages(
                        topics=wanted, start_time=start_time, log_time_order=True):
                    yield BagMessage(channel.topic, schema.name if schema else '',
                                     message.data, message.log_time, message.publish_time)
            except (McapError, ValueError, KeyError, EOFError) as exc:
                raise BagFormatError(f'{path}: corrupt MCAP data ({exc})') from None

        streams = [one_file(reader, Path(stream.name))
                   for stream, reader in self._open]
        yield from heapq.merge(*streams, key=lambda m: m.log_time)

    def close(self) -> None:
        """Close all files."""
        for stream, _ in self._open:
            stream.close()
        self._open = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
