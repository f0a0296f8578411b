"""The bag format: what BagWriter writes is a Jazzy rosbag2 MCAP bag, checked by rosbags."""

from __future__ import annotations

import os
import re
import signal
import subprocess
from pathlib import Path

import pytest
import yaml
from bag_helpers import (
    FLOAT64,
    JOINT_STATE,
    RELIABLE,
    START,
    TYPESTORE,
    deserialize,
    float64_cdr,
    joint_state_cdr,
    log_times_in_file_order,
    read_with_rosbags,
    write_states_bag,
)
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from llrr_sim.bag import msgdefs
from llrr_sim.bag.errors import BagError, BagFormatError, UnknownMessageTypeError
from llrr_sim.bag.metadata import read_metadata
from llrr_sim.bag.qos import dump_profiles, normalize_profiles
from llrr_sim.bag.reader import BagReader
from llrr_sim.bag.recover import recover
from llrr_sim.bag.writer import BagWriter

SHARE = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0]) / 'share'


def test_definition_is_built_like_rosbag2_and_parses_to_the_installed_type():
    text = msgdefs.message_definition(JOINT_STATE)
    root = (SHARE / 'sensor_msgs/msg/JointState.msg').read_text()
    assert text.startswith(root)
    separator = '\n' + '=' * 80 + '\nMSG: '
    assert re.findall(r'^MSG: (\S+)$', text, re.M) == ['std_msgs/Header',
                                                       'builtin_interfaces/Time']
    assert text.count(separator) == 2
    assert text.split(separator)[2] == 'builtin_interfaces/Time\n' + (
        SHARE / 'builtin_interfaces/msg/Time.msg').read_text()
    # An independent parser rebuilds the type from our text; its REP-2011 hash is the one
    # installed, so the text defines exactly the installed type.
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, JOINT_STATE))
    assert store.hash_rihs01(JOINT_STATE) == msgdefs.type_hash(JOINT_STATE)
    assert msgdefs.type_hash(JOINT_STATE) == get_typestore(Stores.ROS2_JAZZY).hash_rihs01(
        JOINT_STATE)


def chunk_indexes(path: Path) -> list:
    """Return the chunk indexes of the summary of MCAP file ``path``."""
    with open(path, 'rb') as stream:
        return make_reader(stream).get_summary().chunk_indexes


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_rosbags_reads_every_message_with_type_definition_and_same_bytes(tmp_path, compression):
    bag = tmp_path / 'run'
    written = write_states_bag(bag, compression=compression, chunk_size=4096)
    connections, messages = read_with_rosbags(bag)
    assert sorted(messages) == sorted(written)
    by_topic = {c.topic: c for c in connections}
    assert by_topic['/joint_states'].msgtype == JOINT_STATE
    assert by_topic['/hip/voltage'].msgtype == FLOAT64
    assert by_topic['/joint_states'].msgdef.data == msgdefs.message_definition(JOINT_STATE)
    assert by_topic['/joint_states'].digest == msgdefs.type_hash(JOINT_STATE)
    assert len(by_topic['/hip/voltage'].ext.offered_qos_profiles) == 2
    assert deserialize(messages[-1][2] if messages[-1][0] == '/joint_states'
                       else messages[-2][2], JOINT_STATE).position[0] == 0.299
    chunks = chunk_indexes(bag / 'run_0.mcap')
    assert len(chunks) >= 5  # 300 JointStates of 107 B: about 8 chunks of 4 KiB
    assert {c.compression for c in chunks} == {'' if compression == 'none' else compression}
    for chunk in chunks:
        if compression == 'none':
            assert chunk.compressed_size == chunk.uncompressed_size
        else:  # repetitive messages: lz4 keeps about half, zstd less
            assert chunk.compressed_size < 0.75 * chunk.uncompressed_size


