"""A RAFT-Stereo network (Lipson et al. 2021), written here, with the dual-exposure fusion of Choi et
al. 2025: encoders, band correlation pyramid, multi-level ConvGRU updates, convex upsampling.

``RAFTStereo.forward(left1, right1, left2, right2, flow_left, flow_right, ratio)`` takes images as
(B, 3, H, W) floats in [0, 1] (linear 8-bit levels / 255), flows (B, 2, H, W) from frame 1 to frame
2 in px, and ``ratio`` = e2 / e1 (image fusion only); it returns the list of full-resolution
disparity predictions (B, 1, H, W) in px of frame 1's left view, one per iteration.
"""

from __future__ import annotations

import functools
from typing import List, Optional, Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F

from .config import FusionConfig, StereoConfig
from .corr import CorrPyramid
from .fusion import deformation_confidence, flow_validity, fuse, resize_flow, warp, weight_map

__all__ = ["RAFTStereo"]


class InstanceNorm(nn.Module):
    """Instance normalisation without affine parameters (nn.InstanceNorm2d's defaults), computed as
    group normalisation with one group per channel: the same statistics (biased variance per image
    and channel, eps 1e-5), and torch's CPU kernel for it is 2x faster and keeps channels-last
    tensors channels-last (which the convolutions' fast paths, bfloat16 above all, need)."""

    def __init__(self, ch: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.ch, self.eps = ch, eps

    def forward(self, x):
        return F.group_norm(x, self.ch, eps=self.eps)


def _norm(kind: str, ch: int) -> nn.Module:
    return {"instance": lambda: InstanceNorm(ch), "batch": lambda: nn.BatchNorm2d(ch), "none": lambda: nn.Identity()}[
        kind
    ]()


def _relu(x):
    """ReLU, in place where no gradient flows (inference): one pass over memory instead of two."""
    return F.relu(x, inplace=not x.requires_grad)


class ResidualBlock(nn.Module):
    def __init__(self, cin: int, cout: int, norm: str, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1, stride=stride)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.n1, self.n2 = _norm(norm, cout), _norm(norm, cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride), _norm(norm, cout))

    def forward(self, x):
        y = _relu(self.n1(self.conv1(x)))
        y = _relu(self.n2(self.conv2(y)))
        return _relu((x if self.down is None else self.down(x)) + y)


class Encoder(nn.Module):
    """Stem (7x7, stride 2) and three residual stages to 1/2^n_downsample, then a 1x1 projection."""

    def __init__(self, widths: Tuple[int, ...], out_dim: int, norm: str, n_downsample: int) -> None:
        super().__init__()
        w0, w1, w2, w3 = widths
        self.stem = nn.Sequential(nn.Conv2d(3, w0, 7, stride=2, padding=3), _norm(norm, w0), nn.ReLU(inplace=True))
        self.layers = nn.Sequential(
            ResidualBlock(w0, w1, norm),
            ResidualBlock(w1, w1, norm),
            ResidualBlock(w1, w2, norm, 2),
            ResidualBlock(w2, w2, norm),
            ResidualBlock(w2, w3, norm, 2 if n_downsample == 3 else 1),
            ResidualBlock(w3, w3, norm),
        )
        self.out = nn.Conv2d(w3, out_dim, 1)

    def forward(self, x):
        return self.out(self.layers(self.stem(x)))


class ConvGRU(nn.Module):
    def __init__(self, hidden: int, inp: int) -> None:
        super().__init__()
        self.convz = nn.Conv2d(hidden + inp, hidden, 3, padding=1)
        self.convr = nn.Conv2d(hidden + inp, hidden, 3, padding=1)
        self.convq = nn.Conv2d(hidden + inp, hidden, 3, padding=1)

    def forward(self, h, x, cz, cr, cq):
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, x], dim=1)) + cq)
        return (1 - z) * h + z * q


class MotionEncoder(nn.Module):
    def __init__(self, corr_ch: int, out_dim: int) -> None:
        super().__init__()
        self.c1, self.c2 = nn.Conv2d(corr_ch, 64, 1), nn.Conv2d(64, 48, 3, padding=1)
        self.d1, self.d2 = nn.Conv2d(1, 32, 7, padding=3), nn.Conv2d(32, 16, 3, padding=1)
        self.out = nn.Conv2d(48 + 16, out_dim - 1, 3, padding=1)

    def forward(self, corr, disp):
        c = F.relu(self.c2(F.relu(self.c1(corr))))
        d = F.relu(self.d2(F.relu(self.d1(disp))))
        return torch.cat([F.relu(self.out(torch.cat([c, d], dim=1))), disp], dim=1)


