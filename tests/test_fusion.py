import numpy as np
import pytest
import torch

from dualexpo.errors import InvalidValueError
from dualexpo.stereo.config import FusionConfig
from dualexpo.stereo.fusion import flow_between, flow_upsampling, fuse, resize_flow, warp, weight_map


def _texture(seed: int, shape, sigma: float, span: float) -> np.ndarray:
    """A blurred random radiance in [0.1, 0.1 + span] (what the DIS tests shift between frames)."""
    import cv2

    tex = cv2.GaussianBlur(np.random.default_rng(seed).random(shape).astype(np.float32), (0, 0), sigma)
    return (tex - tex.min()) / (tex.max() - tex.min()) * span + 0.1


def test_weight_map_is_the_papers_trapezoid():
    i = torch.tensor([0.0, 0.01, 0.02, 0.5, 0.98, 0.99, 1.0]).view(1, 1, 1, -1)
    w = weight_map(i)[0, 0, 0]
    assert torch.allclose(w, torch.tensor([0.0, 0.5, 1.0, 1.0, 1.0, 0.5, 0.0]), atol=1e-6)
    rgb = torch.stack([torch.full((2, 2), 0.01), torch.full((2, 2), 0.01), torch.full((2, 2), 0.01)]).unsqueeze(0)
    assert torch.allclose(weight_map(rgb), torch.full((1, 1, 2, 2), 0.5))


def test_fuse_by_hand():
    f1, f2 = torch.full((1, 2, 1, 1), 2.0), torch.full((1, 2, 1, 1), 6.0)
    w1, w2 = torch.full((1, 1, 1, 1), 1.0), torch.full((1, 1, 1, 1), 3.0)
    assert torch.allclose(fuse(f1, f2, w1, w2, eps=0.0), torch.full((1, 2, 1, 1), (2 + 18) / 4))
    # A clipped frame (weight 0) leaves the other's features; both clipped gives ~0, not NaN.
    assert torch.allclose(fuse(f1, f2, w1, torch.zeros_like(w2)), f1, atol=1e-5)
    assert torch.isfinite(fuse(f1, f2, torch.zeros_like(w1), torch.zeros_like(w2))).all()


def test_warp_moves_content_by_the_flow_and_masks_what_leaves():
    x = torch.arange(20.0).view(1, 1, 4, 5)
    flow = torch.zeros(1, 2, 4, 5)
    flow[:, 0] = 1.0  # sample one pixel to the right
    out, valid = warp(x, flow)
    assert torch.allclose(out[..., :4], x[..., 1:])
    assert valid[0, 0, :, 4].sum() == 0 and valid[0, 0, :, :4].all()
    f = resize_flow(torch.ones(1, 2, 8, 10), (4, 5))
    assert torch.allclose(f, torch.full_like(f, 0.5))
    # A zero flow is the identity, exactly (grid_sample's own is off in the last bits), all valid;
    # a flow that is zero but for one sample still resamples.
    rnd = torch.rand(2, 3, 6, 7)
    same, ok = warp(rnd, torch.zeros(2, 2, 6, 7))
    assert torch.equal(same, rnd) and torch.equal(ok, torch.ones(2, 1, 6, 7))
    tiny = torch.zeros(2, 2, 6, 7)
    tiny[1, 0, 0, 0] = 0.5
    moved, _ = warp(rnd, tiny)
    assert torch.allclose(moved[1, :, 0, 0], (rnd[1, :, 0, 0] + rnd[1, :, 0, 1]) / 2, atol=1e-5)
    assert torch.allclose(moved[0], rnd[0], atol=1e-4)


def test_dis_flow_sees_a_shift_across_exposures():
    rad = _texture(0, (120, 160), 2.0, 0.5)
    img1 = np.clip(rad * 255, 0, 255).astype(np.uint8)
    shifted = np.roll(rad, 3, axis=1)  # frame 2 content moved 3 px right
    img2 = np.clip(shifted * 255 * 2.0, 0, 255).astype(np.uint8)  # one EV brighter
    flow = flow_between(img1, img2, 0.0, 1.0)
    inner = flow[20:-20, 20:-20]
    assert np.median(inner[..., 0]) == pytest.approx(3.0, abs=0.3) and abs(np.median(inner[..., 1])) < 0.3