def test_chunk_size_bounds_each_chunk_and_max_file_size_each_file(tmp_path):
    chunk_size, max_file_size = 4096, 40_000
    write_states_bag(tmp_path / 'sized', count=2000, chunk_size=chunk_size,
              max_file_size=max_file_size)
    files = sorted((tmp_path / 'sized').glob('*.mcap'), key=lambda p: int(p.stem.split('_')[1]))
    assert len(files) >= 5
    record = 31 + len(joint_state_cdr(0))  # one message record, the largest here
    for path in files:
        chunks = chunk_indexes(path)
        # A chunk is closed by the first message that takes it past chunk_size.
        assert all(chunk_size <= c.uncompressed_size < chunk_size + record
                   for c in chunks[:-1])
        assert chunks[-1].uncompressed_size < chunk_size + record
        # What the writer counts: the file so far (header, schemas, channels, finished chunks
        # and their indexes) plus the messages of the open chunk; not the framing and index
        # of the last chunk, nor the rosbag2 metadata record, both added on finishing.
        counted = chunks[0].chunk_start_offset + sum(
            c.chunk_length + c.message_index_length for c in chunks[:-1]
        ) + chunks[-1].uncompressed_size
        if path != files[-1]:
            # Split by the first message that takes the count to max_file_size.
            assert max_file_size <= counted < max_file_size + record, path.name
        else:
            assert counted < max_file_size + record


def test_messages_received_out_of_order_are_written_in_log_time_order(tmp_path):
    """The recorder drains one subscription queue after another: writes interleave in time."""
    window = 5 * 10**6
    arrivals = []  # topic 0 every ms; topic 1 every ms but taken in bursts of 4, 3 ms late
    for i in range(400):
        arrivals.append((0, START + i * 10**6))
        if i % 4 == 3:
            arrivals += [(1, START + (i - 3 + j) * 10**6 + 500) for j in range(4)]
    with BagWriter(tmp_path / 'ordered', chunk_size=2048, reorder_window=window) as writer:
        topics = [writer.add_topic(name, FLOAT64, [RELIABLE]) for name in ('/a', '/b')]
        for n, (topic, log_time) in enumerate(arrivals):
            writer.write(topics[topic], float64_cdr(float(n)), log_time)
            if n % 97 == 0:
                writer.flush()
        writer.write(topics[0], float64_cdr(-1.0), START)  # later than the window allows
    assert writer.late_messages == 1
    order = log_times_in_file_order(tmp_path / 'ordered' / 'ordered_0.mcap')
    assert len(order) == len(arrivals) + 1
    late = order.index(START, 1)  # the late one, written out of order; the rest in order
    assert order[:late] + order[late + 1:] == sorted(order[:late] + order[late + 1:])
    assert sorted(order) != order
    # Without a window, each batch (flush or full chunk) is sorted, not across batches.
    written = write_states_bag(tmp_path / 'plain', count=100)
    assert log_times_in_file_order(tmp_path / 'plain' / 'plain_0.mcap') == sorted(
        t for _, t, _ in written)


