"""``llrr animate``: the frame count of a GIF, and the leg drawn where the kinematics put it."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from llrr_sim.scene.animation import LegAnimation, Timing
from llrr_sim.scene.leg import leg_from_values
from llrr_sim.scene.run import Run

PATIENT = {'patient.enabled': True, 'patient.height': 1.75}
CONFIG = Path(__file__).resolve().parents[1] / 'config'
KNEE_CPM = [str(CONFIG / 'llrr.yaml'), str(CONFIG / 'cpm_knee.yaml')]


def foot_tip(lengths, q):
    """The planar DH chain written out (alpha = d = offset = 0): the foot tip o_3."""
    angles = np.cumsum(q)
    return np.array((sum(length * math.cos(a) for length, a in zip(lengths, angles,
                                                                     strict=True)),
                     sum(length * math.sin(a) for length, a in zip(lengths, angles,
                                                                     strict=True))))


def swinging_run(duration: float, samples: int) -> Run:
    leg = leg_from_values(PATIENT)
    time = np.linspace(0.0, duration, samples)
    position = np.column_stack((-1.6 + 0.6 * time / duration, -0.9 * time / duration,
                                1.5 + 0.2 * time / duration))
    return Run(leg, time, position, title='test swing')


def gif_frames(path):
    with Image.open(path) as image:
        frames = []
        for k in range(image.n_frames):
            image.seek(k)
            frames.append(np.array(image.convert('RGB')))
        return frames


@pytest.mark.parametrize(('duration', 'fps', 'speed', 'count'),
                         [(1.0, 10, 0.5, 21), (1.5, 4, 2.0, 4), (0.99, 10, 1.0, 10)])
def test_frame_count_follows_duration_fps_and_speed(duration, fps, speed, count):
    # One frame at the start, then one per speed / fps s of the run while it lasts.
    assert Timing(0.0, duration, fps, speed).count == count


def test_gif_has_the_frames_of_its_timing_and_the_foot_where_the_kinematics_put_it(tmp_path):
    run = swinging_run(1.0, 101)
    animation = LegAnimation(run, fps=5, speed=0.5)
    target = animation.save(tmp_path / 'leg.gif')
    frames = gif_frames(target)
    assert len(frames) == 11  # 1.0 s at half speed, 5 fps: 10 intervals
    leg = run.leg
    lengths = (leg.segments[0].length, leg.segments[1].length, leg.plant.ankle.length)
    height = frames[0].shape[0]
    for k in (0, 4, 10):
        t = animation.timing.time(k)
        q = run.position[run.index(t)]
        np.testing.assert_allclose(run.time[run.index(t)], t, atol=1e-9)  # a sample's time
        animation.draw(k)  # lays the axes out as in the saved frame
        x, y = animation.side.transData.transform(foot_tip(lengths, q))
        pixels = frames[k].astype(int)
        marker = ((pixels[..., 0] > 200) & (pixels[..., 1] < 70) & (pixels[..., 2] > 200))
        rows, columns = np.nonzero(marker)
        assert len(rows) > 10, f'no foot marker in frame {k}'
        assert abs(columns.mean() + 0.5 - x) <= 2.0
        assert abs(rows.mean() + 0.5 - (height - y)) <= 2.0


def llrr(*args, **env):
    return subprocess.run([sys.executable, '-m', 'llrr_sim.cli.main', *args],
                          capture_output=True, text=True, check=False,
                          env={**os.environ, 'MPLBACKEND': 'Agg', **env})


def exercise_csv(path, duration=0.5, rate=100):
    time = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    rows = ['time,' + ','.join(f'{j}_{q}' for j in ('hip', 'knee', 'ankle')
                               for q in ('reference', 'position', 'velocity', 'voltage',
                                         'current'))]
    for t in time:
        joint = [-1.5 + t, -0.5 * t, 1.6]
        rows.append(','.join([repr(float(t))] + [repr(float(v)) for q in joint
                                          for v in (q + 0.05, q, 0.0, 1.0, 0.5)]))
    path.write_text('\n'.join(rows) + '\n', encoding='utf-8')
    return path


def test_llrr_animate_writes_a_gif_of_an_exercise_csv(tmp_path):
    run = exercise_csv(tmp_path / 'run.csv')
    result = llrr('animate', str(run), '-o', str(tmp_path / 'leg.gif'), '--fps', '4',
                  '--set', 'patient.enabled=true')
    assert result.returncode == 0, result.stderr
    assert len(gif_frames(tmp_path / 'leg.gif')) == 3  # 0.5 s at 4 fps, 1x


def test_llrr_animate_refuses_in_one_line(tmp_path):
    run = exercise_csv(tmp_path / 'run.csv')
    result = llrr('animate', str(run), '-o', str(tmp_path / 'leg.png'))
    assert result.returncode == 2  # a wrong invocation (docs/interface.md, "Exit statuses")
    assert result.stderr.strip().splitlines() == [
        f'llrr animate: error: -o {tmp_path / "leg.png"}: the output must end in .gif or .mp4']
    # MP4 only with ffmpeg: none on this PATH.
    result = llrr('animate', str(run), '-o', str(tmp_path / 'leg.mp4'),
                  PATH=os.path.dirname(sys.executable))
    assert result.returncode == 2  # refused before any work, as a missing input is
    assert len(result.stderr.strip().splitlines()) == 1
    assert 'MP4 needs ffmpeg on the PATH' in result.stderr
    assert not (tmp_path / 'leg.mp4').exists()
    result = llrr('animate', str(tmp_path / 'missing.csv'), '-o', str(tmp_path / 'leg.gif'))
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1


def test_llrr_animate_reruns_a_trials_worst_run(tmp_path):
    import json
    from pathlib import Path

    config = Path(__file__).resolve().parents[1] / 'config'
    command = (f'llrr-exercise --params {config / "llrr.yaml"} {config / "cpm_knee.yaml"} '
               '--set exercise.repetitions=1 --set exercise.hold_time=0.2')
    report = tmp_path / 'report'
    report.mkdir()
    (report / 'report.json').write_text(json.dumps({'worst': [
        {'run': 7, 'outcome': 'pass', 'command': command}]}), encoding='utf-8')
    result = llrr('animate', str(report), '-o', str(tmp_path / 'worst.gif'), '--fps', '1',
                  '--speed', '4')
    assert result.returncode == 0, result.stderr
    seconds = float(result.stdout.split(':')[1].split()[0])  # 'worst.gif: 7.23 s of run ...'
    assert len(gif_frames(tmp_path / 'worst.gif')) == math.floor(seconds / 4 + 1e-9) + 1
    result = llrr('animate', str(report), '-o', str(tmp_path / 'worst.gif'), '--worst', '2')
    assert result.returncode == 2
    assert result.stderr.strip() == 'llrr animate: error: --worst 2: the report lists 1 worst runs'


def test_a_plant_bag_is_read_as_a_run_and_animated(tmp_path):
    from bag_helpers import FIRST_STAMP, PERIOD, STEP_AFTER, plant_run, write_plant_bag

    from llrr_sim.scene.run import read_run

    bag = write_plant_bag(tmp_path / 'bag')
    _, position, _, current, _ = plant_run()
    run = read_run(bag, leg_from_values({}))
    np.testing.assert_array_equal(run.position, position)
    np.testing.assert_array_equal(run.current, current)
    np.testing.assert_allclose(run.time, np.arange(len(position)) * PERIOD / 1e9, atol=1e-12)
    assert FIRST_STAMP > 0 and run.start == 0.0
    # The hip's 5 V command holds from the state it followed on.
    assert run.voltage[STEP_AFTER + 1, 0] == 5.0 and run.voltage[STEP_AFTER - 1, 0] == 0.0
    assert run.reference is None and run.safety(0.2) is None  # open loop: no monitor
    result = llrr('animate', str(bag), '-o', str(tmp_path / 'bag.gif'), '--fps', '5')
    assert result.returncode == 0, result.stderr
    assert len(gif_frames(tmp_path / 'bag.gif')) == math.floor(run.duration * 5 + 1e-9) + 1


def test_llrr_exercise_refuses_an_animation_it_cannot_write_before_the_run(tmp_path):
    from llrr_sim.exercise.cli import main

    assert main(['--animate', str(tmp_path / 'leg.png'), '--output',
                 str(tmp_path / 'run.csv')]) == 2
    assert not (tmp_path / 'run.csv').exists()


SHORT_KNEE_CPM = [('exercise.repetitions', 1), ('exercise.hold_time', 0.2)]


def exercise_seconds(tmp_path, overrides):
    """The run's duration as llrr-exercise writes it: the last time of its CSV."""
    from llrr_sim.exercise.cli import main as exercise

    csv = tmp_path / 'exercise.csv'
    words = [word for name, value in overrides for word in ('--set', f'{name}={value}')]
    assert exercise(['--params', *KNEE_CPM, *words, '--output', str(csv)]) == 0
    lines = csv.read_text(encoding='utf-8').splitlines()
    return float(lines[-1].split(',')[0]) - float(lines[1].split(',')[0])


