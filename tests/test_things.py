"""The FlyingThings-style training world: the primitives' ray caster through the bindings, and the
rendered ground truth (disparity, occlusion, flow) checked against the images it belongs to."""

import json

import cv2
import numpy as np
import pytest

from dualexpo import _native, data
from dualexpo.data import things
from dualexpo.errors import DTypeError, InvalidValueError, ShapeError

SIZE = (160, 112)


def warp(img, map_x, map_y):
    return cv2.remap(
        img.astype(np.float32),
        map_x.astype(np.float32),
        map_y.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )


def away_from_edges(mask, disp):
    gy, gx = np.gradient(disp)
    edge = cv2.dilate(((np.abs(gx) + np.abs(gy)) > 1.0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    return mask & ~edge


def one(kind, to_local, param=0.0):
    return np.array([kind], np.uint8), np.asarray(to_local, np.float32)[None], np.array([param], np.float32)


def test_binding_hits_each_shape_where_computed_by_hand():
    o = np.zeros((1, 3), np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    # A sphere of radius 2 at z = 10 (local = (world - c) / 2): hit at t = 8.
    t, ids, _ = _native.cast_prims_first(*one(1, [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, -5]]), o, d)
    assert t[0] == pytest.approx(8.0) and ids[0] == 0
    # A torus (minor radius 0.25) at z = 5: the tube's outside at z = 3.75.
    t, ids, _ = _native.cast_prims_first(*one(3, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -5]], 0.25), o, d)
    assert t[0] == pytest.approx(3.75, abs=1e-3)
    # Segments: blocked only when the segment reaches the sphere.
    k, x, p = one(1, [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, -5]])
    hit = _native.cast_prims_any(k, x, p, o, np.repeat(d, 2, 0), np.array([7.9, 8.1], np.float32))
    assert hit.tolist() == [False, True]


def test_binding_refuses_bad_primitives_by_name():
    o = np.zeros((1, 3), np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    eye = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -5]]
    with pytest.raises(InvalidValueError, match="kinds"):
        _native.cast_prims_first(*one(7, eye), o, d)
    with pytest.raises(InvalidValueError, match="xforms"):
        _native.cast_prims_first(*one(0, np.zeros((3, 4))), o, d)
    with pytest.raises(InvalidValueError, match="params"):
        _native.cast_prims_first(*one(3, eye, 1.5), o, d)
    with pytest.raises(ShapeError, match="xforms"):
        _native.cast_prims_first(np.zeros(2, np.uint8), np.zeros((1, 3, 4), np.float32), np.zeros(2, np.float32), o, d)
    with pytest.raises(DTypeError, match="xforms"):
        _native.cast_prims_first(np.zeros(1, np.uint8), np.zeros((1, 3, 4)), np.zeros(1, np.float32), o, d)


@pytest.fixture(scope="module")
def scene_and_frames():
    scene = things.sample_scene(5, SIZE)
    return scene, things.render_scene(scene, 0), things.render_scene(scene, 1)


def test_disparity_is_the_geometry_and_the_right_view_agrees(scene_and_frames):
    scene, f0, _ = scene_and_frames
    d, z = f0["disparity_left"], f0["depth_left"]
    assert np.allclose(d, scene.focal_px * scene.baseline_m / z, rtol=1e-5)
    assert np.isfinite(d).all() and d.min() > 0  # the room encloses the rig: no sky
    h, w = d.shape
    v, u = np.mgrid[0:h, 0:w]
    ok = away_from_edges(~f0["occlusion_left"], d)
    assert ok.mean() > 0.3 and f0["occlusion_left"].mean() > 0.005
    # The right image warped by the left disparity is the left image (Lambertian, object-fixed textures).
    back = warp(f0["radiance_right"], u - d, v)
    rel = np.abs(back - f0["radiance_left"]).mean(2) / (f0["radiance_left"].mean(2) + 1e-3)
    assert np.median(rel[ok]) < 0.05, np.median(rel[ok])
    # And the occluded pixels fail that warp far more often.
    occ = f0["occlusion_left"]
    assert np.median(rel[occ]) > 3 * np.median(rel[ok])
    dr = warp(f0["disparity_right"], u - d, v)
    assert np.median(np.abs(dr - d)[ok]) < 0.05