def test_flow_upsampling_brings_small_images_to_the_minimum_width():
    assert [flow_upsampling(w, 640) for w in (320, 300, 640, 1280, 100)] == [2, 3, 1, 1, 4]
    assert flow_upsampling(320, 0) == 1
    for bad in (-1, 2.5, True, "640"):
        with pytest.raises(InvalidValueError, match="flow_min_width"):
            flow_upsampling(320, bad)


def test_dis_on_enlarged_images_gives_the_flow_in_input_pixels():
    rad = _texture(2, (48, 160), 1.5, 0.5)
    img1 = (rad * 255).astype(np.uint8)
    img2 = (np.roll(rad, 3, axis=1) * 255 * 2.0).clip(0, 255).astype(np.uint8)  # 3 px right, one EV brighter
    for up in (2, 3):
        flow = flow_between(img1, img2, 0.0, 1.0, preset=2, check=True, upsample=up)
        assert flow.shape == (48, 160, 2) and flow.dtype == np.float32
        inner = flow[10:-10, 10:-20]
        assert np.nanmedian(inner[..., 0]) == pytest.approx(3.0, abs=0.3) and abs(np.nanmedian(inner[..., 1])) < 0.3
        assert np.isfinite(inner).all(axis=2).mean() > 0.9
        # Columns that move past the right edge still have no match.
        assert not np.isfinite(flow[:, -2:]).all(axis=2).any()
    for bad in (0, 5, 9, 1.5, True):  # 1..MAX_UPSAMPLE (4)
        with pytest.raises(InvalidValueError, match="upsample"):
            flow_between(img1, img2, upsample=bad)


def test_consistency_check_marks_what_has_no_match_and_frame_2_then_gets_no_weight():
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    rad = _texture(1, (96, 160), 2.0, 0.6)
    img1 = (rad * 255).astype(np.uint8)
    img2 = (np.roll(rad, 4, axis=1) * 255).astype(np.uint8)
    img2[:, :4] = 0  # what enters from the left edge is new content, not the wrapped-round columns
    for preset in (1, 2):
        flow = flow_between(img1, img2, 0.0, 0.0, preset, check=True)
        ok = np.isfinite(flow).all(axis=2)
        # Columns that move past the right edge have no match; the textured interior keeps its 4 px.
        assert not ok[:, -3:].any()
        assert ok[10:-10, 10:-20].mean() > 0.95
        assert np.nanmedian(flow[10:-10, 10:-20, 0]) == pytest.approx(4.0, abs=0.3)
        np.testing.assert_array_equal(flow[ok], flow_between(img1, img2, 0.0, 0.0, preset)[ok])
    # A flow with no match anywhere leaves frame 1 alone: the dual result is the single-frame one.
    torch.manual_seed(0)
    net = RAFTStereo(get_config("compact")).eval()
    single = RAFTStereo(get_config("compact"), FusionConfig(fusion="none")).eval()
    single.load_state_dict(net.state_dict())
    x1, x2 = torch.rand(1, 3, 48, 96) * 0.6 + 0.2, torch.rand(1, 3, 48, 96) * 0.6 + 0.2
    nan = torch.full((1, 2, 48, 96), float("nan"))
    with torch.no_grad():
        dual = net(x1, x2, x2, x1, nan, nan, iters=3, final_only=True)[0]
        alone = single(x1, x2, iters=3, final_only=True)[0]
    assert torch.isfinite(dual).all()
    torch.testing.assert_close(dual, alone, atol=1e-3, rtol=0)


def test_image_fusion_keeps_the_highlights_of_a_darker_frame_2():
    """Frame 2 is two stops darker (r = e2 / e1 = 1/4). In the left half both frames see levels that
    frame 1 holds; in the right half the scene is 1.2-3.6x brighter than frame 1's clip, so frame 1 is
    clipped (trapezoid weight 0) and only frame 2 has the texture. The fused image, in the darker
    frame's units, is frame 2's texture there (frame 2 / r clipped to 1 would make it uniformly 1);
    with the frames swapped (r = 4) the units are frame 1's."""
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    net = RAFTStereo(get_config("compact"), FusionConfig(fusion="image"))
    torch.manual_seed(0)
    dark = torch.empty(1, 3, 8, 16)
    dark[..., :8] = 0.1 + 0.1 * torch.rand(1, 3, 8, 8)
    dark[..., 8:] = 0.3 + 0.6 * torch.rand(1, 3, 8, 8)
    bright = (4 * dark).clamp(max=1.0)
    assert bool((bright[..., 8:] == 1.0).all())
    zero = torch.zeros(1, 2, 8, 16)
    fused, _ = net._fuse_images((bright, bright, dark, dark), (zero, zero), torch.tensor([0.25]))
    torch.testing.assert_close(fused, dark, atol=1e-5, rtol=0)
    assert float(fused[..., 8:].std()) > 0.1  # the texture, not a flat clipped patch
    swapped, _ = net._fuse_images((dark, dark, bright, bright), (zero, zero), torch.tensor([4.0]))
    torch.testing.assert_close(swapped, dark, atol=1e-5, rtol=0)


