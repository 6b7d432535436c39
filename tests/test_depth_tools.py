"""`dualexpo depth` and its file formats (issue 23): calibrations from Middlebury, KITTI and OpenCV
files checked by hand, depth in metres, KITTI 16-bit PNG, PLY point clouds, 16-bit input, pictures
with a colour bar, and sequences from folders, globs and side-by-side videos."""

import json

import cv2
import numpy as np
import pytest

from dualexpo import depthio
from dualexpo.cli import main
from dualexpo.data.io import DataFormatError, read_npy, read_pfm
from dualexpo.errors import InvalidValueError

MIDDLEBURY = """cam0=[713.189 0 356.021; 0 713.189 238.263; 0 0 1]
cam1=[713.189 0 387.361; 0 713.189 238.263; 0 0 1]
doffs=31.34
baseline=178.089
width=707
height=481
"""
KITTI = (
    "calib_time: 09-Jan-2012 13:57:47\n"
    "P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 "
    "2.163791e-01 0 0 1 2.745884e-03\n"
    "P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 "
    "2.199936e+00 0 0 1 2.729905e-03\n"
)


def test_calibrations_by_hand(tmp_path):
    p = tmp_path / "calib.txt"
    p.write_text(MIDDLEBURY)
    c = depthio.read_calib(p)
    assert (c.focal_px, c.cx, c.cy, c.doffs) == (713.189, 356.021, 238.263, 31.34)
    assert c.baseline_m == pytest.approx(0.178089)
    # Z = f B / (d + doffs): d = 40 px -> 713.189 * 0.178089 / 71.34 m.
    assert depthio.depth_m(np.array([[40.0]]), c)[0, 0] == pytest.approx(713.189 * 0.178089 / 71.34, rel=1e-6)
    k = tmp_path / "calib_cam_to_cam.txt"
    k.write_text(KITTI)
    c = depthio.read_calib(k)
    # B = (P2[0, 3] - P3[0, 3]) / f = (44.85728 + 339.5242) / 721.5377 = 0.5327 m (KITTI's 0.54 m rig).
    assert c.focal_px == pytest.approx(721.5377) and c.baseline_m == pytest.approx(384.38148 / 721.5377)
    assert (c.cx, c.cy, c.doffs) == (pytest.approx(609.5593), pytest.approx(172.854), 0.0)
    y = tmp_path / "stereo.yaml"
    fs = cv2.FileStorage(str(y), cv2.FILE_STORAGE_WRITE)
    fs.write("K", np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]))
    fs.write("T", np.array([[-120.0], [0.0], [0.0]]))
    fs.write("T_unit_m", 0.001)
    fs.release()
    c = depthio.read_calib(y)
    assert (c.focal_px, c.cx, c.cy) == (500.0, 320.0, 240.0) and c.baseline_m == pytest.approx(0.12)
    j = tmp_path / "stereo.json"
    j.write_text(json.dumps({"focal_px": 400.0, "baseline_m": 0.1, "cx": 10.0, "cy": 8.0}))
    c = depthio.read_calib(j)
    assert (c.focal_px, c.baseline_m, c.cx, c.cy) == (400.0, 0.1, 10.0, 8.0)
    bad = tmp_path / "bad.txt"
    bad.write_text("hello\n")
    with pytest.raises(DataFormatError, match="bad.txt"):
        depthio.read_calib(bad)
    j.write_text(json.dumps({"focal_px": 400.0, "baseline_m": -0.1, "cx": 10.0, "cy": 8.0}))
    with pytest.raises(InvalidValueError, match="baseline_m"):
        depthio.read_calib(j)
    with pytest.raises(InvalidValueError, match="does not exist"):
        depthio.read_calib(tmp_path / "none.txt")


