"""The evaluation: metrics on hand cases, the runner end to end on a tiny split, resume after a
kill, and the same results from every engine."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dualexpo.errors import InvalidValueError, ShapeError
from dualexpo.evaluation import PROTOCOLS, EvalConfig, aggregate, image_row, protocol
from dualexpo.evaluation.merge import _paired
from dualexpo.evaluation.paired import verdict


def test_metrics_by_hand():
    gt = np.array([[10.0, 10.0, 10.0, 100.0, np.nan]])
    pred = np.array([[10.0, 11.5, 12.5, 104.0, 3.0]])
    r = image_row(pred, gt)
    assert r["n"] == 4 and r["sum_abs"] == pytest.approx(0 + 1.5 + 2.5 + 4.0)
    a = aggregate([r])["per_image"]
    assert a["mae_px"] == a["epe_px"] == pytest.approx(2.0)
    assert a["bad1"] == 75.0 and a["bad2"] == 50.0 and a["bad3"] == 25.0
    # D1: > 3 px and > 5% of the truth: 4 px off 100 px is under 5%.
    assert a["d1"] == 0.0
    r2 = image_row(np.array([[10.0, 20.0]]), np.array([[10.0, 10.0]]), valid=np.array([[True, True]]))
    assert aggregate([r2])["per_image"]["d1"] == 50.0


def test_depth_by_hand_and_the_clamp():
    gt = np.array([[10.0, 20.0, 0.0]])
    pred = np.array([[20.0, 0.0, 5.0]])
    r = image_row(pred, gt, focal_px=100.0, baseline_m=0.5)  # fB = 50
    # |50/20 - 50/10| = 2.5; prediction 0 clamps to 1 px: |50 - 2.5| = 47.5; gt 0 is left out.
    assert r["n_depth"] == 2 and r["sum_abs_depth"] == pytest.approx(2.5 + 47.5)
    assert aggregate([r])["per_image"]["depth_mae_m"] == pytest.approx(25.0)


def test_per_image_and_pooled_differ_as_defined():
    a = image_row(np.ones((1, 1)), np.zeros((1, 1)))  # one pixel, error 1
    b = image_row(np.zeros((1, 3)), np.zeros((1, 3)))  # three pixels, error 0
    g = aggregate([a, b, {}])
    assert g["images"] == 2
    assert g["per_image"]["mae_px"] == pytest.approx(0.5) and g["pooled"]["mae_px"] == pytest.approx(0.25)


def test_valid_mask_and_bad_inputs():
    gt = np.array([[1.0, 2.0]])
    assert image_row(np.array([[9.0, 2.0]]), gt, valid=np.array([[False, True]]))["sum_abs"] == 0.0
    assert image_row(gt, gt, valid=np.zeros((1, 2), bool)) == {}
    with pytest.raises(ShapeError, match="pred"):
        image_row(np.zeros((2, 2)), gt)
    with pytest.raises(ShapeError, match="valid"):
        image_row(gt, gt, valid=np.ones((2, 1), bool))
    with pytest.raises(InvalidValueError, match="finite"):
        image_row(np.array([[np.nan, 2.0]]), gt)


def test_config_errors_name_the_argument():
    with pytest.raises(InvalidValueError, match="split"):
        EvalConfig(split="val")
    with pytest.raises(InvalidValueError, match="frames"):
        EvalConfig(frames=1)
    with pytest.raises(InvalidValueError, match="dr_contrasts"):
        EvalConfig(dr_contrasts=(0.0,))
    with pytest.raises(InvalidValueError, match="pair_stride"):
        EvalConfig(pair_stride=0)
    with pytest.raises(InvalidValueError, match="flow_confidence"):
        EvalConfig(fusion=(("flow_confidence", float("nan")),))
    with pytest.raises(InvalidValueError, match="not a fusion switch"):
        EvalConfig(fusion=(("motion_gate", 4.0),))
    with pytest.raises(InvalidValueError, match="ablation"):
        EvalConfig(fusion=(("weighted", False),))
    with pytest.raises(InvalidValueError, match="preset"):
        EvalConfig(preset="authors")
    with pytest.raises(InvalidValueError, match="controllers"):
        EvalConfig(controllers=("average",))  # ADEC is every comparison's reference
    with pytest.raises(InvalidValueError, match="protocol"):
        protocol("fast")
    with pytest.raises(InvalidValueError, match="middlebury_frames"):
        EvalConfig(middlebury_frames=8, middlebury_warmup=8)


def test_protocols_are_configs_and_score_after_the_warm_up():
    """Every named protocol is an EvalConfig; the default scores from frame 20 (ADEC's gap open), and
    a config survives its results.json form."""
    for name in PROTOCOLS:
        cfg = protocol(name)
        assert cfg.protocol == name and EvalConfig.from_dict(cfg.as_dict()) == cfg
    assert EvalConfig().warmup == 20
    acc = protocol("acceptance")
    assert (
        acc.sgbm and acc.middlebury == 15 and acc.middlebury_ablations and set(acc.controllers) == {"average", "adec"}
    )
    from dualexpo.evaluation.closed_loop import scored_frames

    assert scored_frames(40, 20, 8) == [20, 28, 36] and scored_frames(10, 3, 2) == [4, 6, 8]


def _row(err):
    """image_row of a one-pixel image whose error is ``err`` px."""
    return image_row(np.array([[10.0 + err]]), np.array([[10.0]]))


def test_paired_differences_and_verdicts_are_computed_not_assumed():
    """Two videos of two images: AverageAE is 1 px worse than ADEC on every image (the interval
    excludes 0: "worse"), no weights 0.5 px better ("better"), no motion +1 on one video and -1 on the
    other ("level"); an image without valid pixels is left out of every difference."""
    jobs = [
        {
            "id": f"synthetic_{i}",
            "kind": "synthetic",
            "rows": {
                "adec": [_row(1.0), _row(2.0)],
                "average": [_row(2.0), _row(3.0)],
                "no_weights": [_row(0.5), _row(1.5)],
                "no_motion": [_row(1.0 + s), _row(2.0 + s)],
            },
        }
        for i, s in enumerate((1.0, -1.0))
    ]
    jobs[1]["rows"]["average"][1] = {}
    p = _paired(jobs, "synthetic")
    assert p["average"]["mean"] == 1.0 and p["average"]["images"] == 3 and p["average"]["verdict"] == "worse"
    assert p["no_weights"]["mean"] == -0.5 and p["no_weights"]["verdict"] == "better"
    assert p["no_motion"]["mean"] == 0.0 and p["no_motion"]["lo"] < 0 < p["no_motion"]["hi"]
    assert p["no_motion"]["verdict"] == "level" and p["no_motion"]["groups"] == 2
    assert verdict({"lo": 0.0, "hi": 0.1}) == "level" and verdict({"lo": -0.2, "hi": -0.01}) == "better"


TINY = [
    "--videos",
    "2",
    "--frames",
    "4",
    "--size",
    "96x48",
    "--middlebury",
    "0",
    "--dr-videos",
    "1",
    "--fps-seconds",
    "0.2",
    "--warmup",
    "0",
]


def _cli(out, data, *extra, method="network"):
    """The tiny evaluation's command line; these tests check the runner and the network's path
    (``method``), test_eval_runs_sgm_with_its_ablations the SGM's."""
    return [
        sys.executable,
        "-m",
        "dualexpo.cli",
        "eval",
        "--quick",
        "--method",
        method,
        *TINY,
        "--out",
        str(out),
        "--data",
        str(data),
        "--no-progress",
        *extra,
    ]


def _strip_timing(res):
    res = json.loads(json.dumps(res))
    for v in res["table1"].values():
        v.pop("fps")
    return res


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted serial run of the tiny evaluation."""
    root = tmp_path_factory.mktemp("eval")
    r = subprocess.run(
        _cli(root / "ref", root / "data", "--engine", "serial"), capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return root


def test_eval_writes_the_pinned_results_report_and_figures(reference):
    out = reference / "ref"
    res = json.loads((out / "results.json").read_text())
    assert set(res["table1"]) == {"average", "gradient", "neural", "fixed_dual", "adec"}
    for c, v in res["table1"].items():
        for k in ("mae_px", "epe_px", "bad1", "bad2", "bad3", "d1"):
            assert np.isfinite(v[k]), (c, k)
        assert v["fps"] > 0 and v["images"] == 2  # 2 videos x the pair at t = 0 (quick: every 4th pair)
    assert set(res["ablation"]) == {"no_adec", "no_weights", "no_motion", "full"}
    # Table 1 and the ablation recomputed by hand from the jobs' per-image sums in the cache (not
    # one merged view compared with another): the mean over images of sum |error| / n.
    cached = [json.loads(p.read_text()) for p in sorted((out / "cache").glob("synthetic_*.json"))]
    assert len(cached) == 2

    def by_hand(method):
        rows = [r for job in cached for r in job["rows"][method] if r]
        return np.mean([r["sum_abs"] / r["n"] for r in rows])

    for method, entry in (("adec", res["ablation"]["full"]), ("fixed_dual", res["ablation"]["no_adec"])):
        assert entry["mae_px"] == pytest.approx(by_hand(method), abs=1e-4), method
    for c in res["table1"]:
        assert res["table1"][c]["mae_px"] == pytest.approx(by_hand(c), abs=1e-4), c
    assert set(res["exposure_ablation"]) == {"gap_2.5", "gap_1.5", "reduced_rate", "unequal_start"}
    pts = res["dr_expansion"]["points"]
    assert [p["contrast"] for p in pts] == [0.75, 1.0, 1.5, 2.0, 2.5]
    # Raising the contrast raises the scene's DR (by the factor, in dB).
    dr = [p["scene_dr_db"] for p in pts]
    assert dr == sorted(dr) and dr[-1] / dr[1] == pytest.approx(2.5, rel=0.05)
    paired = res["paired_vs_adec"]["synthetic"]
    assert set(paired) == {
        "average",
        "gradient",
        "neural",
        "fixed_dual",
        "no_weights",
        "no_motion",
        "adec_gap_1.5",
        "adec_reduced_rate",
        "adec_unequal_start",
    }
    # Every compared method's own entry: table 1, the fusion ablations, the exposure-control ablations.
    from dualexpo.evaluation.merge import EXPOSURE_ABLATION_NAMES

    entry = {**res["table1"], **res["ablation"]}
    entry.update({src: res["exposure_ablation"][name] for name, src in EXPOSURE_ABLATION_NAMES.items()})
    for key, metric in (("paired_vs_adec", "mae_px"), ("paired_bad2_vs_adec", "bad2")):
        assert set(res[key]["synthetic"]) == set(paired)
        for m, d in res[key]["synthetic"].items():
            assert d["images"] == 2 and d["groups"] == 2 and d["lo"] <= d["mean"] <= d["hi"], m
            assert d["verdict"] == verdict(d)
            # The mean paired difference is the difference of the per-image means (every image scored).
            want = entry[m][metric] - res["table1"]["adec"][metric]
            assert d["mean"] == pytest.approx(want, abs=2e-4), (key, m)
    report = (out / "report.md").read_text()
    assert "Paired differences to ADEC + fusion" in report and "95% interval" in report
    # The report's Table 1 rows carry this run's numbers beside the paper's, for every controller.
    from dualexpo.evaluation.merge import PAPER
    from dualexpo.evaluation.report import LABEL

    lines = report.split("## Table 1")[1].split("\n## ")[0].splitlines()
    for c, v in res["table1"].items():
        row = [line for line in lines if line.startswith(f"| {LABEL[c]} |")]
        assert len(row) == 1, c
        cells = [x.strip() for x in row[0].strip("|").split("|")]
        assert cells[1] == f"{v['mae_px']:.3f}" and cells[4] == f"{v['bad2']:.2f}", (c, cells)
        if c in PAPER["table1"]:
            assert cells[2] == f"{PAPER['table1'][c]['mae_px']:.3f}", (c, cells)
    for f in (
        "table1.png",
        "paired.png",
        "dr_expansion.png",
        "panel_synthetic_00000.png",
        "traces_synthetic_00000.png",
    ):
        assert (out / f).stat().st_size > 10_000, f
        assert f in report
    traces = json.loads((out / "traces.json").read_text())
    assert len(traces["synthetic_00000"]["controllers"]["adec"]) == 4
    assert not list(out.rglob("*.tmp*")), "temporary files left behind"


def test_eval_passes_the_stereo_switches_to_the_model(reference):
    """--preset paper and --flow-confidence reach the model: other numbers than the weights' own
    switches, and the config and the report name them."""
    out = reference / "paper"
    r = subprocess.run(
        _cli(out, reference / "data", "--engine", "serial", "--preset", "paper", "--flow-confidence", "0.5"),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    assert res["config"]["preset"] == "paper" and res["config"]["fusion"] == {"flow_confidence": 0.5}
    ref = json.loads((reference / "ref" / "results.json").read_text())
    assert res["ablation"]["full"]["mae_px"] != ref["ablation"]["full"]["mae_px"]
    assert ref["config"]["preset"] is None and ref["config"]["fusion"] == {}
    assert "preset paper, flow_confidence = 0.5" in (out / "report.md").read_text()
    assert "the weights' own fusion switches" in (reference / "ref" / "report.md").read_text()


def test_eval_runs_sgm_with_its_ablations(tmp_path):
    """--method sgm: the same tables from dual-exposure SGM, its ablation rows, the method in the
    config; the network's fusion switches are refused with it."""
    out = tmp_path / "sgm"
    r = subprocess.run(
        _cli(out, tmp_path / "data", "--engine", "serial", method="sgm"), capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    assert res["config"]["method"] == "sgm"
    assert set(res["table1"]) == {"average", "gradient", "neural", "fixed_dual", "adec"}
    assert all(v["mae_px"] is not None and v["mae_px"] >= 0 for v in res["table1"].values())
    assert {"no_weights", "no_motion", "full"} <= set(res["ablation"])
    assert res["ablation"]["no_weights"]["mae_px"] != res["ablation"]["full"]["mae_px"]
    bad = subprocess.run(
        _cli(tmp_path / "x", tmp_path / "data", "--preset", "paper", method="sgm"), capture_output=True, text=True
    )
    assert bad.returncode == 2 and "with method sgm" in bad.stderr


def test_killed_eval_resumes_to_the_same_result(reference):
    out, data = reference / "killed", reference / "data"
    p = subprocess.Popen(
        _cli(out, data, "--engine", "process", "--workers", "2"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.time() + 300
    while time.time() < deadline and p.poll() is None:
        if (out / "cache").is_dir() and list((out / "cache").glob("synthetic_*.json")):
            break
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    done = sorted(x.name for x in (out / "cache").glob("*.json"))
    assert done and not (out / "results.json").exists(), done
    # What the kill left finished: the resumed run must read these entries, not compute them again (a
    # recomputed entry is written to a temporary and renamed: a new inode).
    before = {n: (out / "cache" / n).stat() for n in done}
    # What a kill between a temporary's creation and its rename leaves (whether or not this kill did).
    (out / "cache" / ".synthetic_00000_panel.npz.killed.tmp.npz").write_bytes(b"partial")
    r = subprocess.run(
        _cli(out, data, "--engine", "process", "--workers", "2"), capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-2000:]
    a = json.loads((reference / "ref" / "results.json").read_text())
    b = json.loads((out / "results.json").read_text())
    assert _strip_timing(a) == _strip_timing(b)
    assert not list(out.rglob("*.tmp*"))
    for n, st in before.items():
        now = (out / "cache" / n).stat()
        assert (now.st_ino, now.st_mtime_ns) == (st.st_ino, st.st_mtime_ns), f"{n} was computed again"
    assert len(list((out / "cache").glob("*.json"))) > len(before)  # and the rest was computed


def test_ray_engine_gives_the_same_result(reference):
    out = reference / "ray"
    r = subprocess.run(
        _cli(out, reference / "data", "--engine", "ray", "--workers", "2"), capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]
    a = json.loads((reference / "ref" / "results.json").read_text())
    b = json.loads((out / "results.json").read_text())
    assert _strip_timing(a) == _strip_timing(b)


def _other_weights(tmp_path, monkeypatch, flip=True):
    """The shipped stereo weights copied to ``tmp_path`` (one byte flipped where ``flip``), and
    ``weights_path`` pointing at the copy: what ``settings_key`` sees after a retraining."""
    from dualexpo.stereo import api

    raw = bytearray(api.weights_path("compact").read_bytes())
    if flip:
        raw[len(raw) // 2] ^= 0x01
    copy = tmp_path / "other_compact.pt"
    copy.write_bytes(bytes(raw))
    monkeypatch.setattr(api, "weights_path", lambda config: copy)
    return copy


def test_stale_cache_is_not_reused(tmp_path, monkeypatch):
    """An entry under another key, a truncated entry, and an entry computed with other stereo weights
    (issue 36: with the weights' hash left out of ``settings_key`` the last one was reused) are
    computed again; an entry of the same settings and weights is read back."""
    from dualexpo.evaluation.runner import run_job, settings_key

    cache = tmp_path / "cache"
    cache.mkdir()
    job = {"id": "fps", "kind": "fps"}
    (cache / "fps.json").write_text(json.dumps({"key": "old", "fps": {"adec": -1.0}}))
    cfg = EvalConfig.quick(fps_size=(64, 32), fps_seconds=0.01)
    res = run_job(job, cfg.as_dict(), str(cache), "new")
    assert res["key"] == "new" and res["fps"]["adec"] > 0
    (cache / "fps.json").write_text("{truncated")
    assert run_job(job, cfg.as_dict(), str(cache), "new")["fps"]["adec"] > 0
    # An entry of these settings and weights, marked (-1) so that a reuse shows.
    shipped = settings_key(cfg)
    (cache / "fps.json").write_text(json.dumps({"key": shipped, "fps": {"adec": -1.0}}))
    assert run_job(job, cfg.as_dict(), str(cache), shipped)["fps"]["adec"] == -1.0
    _other_weights(tmp_path, monkeypatch)
    retrained = settings_key(cfg)
    assert retrained != shipped
    assert run_job(job, cfg.as_dict(), str(cache), retrained)["fps"]["adec"] > 0


def test_the_cache_key_follows_the_weights_bytes(tmp_path, monkeypatch):
    """The key holds the stereo weights' SHA-256 (issue 36: with it removed, test_the_cache_key_follows_
    the_scenes still passed): one flipped byte gives a new key, the same bytes elsewhere the same key."""
    from dualexpo.evaluation.runner import settings_key

    cfg = EvalConfig.quick()
    shipped = settings_key(cfg)
    _other_weights(tmp_path, monkeypatch, flip=False)
    assert settings_key(cfg) == shipped  # the bytes, not the path
    _other_weights(tmp_path, monkeypatch)
    assert settings_key(cfg) != shipped


def test_contrast_video_widens_by_either_mode():
    from dualexpo import data
    from dualexpo.evaluation.runner import ContrastVideo
    from dualexpo.scenes import expand_illumination, luminance, scale_contrast

    vid = data.synthetic_video(3, 2, (64, 32))
    m = float(np.median(luminance(vid[0].radiance_left)))
    for mode, fn in (("power", scale_contrast), ("illumination", expand_illumination)):
        w = ContrastVideo(vid, 2.0, mode=mode)
        assert len(w) == 2 and w.m == pytest.approx(m)
        np.testing.assert_array_equal(w[1].radiance_right, fn(vid[1].radiance_right, 2.0, m))
        np.testing.assert_array_equal(w[1].disparity_left, vid[1].disparity_left)  # geometry untouched
        # The wrapped video's labels and calibration carry through (the intervals resample by scene).
        assert w.labels["name"] == vid.labels["name"] and w.labels["contrast"] == {
            "k": 2.0,
            "mode": mode,
            "median": w.m,
        }
        assert w.calib is vid.calib
    with pytest.raises(InvalidValueError, match="mode"):
        ContrastVideo(vid, 2.0, mode="gamma")


def test_the_cache_key_follows_the_scenes():
    """Results computed on the scenes without street furniture are never reused for those with it
    (the weights' part of the key: test_the_cache_key_follows_the_weights_bytes)."""
    from dualexpo.evaluation.runner import settings_key

    assert settings_key(EvalConfig.quick()) != settings_key(EvalConfig.quick(furniture=False))
    assert settings_key(EvalConfig.quick()) == settings_key(EvalConfig.quick(furniture=True))


def test_sgbm_scores_every_pixel_and_searches_the_range_it_is_given(monkeypatch):
    """Unmatched pixels (SGBM's negative output) take the nearest match to their left in the row, the
    ones before a row's first match that first match, a row without any match 0; the search range is
    the given one rounded up to a multiple of 16 (the leftmost columns of a wider range have no match)."""
    import cv2

    from dualexpo.evaluation.sgbm import sgbm

    raw = np.array([[-16, -16, 32, -16, 48], [16, -16, -16, 64, -16], [-16, -16, -16, -16, -16]], np.int16)
    seen = {}

    class Fake:
        def compute(self, a, b):
            return raw

    def create(**kw):
        seen.update(kw)
        return Fake()

    monkeypatch.setattr(cv2, "StereoSGBM_create", create)
    img = np.zeros((3, 5, 3), np.uint8)
    d = sgbm(img, img, 70)
    np.testing.assert_array_equal(d, [[2, 2, 2, 2, 3], [1, 1, 1, 4, 4], [0, 0, 0, 0, 0]])
    assert seen["numDisparities"] == 80 and seen["minDisparity"] == 0


def test_traces_carry_each_pairs_error_and_the_panel_is_where_adecs_gap_is_widest(reference):
    """Issue 23: per-frame errors in the traces (the figure's fourth row) and the panel's pair chosen
    where ADEC's two exposures are furthest apart among the scored pairs. The tiny run scores one pair
    per video, where any choice is the widest: test_the_panel_is_the_scored_pair_with_the_widest_adec_gap
    checks the choice among several."""
    out = reference / "ref"
    traces = json.loads((out / "traces.json").read_text())
    res = json.loads((out / "results.json").read_text())
    for vid, tr in traces.items():
        errors = tr["errors"]
        assert set(errors) == set(res["table1"]), vid
        # The per-pair errors average to the video's share of Table 1 (2 videos, one scored pair each here).
        assert all(len(e) >= 1 and all(r["mae_px"] >= 0 for r in e) for e in errors.values())
        ad = {r["frame"]: r["exposure_ev"] for r in tr["controllers"]["adec"]}
        scored = [r["frame"] for r in errors["adec"]]
        widest = max(scored, key=lambda t: abs(ad[t + 1] - ad[t]))
        assert tr["panel_frame"] == widest
        assert tr["panel_gap_ev"] == pytest.approx(abs(ad[widest + 1] - ad[widest]), abs=1e-3)
    means = {c: np.mean([r["mae_px"] for tr in traces.values() for r in tr["errors"][c]]) for c in res["table1"]}
    for c, v in res["table1"].items():
        assert means[c] == pytest.approx(v["mae_px"], abs=1e-3), c


def test_the_panel_is_the_scored_pair_with_the_widest_adec_gap(monkeypatch):
    """Guards the panel's choice (issue 36: with one scored pair per video the narrowest gap passed
    too): a 14-frame video scored at every other pair from frame 0 (7 pairs) while ADEC's gap opens,
    0 to 1.5 EV; ADEC's last pair of frames is swapped with its fourth, so that the widest gap lies in
    the middle: the first, the last or the narrowest pair fails. The stereo method is a stand-in
    (zeros): only the choice is tested."""
    from dualexpo import data
    from dualexpo.evaluation import runner

    real = runner.run_controllers

    def widest_in_the_middle(*args, **kw):
        b, caps = real(*args, **kw)
        c = caps["adec"]
        for name in ("left", "right", "exposure_ev", "shutter_s", "gain", "branch", "updates"):
            x = getattr(c, name)
            x[6:8], x[12:14] = x[12:14], x[6:8]
        return b, caps

    monkeypatch.setattr(runner, "run_controllers", widest_in_the_middle)
    video = data.synthetic_video(0, 14, (64, 32))
    cfg = EvalConfig.quick(pair_stride=1, warmup=0, frames=14)

    def zeros(left, *args, **kw):
        return np.zeros(left.shape[:2], np.float32)

    out = runner._closed_loop(video, ("average", "adec"), cfg, 7, {"full": zeros}, 0, panel=True)
    ev = {r["frame"]: r["exposure_ev"] for r in out["traces"]["adec"]}
    scored = out["frames_evaluated"]
    gaps = {t: abs(ev[t + 1] - ev[t]) for t in scored}
    assert len(scored) == 7 and len({round(g, 3) for g in gaps.values()}) == 7, gaps
    widest = max(scored, key=gaps.get)
    assert widest not in (scored[0], scored[-1]) and gaps[widest] > min(gaps.values()) + 0.5, gaps
    assert out["panel_frame"] == widest, (out["panel_frame"], gaps)
    assert out["panel_gap_ev"] == pytest.approx(gaps[widest], abs=1e-3)
