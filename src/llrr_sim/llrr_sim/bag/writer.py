"""Writing rosbag2 MCAP bags: one directory, ``<name>_<i>.mcap`` files and ``metadata.yaml``.

Each MCAP file has profile ``ros2``, one ``ros2msg`` schema per type and one ``cdr`` channel
per topic with the ``offered_qos_profiles`` and ``topic_type_hash`` metadata, like rosbag2's
MCAP storage plugin. Before a file is finished, a ``rosbag2`` metadata record with the bag's
serialized metadata is added. :meth:`BagWriter.flush` writes the open chunk and fsyncs, so a
killed writer loses only what came after the last flush (see :mod:`llrr_sim.bag.recover`).

Every file is written in log-time order, as MCAP readers that play a file front to back (and
``mcap doctor --strict-message-order``) expect. A recorder takes messages from one
subscription queue after another, so they reach :meth:`BagWriter.write` slightly out of
log-time order; the writer holds them back and writes them sorted. A message is kept back
until it is ``reorder_window`` older than the newest one received, so one that arrives later
through another queue with an earlier log time still goes in before it. A caller that knows
up to when it has handed over everything (a recorder that has just emptied every queue) says
so with ``complete_until``; then nothing later than that, less the window, is written before
the caller says more, however late its queues were taken.
"""

from __future__ import annotations

import bisect
import math
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TypeVar

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

from llrr_sim.bag import metadata, msgdefs
from llrr_sim.bag.errors import BagError
from llrr_sim.bag.metadata import BagInfo, FileInfo, TopicInfo
from llrr_sim.bag.qos import QosDict, dump_profiles

_T = TypeVar('_T')

COMPRESSIONS = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
                'lz4': CompressionType.LZ4}
LIBRARY = 'llrr_sim bag writer'
DEFAULT_CHUNK_SIZE = 1024 * 1024
_RECORD_OVERHEAD = 31  # bytes of an MCAP message record besides its data
#: ``reorder_window`` for live recording, ns: a message waited up to 4 ms in one subscription
#: queue while the recorder drained the others (1 kHz plant, 7 topics); behind the
#: recorder's ``complete_until`` it covers the middleware's time between stamping a message
#: and queueing it. Small beside the ``flush_interval`` it adds to what a SIGKILL can lose.
LIVE_REORDER_WINDOW = 50 * 10**6


#: One message held back by :class:`BagWriter`: log time, topic index, data, publish time,
#: sequence.
_Pending = tuple[int, int, bytes, int, int]


def _log_time(message: _Pending) -> int:
    return message[0]


@dataclass
class _Topic:
    info: TopicInfo
    definition: str


def rosbag2_metadata_record(info: BagInfo) -> dict[str, str]:
    """Return the content of the ``rosbag2`` MCAP metadata record for ``info``."""
    return {'serialized_metadata': metadata.dump(info), 'ROS_DISTRO': info.ros_distro}


class McapFile:
    """One open MCAP file of a bag, with its schemas and channels registered lazily."""

    def __init__(self, path: Path, compression: str, chunk_size: int) -> None:
        self.path = path
        try:
            self.stream: IO[bytes] = open(path, 'xb')  # noqa: SIM115 (closed in finish)
        except OSError as exc:
            raise BagError(f'cannot create {path}: {exc.strerror or exc}') from None
        self.writer = Writer(self.stream, chunk_size=chunk_size,
                             compression=COMPRESSIONS[compression])
        self.writer.start(profile=Profile.ROS2, library=LIBRARY)
        self.info = FileInfo(path=path.name)
        self.written_bytes = 0
        self.open_chunk_bytes = 0  # uncompressed bytes of messages added since last chunk
        self._schemas: dict[str, int] = {}
        self.channels: dict[int, int] = {}
        self._syncing: threading.Thread | None = None

    def add_channel(self, index: int, topic: _Topic) -> int:
        """Register ``topic`` (and its type's schema once) and return the channel id."""
        type_name = topic.info.type
        if type_name not in self._schemas:
            self._schemas[type_name] = self.writer.register_schema(
                name=type_name, encoding=SchemaEncoding.ROS2,
                data=topic.definition.encode('utf-8'))
        channel = self.writer.register_channel(
            topic=topic.info.name, message_encoding=MessageEncoding.CDR,
            schema_id=self._schemas[type_name],
            metadata={'offered_qos_profiles': dump_profiles(topic.info.offered_qos_profiles),
                      'topic_type_hash': topic.info.type_description_hash})
        self.channels[index] = channel
        return channel

    def flush(self) -> None:
        """Write the open chunk to the OS now and fsync it in the background.

        After this a killed process loses nothing written before (the kernel holds it); the
        fsync for power loss runs in a thread so the caller does not stall (it releases the
        GIL), one at a time.
        """
        self.writer.flush()  # type: ignore[no-untyped-call]
        if self._syncing is None or not self._syncing.is_alive():
            self._syncing = threading.Thread(target=os.fsync, args=(self.stream.fileno(),),
                                             daemon=True)
            self._syncing.start()

    def finish(self, record: dict[str, str]) -> None:
        """Add the rosbag2 metadata record, write the summary and close the file."""
        if self._syncing is not None:
            self._syncing.join()
        self.writer.add_metadata('rosbag2', record)
        self.writer.finish()  # type: ignore[no-untyped-call]
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()