def test_kitti_png_ply_and_16_bit_input(tmp_path):
    d = np.array([[1.5, 0.0, np.nan], [300.0, 20.25, -2.0]], np.float32)
    depthio.write_kitti_png(tmp_path / "d.png", d)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.tolist() == [[384, 0, 0], [65535, 5184, 0]]
    back = depthio.read_kitti_png(tmp_path / "d.png")
    assert back[0, 0] == 1.5 and back[1, 1] == 20.25 and np.isnan(back[0, 1]) and np.isnan(back[1, 2])
    calib = depthio.StereoCalib(focal_px=100.0, baseline_m=0.5, cx=0.0, cy=0.0)
    img = np.arange(18, dtype=np.uint8).reshape(2, 3, 3)
    n = depthio.write_ply(tmp_path / "c.ply", np.array([[10.0, 0.0, 5.0], [np.nan, 25.0, 50.0]]), img, calib)
    assert n == 4  # the zero and the NaN disparity have no point
    raw = (tmp_path / "c.ply").read_bytes()
    head, body = raw.split(b"end_header\n")
    assert b"element vertex 4" in head and len(body) == 4 * 15
    rec = np.frombuffer(body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    # Pixel (u=2, v=0), d = 5: Z = 100 * 0.5 / 5 = 10 m, X = (2 - 0) * 10 / 100 = 0.2 m, colour img[0, 2].
    assert rec[1]["z"] == pytest.approx(10.0) and rec[1]["x"] == pytest.approx(0.2) and rec[1]["r"] == 6
    # 16-bit files: the top 8 of the camera's bits.
    cv2.imwrite(str(tmp_path / "g16.png"), np.full((4, 4), 4095, np.uint16))
    assert depthio.read_image(tmp_path / "g16.png", bits=12).max() == 255
    assert depthio.read_image(tmp_path / "g16.png").max() == 15
    with pytest.raises(InvalidValueError, match="bits"):
        depthio.read_image(tmp_path / "g16.png", bits=10)
    with pytest.raises(InvalidValueError, match="could not read"):
        depthio.read_image(tmp_path / "none.png")


def _pair(tmp_path, shift=4):
    rng = np.random.default_rng(3)
    left = cv2.GaussianBlur(rng.integers(0, 255, (48, 96, 3), dtype=np.uint8), (3, 3), 0)
    right = np.roll(left, -shift, axis=1)
    for name, img in (("l.png", left), ("r.png", right)):
        cv2.imwrite(str(tmp_path / name), img)
    return left, right


def _ply_points(path):
    """The points of a PLY that ``write_ply`` wrote (x, y, z in m and the colour)."""
    head, body = path.read_bytes().split(b"end_header\n")
    n = int(head.split(b"element vertex ")[1].split(b"\n")[0])
    rec = np.frombuffer(body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    assert len(rec) == n
    return rec


def _depth_by_hand(d, f=100.0, b=0.2, doffs=2.0):
    """Z = f B / (d + doffs) in float32, NaN where d + doffs <= 0 (as the CLI reports it)."""
    d = d.astype(np.float64) + doffs
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(d) & (d > 0), f * b / d, np.nan).astype(np.float32)


def test_depth_cli_writes_every_output_of_one_pair(tmp_path, capsys):
    """Every output of one pair, and what they hold (issue 36: the disparity's value and the depth in
    metres went unchecked, so a CLI that swapped the views or a depth that dropped doffs passed): the
    right view is the left moved 4 px, so the disparity is 4 px (the network to 0.3 px at the median,
    SGM to 0.5 px at every pixel past the unmatched left border), and each point of the cloud lies at
    Z = f B / (d + doffs) = 100 x 0.2 / (4 + 2) = 3.33 m, X = (u - cx) Z / f, as the printed median says."""
    left, _ = _pair(tmp_path)
    calib = {"focal_px": 100.0, "baseline_m": 0.2, "cx": 48.0, "cy": 24.0, "doffs": 2.0}
    (tmp_path / "calib.json").write_text(json.dumps(calib))
    outs = [str(tmp_path / f) for f in ("d.pfm", "d.png", "d.npy", "d.ply")]
    args = [
        "depth",
        "--method",
        "network",
        "--left1",
        str(tmp_path / "l.png"),
        "--right1",
        str(tmp_path / "r.png"),
        "--precision",
        "float32",
    ]
    args += ["--calib", str(tmp_path / "calib.json"), "--out", *outs, "--vis", str(tmp_path / "v.png")]
    assert main(args + ["--vis-range", "1,30"]) == 0
    printed = capsys.readouterr().out
    d = read_pfm(outs[0])
    assert d.shape == (48, 96) and np.array_equal(read_npy(outs[2]), d)
    assert np.allclose(depthio.read_kitti_png(outs[1]), d, atol=1 / 512 + 1e-6, equal_nan=True)
    assert abs(float(np.median(d[:, 8:])) - 4.0) < 0.3, float(np.median(d[:, 8:]))
    z = _depth_by_hand(d)
    assert f"{float(np.nanmedian(z)):.3f} m median depth" in printed, printed
    assert abs(float(np.nanmedian(z[:, 8:])) - 20.0 / 6.0) < 0.2
    pts = _ply_points(tmp_path / "d.ply")
    v, u = np.nonzero(np.isfinite(z))
    assert len(pts) == len(v)
    np.testing.assert_allclose(pts["z"], z[v, u], rtol=1e-6)
    np.testing.assert_allclose(pts["x"], (u - 48.0) * z[v, u] / 100.0, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pts["y"], (v - 24.0) * z[v, u] / 100.0, rtol=1e-5, atol=1e-6)
    assert np.array_equal(pts["r"], left[v, u, 2])  # written by OpenCV as BGR: red is its third channel
    # SGM matches the integer shift to 0.5 px everywhere past the left border, and its cloud too.
    sgm = ["depth", "--method", "sgm", *args[3:7], "--calib", str(tmp_path / "calib.json")]
    assert main(sgm + ["--out", str(tmp_path / "s.pfm"), str(tmp_path / "s.ply")]) == 0
    capsys.readouterr()
    ds = read_pfm(tmp_path / "s.pfm")
    assert np.abs(ds[:, 8:] - 4.0).max() < 0.5, float(np.abs(ds[:, 8:] - 4.0).max())
    zs = _depth_by_hand(ds)
    pts = _ply_points(tmp_path / "s.ply")
    assert len(pts) == np.isfinite(zs).sum()
    np.testing.assert_allclose(pts["z"], zs[np.isfinite(zs)], rtol=1e-6)
    assert np.abs(zs[:, 8:] - 20.0 / 6.0).max() < 0.3
    assert cv2.imread(str(tmp_path / "v.png")).shape[1] > 96  # the picture has its colour bar beside it
    # Named errors before the network runs, each exit 2.
    base = args[:7]
    for extra, word in (
        (["--out", str(tmp_path / "x.ply")], "calibration"),
        (["--out", str(tmp_path / "x.tiff")], "expected one of"),
        (["--vis", str(tmp_path / "v.gif")], "vis"),
        (["--vis", str(tmp_path / "v.png"), "--vis-range", "5,1"], "vis-range"),
        (["--left", str(tmp_path)], "one input"),
        (["--left2", str(tmp_path / "l.png")], "right2"),
    ):
        assert main(base + extra) == 2, extra
        assert word in capsys.readouterr().err, extra
    assert main(["depth", "--right1", str(tmp_path / "r.png")]) == 2
    # --max-disp sets the correlation band: the same disparities here (all below 64 px), and a band
    # too narrow for the pyramid is refused by name.
    assert main(base + ["--out", str(tmp_path / "m.pfm"), "--max-disp", "64"]) == 0
    assert np.abs(read_pfm(tmp_path / "m.pfm") - d).max() < 0.5
    assert main(base + ["--max-disp", "20"]) == 2 and "max_disp" in capsys.readouterr().err


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
def test_depth_cli_runs_the_exported_graph(runtime, tmp_path, capsys, monkeypatch):
    """--runtime: the exported graph gives torch's disparities (within 1e-3 px), one pair and two; a
    precision the graph does not run is refused by name. That the graph ran, not torch (issue 36: a
    --runtime that answered with torch passed the comparison): its file, named by the engine's key,
    appears in the cache folder with each new graph (single, then dual)."""
    from dualexpo.stereo import DualExposureStereo
    from dualexpo.stereo.export import OnnxEngine

    monkeypatch.setenv("DUALEXPO_CACHE", str(tmp_path / "cache"))
    _pair(tmp_path)
    ims = [str(tmp_path / "l.png"), str(tmp_path / "r.png")]
    key = OnnxEngine(DualExposureStereo.from_pretrained(precision="float32").net, runtime=runtime).key
    for frames, graph in (
        (["--left1", ims[0], "--right1", ims[1]], "single"),
        (
            ["--left1", ims[0], "--right1", ims[1], "--left2", ims[0], "--right2", ims[1], "--ev1", "0", "--ev2", "1"],
            "dual",
        ),
    ):
        # --overwrite: the second pair writes the names the first wrote (issue 36: refused without it).
        base = ["depth", "--method", "network", *frames, "--precision", "float32", "--overwrite"]
        assert main(base + ["--out", str(tmp_path / "t.pfm")]) == 0
        assert main(base + ["--runtime", runtime, "--out", str(tmp_path / "o.pfm")]) == 0
        assert np.abs(read_pfm(tmp_path / "o.pfm") - read_pfm(tmp_path / "t.pfm")).max() < 1e-3
        graphs = [p.name for p in (tmp_path / "cache" / "onnx").glob("*.onnx")]
        assert [g for g in graphs if f"_{key}_96x48_{graph}_" in g], (graph, key, graphs)
    capsys.readouterr()
    assert (
        main(
            [
                "depth",
                "--method",
                "network",
                "--left1",
                ims[0],
                "--right1",
                ims[1],
                "--runtime",
                runtime,
                "--precision",
                "bfloat16",
            ]
        )
        == 2
    )
    assert "runtime" in capsys.readouterr().err


def test_depth_cli_runs_sequences_from_folders_globs_and_videos(tmp_path, capsys):
    left, right = _pair(tmp_path)
    frames = tmp_path / "frames"
    (frames / "L").mkdir(parents=True)
    (frames / "R").mkdir()
    for t in range(3):
        gain = 1.0 if t % 2 == 0 else 0.5  # alternating exposures
        for side, img in (("L", left), ("R", right)):
            cv2.imwrite(str(frames / side / f"f{t:03d}.png"), (img * gain).astype(np.uint8))
    out = tmp_path / "out"
    out.mkdir()
    base = ["depth", "--method", "network", "--precision", "float32", "--no-progress", "--out", str(out)]
    assert main([*base, "--left", str(frames / "L"), "--right", str(frames / "R"), "--formats", "pfm,png,vis"]) == 0
    assert "2 disparities" in capsys.readouterr().out
    names = sorted(p.name for p in out.iterdir())
    assert names == ["f000.pfm", "f000.png", "f000_vis.png", "f001.pfm", "f001.png", "f001_vis.png"]
    glob_out = tmp_path / "glob_out"
    glob_out.mkdir()
    args = [
        *base[:-1],
        str(glob_out),
        "--left",
        str(frames / "L" / "f00[01].png"),
        "--right",
        str(frames / "R" / "*.png"),
    ]
    assert main(args) == 2 and "as many frames" in capsys.readouterr().err
    # A side-by-side video (MJPG in AVI, which every OpenCV build writes).
    video = tmp_path / "sbs.avi"
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (192, 48))
    for t in range(3):
        vw.write(np.concatenate([left, right], axis=1))
    vw.release()
    vout = tmp_path / "vout"
    vout.mkdir()
    assert main([*base[:-1], str(vout), "--video", str(video), "--formats", "npy"]) == 0
    assert sorted(p.name for p in vout.iterdir()) == ["frame_000000.npy", "frame_000001.npy"]
    assert read_npy(vout / "frame_000000.npy").shape == (48, 96)
    assert main([*base[:-1], str(tmp_path / "missing"), "--video", str(video)]) == 2
    assert "not a folder" in capsys.readouterr().err
    # A sequence draws its pictures with --formats vis: a --vis path is refused, not ignored.
    assert main([*base, "--video", str(video), "--vis", str(tmp_path / "v.png")]) == 2
    assert "--formats vis" in capsys.readouterr().err
    assert main([*base, "--video", str(tmp_path / "none.avi")]) == 2