def test_a_queue_taken_late_still_goes_in_before_what_came_after_it(tmp_path):
    """A recorder at load: one queue is taken 300 ms after another, with flushes between.

    It tells the writer up to when it had emptied every queue (``complete_until``); with
    the window alone (50 ms) the late queue's messages would be written out of order."""
    window, ms = 50 * 10**6, 10**6
    complete = [START]
    results = {}
    for name, until in (('told', lambda: complete[0]), ('window', None)):
        with BagWriter(tmp_path / name, reorder_window=window, complete_until=until) as writer:
            first, late = (writer.add_topic(t, FLOAT64, [RELIABLE]) for t in ('/first', '/late'))
            for i in range(400):  # /first taken as it comes, flushed every 100 ms
                writer.write(first, float64_cdr(i), START + i * ms)
                if i % 100 == 99:
                    writer.flush()
            for i in range(300):  # /late's queue, received during the first 300 ms
                writer.write(late, float64_cdr(i), START + i * ms + ms // 2)
            complete[0] = START + 400 * ms  # every queue emptied now
            writer.flush()
        results[name] = writer.late_messages
        order = log_times_in_file_order(tmp_path / name / f'{name}_0.mcap')
        assert len(order) == 700
        if name == 'told':
            assert order == sorted(order)
    assert results == {'told': 0, 'window': 300}


def test_a_flush_keeps_back_only_the_reorder_window(tmp_path):
    window = 50 * 10**6
    pid = os.fork()
    if pid == 0:  # the child writes 1 s at 1 kHz, flushes, and dies
        writer = BagWriter(tmp_path / 'held', reorder_window=window)
        topic = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        for i in range(1000):
            writer.write(topic, joint_state_cdr(i), START + i * 10**6)
        writer.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    os.waitpid(pid, 0)
    assert recover(tmp_path / 'held').messages_recovered == 1000 - 50


def test_metadata_yaml_agrees_with_the_mcap_summaries(tmp_path):
    bag = tmp_path / 'split'
    written = write_states_bag(bag, count=2000, max_file_size=40_000)
    info = read_metadata(bag)
    data = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert data['version'] == 9 and data['storage_identifier'] == 'mcap'
    assert data['ros_distro'] == 'jazzy'
    assert data['relative_file_paths'] == [f'split_{i}.mcap' for i in range(len(info.files))]
    assert len(info.files) >= 3
    assert data['message_count'] == len(written)
    assert data['starting_time']['nanoseconds_since_epoch'] == START
    assert data['duration']['nanoseconds'] == max(t for _, t, _ in written) - START
    topic = data['topics_with_message_count'][0]['topic_metadata']
    assert topic['offered_qos_profiles'] == [RELIABLE]
    assert topic['type_description_hash'].startswith('RIHS01_')
    counts = {'/joint_states': 0, '/hip/voltage': 0}
    for entry in data['files']:
        with open(bag / entry['path'], 'rb') as stream:
            reader = make_reader(stream)
            assert reader.get_header().profile == 'ros2'
            summary = reader.get_summary()
            stats = summary.statistics
            assert stats.message_count == entry['message_count']
            assert stats.message_start_time == entry['starting_time']['nanoseconds_since_epoch']
            assert stats.message_end_time - stats.message_start_time == (
                entry['duration']['nanoseconds'])
            assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
            for channel_id, channel in summary.channels.items():
                assert channel.message_encoding == 'cdr'
                assert normalize_profiles(channel.metadata['offered_qos_profiles']) == (
                    info.topics[0].offered_qos_profiles if channel.topic == '/joint_states'
                    else [RELIABLE, RELIABLE])
                assert channel.metadata['topic_type_hash'] == msgdefs.type_hash(
                    summary.schemas[channel.schema_id].name)
                counts[channel.topic] += stats.channel_message_counts.get(channel_id, 0)
            records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
            assert len(records) == 1
            serialized = yaml.safe_load(records[0].metadata['serialized_metadata'])
            assert serialized['version'] == 9
            assert entry['path'] in serialized['relative_file_paths']
    assert counts == {t['topic_metadata']['name']: t['message_count']
                      for t in data['topics_with_message_count']}


def test_split_by_duration_starts_a_file_per_interval(tmp_path):
    write_states_bag(tmp_path / 'd', count=1000, max_file_duration=250 * 10**6)
    files = read_metadata(tmp_path / 'd').files
    assert [f.message_count for f in files] == [275, 275, 275, 275]
    assert all(f.duration < 250 * 10**6 for f in files)


def test_our_reader_returns_messages_in_log_time_order_across_files(tmp_path):
    written = write_states_bag(tmp_path / 'b', count=1000, max_file_size=20_000)
    with BagReader(tmp_path / 'b') as reader:
        got = [(m.topic, m.log_time, m.data) for m in reader.messages()]
        assert [m.publish_time for m in reader.messages(['/joint_states'])][:2] == [
            START - 1000, START + 10**6 - 1000]
    assert got == sorted(written, key=lambda m: m[1])


def test_reader_plays_a_bag_written_by_rosbags(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.metadata import parse_qos

    bag = tmp_path / 'foreign'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', JOINT_STATE,
                                           typestore=get_typestore(Stores.ROS2_JAZZY),
                                           offered_qos_profiles=parse_qos([RELIABLE]))
        for i in range(50):
            writer.write(connection, START + i, joint_state_cdr(i))
    with BagReader(bag) as reader:
        assert reader.topics['/joint_states'].offered_qos_profiles == [RELIABLE]
        assert [m.data for m in reader.messages()] == [joint_state_cdr(i) for i in range(50)]


def test_qos_of_version_8_bags_reads_as_version_9():
    v8 = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
          '    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 0\n    nsec: 0\n'
          '  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
          '  avoid_ros_namespace_conventions: false')
    (profile,) = normalize_profiles(v8)
    assert profile['history'] == 'unknown' and profile['reliability'] == 'reliable'
    assert profile['durability'] == 'volatile' and profile['liveliness'] == 'automatic'
    assert profile['deadline'] == RELIABLE['deadline']  # Foxy's Fast DDS "infinite"
    assert normalize_profiles(dump_profiles([RELIABLE])) == [RELIABLE]
    with pytest.raises(BagFormatError, match='offered_qos_profiles'):
        normalize_profiles([{'history': 'keep_last'}])


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_recover_saves_everything_up_to_the_last_flush(tmp_path, compression):
    bag = tmp_path / 'killed'
    pid = os.fork()
    if pid == 0:  # the child writes, flushes after 700 messages, and dies mid-chunk
        writer = BagWriter(bag, compression=compression)
        topic = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        for i in range(1000):
            writer.write(topic, joint_state_cdr(i), START + i)
            if i == 699:
                writer.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    os.waitpid(pid, 0)
    with pytest.raises(BagError, match='llrr bag recover'):
        BagReader(bag)
    report = recover(bag)
    assert report.rewritten == ['killed_0.mcap'] and report.messages_recovered == 700
    _, messages = read_with_rosbags(bag)
    assert [data for _, _, data in messages] == [joint_state_cdr(i) for i in range(700)]
    # The recovered file keeps the bag's chunk compression.
    chunks = chunk_indexes(bag / 'killed_0.mcap')
    assert chunks and {c.compression for c in chunks} == {
        '' if compression == 'none' else compression}
    assert recover(bag).rewritten == []  # a valid bag is left alone