def test_weight_floor_by_hand_and_the_paper_form_by_default():
    """W' = f + (1 - f) W: f = 0.5 on the trapezoid's 0, 0.5 and 1 gives 0.5, 0.75 and 1; the default
    (f = 0) is weight_map itself; without weighted fusion W' = 1 whatever f."""
    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    i = torch.tensor([0.0, 0.01, 0.5, 0.99, 1.0]).view(1, 1, 1, -1)
    paper = RAFTStereo(get_config("compact"))
    assert FusionConfig().weight_floor == 0.0
    torch.testing.assert_close(paper._weight(i), weight_map(i))
    floored = RAFTStereo(get_config("compact"), FusionConfig(weight_floor=0.5))
    torch.testing.assert_close(floored._weight(i)[0, 0, 0], torch.tensor([0.5, 0.75, 1.0, 0.75, 0.5]))
    flat = RAFTStereo(get_config("compact"), FusionConfig(weight_floor=0.5, weighted=False))
    torch.testing.assert_close(flat._weight(i), torch.ones_like(i))
    for bad in (-0.1, 1.0, float("nan"), "0.2"):
        with pytest.raises(InvalidValueError, match="weight_floor"):
            FusionConfig(weight_floor=bad)


def test_from_pretrained_takes_the_weight_floor_the_weights_were_trained_with(tmp_path):
    from dualexpo.stereo import DualExposureStereo
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo
    from dualexpo.stereo.train import TrainConfig, save_checkpoint

    torch.manual_seed(0)
    net = RAFTStereo(get_config("compact"), FusionConfig(weight_floor=0.2))
    path = tmp_path / "floor.pt"
    save_checkpoint(path, net, 1, TrainConfig(stage="dual"))
    assert DualExposureStereo.from_pretrained(weights=path, precision="float32").fusion.weight_floor == 0.2
    m = DualExposureStereo.from_pretrained(weights=path, precision="float32", weight_floor=0.0)
    assert m.fusion.weight_floor == 0.0
    ref = net.state_dict()
    assert all(torch.equal(v, ref[k]) for k, v in m.net.state_dict().items())


def test_image_warp_moves_frame_2_onto_frame_1_before_encoding():
    """warp="images": frame 2 = frame 1 moved 2 px to the right (img1(x) = img2(x + 2)), flow +2: the
    pre-warped frame 2 is frame 1 where the sample stays inside the image, and the match masks handed
    to the fusion are 1 there and 0 (no match, no weight) in the last 2 columns."""
    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    torch.manual_seed(0)
    net = RAFTStereo(get_config("compact"), FusionConfig(warp="images"))
    i1 = torch.rand(1, 3, 8, 16)
    i2 = torch.roll(i1, 2, dims=-1)
    flow = torch.zeros(1, 2, 8, 16)
    flow[:, 0] = 2.0
    w_l, w_r, m_l, m_r = net._prewarp(i2, i2, flow, flow)
    torch.testing.assert_close(w_l[..., :14], i1[..., :14])
    assert m_l.shape == (1, 1, 8, 16)
    assert bool((m_l[..., 14:] == 0).all()) and bool((m_l[..., :14] == 1).all())
    torch.testing.assert_close(m_l, m_r)
    with pytest.raises(InvalidValueError, match="warp"):
        FusionConfig(warp="flow")