def _layouts(tmp_path):
    """One image in each layout: ground truth 10 px (a 4 px unknown strip), images 24x32."""
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    gt = np.full((24, 32), 10.0, np.float32)
    gt[:, :4] = np.nan
    m6 = tmp_path / "m2006" / "Toy"
    m6.mkdir(parents=True)
    cv2.imwrite(str(m6 / "view1.png"), img)
    cv2.imwrite(str(m6 / "view5.png"), img)
    cv2.imwrite(str(m6 / "disp1.png"), np.nan_to_num(gt * 3, nan=0).astype(np.uint8))
    m14 = tmp_path / "m2014" / "Toy"
    m14.mkdir(parents=True)
    cv2.imwrite(str(m14 / "im0.png"), img)
    cv2.imwrite(str(m14 / "im1.png"), img)
    from dualexpo.data.io import write_pfm

    write_pfm(m14 / "disp0GT.pfm", np.nan_to_num(gt, nan=np.inf))
    k = tmp_path / "kitti"
    for d in ("image_2", "image_3", "disp_occ_0"):
        (k / d).mkdir(parents=True)
    cv2.imwrite(str(k / "image_2" / "000000_10.png"), img)
    cv2.imwrite(str(k / "image_3" / "000000_10.png"), img)
    depthio.write_kitti_png(k / "disp_occ_0" / "000000_10.png", gt)
    return {"middlebury2006": m6.parent, "middlebury2014": m14.parent, "kitti2015": k}, gt


