"""`vioquad compare`: several runs in one figure each and one table (synthetic run dirs)."""

import json

import pytest

from vioquad_drake.cli import main
from vioquad_drake.outputs.thesis_figures import IMAGE_PLANE_PNG, PIXEL_DISTANCE_PNG

from tests.synthetic_runs import search_scenario, synthetic_arrays, write_run_dir


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    near = write_run_dir(root / "fov", synthetic_arrays(0.3), search_scenario("near"))
    # Further off, and a 50 deg roll during the search: a failure by the tilt rule.
    far = write_run_dir(root / "no_fov", synthetic_arrays(1.0, tilt_spike_deg=50.0),
                        search_scenario("far"))
    return root, near, far


def test_compare_two_runs(runs, tmp_path, capsys):
    root, near, far = runs
    out = tmp_path / "cmp"
    assert main(["compare", str(root / "fov"), str(root / "no_fov"), "--labels", "FOV",
                 "no FOV", "--out", str(out)]) == 0
    rows = json.loads((out / "compare.json").read_text())["runs"]
    assert [r["label"] for r in rows] == ["FOV", "no FOV"]
    for row, summary in zip(rows, (near, far)):
        for key in ("landing_error_m", "touchdown_speed_mps", "pad_in_view_fraction",
                    "pad_pixel_dist_max_px"):
            assert row[key] == summary[key]
    # d0 = 0.3 m stays in view (max 317.07 * 0.3 / 0.95 px); d0 = 1.0 m leaves the image.
    assert rows[0]["pad_in_view_fraction"] == 1.0 and rows[1]["pad_in_view_fraction"] < 1.0
    assert rows[0]["pad_pixel_dist_max_px"] == pytest.approx(317.07 * 0.3 / 0.95, rel=1e-3)
    assert rows[0]["max_tilt_deg"] == pytest.approx(0.0, abs=1e-6)
    assert rows[1]["max_tilt_deg"] == pytest.approx(50.0, abs=1e-6)
    assert rows[0]["success"] is True
    assert rows[1]["success"] is False and rows[1]["reasons"] == ["tilt"]
    table = (out / "compare.md").read_text()
    assert table.splitlines()[0].startswith("| run | landed | success |")
    assert "| FOV | yes | yes |" in table and "| no FOV | yes | no |" in table
    assert table in capsys.readouterr().out
    for name in (IMAGE_PLANE_PNG, PIXEL_DISTANCE_PNG):
        assert (out / name).stat().st_size > 10_000


def test_compare_rejects_bad_input(runs, tmp_path, capsys):
    root, _, _ = runs
    assert main(["compare", str(root / "fov"), "--labels", "a", "b", "--out",
                 str(tmp_path)]) == 2
    assert "--labels: expected 1 labels" in capsys.readouterr().err
    assert main(["compare", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "not a run directory (no log.npz" in capsys.readouterr().err
