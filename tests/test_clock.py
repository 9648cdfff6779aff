import pytest

from sitl.process.clock import TickClock


class FakeWall:
    """A wall clock that moves only when slept on or advanced by hand."""

    def __init__(self):
        self.t = 100.0
        self.slept = []

    def now(self):
        return self.t

    def sleep(self, dt):
        self.slept.append(dt)
        self.t += dt


def test_paced_ticks_are_released_at_speedup_times_wall():
    wall = FakeWall()
    clock = TickClock(0.004, speedup=2.0, now=wall.now, sleep=wall.sleep)
    for _ in range(100):
        clock.wait()
        clock.tick_done()
    assert clock.sim_time_s == pytest.approx(0.4)
    assert wall.t - 100.0 == pytest.approx(0.4 / 2.0 - 0.002, abs=1e-9)  # tick 99 is due at 99 * 2 ms
    assert clock.report().achieved_speedup == pytest.approx(2.0)
    assert clock.report().lateness_max_ms == pytest.approx(0.0)


def test_lockstep_never_waits():
    wall = FakeWall()
    clock = TickClock(0.004, speedup=0, now=wall.now, sleep=wall.sleep)
    for _ in range(50):
        clock.wait()
        clock.tick_done()
    assert wall.slept == [] and clock.ticks == 50


def test_late_ticks_run_late_and_are_measured():
    wall = FakeWall()
    clock = TickClock(0.01, speedup=1.0, now=wall.now, sleep=wall.sleep)
    clock.wait()
    wall.t += 0.025  # the tick's work took 25 ms of a 10 ms period
    clock.tick_done()
    clock.wait()  # tick 1 was due 15 ms ago: no sleep
    clock.tick_done()
    assert wall.slept == []
    assert clock.report().lateness_max_ms == pytest.approx(15.0)


def test_wait_lends_its_time_to_a_service():
    wall = FakeWall()
    served = []
    clock = TickClock(0.01, speedup=1.0, now=wall.now, sleep=wall.sleep)
    clock.tick_done()

    def service(timeout):
        served.append(timeout)
        wall.t += timeout / 2

    clock.wait(service)
    assert len(served) >= 2 and served[0] == pytest.approx(0.01)


def test_bad_settings():
    with pytest.raises(ValueError, match="speedup"):
        TickClock(0.01, speedup=-1)
    with pytest.raises(ValueError, match="dt_s"):
        TickClock(0.0)


def test_a_new_pace_starts_from_the_current_tick_without_catching_up():
    wall = FakeWall()
    clock = TickClock(0.01, speedup=None, now=wall.now, sleep=wall.sleep)
    for _ in range(100):  # 1 s of sim time in no wall time: as fast as possible
        clock.wait()
        clock.tick_done()
    wall.t += 5.0  # then waiting (a paced vehicle whose pacer fell silent)
    clock.set_speedup(2.0)
    clock.wait()
    assert wall.slept == []  # due at once, not 5 s late and not 0.5 s early
    clock.tick_done()
    clock.wait()
    assert wall.slept == [pytest.approx(0.005)]  # then at 2x real time
    with pytest.raises(ValueError, match="speedup"):
        clock.set_speedup(float("nan"))
