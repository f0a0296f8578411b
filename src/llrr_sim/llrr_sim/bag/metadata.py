"""``metadata.yaml`` of a rosbag2 bag directory (format version 9, as ROS 2 Jazzy writes it).

Keys and nesting follow rosbag2_storage's YAML encoding: durations as ``{nanoseconds}``, times
as ``{nanoseconds_since_epoch}``, per-topic ``offered_qos_profiles`` as a list of dicts and
``type_description_hash``. The same mapping, without the outer key, is the
``serialized_metadata`` of the ``rosbag2`` metadata record inside each MCAP file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from llrr_sim.bag.errors import BagError, BagFormatError
from llrr_sim.bag.qos import QosDict, normalize_profiles

METADATA_FILE = 'metadata.yaml'
VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_ID = 'mcap'


@dataclass
class TopicInfo:
    """One topic of a bag: what rosbag2 keeps as ``topic_metadata`` and its message count."""

    name: str
    type: str
    offered_qos_profiles: list[QosDict] = field(default_factory=list)
    type_description_hash: str = ''
    serialization_format: str = 'cdr'
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of a bag: path relative to the bag, log-time span, message count."""

    path: str
    starting_time: int = 0
    duration: int = 0
    message_count: int = 0


@dataclass
class BagInfo:
    """The whole of ``metadata.yaml``: files, topics, and the totals derived from them."""

    files: list[FileInfo]
    topics: list[TopicInfo]
    compression_format: str = ''
    compression_mode: str = ''
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO
    version: int = VERSION
    storage_identifier: str = STORAGE_ID

    @property
    def message_count(self) -> int:
        """Messages in all files."""
        return sum(f.message_count for f in self.files)

    @property
    def starting_time(self) -> int:
        """Earliest log time in nanoseconds since the epoch (0 for an empty bag)."""
        starts = [f.starting_time for f in self.files if f.message_count]
        return min(starts) if starts else 0

    @property
    def duration(self) -> int:
        """Nanoseconds from the first to the last log time."""
        ends = [f.starting_time + f.duration for f in self.files if f.message_count]
        return max(ends) - self.starting_time if ends else 0


def to_dict(info: BagInfo) -> dict[str, Any]:
    """Return the mapping under ``rosbag2_bagfile_information``, keys in rosbag2's order."""
    return {
        'version': info.version,
        'storage_identifier': info.storage_identifier,
        'duration': {'nanoseconds': info.duration},
        'starting_time': {'nanoseconds_since_epoch': info.starting_time},
        'message_count': info.message_count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name,
                'type': t.type,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': t.offered_qos_profiles,
                'type_description_hash': t.type_description_hash,
            },
            'message_count': t.message_count,
        } for t in info.topics],
        'compression_format': info.compression_format,
        'compression_mode': info.compression_mode,
        'relative_file_paths': [f.path for f in info.files],
        'files': [{
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f.starting_time},
            'duration': {'nanoseconds': f.duration},
            'message_count': f.message_count,
        } for f in info.files],
        'custom_data': dict(info.custom_data),
        'ros_distro': info.ros_distro,
    }


def dump(info: BagInfo) -> str:
    """Return the YAML text of :func:`to_dict` (the MCAP ``serialized_metadata``)."""
    text: str = yaml.safe_dump(to_dict(info), sort_keys=False, default_flow_style=False)
    return text


def write_metadata(bag_dir: Path, info: BagInfo) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, fsync, rename).

    :raises BagError: if it cannot be written (full disk, permissions).
    """
    path = Path(bag_dir) / METADATA_FILE
    text = yaml.safe_dump({'rosbag2_bagfile_information': to_dict(info)}, sort_keys=False,
                          default_flow_style=False)
    tmp = path.with_name(f'.{METADATA_FILE}.tmp')
    try:
        with open(tmp, 'w', encoding='utf-8') as out:
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise BagError(f'cannot write {path}: {exc.strerror or exc}') from None
    return path


def _require(mapping: Any, key: str, where: str) -> Any:
    if not isinstance(mapping, dict) or key not in mapping:
        raise BagFormatError(f'{where}: missing key {key!r}')
    return mapping[key]


def from_dict(data: Any, where: str) -> BagInfo:
    """Return the :class:`BagInfo` of a ``rosbag2_bagfile_information`` mapping (v4..9).

    :raises BagFormatError: naming ``where`` and the first missing or invalid key.
    """
    version = int(_require(data, 'version', where))
    if not 4 <= version <= VERSION:
        raise BagFormatError(f'{where}: metadata version {version} not supported (4..9)')
    paths = list(_require(data, 'relative_file_paths', where))
    by_path = {f['path']: f for f in data.get('files') or []}
    try:
        files = [FileInfo(
            path=p,
            starting_time=int(by_path[p]['starting_time']['nanoseconds_since_epoch']),
            duration=int(by_path[p]['duration']['nanoseconds']),
            message_count=int(by_path[p]['message_count']),
        ) if p in by_path else FileInfo(path=p) for p in paths]
        topics = [TopicInfo(
            name=str(t['topic_metadata']['name']),
            type=str(t['topic_metadata']['type']),
            serialization_format=str(t['topic_metadata']['serialization_format']),
            offered_qos_profiles=normalize_profiles(
                t['topic_metadata'].get('offered_qos_profiles')),
            type_description_hash=str(t['topic_metadata'].get('type_description_hash') or ''),
            message_count=int(t['message_count']),
        ) for t in _require(data, 'topics_with_message_count', where) or []]
    except (KeyError, TypeError, ValueError) as exc:
        raise BagFormatError(f'{where}: invalid topic or file entry ({exc})') from None
    if not by_path and paths:
        # Before version 5 there is no per-file information: give the totals to the first file.
        files[0] = FileInfo(path=paths[0],
                            starting_time=int(data['starting_time']['nanoseconds_since_epoch']),
                            duration=int(data['duration']['nanoseconds']),
                            message_count=int(data['message_count']))
    return BagInfo(
        files=files, topics=topics, version=version,
        storage_identifier=str(_require(data, 'storage_identifier', where)),
        compression_format=str(data.get('compression_format') or ''),
        compression_mode=str(data.get('compression_mode') or ''),
        custom_data={str(k): str(v) for k, v in (data.get('custom_data') or {}).items()},
        ros_distro=str(data.get('ros_distro') or ''))


def read_metadata(bag_dir: Path) -> BagInfo:
    """Read and validate ``bag_dir/metadata.yaml``.

    :raises BagError: if the bag directory or its metadata file does not exist.
    :raises BagFormatError: if the file is not valid rosbag2 metadata.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f'bag directory {bag_dir} does not exist')
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        raise BagError(f'{bag_dir} has no {METADATA_FILE}; if the recorder was killed, '
                       f'run: llrr bag recover {bag_dir}')
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagFormatError(f'{path}: not readable YAML ({exc})') from None
    return from_dict(_require(data, 'rosbag2_bagfile_information', str(path)), str(path))