def test_score_finds_each_layout_and_scores_predictions_by_hand(tmp_path, capsys):
    from dualexpo.evaluation.score import find_layout, score

    roots, gt = _layouts(tmp_path)
    pred = tmp_path / "pred"
    pred.mkdir()
    # 11.5 px everywhere: EPE 1.5, bad-1 100 %, bad-2 0 %, D1 0 % (1.5 px is not > 3 px).
    for layout, root in roots.items():
        assert find_layout(root) == layout
        name = "000000_10" if layout == "kitti2015" else "Toy"
        depthio.write_disparity(pred / f"{name}.npy", np.full(gt.shape, 11.5, np.float32))
        res = score(root, pred, progress=False)
        assert res["layout"] == layout and res["images"] == 1
        m = res["mean"]["pred"]
        assert (m["epe_px"], m["bad1"], m["bad2"], m["d1"]) == (1.5, 100.0, 0.0, 0.0), (layout, m)
    # The CLI: the model run on the pairs (and SGBM), a table and score.json; the predictions saved.
    out = tmp_path / "score_out"
    assert main(["score", "--gt", str(roots["kitti2015"]), "--sgbm", "--no-progress", "--out", str(out)]) == 0
    res = json.loads((out / "score.json").read_text())
    assert res["methods"] == ["model", "sgbm"] and set(res["mean"]["model"]) == {"epe_px", "bad1", "bad2", "bad3", "d1"}
    assert (out / "pred" / "000000_10.pfm").exists() and "mean" in capsys.readouterr().out
    assert main(["score", "--gt", str(tmp_path / "pred"), "--out", str(out)]) == 2
    assert "none of the layouts" in capsys.readouterr().err
    argv = ["score", "--gt", str(roots["kitti2015"]), "--pred", str(tmp_path), "--out", str(out), "--overwrite"]
    assert main(argv) == 2  # --overwrite: out holds the first run's score.json (issue 36)
    assert "000000_10" in capsys.readouterr().err


def test_picture_writers_refuse_names_matplotlib_cannot_write(tmp_path):
    """The two figure writers check the name themselves, for API callers as for the CLI."""
    from dualexpo import depthio
    from dualexpo.data.viz import contact_sheet
    from dualexpo.errors import InvalidValueError

    img = np.zeros((8, 8), np.float32)
    for name in ("p.pfm", "p"):
        with pytest.raises(InvalidValueError, match="path"):
            depthio.save_picture(tmp_path / name, img)
        with pytest.raises(InvalidValueError, match="path"):
            contact_sheet([[img]], [["x"]], tmp_path / name)
        assert not (tmp_path / name).exists()
    depthio.save_picture(tmp_path / "p.png", img + 1.0)
    assert (tmp_path / "p.png").stat().st_size > 0
