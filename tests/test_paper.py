import json

import numpy as np
import pytest

from sitl.cli import paper_main
from sitl.tools import paper


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert paper_main(["--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_results_json_has_the_documented_fields(outputs):
    _, results = outputs
    assert results["ranks"] == {"controllability": 12, "observability": 12}
    assert [row["q_variant"] for row in results["altitude_step"]] == [1, 2, 3, 4, 5]
    for row in results["altitude_step"]:
        for key in paper.STEP_KEYS:
            assert np.isfinite(row[key]) and np.isfinite(row["errors"][key])
            assert row["paper"][key] == paper.PAPER_ALTITUDE[row["q_variant"]][paper.STEP_KEYS.index(key)]
    assert "25 entries" in results["altitude_metric"]
    assert 0 < results["altitude_mean_rel_error"] < 1
    assert set(results["altitude_ranking"]) == set(results["altitude_readings"]) == \
        {r.name for r in paper.ALTITUDE_READINGS}
    combos = {(r["mode"], r["trajectory"], r["controller"]) for r in results["tracking"]}
    assert combos == {(m, t, c) for m in ("paper", "flight") for t in ("circle", "figure8") for c in ("lqr", "lqg")}
    for row in results["tracking"]:
        assert row["payload"] is True
        for key in ("rmse_x_m", "rmse_y_m", "rmse_z_m", "steady_rmse_x_m", "steady_rmse_y_m", "steady_rmse_3d_m"):
            assert np.isfinite(row[key]) and row[key] >= 0
        assert row["paper_rmse_x_m"] == paper.PAPER_TRACKING[(row["trajectory"], row["controller"])][0]
    assert len(results["tracking_verdicts"]) == 8


def test_the_altitude_score_leaves_overshoot_out_and_reports_it_in_points():
    published = paper.PAPER_ALTITUDE[2]  # overshoot 1.3647 %
    exact = dict(zip(paper.STEP_KEYS, published, strict=True))
    assert paper.entry_errors(exact, published) == {k: 0.0 for k in paper.STEP_KEYS}
    # A huge overshoot costs the score nothing; it is a difference in points beside it.
    wild = exact | {"overshoot_pct": 40.0}
    errors = paper.entry_errors(wild, published)
    assert errors["overshoot_pct"] == pytest.approx(40.0 - 1.3647)
    # One entry 10 % off in one of five rows: 0.1 / 25 over the table.
    off = exact | {"settling_time_s": 1.1 * exact["settling_time_s"]}
    rows = [{"errors": paper.entry_errors(off, published)}] + [{"errors": paper.entry_errors(exact, published)}] * 4
    assert paper.table_score(rows) == pytest.approx(0.1 / 25)
    rows[0]["errors"] = paper.entry_errors(wild, published)
    assert paper.table_score(rows) == 0.0


def test_readings_are_ranked_on_the_fair_score_and_the_headline_respects_the_caption(outputs):
    _, results = outputs
    readings = results["altitude_readings"]
    scores = [readings[name]["mean_rel_error"] for name in results["altitude_ranking"]]
    assert scores == sorted(scores)
    assert [readings[name]["rank"] for name in results["altitude_ranking"]] == list(range(1, len(scores) + 1))
    # The 250 Hz redesign is scored and ranked but cannot be the paper's.
    assert readings["circle_z_250hz"]["eligible"] is False and readings["circle_z_250hz"]["why_not"]
    headline = results["altitude_reading"]
    assert readings[headline]["eligible"] and readings[headline]["respects_caption"]
    assert readings[headline]["gain"] == "lqr"
    better = [n for n in results["altitude_ranking"][:readings[headline]["rank"] - 1]]
    assert all(not readings[n]["eligible"] or not readings[n]["respects_caption"] for n in better)
    assert results["altitude_mean_rel_error"] == pytest.approx(readings[headline]["mean_rel_error"])
    # The full-reference LQR reading (the caption's controller with the circle's velocities) scores <= 10 %.
    assert readings["circle_z_full_reference"]["mean_rel_error"] <= 0.10
    # Only the full-reference readings tilt the vehicle as far as the paper's offsets imply (about 53 deg).
    for name, reading in readings.items():
        assert (reading["tilt_max_deg"] > 45) == (reading["reference"] == "position_velocity"), name


def test_paper_lqg_with_observer_stays_on_our_ground_and_falls_without_one(outputs):
    _, results = outputs
    lqg = next(r for r in results["tracking"] if (r["mode"], r["trajectory"], r["controller"]) ==
               ("paper", "circle", "lqg"))
    assert lqg["rmse_z_m"] > 1.9 and abs(lqg["final_altitude_m"]) < 0.01
    assert lqg["rmse_x_m"] == pytest.approx(results["design_facts"]["reference_rms_circle_m"], rel=0.01)
    falling = next(r for r in results["tracking_alternatives"] if r["trajectory"] == "circle"
                   and r["reading"] == "observer, no ground")
    # Free fall for the run, nearly: -g t^2 / 2 is -490 m after 10 s.
    assert falling["final_altitude_m"] < -0.8 * 0.5 * 9.81 * results["duration_s"] ** 2


def test_offline_flight_lqg_is_no_worse_than_its_lqr_and_meets_its_targets(outputs):
    """The flight mode's LQG, flown offline as the ground station flies it (take-off, approach leg), with
    the payload and default noise: no worse than the LQR in 3D on the circle and the figure-8, and within
    10 mm (circle) and 5 mm (figure-8) per axis in the steady window."""
    _, results = outputs
    rows = {(r["trajectory"], r["controller"]): r for r in results["tracking"] if r["mode"] == "flight"}
    for trajectory, target in (("circle", 0.010), ("figure8", 0.005)):
        lqr, lqg = rows[(trajectory, "lqr")], rows[(trajectory, "lqg")]
        assert lqg["steady_rmse_3d_m"] <= lqr["steady_rmse_3d_m"], trajectory
        for axis in "xyz":
            assert lqg[f"steady_rmse_{axis}_m"] <= target, (trajectory, axis)


def test_flight_mode_beats_paper_mode_on_every_axis(outputs):
    _, results = outputs
    rows = {(r["mode"], r["trajectory"], r["controller"]): r for r in results["tracking"]}
    for trajectory in ("circle", "figure8"):
        for axis in ("x", "y"):
            assert rows[("flight", trajectory, "lqg")][f"steady_rmse_{axis}_m"] < \
                0.2 * rows[("paper", trajectory, "lqr")][f"steady_rmse_{axis}_m"]


def test_figures_and_report_are_written(outputs):
    out, _ = outputs
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 14
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "Not reproduced:" in report and "altitude_responses.png" in report and "25 entries" in report
    assert report.startswith("# Reproduction of") and "cores" in report.split("\n")[2]  # the machine it ran on


def test_bad_arguments_exit_with_a_message(capsys):
    with pytest.raises(SystemExit) as exc:
        paper_main(["--duration", "-1"])
    assert exc.value.code == 2
    assert "positive" in capsys.readouterr().err


def test_unwritable_output_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert paper_main(["--out", str(blocker / "sub"), "--mode", "flight", "--duration", "1"]) == 1
    assert "cannot write" in capsys.readouterr().err
