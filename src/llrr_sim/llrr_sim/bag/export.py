"""``llrr bag export``: one CSV file per topic, one row per message, one column per field.

Messages are deserialized with the installed Python message classes; nested fields become
dotted columns (``header.stamp.sec``), arrays one column per element (``position[0]``).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from llrr_sim.bag import msgdefs
from llrr_sim.bag.errors import BagError
from llrr_sim.bag.reader import BagMessage, BagReader


def flatten(msg: Any, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """Yield ``(column, value)`` for every primitive field of ROS message ``msg``."""
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        name = f'{prefix}{field}'
        if hasattr(value, 'get_fields_and_field_types'):
            yield from flatten(value, f'{name}.')
        elif isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
            yield name, value
        else:
            for i, item in enumerate(value):
                if hasattr(item, 'get_fields_and_field_types'):
                    yield from flatten(item, f'{name}[{i}].')
                else:
                    yield f'{name}[{i}]', item


def decoded(messages: Iterable[BagMessage]) -> Iterator[tuple[BagMessage, Any]]:
    """Yield each message with its deserialized ROS message.

    :raises UnknownMessageTypeError: if a type is not installed.
    """
    from rclpy.serialization import deserialize_message

    classes: dict[str, Any] = {}
    for message in messages:
        if message.type not in classes:
            classes[message.type] = msgdefs.message_class(message.type)
        yield message, deserialize_message(message.data, classes[message.type])


def csv_name(topic: str) -> str:
    """Return the CSV file name of ``topic`` (``/hip/voltage`` -> ``hip__voltage.csv``)."""
    return topic.strip('/').replace('/', '__') + '.csv'


def export_csv(bag_dir: Path | str, out_dir: Path | str,
               topics: list[str] | None = None) -> list[Path]:
    """Write ``<out_dir>/<topic>.csv`` for each topic and return the paths written.

    Columns: ``time`` (seconds since the bag's start), ``log_time_ns``, ``publish_time_ns``,
    then the message fields.

    :raises BagError: if the bag or the output directory is unusable, or a topic is unknown.
    """
    out_dir = Path(out_dir)
    rows: dict[str, list[dict[str, Any]]] = {}
    with BagReader(bag_dir) as reader:
        unknown = sorted(set(topics or ()) - set(reader.topics))
        if unknown:
            raise BagError(f'topics not in the bag: {", ".join(unknown)}')
        start = reader.info.starting_time
        for message, msg in decoded(reader.messages(topics)):
            row = {'time': (message.log_time - start) / 1e9, 'log_time_ns': message.log_time,
                   'publish_time_ns': message.publish_time}
            row.update(flatten(msg))
            rows.setdefault(message.topic, []).append(row)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for topic, topic_rows in rows.items():
            columns = list(dict.fromkeys(key for row in topic_rows for key in row))
            path = out_dir / csv_name(topic)
            with open(path, 'w', newline='', encoding='utf-8') as out:
                writer = csv.DictWriter(out, fieldnames=columns)
                writer.writeheader()
                writer.writerows(topic_rows)
            written.append(path)
    except OSError as exc:
        raise BagError(f'cannot write CSV into {out_dir}: {exc.strerror or exc}') from None
    return written
