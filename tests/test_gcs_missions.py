"""Mission files and trajectories for `bicopter-gcs fly`: what loads, and what is refused where."""

import json
import math

import pytest

from gcs_tools.flight.missions import PlanError, TrajectoryPlan, load_plan, load_qgc_plan, load_targets_csv, load_wpl

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t2.0\t1
2\t0\t3\t16\t0\t0.3\t0\t0\t47.3977600\t8.5456200\t2.0\t1
3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


def test_wpl_skips_the_home_row_and_keeps_items_as_mavlink_stores_them():
    plan = load_wpl(WPL, "m.waypoints")
    assert [i.command for i in plan.items] == [22, 16, 21]
    assert [i.seq for i in plan.items] == [0, 1, 2]
    wp = plan.items[1]
    assert (wp.frame, wp.param2, wp.x, wp.y, wp.z) == (3, 0.3, 473977600, 85456200, 2.0)
    assert plan.items[0].current == 1 and plan.items[1].current == 0


def test_wpl_bad_line_names_the_line():
    with pytest.raises(PlanError, match=r"m.waypoints:3: expected 12 tab-separated fields, got 5"):
        load_wpl(WPL.replace("1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t2.0\t1", "1\t0\t3\t22\t0"), "m.waypoints")
    with pytest.raises(PlanError, match=r":4: field 9 is not a number"):
        load_wpl(WPL.replace("47.3977600", "north"), "m.waypoints")
    with pytest.raises(PlanError, match=r":1: expected the header"):
        load_wpl("QGC WPL 100\n", "m.waypoints")
    with pytest.raises(PlanError, match=r":4: the vehicle would refuse"):
        load_wpl(WPL.replace("2\t0\t3\t16\t0\t0.3\t0\t0\t47.3977600\t8.5456200", "2\t0\t1\t16\t0\t0.3\t0\t0\t1\t1"),
                 "m.waypoints")


def test_qgc_plan_simple_items_and_refusals():
    items = [{"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, None, 0, 0, 2.5],
              "autoContinue": True},
             {"type": "SimpleItem", "command": 16, "frame": 3, "params": [1.0, 0, 0, None, 47.39777, 8.5456, 2.5],
              "autoContinue": True}]
    plan = load_qgc_plan(json.dumps({"fileType": "Plan", "mission": {"items": items}}), "p.plan")
    assert [i.command for i in plan.items] == [22, 16]
    assert math.isnan(plan.items[1].param4) and plan.items[1].param1 == 1.0 and plan.items[1].x == 473977700
    survey = {"type": "ComplexItem", "complexItemType": "survey"}
    with pytest.raises(PlanError, match="item 2: only SimpleItem is supported, got 'survey'"):
        load_qgc_plan(json.dumps({"fileType": "Plan", "mission": {"items": [items[0], survey]}}), "p.plan")
    with pytest.raises(PlanError, match=r"p.plan:1: not valid JSON"):
        load_qgc_plan("{nope", "p.plan")
    with pytest.raises(PlanError, match="not a QGroundControl plan"):
        load_qgc_plan(json.dumps({"fileType": "Other"}), "p.plan")
    for frame in ("1e999", "NaN"):  # json reads these as inf and nan: int() of them raises
        text = json.dumps({"fileType": "Plan", "mission": {"items": [items[0]]}})
        text = text.replace('"frame": 3', f'"frame": {frame}')
        with pytest.raises(PlanError, match="needs integer 'frame'"):
            load_qgc_plan(text, "p.plan")


def test_csv_targets_are_held_until_the_next_row():
    plan = load_targets_csv("t,x,y,z,yaw\n0,0,0,-2,0\n3,0,0,-3,0.5\n6,1,0,-3,0\n", "step.csv")
    assert plan.duration_s == 6.0
    assert plan.setpoint(0.0).position_m == (0.0, 0.0, -2.0)
    assert plan.setpoint(2.999).position_m == (0.0, 0.0, -2.0)
    assert plan.setpoint(3.0).position_m == (0.0, 0.0, -3.0) and plan.setpoint(3.0).yaw_rad == 0.5
    assert plan.setpoint(4.0).velocity_m_s is None and plan.setpoint(4.0).acceleration_m_s2 is None


@pytest.mark.parametrize("text, message", [
    ("t,x,y\n0,0,0\n", "missing z"),
    ("t,x,y,z\n0,0,0,-2\n0,1,0,-2\n", ":3: times must increase"),
    ("t,x,y,z\n0,0,0,nan\n", ":2: values must be finite"),
    ("t,x,y,z\n0,0,0,-2,9\n", ":2: expected 4 fields, got 5"),
    ("t,x,y,z\n0,0,0,50\n", ":2: target out of range"),
    ("t,x,y,z\n", "no targets"),
])
def test_csv_errors_name_the_line(text, message):
    with pytest.raises(PlanError, match=message):
        load_targets_csv(text, "bad.csv")


def test_paper_trajectories_feed_velocity_and_acceleration_forward():
    plan = load_plan("circle", duration_s=10.0)
    assert isinstance(plan, TrajectoryPlan) and plan.settle_s == pytest.approx(2.0)
    start = plan.start
    assert start.position_m == pytest.approx((-1.3, 0.0, -2.0))
    assert start.velocity_m_s == pytest.approx((0.0, 1.3 * math.pi, 0.0))
    assert start.acceleration_m_s2 == pytest.approx((1.3 * math.pi**2, 0.0, 0.0))
    big = load_plan("figure8", duration_s=16.0, scale=2.0, altitude_m=3.0)
    assert big.setpoint(2.0).position_m == pytest.approx((2.0 * math.sin(math.pi / 2), 0.0, -3.0), abs=1e-9)
    assert big.settle_s == pytest.approx(8.0)


def test_files_are_recognised_by_content_and_missing_ones_refused(tmp_path):
    (tmp_path / "m.txt").write_text(WPL)
    assert len(load_plan(str(tmp_path / "m.txt")).items) == 3
    with pytest.raises(PlanError, match="no such file"):
        load_plan(str(tmp_path / "absent.waypoints"))
    (tmp_path / "x.bin").write_text("hello")
    with pytest.raises(PlanError, match="not a QGC WPL 110 file"):
        load_plan(str(tmp_path / "x.bin"))
    with pytest.raises(PlanError, match="positive"):
        load_plan("circle", duration_s=-1.0)