def test_image_warp_video_mode_matches_pairs():
    """In video mode frame 2's cached features cannot be reused with warp="images" (they depend on the
    flow): the streamed disparities still equal the pairwise ones, and differ from the paper's
    feature warp."""
    from dualexpo.stereo import DualExposureStereo

    model = DualExposureStereo.from_pretrained(precision="float32")
    assert model.fusion.warp == "images"  # the shipped weights' own
    rng = np.random.default_rng(4)
    base = rng.integers(0, 200, (40, 72, 3), dtype=np.uint8)
    frames = [(np.roll(base, k, axis=1), np.roll(base, k - 3, axis=1), ev) for k, ev in ((0, 0.0), (2, 1.0), (4, 0.0))]
    streamed = list(model.video(frames, iters=2))
    assert len(streamed) == 2
    for t, d in enumerate(streamed):
        (l1, r1, e1), (l2, r2, e2) = frames[t], frames[t + 1]
        assert np.allclose(d, model(l1, r1, l2, r2, ev1=e1, ev2=e2, iters=2), atol=1e-4)
    paper = DualExposureStereo.from_pretrained(precision="float32", warp="features")
    (l1, r1, e1), (l2, r2, e2) = frames[0], frames[1]
    assert not np.allclose(paper(l1, r1, l2, r2, ev1=e1, ev2=e2, iters=2), streamed[0], atol=1e-3)


def test_fused_context_by_hand():
    """context="fused": the context encoder's input is Eq. 11 on the left images in the brighter
    frame's units. Frame 1 at e1, frame 2 two stops brighter (r = 4), no motion: where both are well
    exposed the mean of frame 1 x 4 and frame 2; where frame 1 is black (W1 = 0) frame 2; where frame 2
    is clipped (W2 = 0) frame 1 x 4 (clipped to 1); with r = 1 / 4 (frame 1 the brighter) the same in
    frame 1's units; without weights the plain mean; the paper's "frame1" is the default."""
    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    net = RAFTStereo(get_config("compact"), FusionConfig(context="fused"))
    assert FusionConfig().context == "frame1"
    f1 = torch.tensor([0.1, 0.0, 0.2, 0.3]).view(1, 1, 1, 4).expand(1, 3, 2, 4).contiguous()
    f2 = torch.tensor([0.5, 0.6, 1.0, 0.3]).view(1, 1, 1, 4).expand(1, 3, 2, 4).contiguous()
    zero = torch.zeros(1, 2, 2, 4)
    ctx = net._fused_context(f1, f2, zero, torch.tensor([4.0]))
    # columns: both fine -> (0.4 + 0.5) / 2; frame 1 black -> 0.6; frame 2 clipped -> 0.8; 1.2 clipped -> (1 + 0.3) / 2
    expect = torch.tensor([0.45, 0.6, 0.8, 0.65]).view(1, 1, 1, 4).expand(1, 3, 2, 4)
    torch.testing.assert_close(ctx, expect, atol=1e-5, rtol=0)
    swapped = net._fused_context(f2, f1, zero, torch.tensor([0.25]))  # frame 1 the brighter: frame 2 x 4
    torch.testing.assert_close(swapped, expect, atol=1e-5, rtol=0)
    flat = RAFTStereo(get_config("compact"), FusionConfig(context="fused", weighted=False))
    mean = torch.tensor([0.45, 0.3, 0.9, 0.65]).view(1, 1, 1, 4).expand(1, 3, 2, 4)
    torch.testing.assert_close(flat._fused_context(f1, f2, zero, torch.tensor([4.0])), mean, atol=1e-5, rtol=0)
    # A flow with no match (NaN) leaves frame 1 alone there (x 4, clipped).
    nan = torch.full((1, 2, 2, 4), float("nan"))
    alone = net._fused_context(f1, f2, nan, torch.tensor([4.0]))
    assert torch.isfinite(alone).all()
    torch.testing.assert_close(alone[0, 0, 0, [0, 2, 3]], torch.tensor([0.4, 0.8, 1.0]), atol=1e-5, rtol=0)
    with pytest.raises(InvalidValueError, match="context"):
        FusionConfig(context="frame2")


def test_from_pretrained_takes_the_context_the_weights_were_trained_with(tmp_path):
    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo import DualExposureStereo
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo
    from dualexpo.stereo.train import TrainConfig, save_checkpoint

    torch.manual_seed(0)
    path = tmp_path / "paper.pt"
    save_checkpoint(path, RAFTStereo(get_config("compact")), 1, TrainConfig(stage="dual"))
    assert DualExposureStereo.from_pretrained(weights=path, precision="float32").fusion.context == "frame1"
    m = DualExposureStereo.from_pretrained(weights=path, precision="float32", context="fused")
    assert m.fusion.context == "fused"
    with pytest.raises(InvalidValueError, match="context"):
        DualExposureStereo.from_pretrained(weights=path, precision="float32", context="left")
    shipped = DualExposureStereo.from_pretrained(precision="float32")
    assert (
        shipped.fusion.context == "fused" and shipped.fusion.weight_floor == 0.1
    )  # the shipped weights were trained with both
    # The context changes the result of a dual pair, not of a single one.
    rng = np.random.default_rng(1)
    l1 = rng.integers(0, 120, (32, 64, 3), dtype=np.uint8)
    r1 = np.roll(l1, -2, axis=1)
    l2, r2 = np.clip(l1.astype(int) * 2, 0, 255).astype(np.uint8), np.clip(r1.astype(int) * 2, 0, 255).astype(np.uint8)
    paper = shipped.with_variant(context="frame1")
    assert not np.allclose(
        shipped(l1, r1, l2, r2, ev1=0.0, ev2=1.0), paper(l1, r1, l2, r2, ev1=0.0, ev2=1.0), atol=1e-3
    )
    assert np.allclose(shipped(l1, r1), paper(l1, r1), atol=1e-5)