def test_a_report_gif_plays_a_long_run_faster_to_fit_and_a_short_one_at_real_time(tmp_path):
    from llrr_sim.scene.rerun import animate_exercise

    seconds = exercise_seconds(tmp_path, SHORT_KNEE_CPM)
    assert seconds > 4.0  # longer than the first GIF may last
    # At most 2 s at 2 fps: the run sped up to fit, 4 intervals whatever its length.
    fitted = animate_exercise(tmp_path / 'fitted.gif', KNEE_CPM, SHORT_KNEE_CPM, fps=2,
                              seconds=2.0)
    assert len(gif_frames(fitted)) == 5
    with Image.open(fitted) as image:
        assert image.info['duration'] == 500  # ms per frame at 2 fps
    # A run shorter than the limit is not slowed down: one frame per run second at 1 fps.
    real_time = animate_exercise(tmp_path / 'real.gif', KNEE_CPM, SHORT_KNEE_CPM, fps=1,
                                 seconds=60.0)
    assert len(gif_frames(real_time)) == math.floor(seconds) + 1


def test_a_fault_window_is_shaded_on_the_traces_and_named_in_its_frames(tmp_path):
    from llrr_sim.faults.spec import parse_fault

    fault = parse_fault({'kind': 'encoder_frozen', 'joint': 'knee', 'onset': 0.4, 'end': 0.6})
    run = dataclasses.replace(swinging_run(1.0, 101), faults=(fault,))
    animation = LegAnimation(run, fps=10, speed=1.0)
    frames = gif_frames(animation.save(tmp_path / 'fault.gif'))
    height = frames[0].shape[0]

    def pixel(frame, t):
        """The hip trace's background at run time t: the median down its top tenth."""
        ax = animation.traces[0]
        x, _ = ax.transData.transform((t, 0.0))
        _, low = ax.transAxes.transform((0.0, 0.88))
        _, high = ax.transAxes.transform((0.0, 0.98))
        column = frames[frame][int(height - high):int(height - low), int(x)]
        return np.median(column, axis=0).astype(int)

    shaded, clear = pixel(0, 0.45), pixel(0, 0.25)  # away from the grid's lines at 0.2, 0.4
    assert tuple(clear) == (255, 255, 255)
    assert shaded[0] > 230 and shaded[1] < 235 and shaded[0] - shaded[1] > 15  # pale red

    def fault_text(frame):
        """Pixels of the fault's red in the side view's top tenth (where its name is written)."""
        _, bottom = animation.side.transAxes.transform((0.0, 0.9))
        _, top = animation.side.transAxes.transform((0.0, 1.0))
        top = frames[frame][int(height - top) + 3:int(height - bottom)].astype(int)
        return int(((top[..., 0] > 180) & (top[..., 1] < 80) & (top[..., 2] < 80)).sum())

    assert fault_text(5) > 30  # t = 0.5 s: inside the window
    assert fault_text(2) == 0 and fault_text(8) == 0  # before and after it