def test_flow_carries_each_object_to_where_it_is_in_the_next_frame(scene_and_frames):
    scene, f0, f1 = scene_and_frames
    fl = f0["flow_left"]
    h, w = fl.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    view = things._view(scene, 0, 0.0)
    ids = view["ids"].reshape(h, w)
    objects = ids >= 2 if scene.info["window"] else ids >= 1  # not the room (or its window)
    ok = away_from_edges(~f0["flow_occlusion_left"], f0["disparity_left"])
    # Each point moved with its object; its depth in the next frame's camera, against what the
    # next frame's own (independent) ray casting sees where the flow lands.
    moved = view["points"].copy()
    for k, th in enumerate(scene.things):
        sel = view["ids"] == k
        (r0, c0), (r1, c1) = th.at(0), th.at(1)
        moved[sel] = (moved[sel] - c0) @ r0 @ r1.T + c1
    _, z1 = things._project(scene, 1, 0.0, moved)
    want = (scene.focal_px * scene.baseline_m / z1).reshape(h, w)
    back = warp(f1["disparity_left"], u + fl[..., 0], v + fl[..., 1])
    sel = ok & objects
    assert sel.sum() > 100
    rel = np.abs(back - want) / want
    assert np.median(rel[sel]) < 0.01 and np.percentile(rel[sel], 90) < 0.05, np.median(rel[sel])
    # The radiance too, where shading changes little (a small rotation).
    rb = warp(f1["radiance_left"], u + fl[..., 0], v + fl[..., 1])
    rr = np.abs(rb - f0["radiance_left"]).mean(2) / (f0["radiance_left"].mean(2) + 1e-3)
    assert np.median(rr[sel]) < 0.15, np.median(rr[sel])
    # Objects move on their own: their flow differs from the room's.
    room = ok & ~objects
    assert np.abs(np.median(fl[sel], 0) - np.median(fl[room], 0)).max() > 0.2


def test_scenes_are_seeded_and_span_ten_stops_or_more():
    a = things.render_scene(things.sample_scene(11, (64, 48)), 0)
    b = things.render_scene(things.sample_scene(11, (64, 48)), 0)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = things.render_scene(things.sample_scene(12, (64, 48)), 0)
    assert not np.array_equal(a["disparity_left"], c["disparity_left"])
    # The 0.1-99.9 % luminance range of most scenes exceeds an 8-bit camera's (about 48 dB) by far.
    from dualexpo.data.videogen import dynamic_range_db

    dr = [dynamic_range_db(things.render_scene(things.sample_scene(s, (96, 64)), 0)["radiance_left"]) for s in range(8)]
    assert np.median(dr) > 60.0, dr


def test_generate_things_split_and_its_refusals(tmp_path):
    st = data.generate(tmp_path, "things", videos=2, size=(64, 48), progress=False, workers=1)
    assert st["world"] == "things" and st["rendered_videos"] == 2
    ds = data.open_dataset(tmp_path, "things")
    assert len(ds) == 2 and len(ds[0]) == 2 and ds[0].labels["source"] == "things"
    done = json.loads((tmp_path / "things" / "video_00000" / "done.json").read_text())
    assert done["world"] == "things" and done["generator"] == things.VERSION
    # Resumes: nothing rendered again.
    assert data.generate(tmp_path, "things", videos=2, size=(64, 48), progress=False, workers=1)["rendered_videos"] == 0
    # Another size would render again: refused without overwrite.
    with pytest.raises(InvalidValueError, match="overwrite"):
        data.generate(tmp_path, "things", videos=2, size=(80, 48), progress=False, workers=1)
    with pytest.raises(InvalidValueError, match="frames"):
        data.generate(tmp_path, "things", videos=1, frames=3, size=(64, 48), progress=False, workers=1)
    with pytest.raises(InvalidValueError, match="world"):
        data.generate(tmp_path, "train", videos=1, size=(64, 48), progress=False, world="moon")


def test_moderate_lighting_is_the_same_scene_with_a_narrower_range():
    """The single-exposure pretraining's world: geometry, motion and textures as in the HDR scene,
    the lights' levels above the ambient in stops times 0.35."""
    from dualexpo.data.videogen import dynamic_range_db

    drs = {"hdr": [], "moderate": []}
    for s in range(6):
        out = {k: things.render_scene(things.sample_scene(s, (96, 64), k), 0) for k in drs}
        for k in ("disparity_left", "occlusion_left", "flow_left"):
            assert np.array_equal(out["hdr"][k], out["moderate"][k], equal_nan=True), k
        for k in drs:
            drs[k].append(dynamic_range_db(out[k]["radiance_left"]))
    # Lower in every scene, by 20 dB or more at the median.
    assert all(m < h for m, h in zip(drs["moderate"], drs["hdr"])), drs
    assert np.median(np.subtract(drs["hdr"], drs["moderate"])) > 20.0, drs
    assert things.sample_scene(3, (64, 48), "moderate").info["lighting"] == "moderate"
    with pytest.raises(InvalidValueError, match="lighting"):
        things.sample_scene(3, (64, 48), "dim")


def test_generate_the_moderate_split_records_its_world(tmp_path):
    st = data.generate(tmp_path, "things_moderate", videos=1, size=(64, 48), progress=False, workers=1)
    assert st["world"] == "things_moderate" and st["rendered_videos"] == 1
    done = json.loads((tmp_path / "things_moderate" / "video_00000" / "done.json").read_text())
    assert done["world"] == "things_moderate"
    v = data.open_dataset(tmp_path, "things_moderate")[0]
    ref = things.things_video(done["seed"], (64, 48), lighting="moderate")
    assert np.allclose(v[0].radiance_left, ref[0].radiance_left, rtol=1e-3)
    assert (
        data.generate(tmp_path, "things_moderate", videos=1, size=(64, 48), progress=False, workers=1)[
            "rendered_videos"
        ]
        == 0
    )