def test_deformation_confidence_hand_computed():
    """flow_confidence tau: c = exp(-(|dfx/dx| + |dfx/dy| + |dfy/dx| + |dfy/dy|) / tau), central
    differences, border rows / columns 0. fx = 0.1 x (an expansion along x): dfx/dx = 0.1 inside, so c
    = exp(-0.1 / 0.5) there and 1 in the first and last columns. A constant flow (a pure shift) has c
    = 1 everywhere. A no-match pixel (NaN) counts as flow 0: with a flow of 2 px its left and right
    neighbours see |dfx/dx| = 1 and those above and below |dfx/dy| = 1. Off (0) or without motion
    compensation: no confidence."""
    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    cfg = FusionConfig(flow_confidence=0.5)
    net = RAFTStereo(get_config("compact"), cfg)
    flow = torch.zeros(1, 2, 6, 8)
    flow[:, 0] = 0.1 * torch.arange(8, dtype=torch.float32)
    c = net._deformation_confidence(flow)
    want = torch.full((1, 1, 6, 8), float(np.exp(-0.2)))
    want[..., 0] = want[..., -1] = 1.0
    torch.testing.assert_close(c, want)
    shift = torch.full((1, 2, 6, 8), 2.0)
    torch.testing.assert_close(net._deformation_confidence(shift), torch.ones(1, 1, 6, 8))
    shift[:, :, 3, 5] = float("nan")
    c = net._deformation_confidence(shift)[0, 0]
    e = float(np.exp(-1.0 / 0.5 * 2))  # both components of the flow jump by 2 px: |dfx| + |dfy| = 2 x 1
    for y, x in ((3, 4), (3, 6), (2, 5), (4, 5)):
        assert float(c[y, x]) == pytest.approx(e, rel=1e-5)
    assert float(c[3, 5]) == 1.0 and float(c[0, 0]) == 1.0
    assert RAFTStereo(get_config("compact"))._deformation_confidence(flow) is None
    assert RAFTStereo(get_config("compact"), cfg.variant(motion=False))._deformation_confidence(flow) is None
    for bad in (-0.1, True, float("inf"), "0.5"):
        with pytest.raises(InvalidValueError, match="flow_confidence"):
            cfg.variant(flow_confidence=bad)


def test_deformation_confidence_leaves_a_pure_shift_alone():
    """A constant flow deforms nothing: the disparity with flow_confidence on equals the one without;
    a flow that stretches the image changes it (frame 2 counts less there)."""
    from dualexpo.stereo.config import get_config
    from dualexpo.stereo.model import RAFTStereo

    torch.manual_seed(0)
    base = RAFTStereo(get_config("compact"), FusionConfig(warp="images", context="fused")).eval()
    conf = RAFTStereo(base.cfg, base.fcfg.variant(flow_confidence=0.5)).eval()
    conf.load_state_dict(base.state_dict())
    imgs = [torch.rand(1, 3, 32, 64) for _ in range(4)]
    shift = torch.zeros(1, 2, 32, 64)
    shift[:, 0] = 1.5
    ratio = torch.tensor([2.0])
    with torch.no_grad():
        a = base(*imgs, shift, shift, ratio, iters=2)[-1]
        b = conf(*imgs, shift, shift, ratio, iters=2)[-1]
        torch.testing.assert_close(a, b)
        stretch = shift.clone()
        stretch[:, 0] += 0.05 * torch.arange(64, dtype=torch.float32)
        assert not torch.allclose(
            base(*imgs, stretch, stretch, ratio, iters=2)[-1], conf(*imgs, stretch, stretch, ratio, iters=2)[-1]
        )