class BagWriter:
    """Writes pre-serialized CDR messages into a new rosbag2 MCAP bag directory.

    :param bag_dir: the directory to create; it must not exist yet.
    :param compression: MCAP chunk compression, ``none``, ``zstd`` or ``lz4``.
    :param chunk_size: bytes of messages per MCAP chunk.
    :param max_file_size: start a new file when the file plus its open chunk (counted
        uncompressed) reaches this many bytes (0: never).
    :param max_file_duration: start a new file when a message is this many nanoseconds after
        the file's first one (0: never).
    :param custom_data: free key-value pairs for ``metadata.yaml``.
    :param reorder_window: nanoseconds a message is held back for later arrivals with an
        earlier log time (0: each batch is sorted, :meth:`flush` writes everything). A message
        arriving more than this late is still written, out of order, and counted in
        :attr:`late_messages`.
    :param complete_until: returns a log time (ns) before which every message has been given
        to :meth:`write` (``None``: always all of them); messages are written only up to the
        earlier of it and the newest log time, less ``reorder_window``.
    :raises BagError: if the directory exists or cannot be created.
    """

    def __init__(self, bag_dir: Path | str, *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE, max_file_size: int = 0,
                 max_file_duration: int = 0, custom_data: dict[str, str] | None = None,
                 reorder_window: int = 0,
                 complete_until: Callable[[], int] | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f'compression {compression!r} is not one of {sorted(COMPRESSIONS)}')
        if chunk_size <= 0 or max_file_size < 0 or max_file_duration < 0 or reorder_window < 0:
            raise BagError('chunk_size must be positive, split limits and reorder_window zero '
                           'or positive')
        self.bag_dir = Path(bag_dir)
        try:
            self.bag_dir.mkdir(parents=True)
        except FileExistsError:
            raise BagError(f'bag directory {self.bag_dir} already exists') from None
        except OSError as exc:
            raise BagError(f'cannot create bag directory {self.bag_dir}: '
                           f'{exc.strerror or exc}') from None
        self._compression = compression
        self._chunk_size = chunk_size
        self._max_file_size = max_file_size
        self._max_file_duration = max_file_duration
        self._topics: list[_Topic] = []
        self._files: list[FileInfo] = []
        self._custom_data = dict(custom_data or {})
        self._reorder_window = reorder_window
        self._complete_until = complete_until
        self._pending: list[_Pending] = []
        self._pending_bytes = 0
        self._newest = 0  # the largest log time received
        self._last_written = 0  # the largest log time written to a file
        #: Messages that arrived after a later one had been written (written out of order).
        self.late_messages = 0
        self._file: McapFile | None = self._open_file()

    @property
    def message_count(self) -> int:
        """Messages received so far (all of them are in the bag once it is closed)."""
        return sum(t.info.message_count for t in self._topics) + len(self._pending)

    @property
    def topics(self) -> list[TopicInfo]:
        """The topics added so far, with their message counts."""
        return [t.info for t in self._topics]

    def info(self) -> BagInfo:
        """Return the bag's metadata as of now."""
        files = self._files + ([self._file.info] if self._file else [])
        return BagInfo(files=list(files), topics=list(self.topics),
                       custom_data=self._custom_data)

    def _open_file(self) -> McapFile:
        path = self.bag_dir / f'{self.bag_dir.name}_{len(self._files)}.mcap'
        file = McapFile(path, self._compression, self._chunk_size)
        for index, topic in enumerate(self._topics):
            file.add_channel(index, topic)
        return file

    def _current(self) -> McapFile:
        if self._file is None:
            raise BagError(f'bag {self.bag_dir} is closed')
        return self._file

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[QosDict], *,
                  definition: str | None = None, type_hash: str | None = None) -> int:
        """Add a topic and return its index for :meth:`write`.

        :param definition: the ``ros2msg`` text; default: built from the installed ``.msg``.
        :param type_hash: the ``RIHS01_`` hash; default: the installed one.
        :raises UnknownMessageTypeError: if a default is needed and the type is not installed.
        """
        type_name = msgdefs.full_type_name(type_name)
        if any(t.info.name == name for t in self._topics):
            raise BagError(f'topic {name!r} is already in bag {self.bag_dir}')
        topic = _Topic(
            info=TopicInfo(name=name, type=type_name, offered_qos_profiles=offered_qos_profiles,
                           type_description_hash=(type_hash if type_hash is not None
                                                  else msgdefs.type_hash(type_name))),
            definition=(definition if definition is not None
                        else msgdefs.message_definition(type_name)))
        self._topics.append(topic)
        index = len(self._topics) - 1
        self._guard(lambda: self._current().add_channel(index, topic))
        return index

    def write(self, topic: int, data: bytes, log_time: int, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Add one serialized message of topic index ``topic`` at ``log_time`` (ns).

        It reaches the file in log-time order, once it is ``reorder_window`` older than the
        newest message and the held messages fill two chunks, or on :meth:`flush`.

        :raises BagError: if the disk is full or the file cannot be written.
        """
        self._current()
        if not 0 <= topic < len(self._topics):
            raise BagError(f'no topic with index {topic} in bag {self.bag_dir}')
        log_time = int(log_time)  # a numpy integer would reach metadata.yaml as an object
        self._pending.append((
            log_time, topic, data, log_time if publish_time is None else int(publish_time),
            int(sequence) & 0xFFFFFFFF))
        self._newest = max(self._newest, log_time)
        self._pending_bytes += len(data) + _RECORD_OVERHEAD
        if self._pending_bytes >= 2 * self._chunk_size:
            self._write_until(self._watermark())

    def _watermark(self) -> float:
        """Return the log time up to which the held messages are complete: writable."""
        complete = math.inf if self._complete_until is None else self._complete_until()
        return min(self._newest, complete) - self._reorder_window

    def _write_until(self, watermark: float) -> None:
        """Write the held messages with log times up to ``watermark``, oldest first."""
        pending = self._pending
        # A stable sort keeps equal log times in arrival order; on nearly sorted data (what a
        # recorder delivers) Timsort costs about one pass.
        pending.sort(key=_log_time)
        ready = bisect.bisect_right(pending, watermark, key=_log_time)
        for log_time, topic, data, publish_time, sequence in pending[:ready]:
            self._pending_bytes -= len(data) + _RECORD_OVERHEAD
            self._write_now(topic, data, log_time, publish_time, sequence)
        del pending[:ready]

    def _write_now(self, topic: int, data: bytes, log_time: int, publish_time: int,
                   sequence: int) -> None:
        file = self._current()
        if file.info.message_count and self._should_split(file, log_time):
            file = self.split()
        try:
            file.writer.add_message(file.channels[topic], log_time, data, publish_time,
                                    sequence)
        except OSError as exc:
            raise BagError(f'cannot write {file.path}: {exc.strerror or exc}') from None
        file.open_chunk_bytes += len(data) + _RECORD_OVERHEAD
        if log_time < self._last_written:
            self.late_messages += 1
        self._last_written = max(self._last_written, log_time)
        info = file.info
        if info.message_count == 0 or log_time < info.starting_time:
            end = info.starting_time + info.duration if info.message_count else log_time
            info.starting_time = log_time
            info.duration = end - log_time
        else:
            info.duration = max(info.duration, log_time - info.starting_time)
        info.message_count += 1
        self._topics[topic].info.message_count += 1

    def _should_split(self, file: McapFile, log_time: int) -> bool:
        if self._max_file_duration and (
                log_time - file.info.starting_time >= self._max_file_duration):
            return True
        if self._max_file_size:
            written = file.stream.tell()
            if written != file.written_bytes:  # a chunk went out: the open one starts empty
                file.written_bytes = written
                file.open_chunk_bytes = 0
            return written + file.open_chunk_bytes >= self._max_file_size
        return False

    def _guard(self, action: Callable[[], _T]) -> _T:
        try:
            return action()
        except OSError as exc:
            path = self._file.path if self._file else self.bag_dir
            raise BagError(f'cannot write {path}: {exc.strerror or exc}') from None

    def flush(self) -> None:
        """Write what was received so far to disk (ends the open chunk).

        Messages within ``reorder_window`` of the newest one (or of ``complete_until``) stay
        held for the next flush.

        :raises BagError: if the disk is full or the file cannot be written.
        """
        self._write_until(self._watermark())
        self._guard(self._current().flush)

    def split(self) -> McapFile:
        """Finish the current file and continue in a new one; return the new file."""
        file = self._current()
        self._guard(lambda: file.finish(rosbag2_metadata_record(self.info())))
        self._files.append(file.info)
        self._file = None
        self._file = self._guard(self._open_file)
        return self._file

    def close(self) -> BagInfo:
        """Write the held messages, finish the last file and ``metadata.yaml``; return the info."""
        self._write_until(float('inf'))
        file = self._current()
        info = self.info()
        self._guard(lambda: file.finish(rosbag2_metadata_record(info)))
        self._files.append(file.info)
        self._file = None
        metadata.write_metadata(self.bag_dir, info)
        return info

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self.close()
