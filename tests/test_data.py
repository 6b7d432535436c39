import json
import math
import shutil

import cv2
import numpy as np
import pytest

from dualexpo import capture, control, data
from dualexpo.data import io
from dualexpo.data.render import Box, Pose, Rig, Scene, Sky, render_frame
from dualexpo.data.synthetic import TIMES, build_scene, sample_spec
from dualexpo.data.textures import bank
from dualexpo.errors import InvalidValueError

RIG = Rig(width=240, height=96)


def day_scene(moving=0.0):
    """A street with a box in front, lit by a fixed sun (no glints, so radiance is view-independent)."""
    boxes = [
        Box([-1.5, -0.5, 14.0], [1.0, 1.5, 16.0], texture=1, tex_scale_m=1.5, velocity=(moving, 0.0, 0.0)),
        Box([6.0, -8.0, 0.0], [12.0, 1.5, 60.0], texture=4, tex_scale_m=3.0),
        Box([-12.0, -6.0, 5.0], [-6.0, 1.5, 40.0], texture=9, tex_scale_m=4.0),
    ]
    return Scene(boxes=boxes, sky=Sky(sun_dir=(0.4, -0.8, 0.3)), textures=bank(5))


def warp(img, map_x, map_y):
    return cv2.remap(
        img.astype(np.float32),
        map_x.astype(np.float32),
        map_y.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def interior(mask, depth):
    """Pixels away from depth edges (bilinear interpolation mixes surfaces there)."""
    gz = np.abs(np.gradient(np.where(np.isfinite(depth), depth, 1e3))[1]) + np.abs(
        np.gradient(np.where(np.isfinite(depth), depth, 1e3))[0]
    )
    edge = (
        cv2.dilate((gz > 0.05 * np.where(np.isfinite(depth), depth, 1e3)).astype(np.uint8), np.ones((5, 5), np.uint8))
        > 0
    )
    return mask & ~edge


def test_depth_is_the_geometry():
    fr = render_frame(day_scene(), RIG, Pose((0.0, 0.0, 0.0)), Pose((0.0, 0.0, 1.0)), 0)
    z = fr["depth_left"]
    f, cy = RIG.focal_px, RIG.cy
    # The box's front face at z = 14 m, straight ahead.
    u, v = RIG.width // 2, int(cy)
    assert z[v, u] == pytest.approx(14.0, rel=1e-5)
    # Ground rows below the horizon: z = f * 1.5 / (v - cy) where the ground is seen.
    v = RIG.height - 1
    assert z[v, 5] == pytest.approx(f * 1.5 / (v - cy), rel=1e-4)
    # Disparity = f B / z; the sky at infinity has disparity 0.
    d = fr["disparity_left"]
    fin = np.isfinite(z)
    assert np.allclose(d[fin], f * RIG.baseline_m / z[fin], rtol=1e-5)
    assert (d[~fin] == 0).all() and (~fin).any()


def test_right_radiance_warped_by_left_disparity_reproduces_the_left():
    fr = render_frame(day_scene(), RIG, Pose((0.5, 0.0, 2.0)), Pose((0.5, 0.0, 3.0)), 0)
    d = fr["disparity_left"]
    v, u = np.mgrid[0 : RIG.height, 0 : RIG.width]
    back = warp(fr["radiance_right"], u - d, v)
    ok = interior(~fr["occlusion_left"], fr["depth_left"])
    rel = np.abs(back - fr["radiance_left"]).mean(2) / (fr["radiance_left"].mean(2) + 1e-3)
    assert ok.mean() > 0.5
    assert np.median(rel[ok]) < 0.02 and np.percentile(rel[ok], 90) < 0.15, (
        np.median(rel[ok]),
        np.percentile(rel[ok], 90),
    )
    # The masks are not empty, and where they flag pixels the warp fails far more often.
    occ = fr["occlusion_left"]
    assert occ.mean() > 0.01
    assert np.median(rel[interior(occ, fr["depth_left"]) | occ]) > 3 * np.median(rel[ok])
    # The right disparity agrees with the left one at corresponding pixels.
    dr = warp(fr["disparity_right"], u - d, v)
    assert np.median(np.abs(dr - d)[ok]) < 0.05


def test_flow_warps_the_next_frame_onto_this_one():
    scene = day_scene(moving=0.2)
    p0, p1, p2 = Pose((0.5, 0.0, 2.0), 0.0), Pose((0.5, 0.0, 2.8), 0.01), Pose((0.5, 0.0, 3.6), 0.02)
    f0 = render_frame(scene, RIG, p0, p1, 0)
    f1 = render_frame(scene, RIG, p1, p2, 1)
    for view in ("left", "right"):
        fl = f0[f"flow_{view}"]
        v, u = np.mgrid[0 : RIG.height, 0 : RIG.width]
        back = warp(f1[f"radiance_{view}"], u + fl[..., 0], v + fl[..., 1])
        ok = interior(~f0[f"flow_occlusion_{view}"], f0[f"depth_{view}"])
        rel = np.abs(back - f0[f"radiance_{view}"]).mean(2) / (f0[f"radiance_{view}"].mean(2) + 1e-3)
        assert ok.mean() > 0.4
        assert np.median(rel[ok]) < 0.03 and np.percentile(rel[ok], 90) < 0.2, (view, np.median(rel[ok]))
    # The box's own motion (0.2 m/frame sideways at 12-14 m) adds about f 0.2 / z ~ 3 px of flow on its
    # pixels and nothing elsewhere, compared with the same scene standing still.
    still = render_frame(day_scene(moving=0.0), RIG, p0, p1, 0)
    dx = f0["flow_left"][..., 0] - still["flow_left"][..., 0]
    moved = np.abs(dx) > 0.5
    assert moved.any() and np.median(dx[moved]) == pytest.approx(RIG.focal_px * 0.2 / 12.0, rel=0.25)
    assert np.abs(dx[~moved]).max() < 1e-3


def test_videos_are_deterministic_per_seed():
    a = data.synthetic_video(11, 2, (96, 32))
    b = data.synthetic_video(11, 2, (96, 32))
    c = data.synthetic_video(12, 2, (96, 32))
    assert a.labels == b.labels
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.radiance_left, fb.radiance_left) and np.array_equal(fa.flow_right, fb.flow_right)
    assert not np.array_equal(a[0].radiance_left, c[0].radiance_left)


