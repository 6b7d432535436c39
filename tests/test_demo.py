import json

import numpy as np
import pytest

from dualexpo import cli, scenes
from dualexpo.demo import run_demo
from dualexpo.errors import InvalidValueError


def test_demo_on_the_generated_scene_writes_figures_and_summary(tmp_path):
    run_demo(tmp_path, frames=60, scene="generated", progress=False)
    for f in ("exposures.png", "frames.png", "summary.json", "summary.txt", "frames.jsonl"):
        assert (tmp_path / f).stat().st_size > 0, f
    assert (tmp_path / "exposures.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["scene"] == "generated" and len(saved["acts"]) == 3
    hdr, dim, low = saved["acts"]
    assert hdr["scene_dr_stops"] > 12 and low["scene_dr_stops"] < 4
    # The HDR act starts from equal exposures and diverges; the low-DR act narrows the gap.
    assert hdr["branches"]["diverge"] > 0 and hdr["final_gap_ev"] > 0.5
    assert low["final_gap_ev"] < hdr["final_gap_ev"]
    rows = [json.loads(line) for line in (tmp_path / "frames.jsonl").read_text().splitlines()]
    assert len(rows) == 60 and rows[0]["exposure_ev"] == rows[1]["exposure_ev"] == 0.0


def test_demo_on_memorial_when_the_data_is_present(tmp_path):
    if scenes.memorial() is None:
        pytest.skip("shared/data/hdr is absent here: the memorial scene cannot be loaded")
    s = run_demo(tmp_path, frames=200, progress=False, plot=False)
    hdr = s["acts"][0]
    assert s["scene"].startswith("memorial")
    assert hdr["branches"]["hold"] > 0 and 2.5 < hdr["final_gap_ev"] <= 3.5


def test_cli_runs_and_reports_bad_arguments(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path), "--frames", "24", "--scene", "generated", "--no-progress"]) == 0
    assert "ADEC closed loop" in capsys.readouterr().out
    assert cli.main(["demo", "--out", str(tmp_path), "--frames", "5", "--no-progress"]) == 2
    assert "frames: expected at least 12" in capsys.readouterr().err


def test_scene_loading_errors_and_generation(tmp_path):
    with pytest.raises(InvalidValueError, match="path"):
        scenes.load_radiance(tmp_path / "nope.hdr")
    bad = tmp_path / "bad.npy"
    np.save(bad, np.full((4, 4, 3), -1.0, np.float32))
    with pytest.raises(InvalidValueError, match="negative or non-finite"):
        scenes.load_radiance(bad)
    g1, g2 = scenes.generated(seed=3), scenes.generated(seed=3)
    assert np.array_equal(g1, g2) and g1.dtype == np.float32
    assert 13 < scenes.dynamic_range_stops(scenes.generated(stops=15)) < 17
