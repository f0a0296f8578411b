"""`llrr-simulate --output`: the suffix chooses CSV, .npz or Parquet, all the same floats."""

import csv
import json

import numpy as np
import pytest
from test_simulate_cli import CONFIG, run

from llrr_sim.simulate import output
from llrr_sim.simulate.output import CSV_COLUMNS

# The hanging leg into its stops and back: currents, speeds and holds, every joint moving.
ARGS = ['--params', str(CONFIG / 'llrr.yaml'), '--voltage', 'hip=8', 'knee=-6', 'ankle=3',
        '--duration', '0.2', '--rate', '500']


def read_csv_exact(path):
    with open(path, newline='') as stream:
        rows = list(csv.reader(stream))
    return rows[0], rows[1:]


def bits(values):
    # Compare the stored bits, so -0.0 against 0.0 or a rounding in the last place shows.
    return np.asarray(values, dtype=np.float64).view(np.int64)


def write(tmp_path, capsys, suffix, *extra):
    path = tmp_path / f'run{suffix}'
    code, stdout, stderr = run(capsys, *ARGS, *extra, '--output', path)
    assert (code, stdout, stderr) == (0, '', '')
    return path


def test_the_npz_holds_bit_for_bit_the_numbers_of_the_csv_and_what_was_run(tmp_path, capsys):
    header, rows = read_csv_exact(write(tmp_path, capsys, '.csv'))
    path = write(tmp_path, capsys, '.npz')
    with np.load(path) as data:  # no allow_pickle: plain arrays and texts only
        assert list(data['columns']) == header == list(CSV_COLUMNS)
        assert len(rows) == 101
        for k, name in enumerate(header):
            column = data[name]
            assert column.dtype == np.float64 and column.shape == (101,)
            np.testing.assert_array_equal(bits(column), bits([float(r[k]) for r in rows]))
            # and the CSV's text is that float's shortest round-trip form
            assert [repr(v) for v in column.tolist()] == [r[k] for r in rows]
        assert (data['integration_step'], data['rate'], data['duration']) == (0.001, 500, 0.2)
        assert str(data['input']) == 'hip 8 V, knee -6 V, ankle 3 V'
        assert str(data['command']).startswith('llrr-simulate --params ')
        assert str(data['command']).endswith(f'--output {path}')
        params = json.loads(str(data['params']))
        assert (params['hip.mass'], params['knee.gear_ratio']) == (3.2, 19.0)
        assert json.loads(str(data['units']))['knee_current'] == 'A'
    assert np.ptp([float(r[header.index('knee_position')]) for r in rows]) > 0.1


def test_the_parquet_holds_the_same_numbers_and_metadata(tmp_path, capsys):
    pq = pytest.importorskip('pyarrow.parquet')
    table = pq.read_table(write(tmp_path, capsys, '.parquet'))
    with np.load(write(tmp_path, capsys, '.npz')) as data:
        assert table.column_names == list(CSV_COLUMNS)
        for name in CSV_COLUMNS:
            np.testing.assert_array_equal(bits(table[name].to_numpy()), bits(data[name]))
        metadata = {key.decode(): json.loads(value)
                    for key, value in table.schema.metadata.items()}
        assert metadata['integration_step'] == 0.001 and metadata['rate'] == 500.0
        assert metadata['params'] == json.loads(str(data['params']))


def test_the_csv_is_written_in_blocks_that_join_seamlessly(tmp_path, capsys, monkeypatch):
    whole = write(tmp_path, capsys, '.csv').read_text()
    monkeypatch.setattr(output, 'CSV_BLOCK_ROWS', 7)  # 101 rows: 14 blocks and a part
    writes = []
    real_open = open

    def recording_open(*args, **kwargs):
        stream = real_open(*args, **kwargs)
        if str(args[0]).endswith('.csv'):
            real_write = stream.write
            stream.write = lambda text: writes.append(len(text)) or real_write(text)
        return stream

    monkeypatch.setattr('builtins.open', recording_open)
    assert write(tmp_path, capsys, '.csv').read_text() == whole
    line = max(len(row) for row in whole.splitlines()) + 1
    assert len(writes) == 1 + 15 and max(writes[1:]) <= 7 * line  # the header, then blocks


@pytest.mark.parametrize(('target', 'message'), [
    ('run.txt', "run.txt: unknown output format '.txt'; the suffix chooses it: .csv, .npz, "
                '.parquet'),
    ('run.npy', "unknown output format '.npy'"),
])
def test_an_unknown_suffix_is_refused_in_one_line_before_the_run(tmp_path, capsys, target,
                                                                  message):
    code, stdout, stderr = run(capsys, *ARGS, '--output', tmp_path / target)
    assert (code, stdout) == (2, '')
    assert stderr.count('\n') == 1 and stderr.startswith('llrr-simulate: error: ')
    assert message in stderr
    assert list(tmp_path.iterdir()) == []


def test_parquet_without_pyarrow_says_how_to_get_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(output.importlib.util, 'find_spec',
                        lambda name: None if name == 'pyarrow' else 'found')
    code, _, stderr = run(capsys, *ARGS, '--output', tmp_path / 'run.parquet')
    assert code == 2 and stderr.count('\n') == 1
    assert "needs pyarrow (pip install 'llrr_sim[trials]'); or use .npz" in stderr
    assert list(tmp_path.iterdir()) == []


def test_the_suffix_is_case_blind_and_none_means_csv(tmp_path, capsys):
    with np.load(write(tmp_path, capsys, '.NPZ')) as data:
        assert len(data['time']) == 101
    header, rows = read_csv_exact(write(tmp_path, capsys, ''))
    assert header == list(CSV_COLUMNS) and len(rows) == 101


def test_help_names_the_formats(capsys):
    code, stdout, _ = run(capsys, '--help')
    assert code == 0
    for text in ('.csv', '.npz', '.parquet', 'np.load', 'suffix'):
        assert text in stdout