def test_scene_mix_matches_the_paper():
    tod = [sample_spec(s, 20).time_of_day for s in range(600)]
    for name, share in TIMES:
        assert abs(tod.count(name) / len(tod) - share) < 0.06, (name, tod.count(name))


def _seed_with(event, tod=None):
    for s in range(500):
        spec = sample_spec(s, 16)
        if any(e == event for e, _ in spec.events) and (tod is None or spec.time_of_day == tod):
            return s, dict(spec.events)[event]
    raise AssertionError(event)


def test_tunnel_entry_darkens_the_view_and_night_has_over_120_db():
    s, f = _seed_with("tunnel_entry", "day")
    vid = data.synthetic_video(s, 16, (160, 48))
    mean = [float(fr.radiance_left.mean()) for fr in vid]
    assert max(mean[: max(1, f - 2)]) > 4 * min(mean[f + 2 :]), (f, mean)
    s, _ = _seed_with("oncoming_headlights", "night")
    vid = data.synthetic_video(s, 8, (160, 48))
    assert max(vid.labels["dr_db"]) > 120, vid.labels["dr_db"]


def test_loader_round_trips_every_file(tmp_path):
    vid = data.synthetic_video(3, 2, (64, 24), name="video_00000")
    data.write_video(tmp_path / "s" / "video_00000", vid)
    ds = data.open_dataset(tmp_path / "s")
    got = ds[0]
    assert len(ds) == 1 and len(got) == 2 and got.calib == vid.calib and got.labels == vid.labels
    for a, b in zip(vid, got):
        np.testing.assert_allclose(b.radiance_left, a.radiance_left.astype(np.float16), rtol=0)
        for k in (
            "disparity_left",
            "disparity_right",
            "flow_left",
            "flow_right",
            "occlusion_left",
            "occlusion_right",
            "flow_occlusion_left",
            "flow_occlusion_right",
        ):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
        assert b.radiance_left.dtype == np.float32 and b.flow_left.shape == (24, 64, 2)
    f = got[0]
    assert np.allclose(
        f.depth_left[np.isfinite(f.depth_left)],
        (f.calib.focal_px * f.calib.baseline_m / f.disparity_left)[np.isfinite(f.depth_left)],
    )
    # PFM: Middlebury convention, bottom-up rows; big-endian files read too.
    m = np.arange(12, dtype=np.float32).reshape(3, 4)
    io.write_pfm(tmp_path / "m.pfm", m)
    raw = (tmp_path / "m.pfm").read_bytes()
    assert raw.startswith(b"Pf\n4 3\n-1.0\n") and np.frombuffer(raw[-16:], "<f4").tolist() == [0, 1, 2, 3]
    (tmp_path / "b.pfm").write_bytes(b"Pf\n4 3\n1.0\n" + np.ascontiguousarray(m[::-1]).astype(">f4").tobytes())
    assert np.array_equal(io.read_pfm(tmp_path / "b.pfm"), m)