def test_recover_of_one_killed_file_rebuilds_the_metadata_of_its_bag(tmp_path):
    bag = tmp_path / 'killed'
    pid = os.fork()
    if pid == 0:  # two files finished, the third cut at its last flush
        writer = BagWriter(bag, max_file_duration=100)
        topic = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        for i in range(250):
            writer.write(topic, joint_state_cdr(i), START + i)
            if i == 239:
                writer.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    os.waitpid(pid, 0)
    report = recover(bag / 'killed_2.mcap')
    assert report.rewritten == ['killed_2.mcap'] and report.messages_recovered == 40
    assert [f.message_count for f in read_metadata(bag).files] == [100, 100, 40]
    with BagReader(bag) as reader:
        assert [m.data for m in reader.messages()] == [joint_state_cdr(i) for i in range(240)]


def test_one_mcap_file_of_a_split_bag_reads_on_its_own(tmp_path):
    written = write_states_bag(tmp_path / 'split', count=1000, max_file_size=20_000)
    files = read_metadata(tmp_path / 'split').files
    second = tmp_path / 'split' / files[1].path
    (tmp_path / 'split' / 'metadata.yaml').unlink()  # a file alone needs no metadata.yaml
    with BagReader(second) as reader:
        got = [(m.topic, m.log_time, m.data) for m in reader.messages()]
        assert reader.info.message_count == files[1].message_count == len(got)
        assert reader.info.files[0].starting_time == files[1].starting_time
        assert reader.topics['/joint_states'].offered_qos_profiles == [RELIABLE]
        assert reader.topics['/hip/voltage'].type == FLOAT64 and reader.info.ros_distro == 'jazzy'
    first = files[0].message_count
    assert got == sorted(written, key=lambda m: m[1])[first:first + len(got)]
    with pytest.raises(BagError, match='bag file .* does not exist'):
        BagReader(tmp_path / 'split' / 'nope.mcap')