def _pool2(x):
    return F.avg_pool2d(x, 3, stride=2, padding=1)


def _pool_to(x, size):
    """``F.adaptive_avg_pool2d(x, size)``; where the sides divide (always, for the padded images) as a
    plain average pool with a constant kernel, which an ONNX export can take (the same values)."""
    h, w = int(x.shape[-2]), int(x.shape[-1])
    if h % size[0] == 0 and w % size[1] == 0:
        return F.avg_pool2d(x, (h // size[0], w // size[1]))
    return F.adaptive_avg_pool2d(x, size)


def _interp(x, like):
    return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=True)


class RAFTStereo(nn.Module):
    """The network of the layers ``cfg``, fusing two exposures as ``fusion`` says (the paper's form
    by default)."""

    def __init__(self, cfg: StereoConfig, fusion: Optional[FusionConfig] = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.fcfg = fusion if fusion is not None else FusionConfig()
        # The correlation's implementation (``CorrPyramid``'s impl): "auto" (the Rust kernel on CPU),
        # or "torch" (standard ops only: what an ONNX export traces).
        self.corr_impl = "auto"
        hd = cfg.hidden_dims
        self.fnet = Encoder(cfg.widths, cfg.feat_dim, "instance", cfg.n_downsample)
        ctx_out = hd[0] + cfg.context_dim
        if cfg.shared_backbone:
            self.cnet = None
            self.cproj = nn.Conv2d(cfg.feat_dim, ctx_out, 3, padding=1)
        else:
            self.cnet = Encoder(cfg.widths, ctx_out, "batch", cfg.n_downsample)
        self.hinit = nn.ModuleList([nn.Conv2d(ctx_out, h, 1) for h in hd])
        self.cinit = nn.ModuleList([nn.Conv2d(ctx_out, cfg.context_dim, 1) for _ in hd])
        self.czqr = nn.ModuleList([nn.Conv2d(cfg.context_dim, 3 * h, 3, padding=1) for h in hd])
        corr_ch = cfg.corr_levels * (2 * cfg.corr_radius + 1)
        self.motion = MotionEncoder(corr_ch, 64)
        self.grus = nn.ModuleList()
        for k, h in enumerate(hd):
            inp = (64 if k == 0 else hd[k - 1]) + (hd[k + 1] if k + 1 < len(hd) else 0)
            self.grus.append(ConvGRU(h, inp))
        self.disp_head = nn.Sequential(
            nn.Conv2d(hd[0], 64, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(64, 1, 3, padding=1)
        )
        f = cfg.factor
        self.mask_head = nn.Sequential(
            nn.Conv2d(hd[0], 64, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(64, 9 * f * f, 1)
        )

    # The update block (RAFT-Stereo's): what the supplement fine-tunes, every other layer frozen.
    UPDATE_BLOCK = ("motion", "grus", "disp_head", "mask_head")

    def update_block_parameters(self):
        """The parameters of the update block (the motion encoder, the GRUs and the two heads)."""
        return [p for name in self.UPDATE_BLOCK for p in getattr(self, name).parameters()]

    # -- helpers ------------------------------------------------------------------------------
    @property
    def dtype(self) -> torch.dtype:
        """The parameters' dtype: float32, or bfloat16 for inference on hardware that multiplies it."""
        return self.disp_head[0].weight.dtype

    def _prep(self, img):
        # Gamma 2 on linear levels, in float32, then the network's dtype.
        return (2.0 * torch.sqrt(img.float().clamp(0.0, 1.0) + 1e-6) - 1.0).to(self.dtype)

    def _upsample(self, disp, mask):
        b, _, h, w = disp.shape
        f = self.cfg.factor
        mask = torch.softmax(mask.view(b, 1, 9, f, f, h, w), dim=2)
        up = F.unfold(f * disp, 3, padding=1).view(b, 1, 9, 1, 1, h, w)
        up = (mask * up).sum(dim=2).permute(0, 1, 4, 2, 5, 3)
        return up.reshape(b, 1, f * h, f * w)

    def _features(self, *images):
        """Features of each (prepared) image, encoded in one batch: instance norm keeps them per image."""
        return self.fnet(torch.cat(images, dim=0)).chunk(len(images), dim=0)

    def _motion(self, flow, like, match=None):
        """(flow, match (B, 1, H, W)) for warping frame 2: the flow with NaN (no match: the consistency
        check) as 0 and match 0 there; zero flow and full match without motion compensation. A given
        ``match`` (``_prewarp``'s: frame 2 is on frame 1's grid already) gives zero flow and it."""
        b, _, h, w = like.shape
        if match is not None:
            return like.new_zeros(b, 2, h, w), match
        if self.fcfg.motion and flow is not None:
            return flow_validity(flow)
        return like.new_zeros(b, 2, h, w), like.new_ones(b, 1, h, w)

    def _weight(self, img):
        """The paper's intensity weight of an image (B, 1, H, W) (raised to f + (1 - f) W by the
        config's ``weight_floor`` f), or 1 without weighted fusion."""
        if not self.fcfg.weighted:
            return torch.ones_like(img[:, :1])
        f = self.fcfg.weight_floor
        return f + (1.0 - f) * weight_map(img)  # f = 0: W itself, bit for bit

    @staticmethod
    def _warp_with_weight(x, w, flow):
        """Frame 2's map ``x`` and its weight ``w`` warped to frame 1 in one resampling:
        (x warped, w warped times the in-image mask)."""
        both, valid = warp(torch.cat([x, w], dim=1), flow)
        return both[:, :-1], both[:, -1:] * valid

    def _deformation_confidence(self, flow):
        """``deformation_confidence`` of the flow frame 1 -> frame 2 with this model's tau; None where
        tau is 0, motion compensation is off or there is no flow."""
        tau = self.fcfg.flow_confidence
        if not tau or not self.fcfg.motion or flow is None:
            return None
        return deformation_confidence(flow, tau)

    @staticmethod
    def _soft_match(ok, conf):
        """The match mask times the deformation confidence (where there is one)."""
        return ok if conf is None else ok * conf.to(ok.dtype)

    def _fuse_features(self, feats, imgs, flows, confs=(None, None), matches=(None, None)):
        """``matches``: ``_prewarp``'s (frame 2 on frame 1's grid already), else None."""
        l1, r1, l2, r2 = (f.float() for f in feats)  # fusion and warping in float32 (sub-pixel positions)
        il1, ir1, il2, ir2 = imgs
        size = (int(l1.shape[-2]), int(l1.shape[-1]))  # plain ints: an ONNX export takes them as constants
        out = []
        for f1, f2, i1, i2, flow, conf, match in (
            (l1, l2, il1, il2, flows[0], confs[0], matches[0]),
            (r1, r2, ir1, ir2, flows[1], confs[1], matches[1]),
        ):
            w1 = _pool_to(self._weight(i1), size)
            w2 = _pool_to(self._weight(i2), size)
            # A feature cell keeps the fraction of its pixels that have a match in frame 2 (each
            # counted with its deformation confidence, where ``flow_confidence`` is on).
            flow, ok = self._motion(flow, i1, match)
            # With warp="images" frame 2 is on frame 1's grid already (``_prewarp``: zero flow and
            # its match mask), and ``warp`` returns a zero-flow input as it is.
            f2w, w2w = self._warp_with_weight(f2, w2, resize_flow(flow, size))
            out.append(fuse(f1, f2w, w1, w2w * _pool_to(self._soft_match(ok, conf), size)))
        return out[0], out[1]

    def _prewarp(self, left2, right2, flow_left, flow_right):
        """``warp="images"``: frame 2's images sampled at x + flow(x) at full resolution (bilinear),
        and their match masks (B, 1, H, W): 1 where frame 2 has a match, 0 (no weight) where the flow
        had none or the sample left the image; the feature fusion then resamples nothing. The masks
        are tensors of their own, not NaN flows: OpenVINO 2026.5 reads every value of
        where(mask, 0, NaN) as finite (experiments/openvino_onnx.py)."""
        out = []
        for img, flow in ((left2, flow_left), (right2, flow_right)):
            fz, ok = self._motion(flow, img)
            warped, valid = warp(img, fz)
            out.append((warped, ((ok * valid) > 0).to(img.dtype)))
        return out[0][0], out[1][0], out[0][1], out[1][1]

    def _fused_context(self, left1, left2, flow_left, ratio, conf=None, match=None):
        """``context="fused"``: the context encoder's input, the left images fused by Eq. 11 with
        frame 2 warped to frame 1 (or, given ``_prewarp``'s ``match``, already on frame 1's grid), both in the
        brighter frame's units: the darker frame times r = e2 / e1 (or frame 2 times 1 / r), clipped
        to 1; the ablation switches apply (no weights: W = 1; no motion: flow 0)."""
        r = left1.new_ones(left1.shape[0], 1, 1, 1) if ratio is None else ratio.view(-1, 1, 1, 1).to(left1.dtype)
        fz, ok = self._motion(flow_left, left1, match)
        i2w, w2w = self._warp_with_weight(left2, self._weight(left2), fz)
        up1, up2 = torch.clamp(r, min=1.0), torch.clamp(1.0 / r, min=1.0)  # one of them is 1
        return fuse(
            (left1 * up1).clamp(max=1.0),
            (i2w * up2).clamp(max=1.0),
            self._weight(left1),
            w2w * self._soft_match(ok, conf),
        )

    def _fuse_images(self, imgs, flows, ratio, confs=(None, None)):
        """Image-level fusion (the paper's ablation): Eq. 11 on the images, frame 2 divided by the
        exposure ratio r = e2 / e1 (linear levels) and warped to frame 1. The result is in the darker
        frame's units (times min(1, r)), so that it stays in [0, 1] without clipping: a darker frame 2
        keeps the highlight detail it was taken for (frame 1's clipped pixels have no weight); before,
        frame 2 / r was clipped to 1, which erased it. With r >= 1 (a brighter frame 2) nothing changes.
        The feature encoder's instance norm cancels most of the global
        scale (not at the zero-padded borders); the context encoder's batch norm does not."""
        il1, ir1, il2, ir2 = imgs
        r = il1.new_ones(il1.shape[0], 1, 1, 1) if ratio is None else ratio.view(-1, 1, 1, 1).to(il1.dtype)
        out = []
        for i1, i2, flow, conf in ((il1, il2, flows[0], confs[0]), (ir1, ir2, flows[1], confs[1])):
            fz, ok = self._motion(flow, i1)
            i2w, w2w = self._warp_with_weight(i2 / r, self._weight(i2), fz)
            out.append(torch.clamp(r, max=1.0) * fuse(i1, i2w, self._weight(i1), w2w * self._soft_match(ok, conf)))
        return out[0], out[1]

    def _run(self, fmap_l, fmap_r, ctx_src, iters, final_only=False, disp_init=None):
        cfg = self.cfg
        dt = self.dtype
        ctx = self.cproj(ctx_src.to(dt)) if self.cnet is None else self.cnet(ctx_src)
        levels = [ctx]
        for _ in range(1, len(cfg.hidden_dims)):
            levels.append(_pool2(levels[-1]))
        hs = [torch.tanh(self.hinit[k](c)) for k, c in enumerate(levels)]
        czqr = [self.czqr[k](F.relu(self.cinit[k](c))).chunk(3, dim=1) for k, c in enumerate(levels)]
        corr = CorrPyramid(
            fmap_l.float(), fmap_r.float(), cfg.band, cfg.corr_levels, cfg.corr_radius, impl=self.corr_impl
        )
        b, _, h, w = fmap_l.shape
        # The disparity stays float32 whatever the network's dtype (bfloat16 would round it to 1/128).
        disp = torch.zeros(b, 1, h, w, dtype=torch.float32, device=fmap_l.device)
        if disp_init is not None:  # RAFT-Stereo's flow_init: the full-resolution px, pooled to the grid
            disp = _pool_to(disp_init.float(), (int(h), int(w))) / float(cfg.factor)
        preds = []
        nl = len(hs)
        for it in range(iters):
            disp = disp.detach()
            for _rep in range(2 if (cfg.slow_fast and nl > 1) else 1):
                for k in range(nl - 1, 0, -1):  # coarse to fine
                    x = _pool2(hs[k - 1])
                    if k + 1 < nl:
                        x = torch.cat([x, _interp(hs[k + 1], hs[k])], dim=1)
                    hs[k] = self.grus[k](hs[k], x, *czqr[k])
            m = self.motion(corr(disp).to(dt), disp.to(dt))
            x = torch.cat([m, _interp(hs[1], hs[0])], dim=1) if nl > 1 else m
            hs[0] = self.grus[0](hs[0], x, *czqr[0])
            disp = disp + self.disp_head(hs[0]).float()
            if not final_only or it == iters - 1:
                preds.append(self._upsample(disp, 0.25 * self.mask_head(hs[0]).float()))
        return preds

    def _pad(self, x):
        if x is None:
            return None
        h, w = x.shape[-2:]
        m = self.cfg.factor * 2 ** (len(self.cfg.hidden_dims) - 1)
        return F.pad(x, (0, (-w) % m, 0, (-h) % m), mode="replicate")

    def encode(self, left, right):
        """Features (left, right) of one stereo frame, as ``forward`` computes them: in a video, frame
        t's features serve both pairs (t-1, t) and (t, t+1), so they are computed once."""
        return self._features(self._prep(self._pad(left)), self._prep(self._pad(right)))

    def forward(
        self,
        left1,
        right1,
        left2=None,
        right2=None,
        flow_left=None,
        flow_right=None,
        ratio=None,
        iters: Optional[int] = None,
        features=None,
        final_only: bool = False,
        disp_init=None,
    ) -> List[torch.Tensor]:
        """``features``: (l1, r1, l2, r2) from ``encode`` (feature fusion only), instead of encoding here.
        ``final_only``: upsample only the last iteration's disparity (inference; the list has one entry,
        equal to the last of the full list), instead of every iteration's (the sequence loss).
        ``disp_init``: (B, 1, H, W) px of frame 1's left view to start the updates from (e.g.
        ``DualExposureSGM``'s), instead of 0 (RAFT-Stereo's ``flow_init``)."""
        cfg, fcfg = self.cfg, self.fcfg
        iters = iters or cfg.iters
        h, w = left1.shape[-2:]
        pad = self._pad

        left1, right1, left2, right2, flow_left, flow_right, disp_init = map(
            pad, (left1, right1, left2, right2, flow_left, flow_right, disp_init)
        )
        run = functools.partial(self._run, final_only=final_only, disp_init=disp_init)
        dual = left2 is not None and fcfg.fusion != "none"
        # From the flows as given (``_prewarp`` replaces them by match masks).
        confs = (
            (self._deformation_confidence(flow_left), self._deformation_confidence(flow_right))
            if dual
            else (None, None)
        )
        if not dual:
            fl, fr = self._features(self._prep(left1), self._prep(right1))
            preds = run(fl, fr, fl if self.cnet is None else self._prep(left1), iters)
        elif fcfg.fusion == "feature":
            matches = (None, None)
            if fcfg.warp == "images" and fcfg.motion and flow_left is not None:
                left2, right2, *matches = self._prewarp(left2, right2, flow_left, flow_right)
                if features is not None:  # frame 2's features depend on the flow now: encoded here
                    features = (*tuple(features)[:2], *self._features(self._prep(left2), self._prep(right2)))
            if features is not None:
                feats = tuple(features)
            else:
                feats = self._features(self._prep(left1), self._prep(right1), self._prep(left2), self._prep(right2))
            fl, fr = self._fuse_features(feats, (left1, right1, left2, right2), (flow_left, flow_right), confs, matches)
            ctx = (
                left1
                if fcfg.context == "frame1" or self.cnet is None
                else self._fused_context(left1, left2, flow_left, ratio, confs[0], matches[0])
            )
            preds = run(fl, fr, fl if self.cnet is None else self._prep(ctx), iters)
        elif fcfg.fusion == "image":
            fused = self._fuse_images((left1, right1, left2, right2), (flow_left, flow_right), ratio, confs)
            fl, fr = self._features(self._prep(fused[0]), self._prep(fused[1]))
            preds = run(fl, fr, fl if self.cnet is None else self._prep(fused[0]), iters)
        else:  # "disparity": one pass per pair, fused per iteration with the weights of frame 1's left view
            init = None if disp_init is None else disp_init[..., :h, :w]
            p1 = self.forward(left1, right1, iters=iters, final_only=final_only, disp_init=init)
            p2 = self.forward(left2, right2, iters=iters, final_only=final_only, disp_init=init)
            w1 = self._weight(left1)
            fz, ok = self._motion(flow_left, left1)
            w2w, valid = warp(self._weight(left2), fz)
            preds = [
                fuse(a, warp(b_, fz)[0], w1, w2w * valid * self._soft_match(ok, confs[0])) for a, b_ in zip(p1, p2)
            ]
            return [p[..., :h, :w] for p in preds]
        return [p[..., :h, :w] for p in preds]