def test_bad_paths_and_corrupt_files_give_clear_errors(tmp_path):
    with pytest.raises(InvalidValueError, match="path"):
        data.open_dataset(tmp_path / "nothing")
    vid = data.synthetic_video(4, 1, (32, 16), name="video_00000")
    d = tmp_path / "s" / "video_00000"
    data.write_video(d, vid)
    pfm = d / "000000" / "disparity_left.pfm"
    pfm.write_bytes(pfm.read_bytes()[:100])
    with pytest.raises(io.DataFormatError, match="truncated PFM"):
        data.open_dataset(tmp_path / "s")[0][0]
    (d / "000000" / "flow_left.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(io.DataFormatError, match="flow_left.npy"):
        io.read_npy(d / "000000" / "flow_left.npy")
    (d / "calib.json").write_text("{not json")
    with pytest.raises(io.DataFormatError, match="corrupt JSON"):
        data.Video.open(d)
    (d / "calib.json").write_text(json.dumps({"width": 32}))
    with pytest.raises(io.DataFormatError, match="focal_px"):
        data.Video.open(d)
    (d / "done.json").unlink()
    with pytest.raises(io.DataFormatError, match="incomplete"):
        data.Video.open(d)
    with pytest.raises(InvalidValueError, match="size"):
        data.dataset.parse_size("1280by384")


def test_generation_resumes_to_the_same_result(tmp_path):
    full = data.generate(tmp_path / "a", "train", videos=3, frames=2, size=(48, 16), workers=2, progress=False)
    assert full["rendered_videos"] == 3 and full["bytes_per_frame"] > 0
    # A run killed mid-video: one video without done.json and a frame missing.
    data.generate(tmp_path / "b", "train", videos=3, frames=2, size=(48, 16), workers=1, progress=False)
    v1 = tmp_path / "b" / "train" / "video_00001"
    (v1 / "done.json").unlink()
    shutil.rmtree(v1 / "000001")
    assert len(data.open_dataset(tmp_path / "b", "train")) == 2
    again = data.generate(tmp_path / "b", "train", videos=3, frames=2, size=(48, 16), workers=1, progress=False)
    assert (again["rendered_videos"], again["skipped_videos"]) == (1, 2)
    a, b = data.open_dataset(tmp_path / "a", "train"), data.open_dataset(tmp_path / "b", "train")
    for va, vb in zip(a, b):
        assert va.labels == vb.labels
        assert np.array_equal(va[1].radiance_right, vb[1].radiance_right)


def test_generation_refuses_a_folder_of_another_seed(tmp_path):
    """A split rendered with seed 5 is not taken for seed 6's (nor deleted): a named error; each
    video's done.json records its seed, so a video of another seed is rendered again even where the
    split's generation.json is gone."""
    kw = dict(videos=2, frames=2, size=(48, 16), workers=1, progress=False)
    data.generate(tmp_path, "test", seed=5, **kw)
    before = data.open_dataset(tmp_path, "test")[0][1].radiance_left.copy()
    with pytest.raises(InvalidValueError, match="seed"):
        data.generate(tmp_path, "test", seed=6, **kw)
    assert np.array_equal(data.open_dataset(tmp_path, "test")[0][1].radiance_left, before)  # nothing lost
    assert data.generate(tmp_path, "test", seed=5, **kw)["skipped_videos"] == 2  # the same seed resumes
    (tmp_path / "test" / "generation.json").unlink()
    with pytest.raises(InvalidValueError, match="overwrite"):  # finished videos of seed 5: kept unless asked
        data.generate(tmp_path, "test", seed=6, **kw)
    again = data.generate(tmp_path, "test", seed=6, overwrite=True, **kw)
    assert again["rendered_videos"] == 2
    assert not np.array_equal(data.open_dataset(tmp_path, "test")[0][1].radiance_left, before)


def test_closed_loop_capture_with_every_controller():
    vid = data.synthetic_video(5, 6, (96, 32))
    for name in ("adec", "average", "gradient", "fixed_dual"):
        ctl = control.make(name)
        commanded = []
        real_next = ctl.exposure_for_next_frame
        ctl.exposure_for_next_frame = lambda: commanded.append(real_next()) or commanded[-1]
        cap = capture.run(vid, ctl)
        assert len(cap) == 6 and cap.left[0].dtype == np.uint8 and cap.left[0].shape == (32, 96, 3)
        # Frame t is captured at the exposure the controller set for it, and the controller is told so.
        assert cap.exposure_ev == pytest.approx(commanded)
        assert [u.exposure_ev for u in cap.updates] == cap.exposure_ev
        if name == "adec":  # a step completes each pair
            assert [b is None for b in cap.branch] == [True, False] * 3
            assert all(b in ("diverge", "hold", "skewness") for b in cap.branch[1::2])
        else:
            assert cap.branch == [name] * 6
        assert all(math.isfinite(e) for e in cap.exposure_ev) and len(cap.table()) == 6
    fixed = capture.run(vid[:2], control.FixedDual(-1.0, 1.0))
    assert fixed.exposure_ev == [-1.0, 1.0] and fixed.left[1].mean() > fixed.left[0].mean()
    # Both views of a frame share its exposure: the brighter frame is brighter in the right view too.
    assert fixed.right[1].mean() > fixed.right[0].mean()


def test_middlebury_videos_have_exact_motion_and_ground_truth():
    vids = data.middlebury_videos(frames=6, scenes=None)
    if not vids:
        pytest.skip("shared/data/middlebury2006_thirdsize is absent here")
    v = vids[0]
    f0, f1 = v[0], v[1]  # before the window switches on: same light, shifted crop
    fl = f0.flow_left
    dx, dy = int(fl[0, 0, 0]), int(fl[0, 0, 1])
    assert (fl[..., 0] == dx).all() and (fl[..., 1] == dy).all()
    h, w = f0.disparity_left.shape
    ys, xs = slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx))
    yt, xt = slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx))
    assert np.array_equal(f0.radiance_left[ys, xs], f1.radiance_left[yt, xt])
    assert np.array_equal(np.isinf(f0.disparity_left[ys, xs]), np.isinf(f1.disparity_left[yt, xt]))
    assert v.labels["dr_db"][-1] > v.labels["dr_db"][0] + 10  # the window switched on
    assert 50 < v.labels["dr_db"][0] and v.labels["dr_db"][-1] < 110  # 10-16+ stops with the reflectance
    assert f0.valid_left().mean() > 0.5 and np.nanmax(np.where(f0.valid_left(), f0.disparity_left, np.nan)) < 80


