import numpy as np
import pytest

from sitl.contract.layout import R_ACC, R_JERK, R_POS, R_SNAP, R_VEL, REF_SIZE
from sitl.reference.trajectories import (
    AltitudeStep,
    Approach,
    Approached,
    Circle,
    FigureEight,
    Hover,
    Orbit,
    WaypointPath,
)


def test_paper_circle_and_figure8_equations():
    t = np.array([0.0, 0.25, 1.0])
    c = Circle().sample(t)
    assert np.allclose(c[:, R_POS], -1.3 * np.cos(np.pi * t))
    assert np.allclose(c[:, R_POS + 1], 1.3 * np.sin(np.pi * t))
    assert np.allclose(c[:, R_POS + 2], -2.0)
    f = FigureEight().sample(t)
    assert np.allclose(f[:, R_POS], np.sin(0.25 * np.pi * t))
    assert np.allclose(f[:, R_POS + 1], np.sin(0.5 * np.pi * t))
    assert Circle().period_s == pytest.approx(2.0) and FigureEight().period_s == pytest.approx(8.0)


@pytest.mark.parametrize("trajectory", [
    Circle(), FigureEight(),
    WaypointPath([[0, 0, -1], [3, 0, -2], [3, 4, -2], [0, 0, -1]], speed_m_s=2.0, hold_s=0.5),
])
def test_derivatives_are_consistent(trajectory):
    t = np.linspace(0.05, 9.5, 400)
    h = 1e-5
    plus, minus, mid = trajectory.sample(t + h), trajectory.sample(t - h), trajectory.sample(t)
    for value, derivative in ((R_POS, R_VEL), (R_VEL, R_ACC), (R_ACC, R_JERK), (R_JERK, R_SNAP)):
        numeric = (plus[:, value:value + 3] - minus[:, value:value + 3]) / (2 * h)
        smooth = np.all(np.abs(numeric - mid[:, derivative:derivative + 3]) < 1e-3 * (1 + np.abs(numeric)), axis=1)
        assert smooth.mean() > 0.97


def test_waypoints_are_visited_at_rest_within_limits():
    points = [[0, 0, 0], [2, 0, -2], [2, 2, -2]]
    path = WaypointPath(points, speed_m_s=1.0, accel_m_s2=1.5, hold_s=1.0)
    t = np.linspace(0, path.end_time_s + 2, 5000)
    ref = path.sample(t)
    assert np.allclose(ref[-1, R_POS:R_POS + 3], points[-1])
    assert np.max(np.linalg.norm(ref[:, R_VEL:R_VEL + 3], axis=1)) <= 1.0 + 1e-6
    assert np.max(np.linalg.norm(ref[:, R_ACC:R_ACC + 3], axis=1)) <= 1.5 + 1e-3
    for start in path.segment_start_s:
        before = path.sample(np.array([start]))
        assert np.allclose(before[0, R_VEL:R_VEL + 3], 0.0)


def test_bad_waypoints_are_refused():
    with pytest.raises(ValueError, match="waypoints"):
        WaypointPath([[0, 0]])
    with pytest.raises(ValueError, match="finite"):
        WaypointPath([[0, 0, np.nan]])


def test_step_and_hover():
    s = AltitudeStep(step_time_s=1.0).sample(np.array([0.5, 1.5]))
    assert list(s[:, R_POS + 2]) == [0.0, -2.0]
    h = Hover((1.0, 2.0, -3.0)).sample(np.array([0.0, 10.0]))
    assert np.all(h[:, R_POS:R_POS + 3] == [1.0, 2.0, -3.0])


def test_sample_one_equals_sample():
    path = WaypointPath([[0, 0, 0], [2, 1, -2], [2, 3, -2]], speed_m_s=1.0, hold_s=[0.5, 1.0, 0.0],
                        yaw_rad=[0.0, 0.5, 1.0], start_time_s=1.0)
    t = np.linspace(0.0, path.end_time_s + 1.0, 777)
    batch = path.sample(t)
    for i, ti in enumerate(t):
        assert np.allclose(path.sample_one(float(ti)), batch[i], atol=1e-12, rtol=0)


def test_an_approached_plan_is_lead_in_then_leg_then_settle_then_plan_then_hold():
    """The offline flight rows fly what bicopter-gcs fly flies: one Approach rule for both."""
    circle = Circle()
    climb = WaypointPath([[0, 0, 0], [0, 0, -2]], speed_m_s=1.0, accel_m_s2=2.0)
    flight = Approached(circle, 10.0, [0, 0, -2], lead_in=climb, start_time_s=climb.end_time_s)
    a = flight.approach
    start = circle.sample(np.zeros(1))[0]
    assert np.allclose(a.leg.points, [[0, 0, -2], start[:3]])
    assert a.plan_start_s == pytest.approx(a.leg.end_time_s + Approach.SETTLE_S)
    assert flight.window_s == pytest.approx((climb.end_time_s + a.plan_start_s, climb.end_time_s + a.plan_end_s))
    assert flight.steady_from_s == pytest.approx(flight.window_s[0] + circle.period_s)
    t = np.array([0.5 * climb.end_time_s, climb.end_time_s + 0.5 * a.leg.end_time_s,
                  flight.window_s[0] - 0.1, flight.window_s[0] + 0.7, flight.window_s[1] + 1.0])
    out = flight.sample(t)
    assert np.allclose(out[0], climb.sample(t[:1])[0])
    assert np.allclose(out[1], a.leg.sample(t[1:2] - climb.end_time_s)[0])
    assert np.allclose(out[2, :3], start[:3]) and np.allclose(out[2, 3:12], 0.0)  # settling on the start
    assert np.allclose(out[3], circle.sample(np.array([0.7]))[0])
    end = circle.sample(np.array([10.0]))[0]
    assert np.allclose(out[4, :3], end[:3]) and np.allclose(out[4, 3:12], 0.0)  # holding the plan's end
    assert a.plan_time(a.plan_start_s - 1e-9) is None and a.plan_time(a.plan_end_s + 5.0) == pytest.approx(10.0)


def test_one_instant_into_a_buffer_is_the_same_reference_and_allocates_nothing():
    """The SITL's per-tick path: ``sample_one(t, out)`` overwrites and returns ``out``, whatever it held."""
    buffer = np.full(REF_SIZE, 7.0)
    for path, times in ((WaypointPath([[0, 0, 0], [1, 2, -3]], speed_m_s=1.0), (-1.0, 0.5, 1.7, 100.0)),
                        (Orbit([0, 0, -2], 2.0, 1.0), (0.0, 0.5, 3.0))):
        for t in times:
            assert path.sample_one(t, buffer) is buffer
            assert np.array_equal(buffer, path.sample_one(t)), (path, t)
