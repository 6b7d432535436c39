"""Tests of the experiments' probes (``probes.py``): run with ``pytest experiments/`` (not part of the
product's suite)."""

import math

import pytest

from dualexpo.errors import InvalidValueError
from dualexpo.stereo import DualExposureStereo


def test_decompose_cross_checks_compare_and_partitions_by_gap(tmp_path):
    from dualexpo import data

    from probes import GAP_BINS, compare, decompose

    data.generate(tmp_path, "test", videos=1, frames=8, size=(128, 48), seed=5, progress=False)
    vids = list(data.open_dataset(tmp_path, "test"))
    model = DualExposureStereo.from_pretrained(precision="float32")
    res = decompose(vids, model, contrasts=(1.0, 2.0))
    assert res["all"]["images"] == 2 * 2  # frames 4 and 6 of one video at two contrasts
    assert sum(b["images"] for b in res["by_gap"].values()) == res["all"]["images"]
    assert set(res["by_gap"]) == {f"{lo}-{hi}" for lo, hi in GAP_BINS}
    one = res["by_contrast"]["1.0"]
    # The closed-loop rows are compare's (same seeds, same frames).
    ref = compare(vids, model)
    assert one["adec_dual"] == pytest.approx(ref["adec_dual"]["mae_px"], abs=1e-4)
    assert one["average_single"] == pytest.approx(ref["average_single"]["mae_px"], abs=1e-4)
    # compare's gap is ADEC's on the scored pairs, as decompose bins it.
    assert ref["adec_dual"]["gap_ev"] == pytest.approx(one["gap_ev"], abs=1e-3)
    assert "gap_ev" not in ref["average_single"] and ref["adec_dual"]["images"] == 2
    # The paired differences are the differences of the means (every image scored), one video.
    for k in ("average_single", "no_weights", "no_motion"):
        pair = ref["paired_mae_vs_adec_dual"][k]
        assert pair["mean"] == pytest.approx(ref[k]["mae_px"] - ref["adec_dual"]["mae_px"], abs=2e-4)
        assert pair["images"] == 2 and pair["groups"] == 1
    later = compare(vids, model, warmup=6)  # t = 6 only
    assert later["adec_dual"]["images"] == 1 and later["no_weights"]["images"] == 1
    # every=True scores t = 4, 5, 6 (frame 1 alternates between ADEC's exposures); t = 4 and 6 are the
    # pairs above, so the mean over three images is theirs and t = 5's.
    every = compare(vids, model, every=True)
    assert every["adec_dual"]["images"] == 3 and every["average_single"]["images"] == 3
    # Shares of pairs whose frame 1 is the brighter exposure: t = 5 adds none or one to t = 4 and 6's.
    added = 3 * every["adec_dual"]["frame1_brighter"] - 2 * ref["adec_dual"]["frame1_brighter"]
    assert min(abs(added), abs(added - 1.0)) < 1e-3  # (4-decimal means)
    assert every["no_motion"]["images"] == 3 and every["adec_dual"]["mae_px"] != ref["adec_dual"]["mae_px"]
    for key in (
        "adec_dual",
        "adec_gt_flow",
        "adec_same_frame",
        "adec_frame1",
        "single_b",
        "single_b-1",
        "single_b+1",
        "bracket_b-1_b+1",
    ):
        # The bins and the contrasts each partition the images: their weighted means are the overall one.
        for part in ("by_gap", "by_contrast"):
            groups = [g for g in res[part].values() if g["images"]]
            pooled = sum(g[key] * g["images"] for g in groups) / res["all"]["images"]
            assert pooled == pytest.approx(res["all"][key], abs=2e-4), (key, part)