def test_torch_pairs_and_cli(tmp_path, capsys):
    import torch

    from dualexpo import cli
    from dualexpo.data.torch import StereoPairs

    assert (
        cli.main(
            [
                "dataset",
                "generate",
                "--split",
                "test",
                "--videos",
                "2",
                "--frames",
                "3",
                "--size",
                "64x32",
                "--out",
                str(tmp_path),
                "--no-progress",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    assert "bytes/frame" in capsys.readouterr().out
    ds = data.open_dataset(tmp_path, "test")
    pairs = StereoPairs(ds, crop=(16, 32), seed=1)
    assert len(pairs) == 4
    item = pairs[0]
    assert item["radiance_left_1"].shape == (3, 16, 32) and item["disparity"].shape == (1, 16, 32)
    assert item["valid"].dtype == torch.bool and item["flow_12"].shape == (2, 16, 32)
    assert torch.equal(pairs[0]["radiance_left_2"], StereoPairs(ds, crop=(16, 32), seed=1)[0]["radiance_left_2"])
    assert cli.main(["dataset", "show", str(tmp_path / "test"), "--frame", "1", "--out", str(tmp_path / "s.png")]) == 0
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


def test_cars_in_the_ego_lane_stay_ahead():
    """Seed 1's test video 7 drove into a slower car in its lane (a box 1 m away filled the view)."""
    from dualexpo.data.dataset import _video_seed
    from dualexpo.data.render import Rig
    from dualexpo.data.synthetic import build_scene, sample_spec

    for seed in [_video_seed(1, i) for i in range(12)] + list(range(20)):
        rig = Rig(width=64, height=32)
        spec = sample_spec(seed, 40, rig.fps)
        scene = build_scene(spec, rig)
        for b in scene.boxes:
            if b.kind == "car" and abs(float(b.lo[0]) + 0.9 - 1.8) < 1e-6:
                for f in range(spec.frames + 1):
                    gap = float(b.lo[2]) + float(b.velocity[2]) * f - spec.speed_m_per_frame * f
                    assert gap >= 7.9, (seed, f, gap)


def test_generation_renders_again_what_another_version_or_size_made(tmp_path):
    a = data.generate(tmp_path, "train", videos=1, frames=2, size=(48, 16), workers=1, progress=False)
    assert a["rendered_videos"] == 1
    assert (
        data.generate(tmp_path, "train", videos=1, frames=2, size=(48, 16), workers=1, progress=False)["skipped_videos"]
        == 1
    )
    b = data.generate(tmp_path, "train", videos=1, frames=1, size=(64, 16), workers=1, progress=False, overwrite=True)
    assert b["rendered_videos"] == 1
    v = data.open_dataset(tmp_path, "train")[0]
    assert len(v) == 1 and v.calib.width == 64
    done = tmp_path / "train" / "video_00000" / "done.json"
    done.write_text('{"frames": 1}')  # an older renderer's marker
    kw = dict(videos=1, frames=1, size=(64, 16), workers=1, progress=False)
    with pytest.raises(InvalidValueError, match="overwrite"):
        data.generate(tmp_path, "train", **kw)
    assert data.generate(tmp_path, "train", overwrite=True, **kw)["rendered_videos"] == 1


def test_street_furniture_adds_kerbside_objects_and_leaves_the_rest_of_the_scene():
    from dualexpo.data.synthetic import street_furniture

    rig = Rig(width=64, height=32)
    for seed in range(6):
        spec = sample_spec(seed, 20, rig.fps)
        with_f = build_scene(spec, rig)
        without = build_scene(spec, rig, furniture=False)
        old = [(tuple(b.lo), tuple(b.hi), b.kind) for b in without.boxes]
        new = [(tuple(b.lo), tuple(b.hi), b.kind) for b in with_f.boxes]
        extra = [b for b in new if b not in old]
        # Every box of the old scene is still there, the additions are furniture on the kerbs.
        assert all(b in new for b in old) and len(extra) >= 10, (seed, len(extra))
        assert {b[2] for b in extra} <= {"bollard", "bin", "pedestrian", "sign", "hedge", "kiosk"}
        for lo, hi, kind in extra:
            cx = (lo[0] + hi[0]) / 2
            assert 3.2 <= abs(cx) <= 5.7 and hi[1] == pytest.approx(1.5) or kind == "sign", (lo, hi, kind)
        # Deterministic per seed (a rebuilt scene has the same furniture), different across seeds.
        assert new == [(tuple(b.lo), tuple(b.hi), b.kind) for b in build_scene(spec, rig).boxes]
        other = street_furniture(sample_spec(seed + 100, 20, rig.fps), 100.0, 18)
        assert [(b.lo, b.hi) for b in other] != [(b.lo, b.hi) for b in street_furniture(spec, 100.0, 18)]
    # A video records which scenes it shows, and rendering with furniture changes the depth.
    a = data.synthetic_video(3, 1, (160, 48))
    b = data.synthetic_video(3, 1, (160, 48), furniture=False)
    assert a.labels["furniture"] is True and b.labels["furniture"] is False
    da, db = a[0].depth_left, b[0].depth_left
    # isclose treats the sky (inf in both) as equal, where a plain difference gives inf - inf = NaN.
    changed = ~np.isclose(da, db, rtol=0.0, atol=0.5)
    assert changed.mean() > 0.005 and np.all(da[changed] < db[changed] + 1e-6)


def test_generation_keeps_the_scenes_it_was_asked_for(tmp_path):
    kw = dict(videos=1, frames=1, size=(48, 16), workers=1, progress=False)
    assert data.generate(tmp_path, "train", **kw)["rendered_videos"] == 1
    done = tmp_path / "train" / "video_00000" / "done.json"
    assert json.loads(done.read_text())["furniture"] is True
    # Asking for the scenes without furniture renders again, and a version-2 render of those is reused.
    assert data.generate(tmp_path, "train", furniture=False, overwrite=True, **kw)["rendered_videos"] == 1
    d = json.loads(done.read_text())
    assert d["furniture"] is False
    d.pop("furniture")
    d["generator"] = 2
    done.write_text(json.dumps(d))
    assert data.generate(tmp_path, "train", furniture=False, **kw)["skipped_videos"] == 1
    assert data.generate(tmp_path, "train", overwrite=True, **kw)["rendered_videos"] == 1
    # A bad value is refused before anything is written.
    with pytest.raises(InvalidValueError, match="furniture"):
        data.generate(tmp_path / "fresh", "train", furniture="yes", **kw)
    assert not (tmp_path / "fresh").exists()


def test_generate_never_deletes_finished_videos_of_other_settings_unasked(tmp_path):
    """A second generate into the folder with another frame count (or size) would delete the finished
    videos to render them again: that is a named error and the files stay, unless overwrite
    (--overwrite) asks for it (issue 26, item 1)."""
    from dualexpo.cli import main
    from dualexpo.data import generate

    generate(tmp_path, "test", videos=1, frames=2, size=(64, 32), seed=5, progress=False)
    video = tmp_path / "test" / "video_00000"
    before = sorted(p.name for p in video.rglob("*"))
    for change in ({"frames": 1}, {"size": (96, 32)}):
        with pytest.raises(InvalidValueError, match="overwrite"):
            generate(tmp_path, "test", videos=1, progress=False, seed=5, **{"frames": 2, "size": (64, 32), **change})
        assert sorted(p.name for p in video.rglob("*")) == before
    args = [
        "dataset",
        "generate",
        "--split",
        "test",
        "--videos",
        "1",
        "--frames",
        "1",
        "--size",
        "64x32",
        "--seed",
        "5",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main(args) != 0 and sorted(p.name for p in video.rglob("*")) == before
    assert main([*args, "--overwrite"]) == 0
    assert len(list(data.open_dataset(tmp_path, "test"))[0]) == 1  # rendered again, as asked


def test_the_loader_refuses_corrupt_data(tmp_path):
    """A PFM of no byte order, a mask of another size, radiance of another dtype, a video shorter
    than its record, an infinite focal length: named errors; negative disparities are not valid."""
    data.generate(tmp_path, "test", videos=1, frames=2, size=(64, 32), progress=False, workers=1)
    root = tmp_path / "test" / "video_00000"

    def fresh():
        return data.open_dataset(tmp_path, "test")[0]

    # PFM scale 0 or NaN: its sign is the byte order.
    pfm = root / "000000" / "disparity_left.pfm"
    good = pfm.read_bytes()
    for scale in (b"0", b"nan"):
        head, rest = good.split(b"\n", 2)[:2], good.split(b"\n", 3)[3]
        pfm.write_bytes(b"\n".join(head + [scale, rest]))
        with pytest.raises(io.DataFormatError, match="scale"):
            io.read_pfm(pfm)
    pfm.write_bytes(good)
    # A (1, W) occlusion mask.
    m = root / "000000" / "occlusion_left.png"
    keep = m.read_bytes()
    cv2.imwrite(str(m), np.zeros((1, 64), np.uint8))
    with pytest.raises(io.DataFormatError, match="mask"):
        fresh()[0]
    m.write_bytes(keep)
    # Radiance of another dtype.
    r = root / "000000" / "radiance_left.npy"
    keep = r.read_bytes()
    np.save(r, np.zeros((32, 64, 3), bool))
    with pytest.raises(io.DataFormatError, match="dtype"):
        fresh()[0]
    r.write_bytes(keep)
    # A deleted last frame folder.
    shutil.move(str(root / "000001"), str(tmp_path / "moved"))
    with pytest.raises(io.DataFormatError, match="2 frames"):
        fresh()
    shutil.move(str(tmp_path / "moved"), str(root / "000001"))
    # An infinite focal length.
    calib = json.loads((root / "calib.json").read_text())
    (root / "calib.json").write_text(json.dumps({**calib, "focal_px": "inf"}))
    with pytest.raises(io.DataFormatError, match="finite"):
        fresh()
    (root / "calib.json").write_text(json.dumps(calib))
    # Negative disparities are not valid ground truth.
    f = fresh()[0]
    f.disparity_left[0, :5] = -3.0
    assert not f.valid_left()[0, :5].any()


def test_middlebury_split_resumes_and_never_replaces_finished_work(tmp_path, capsys):
    """`dataset generate --split middlebury` keeps a finished video of the same settings, refuses
    (exit 2, nothing touched) to replace one of other settings without --overwrite, and honours
    --videos (the first N scenes) and --overwrite (no frame of the old video stays); --size, zero or
    too many videos, zero frames and a negative seed are usage errors."""
    from dualexpo import cli
    from dualexpo.data.middlebury import scene_names

    if not scene_names():
        pytest.skip("shared/data/middlebury2006_thirdsize is absent here")
    base = ["dataset", "generate", "--split", "middlebury", "--out", str(tmp_path), "--no-progress"]
    assert cli.main(base + ["--videos", "1", "--frames", "2"]) == 0
    made = sorted((tmp_path / "middlebury").iterdir())
    assert len(made) == 1 and io.read_json(made[0] / "done.json")["frames"] == 2
    stamp = (made[0] / "000001" / "radiance_left.npy").stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(base + ["--videos", "1", "--frames", "2"]) == 0  # the same: kept
    assert "0 videos rendered, 1 already done" in capsys.readouterr().out
    assert cli.main(base + ["--videos", "1", "--frames", "1"]) == 2  # other frames: refused
    assert "--overwrite" in capsys.readouterr().err
    assert (made[0] / "000001" / "radiance_left.npy").stat().st_mtime_ns == stamp
    assert cli.main(base + ["--videos", "1", "--frames", "1", "--overwrite"]) == 0
    assert io.read_json(made[0] / "done.json")["frames"] == 1 and not (made[0] / "000001").exists()
    for bad in (["--videos", "0"], ["--videos", "99"], ["--frames", "0"], ["--seed", "-1"], ["--size", "64x64"]):
        assert cli.main(base + bad) == 2, bad
        assert "Traceback" not in capsys.readouterr().err


def test_sigint_stops_a_rendering_pool_promptly_and_quietly(tmp_path):
    """Issue 36 row 17: SIGINT to ``dataset generate --workers 2`` rendered every remaining video before
    exiting, and a Ctrl-C to the process group printed each worker's traceback. Now the workers ignore
    SIGINT, the parent terminates them: exit 130 within a second or two, one line, the finished
    videos kept (a rerun resumes them)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    # Enough videos that the run is still rendering when the signal comes, however fast the machine.
    cmd = [sys.executable, "-m", "dualexpo.cli", "dataset", "generate", "--split", "train", "--videos", "400"]
    cmd += ["--frames", "12", "--size", "192x64", "--workers", "2", "--out", str(tmp_path), "--no-progress"]
    # The run starts with SIGINT at its default even where this test's own process ignores it (a
    # background job of a non-interactive shell does; a program keeps an ignored SIGINT ignored).
    p = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    root = tmp_path / "train"
    try:
        t0 = time.monotonic()
        while not list(root.glob("video_*/done.json")) and time.monotonic() - t0 < 120:
            time.sleep(0.1)
        assert list(root.glob("video_*/done.json")), "no video finished in 2 minutes"
        os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
        t1 = time.monotonic()
        out, err = p.communicate(timeout=60)
        waited = time.monotonic() - t1
    finally:  # a run that did not stop must not outlive the test
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    finished = len(list(root.glob("video_*/done.json")))
    assert p.returncode == 130, (p.returncode, err)
    assert waited < 5.0, f"took {waited:.1f} s to stop"
    assert "Traceback" not in err and err.strip().count("\n") == 0, err
    assert 1 <= finished < 400


def test_the_worlds_default_size_is_one_setting_for_the_api_and_the_cli(tmp_path):
    """Issue 37: ``data.generate(out, "things")`` rendered 1280x384 while the CLI rendered 448x320; both
    now take ``dataset.WORLD_SIZE``."""
    from dualexpo.cli import main
    from dualexpo.data.dataset import WORLD_SIZE

    st = data.generate(tmp_path / "api", "things", videos=1, workers=1, progress=False)
    assert tuple(st["size"]) == WORLD_SIZE["things"] == (448, 320)
    assert (
        main(
            [
                "dataset",
                "generate",
                "--split",
                "things",
                "--videos",
                "1",
                "--workers",
                "1",
                "--no-progress",
                "--out",
                str(tmp_path / "cli"),
            ]
        )
        == 0
    )
    done = json.loads((tmp_path / "cli" / "things" / "generation.json").read_text())
    assert tuple(done["size"]) == WORLD_SIZE["things"]