def test_bad_input_raises_clear_errors(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        BagReader(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='no metadata.yaml'):
        BagReader(tmp_path / 'empty')
    write_states_bag(tmp_path / 'cut')
    mcap_file = tmp_path / 'cut' / 'cut_0.mcap'
    mcap_file.write_bytes(mcap_file.read_bytes()[:-300])
    with pytest.raises(BagFormatError, match='not a complete MCAP file'):
        BagReader(tmp_path / 'cut')
    with pytest.raises(UnknownMessageTypeError, match='nope_msgs'):
        BagWriter(tmp_path / 'unknown').add_topic('/x', 'nope_msgs/msg/Nope', [])
    with pytest.raises(UnknownMessageTypeError, match='package/msg/Type'):
        msgdefs.message_definition('not a type')
    (tmp_path / 'file').write_text('')
    with pytest.raises(BagError, match='cannot create bag directory'):
        BagWriter(tmp_path / 'file' / 'bag')
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'cut')
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'c', compression='gzip')


def test_a_full_disk_is_a_clear_error(tmp_path):
    disk = tmp_path / 'disk'
    disk.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=64k', 'tmpfs', str(disk)],
                             capture_output=True)
    if mounted.returncode:
        pytest.skip('needs root to mount a small tmpfs')
    try:
        writer = BagWriter(disk / 'bag', chunk_size=4096)
        topic = writer.add_topic('/joint_states', JOINT_STATE, [RELIABLE])
        with pytest.raises(BagError, match='No space left on device'):
            for i in range(10_000):
                writer.write(topic, joint_state_cdr(i), START + i)
    finally:
        subprocess.run(['umount', '-l', str(disk)], check=True)


def test_reads_version_8_metadata_as_iron_and_jazzy_rosbag2_wrote_it(tmp_path):
    bag = tmp_path / 'v8'
    written = write_states_bag(bag, count=20)
    data = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = data['rosbag2_bagfile_information']
    info['version'] = 8
    for topic in info['topics_with_message_count']:  # v8: a string with integer policies
        topic['topic_metadata']['offered_qos_profiles'] = (
            '- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
            '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
            '    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n'
            '    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false')
    info['custom_data'] = None
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(data))
    with BagReader(bag) as reader:
        (profile,) = reader.topics['/joint_states'].offered_qos_profiles
        assert profile == {**RELIABLE, 'history': 'unknown', 'depth': 0}
        assert sorted((m.topic, m.log_time, m.data) for m in reader.messages()) == sorted(
            written)


def test_foxglove_decoder_reads_every_message_from_our_schema_text(tmp_path):
    """Foxglove's own ros2msg parser (mcap_ros2) decodes nested types from our definitions."""
    from mcap_ros2.decoder import DecoderFactory

    types = TYPESTORE.types
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=1, name='watchdog', message='late', hardware_id='',
        values=[types['diagnostic_msgs/msg/KeyValue'](key='hip', value='0 V')])
    diagnostics = bytes(TYPESTORE.serialize_cdr(types['diagnostic_msgs/msg/DiagnosticArray'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=3, nanosec=4), frame_id='base'),
        status=[status]), 'diagnostic_msgs/msg/DiagnosticArray'))
    bag = tmp_path / 'fox'
    with BagWriter(bag, compression='zstd') as writer:
        topic = writer.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', [])
        writer.write(topic, diagnostics, START)
    written = write_states_bag(tmp_path / 'more', count=30)
    decoded = []
    for path in (bag / 'fox_0.mcap', tmp_path / 'more' / 'more_0.mcap'):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            decoded += [(c.topic, m) for _, c, _, m in reader.iter_decoded_messages()]
    (_, first), *rest = decoded
    assert first.header.frame_id == 'base' and first.status[0].values[0].value == '0 V'
    assert [m.header.stamp.nanosec for t, m in rest if t == '/joint_states'] == [
        i % 1000 * 10**6 for i in range(30)]
    assert [m.data for t, m in rest if t == '/hip/voltage'] == [0.0, 1.0, 2.0]
    assert len(rest) == len(written)