def test_compare_resamples_a_real_scene_as_one_group(tmp_path):
    """Videos of one real scene (labels["scene"], as the Middlebury videos of several seeds) are one
    group of the paired intervals; videos without the label are one group each."""
    from dualexpo import data

    from probes import compare

    data.generate(tmp_path, "test", videos=1, frames=6, size=(96, 32), seed=5, progress=False)
    a, b = list(data.open_dataset(tmp_path, "test")) + list(data.open_dataset(tmp_path, "test"))
    model = DualExposureStereo.from_pretrained(precision="float32")
    apart = compare([a, b], model)["paired_mae_vs_adec_dual"]["no_weights"]
    assert apart["images"] == 2 and apart["groups"] == 2  # t = 4 of each video
    a.labels["scene"] = b.labels["scene"] = "Baby1"
    one = compare([a, b], model)["paired_mae_vs_adec_dual"]["no_weights"]
    assert one["images"] == 2 and one["groups"] == 1
    assert one["lo"] == one["hi"] == one["mean"] == apart["mean"]  # one group: every resample is the mean


def test_by_exposure_region_partitions_pixels_and_matches_compare(tmp_path):
    from dualexpo import data

    from probes import REGIONS, by_exposure_region, compare

    data.generate(tmp_path, "test", videos=1, frames=8, size=(128, 48), seed=5, progress=False)
    vids = list(data.open_dataset(tmp_path, "test"))
    model = DualExposureStereo.from_pretrained(precision="float32")
    res = by_exposure_region(vids, model, warmup=6)  # one scored image: t = 6
    f = vids[0][6]
    assert res["all"]["pixels"] == int(f.valid_left().sum()) == sum(res[r]["pixels"] for r in REGIONS)
    assert sum(res[r]["fraction"] for r in REGIONS) == pytest.approx(1.0, abs=1e-3)
    # With one image the pixel mean is compare's image mean.
    ref = compare(vids, model, warmup=6)
    for key in ("adec_dual", "no_weights", "average_single"):
        assert res["all"][key] == pytest.approx(ref[key]["mae_px"], abs=1e-3), key
        pooled = sum(res[r][key] * res[r]["pixels"] for r in REGIONS if res[r]["pixels"]) / res["all"]["pixels"]
        assert pooled == pytest.approx(res["all"][key], abs=1e-3), key
    assert {"adec_gt_flow", "no_weights_gt_flow"} <= set(res["all"])
    empty = [r for r in REGIONS if res[r]["pixels"] == 0]
    assert all(res[r]["adec_dual"] is None for r in empty)  # no pixels: no number, not NaN


def test_exposure_sensitivity_scores_offsets_and_brackets(tmp_path):
    from dualexpo import data

    from probes import exposure_sensitivity

    data.generate(tmp_path, "test", videos=1, frames=8, size=(128, 48), seed=5, progress=False)
    vids = list(data.open_dataset(tmp_path, "test"))
    model = DualExposureStereo.from_pretrained(precision="float32")
    res = exposure_sensitivity(
        vids, model, (("power", 1.0), ("illumination", 2.0)), offsets=(-2, 0, 2), brackets=((-2, 2),), frames=(4, 6, 99)
    )
    assert set(res) == {"power:1", "illumination:2"}
    for r in res.values():
        assert r["images"] == 2  # frames 4 and 6 (the video has no frame 99)
        # Longer exposures: fewer dark pixels, more clipped ones.
        assert r["dark_%_-2"] >= r["dark_%_+0"] >= r["dark_%_+2"]
        assert r["clipped_%_-2"] <= r["clipped_%_+0"] <= r["clipped_%_+2"]
        assert all(
            math.isfinite(r[k]) and r[k] >= 0 for k in ("single_+0", "bracket_-2/+2_feature", "bracket_-2/+2_image")
        )
    # Widening the illumination about the median pushes more of the scene out of b's range.
    wide, plain = res["illumination:2"], res["power:1"]
    assert wide["dark_%_+0"] + wide["clipped_%_+0"] > plain["dark_%_+0"] + plain["clipped_%_+0"]
    with pytest.raises(InvalidValueError, match="expansions"):
        exposure_sensitivity(vids, model, (("gamma", 2.0),))
