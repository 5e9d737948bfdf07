"""The loop's parts: the pacer (simulated clock), the real-time options, the SIGINT stop."""

import os
import signal

import pytest

from cablehaptics.errors import ConfigurationError
from cablehaptics.runtime.interrupt import SigintStop
from cablehaptics.runtime.pacing import Pacer, RealtimeOptions


class _Clock:
    """A simulated clock: each read advances it by ``tick``; sleep advances it by the amount
    asked plus a fixed oversleep."""

    def __init__(self, tick=1e-6, oversleep=50e-6):
        self.now = 0.0
        self.tick = tick
        self.oversleep = oversleep
        self.sleeps = []

    def __call__(self):
        self.now += self.tick
        return self.now

    def sleep(self, s):
        self.sleeps.append(s)
        self.now += s + self.oversleep


def test_pacer_sleeps_to_the_spin_window_then_spins_to_the_deadline():
    c = _Clock(tick=1e-6, oversleep=20e-6)
    pace = Pacer(200e-6, c, c.sleep)
    now = pace.wait(1e-3)
    assert now >= 1e-3 and now - 1e-3 <= 1e-6 + 1e-15  # spun to within one clock tick
    assert c.sleeps == pytest.approx([1e-3 - 1e-6 - 200e-6])


def test_pacer_never_sleeps_inside_the_spin_window_or_past_the_deadline():
    c = _Clock(tick=1e-6)
    pace = Pacer(200e-6, c, c.sleep)
    c.now = 1e-3 - 150e-6
    assert pace.wait(1e-3) >= 1e-3
    c.now = 2e-3
    assert pace.wait(1e-3) == pytest.approx(2e-3 + 2e-6)  # late: two clock reads, no wait
    assert c.sleeps == []


def test_a_sleep_that_oversleeps_the_deadline_returns_late_without_spinning():
    c = _Clock(tick=1e-6, oversleep=500e-6)
    now = Pacer(0.0, c, c.sleep).wait(1e-3)
    assert now == pytest.approx(1e-3 + 500e-6 + 1e-6)  # the sleep, then one clock read


@pytest.mark.parametrize(
    ("options", "field"),
    [(RealtimeOptions(spin_time=1e-3), "spin_time"), (RealtimeOptions(spin_time=-1.0), "spin_time"),
     (RealtimeOptions(priority=0), "priority"), (RealtimeOptions(priority=True), "priority")],
)
def test_realtime_options_are_checked(options, field):
    with pytest.raises(ConfigurationError, match=field):
        options.check(1e-3)
    RealtimeOptions().check(1e-3)


def test_sigint_stop_sets_the_flag_then_raises_and_restores_the_handler():
    before = signal.getsignal(signal.SIGINT)
    with SigintStop() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.requested
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before
    with SigintStop(enabled=False) as off:
        assert signal.getsignal(signal.SIGINT) is before and not off.requested


def test_a_stall_longer_than_a_period_skips_the_missed_slots():
    import sys
    from pathlib import Path

    import numpy as np

    import cablehaptics as ch
    from cablehaptics.runtime import run_loop

    sys.path.insert(0, str(Path(__file__).parent))
    from _runtime_fakes import FakeClock, FakeController, FakeDevice

    spec = ch.paper_device()
    clock = FakeClock(tick=1e-6)
    # 0.3 ms of work a period, but 3.5 ms at step 10: it ends 2.5 ms after its deadline, so the
    # next two slots pass with no period started in them
    dev = FakeDevice(spec, clock=clock, work=lambda k: 3.5e-3 if k == 10 else 0.3e-3)
    res = run_loop(dev, FakeController(spec), duration=0.04, realtime=True, clock=clock,
                   sleep=clock.sleep, priority=None, skip_missed=True)
    t = res.timing
    assert t.overruns == 1 and t.skipped_periods == 2
    late = res.log["lateness"]
    wall = res.log["wall_time"]
    # the period after the stall takes the latest slot that has passed, late by the rest...
    assert late[11] == pytest.approx(0.5e-3, abs=2e-5)
    # ... and the loop is back on the grid, slots of dt from the start, none back to back
    assert np.all(np.abs(late[12:]) < 2e-5)
    assert np.all(np.diff(wall[12:]) == pytest.approx(1e-3, abs=2e-5))
    assert wall[12] - wall[1] == pytest.approx((12 - 1 + 2) * 1e-3, abs=3e-5)


def test_by_default_a_stall_is_caught_up_period_by_period():
    import sys
    from pathlib import Path

    import cablehaptics as ch
    from cablehaptics.runtime import run_loop

    sys.path.insert(0, str(Path(__file__).parent))
    from _runtime_fakes import FakeClock, FakeController, FakeDevice

    spec = ch.paper_device()
    clock = FakeClock(tick=1e-6)
    dev = FakeDevice(spec, clock=clock, work=lambda k: 3.5e-3 if k == 10 else 0.3e-3)
    res = run_loop(dev, FakeController(spec), duration=0.04, realtime=True, clock=clock,
                   sleep=clock.sleep, priority=None)
    # 2.5 ms behind after step 10: steps 11, 12 and 13 run back to back, each still ending
    # after its deadline (0.3 ms of work recovers 0.7 ms a period): four overruns, not one
    assert res.timing.skipped_periods == 0 and res.timing.overruns == 4
    assert res.log["lateness"][11] == pytest.approx(2.5e-3, abs=2e-5)
