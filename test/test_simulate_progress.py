import io

from llrr_sim.simulate.progress import ProgressLine


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_waits_for_the_delay_then_rewrites_one_line_at_most_per_interval():
    stream, clock = io.StringIO(), FakeClock()
    progress = ProgressLine(stream, 4.0, delay=0.5, interval=0.25, clock=clock)
    progress(1.0)
    assert stream.getvalue() == ''
    clock.now += 0.5
    progress(2.0)
    clock.now += 0.1
    progress(2.5)
    clock.now += 0.2
    progress(3.0)
    progress.finish()
    lines = stream.getvalue().split('\r')[1:]
    assert [line.split('%')[0].split()[-1] for line in lines] == ['50.0', '75.0', '100.0']
    assert lines[0] == 'llrr-simulate:  50.0%  2.000 of 4 s simulated  (0.5 s wall)'
    assert stream.getvalue().endswith('(0.8 s wall)\n')


def test_a_run_shorter_than_the_delay_shows_nothing():
    stream, clock = io.StringIO(), FakeClock()
    progress = ProgressLine(stream, 1.0, delay=0.5, clock=clock)
    progress(1.0)
    progress.finish()
    assert stream.getvalue() == ''
