import json

import numpy as np
import pytest

from sitl.cli import paper_main
from sitl.tools import paper


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert paper_main(["--out", str(out), "--duration", "6"]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_results_json_has_the_documented_fields(outputs):
    _, results = outputs
    assert results["ranks"] == {"controllability": 12, "observability": 12}
    assert [row["q_variant"] for row in results["altitude_step"]] == [1, 2, 3, 4, 5]
    for row in results["altitude_step"]:
        for key in paper.STEP_KEYS:
            assert np.isfinite(row[key])
            assert row["paper"][key] == paper.PAPER_ALTITUDE[row["q_variant"]][paper.STEP_KEYS.index(key)]
    assert 0 < results["altitude_mean_rel_error"] < 1
    assert results["altitude_reading"] in results["altitude_readings"]
    combos = {(r["mode"], r["trajectory"], r["controller"]) for r in results["tracking"]}
    assert combos == {(m, t, c) for m in ("paper", "flight") for t in ("circle", "figure8") for c in ("lqr", "lqg")}
    for row in results["tracking"]:
        assert row["payload"] is True
        for key in ("rmse_x_m", "rmse_y_m", "rmse_z_m", "steady_rmse_x_m", "steady_rmse_y_m"):
            assert np.isfinite(row[key]) and row[key] >= 0
        assert row["paper_rmse_x_m"] == paper.PAPER_TRACKING[(row["trajectory"], row["controller"])][0]


def test_best_reading_is_the_one_with_the_smallest_error(outputs):
    _, results = outputs
    errors = {name: v["mean_rel_error"] for name, v in results["altitude_readings"].items()}
    assert results["altitude_reading"] == min(errors, key=errors.get)
    assert results["altitude_mean_rel_error"] == pytest.approx(errors[results["altitude_reading"]])


def test_paper_lqg_with_observer_never_leaves_the_ground(outputs):
    _, results = outputs
    lqg = next(r for r in results["tracking"] if (r["mode"], r["trajectory"], r["controller"]) ==
               ("paper", "circle", "lqg"))
    assert lqg["rmse_z_m"] > 1.9
    assert lqg["rmse_x_m"] == pytest.approx(results["design_facts"]["reference_rms_circle_m"], rel=0.01)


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
    assert len(pngs) == 13
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "does not reproduce" in report and "altitude_responses.png" in report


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
