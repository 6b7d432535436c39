"""NeuralAE (Onzon et al. 2021): a learned single-exposure controller, trained here through the
stereo error.

Features: log-intensity histograms of the luminance on 1x1, 3x3 and 7x7 grids (59 histograms of 256
bins, each summing to 1). The level histograms come from the Rust core (one call per grid cell);
level j maps to the log bin of log2((j + 0.5) / (K + 1)) over [log2(0.5 / (K + 1)), 0].
Network: four strided 1-D convolutions over the bins (59 -> 32 channels) and a linear layer to one
output x, mapped to an exposure multiplier m = exp(2 (sigmoid(3 x) - 0.5) ln 4) in [1/4, 4]; the
next exposure is EV + log2 m.

Training (documented proxy for "end to end through the downstream task"): capture the camera's
physics is not differentiable, so for each training sample (frame t of a synthetic training video
at a random exposure) the stereo error of the single-exposure backbone on frame t + 1 is tabulated
at nine exposure changes log2 m in {-2, -1.5, ..., 2}; the network minimises that error,
interpolated linearly at its own log2 m (each row divided by its minimum, so scenes weigh
alike). The tabulated error is the stereo loss itself; only the path from the multiplier to it is
a table instead of a gradient through the camera.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from . import _native
from .errors import InvalidValueError, ShapeError

__all__ = [
    "GRIDS",
    "DELTAS",
    "histogram_features",
    "multiplier_ev",
    "NeuralAENet",
    "NeuralAE",
    "weights_path",
    "load",
    "tabulate",
    "fit",
]

GRIDS = (1, 3, 7)
N_HIST = sum(g * g for g in GRIDS)  # 59
BINS = 256
DELTAS = np.arange(-2.0, 2.0001, 0.5)  # log2 of the tabulated multipliers
WEIGHTS = Path(__file__).resolve().parent / "weights" / "neural_ae.pt"


def weights_path() -> Path:
    return WEIGHTS


def _level_to_bin(bits: int) -> np.ndarray:
    k1 = 1 << bits
    lo = math.log2(0.5 / k1)
    x = np.log2((np.arange(k1) + 0.5) / k1)
    return np.clip(((x - lo) / -lo * BINS).astype(np.int64), 0, BINS - 1)


def level_histograms(img: np.ndarray, bits: Optional[int] = None) -> Tuple[np.ndarray, int]:
    """(59, 2^bits) uint64 level histograms of the grid cells (row 0: the whole image), and bits."""
    if not isinstance(img, np.ndarray) or img.dtype not in (np.uint8, np.uint16):
        raise InvalidValueError(f"img: expected a uint8 or uint16 numpy image, got {getattr(img, 'dtype', type(img))}")
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3)):
        raise ShapeError(f"img: expected (H, W) or (H, W, 3), got {img.shape}")
    h, w = img.shape[:2]
    if h < 7 or w < 7:
        raise ShapeError(f"img: expected at least 7x7 pixels for the 7x7 grid, got {h}x{w}")
    bits = bits or (8 if img.dtype == np.uint8 else 16)
    rows = []
    for g in GRIDS:
        ys = np.linspace(0, h, g + 1).astype(int)
        xs = np.linspace(0, w, g + 1).astype(int)
        for i in range(g):
            for j in range(g):
                roi = (int(ys[i]), int(xs[j]), int(ys[i + 1] - ys[i]), int(xs[j + 1] - xs[j]))
                rows.append(_native.histogram(img, bits, roi, 1))
    return np.stack(rows), bits


def features_from_levels(levels: np.ndarray, bits: int) -> np.ndarray:
    """(59, 256) log-bin histograms, each summing to 1, from ``level_histograms``."""
    f = np.zeros((levels.shape[0], BINS))
    np.add.at(f.T, _level_to_bin(bits), levels.T.astype(np.float64))
    return (f / np.maximum(f.sum(axis=1, keepdims=True), 1.0)).astype(np.float32)


def histogram_features(img: np.ndarray, bits: Optional[int] = None) -> np.ndarray:
    """(59, 256) float32 log-intensity histograms of a uint8/uint16 gray or RGB image."""
    return features_from_levels(*level_histograms(img, bits))


def multiplier_ev(x):
    """log2 of the multiplier exp(2 (sigmoid(3 x) - 0.5) ln 4): in [-2, 2] EV (works on torch or numpy)."""
    try:
        import torch

        if torch.is_tensor(x):
            return 4.0 * (torch.sigmoid(3.0 * x) - 0.5)
    except ImportError:  # pragma: no cover - numpy-only use
        pass
    return 4.0 * (1.0 / (1.0 + np.exp(-3.0 * np.asarray(x, dtype=np.float64))) - 0.5)


@functools.lru_cache(maxsize=None)
def _net_class():
    import torch
    from torch import nn

    class NeuralAENet(nn.Module):
        """(B, 59, 256) histograms -> (B,) pre-activation x."""

        def __init__(self, width: int = 32) -> None:
            super().__init__()
            layers, cin = [], N_HIST
            for _ in range(4):
                layers += [nn.Conv1d(cin, width, 4, stride=2, padding=1), nn.ReLU(inplace=True)]
                cin = width
            self.conv = nn.Sequential(*layers)
            self.head = nn.Linear(width * (BINS // 16), 1)

        def forward(self, h: "torch.Tensor") -> "torch.Tensor":
            return self.head(self.conv(h).flatten(1))[:, 0]

    return NeuralAENet


def NeuralAENet(width: int = 32):  # noqa: N802 - a factory that keeps torch an optional import
    return _net_class()(width)


def load(path: "str | Path | None" = None):
    """The shipped (or given) NeuralAE network, loaded with weights_only."""
    import torch

    p = Path(path) if path else WEIGHTS
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise InvalidValueError(
            f"weights: no NeuralAE weights at {str(p)!r} (train them: `dualexpo train-neural-ae`)"
        ) from None
    except Exception as e:
        raise InvalidValueError(f"weights: {str(p)!r} is not a loadable weights-only checkpoint ({e})") from None
    if not isinstance(state, dict) or state.get("kind") != "neural_ae" or "model" not in state:
        raise InvalidValueError(f"weights: {str(p)!r} is not a NeuralAE checkpoint")
    net = NeuralAENet(int(state.get("width", 32)))
    try:
        net.load_state_dict(state["model"])
    except RuntimeError as e:
        raise InvalidValueError(f"weights: {str(p)!r} does not fit the NeuralAE network: {e}") from None
    return net.eval(), state


class NeuralAE:
    """The NeuralAE controller: each frame's histograms give the multiplier for the next frame."""

    name = "neural"
    dual = False

    def __init__(
        self,
        exposure_ev: float = 0.0,
        weights: "str | Path | None" = None,
        ev_min: float = -10.0,
        ev_max: float = 10.0,
        bits: Optional[int] = None,
    ) -> None:
        import torch

        if not (math.isfinite(exposure_ev) and math.isfinite(ev_min) and math.isfinite(ev_max) and ev_min <= ev_max):
            raise InvalidValueError(
                f"exposure_ev, ev_min, ev_max: expected finite values with ev_min <= ev_max, "
                f"got {exposure_ev}, {ev_min}, {ev_max}"
            )
        self._torch = torch
        self.net, _ = load(weights)
        self.params = dict(weights=str(weights) if weights else None, ev_min=ev_min, ev_max=ev_max, bits=bits)
        self._ev = float(min(max(exposure_ev, ev_min), ev_max))
        self._frame = 0
        self.last_delta: Optional[float] = None

    def exposure_for_next_frame(self) -> float:
        return self._ev

    def predict_delta(self, img: np.ndarray) -> float:
        """log2 of the multiplier the network gives for this image."""
        return self._delta(histogram_features(img, self.params["bits"]))

    def _delta(self, f: np.ndarray) -> float:
        with self._torch.no_grad():
            x = self.net(self._torch.from_numpy(f)[None])
        return float(multiplier_ev(x)[0])

    def update(self, img: np.ndarray, exposure_ev: Optional[float] = None):
        from .adec import Update
        from .metrics import metrics_from_histogram

        ev = self._ev if exposure_ev is None else float(exposure_ev)
        if not np.isfinite(ev):  # a NaN would stay in the controller for good
            from .errors import InvalidValueError

            raise InvalidValueError(f"exposure_ev: expected a finite exposure in EV, got {exposure_ev!r}")
        levels, bits = level_histograms(img, self.params["bits"])
        m = metrics_from_histogram(levels[0])  # the 1x1 cell is the whole image: ADEC's S, L, H for the logs
        self.last_delta = self._delta(features_from_levels(levels, bits))
        self._ev = float(min(max(ev + self.last_delta, self.params["ev_min"]), self.params["ev_max"]))
        u = Update(self._frame, ev, m, self._ev, None, None)
        self._frame += 1
        return u

    def __repr__(self) -> str:
        return f"NeuralAE(exposure_ev={self._ev:.3f}, params={self.params})"


# --- training -------------------------------------------------------------------------------------


def _tab_one(args) -> Tuple[np.ndarray, np.ndarray, float]:
    """Worker: one sample's histograms at exposure b + e, and the stereo MAE on the next frame at
    b + e + delta for each tabulated delta."""
    import torch

    from .formation import CameraModel, capture_stereo
    from .scenes import base_ev
    from .stereo import DualExposureStereo

    video_path, t, e, seed = args
    torch.set_num_threads(1)
    global _TAB_MODEL
    if _TAB_MODEL is None:
        _TAB_MODEL = DualExposureStereo.from_pretrained("compact", precision="float32")
    from .data import Video

    video = Video.open(video_path)
    cam = CameraModel()
    f1, f2 = video[t], video[t + 1]
    b = base_ev(f1.radiance_left, cam)
    lo, hi = cam.ev_bounds()
    l1, _ = capture_stereo(f1.radiance_left, f1.radiance_right, float(np.clip(b + e, lo, hi)), cam, seed=seed)
    feats = histogram_features(l1)
    valid = f2.valid_left()
    gt = np.where(valid, f2.disparity_left, 0.0)
    errs = []
    for k, d in enumerate(DELTAS):
        l2, r2 = capture_stereo(
            f2.radiance_left, f2.radiance_right, float(np.clip(b + e + d, lo, hi)), cam, seed=seed + 1 + k
        )
        pred = _TAB_MODEL(l2, r2)
        errs.append(float(np.abs(pred - gt)[valid].mean()) if valid.any() else np.nan)
    return feats, np.asarray(errs, np.float32), e


_TAB_MODEL = None


def tabulate(
    video_paths: Sequence[str],
    samples: int,
    seed: int = 0,
    workers: int = 2,
    progress: bool = True,
    cache: "str | Path | None" = None,
) -> Dict[str, np.ndarray]:
    """The training table: ``samples`` draws of (video, frame t, exposure b + U(-3, 3)); histograms
    (n, 59, 256) and errors (n, 9). With ``cache``, finished rows are kept and a rerun resumes."""
    from ._progress import track

    rng = np.random.default_rng(seed)
    jobs = []
    lengths: Dict[str, int] = {}
    for i in range(samples):
        p = video_paths[int(rng.integers(len(video_paths)))]
        if str(p) not in lengths:
            lengths[str(p)] = _video_len(p)
        n = lengths[str(p)]
        jobs.append((str(p), int(rng.integers(n - 1)), float(rng.uniform(-3.0, 3.0)), int(rng.integers(1 << 40))))
    cache = Path(cache) if cache else None
    done: Dict[int, Tuple] = {}
    if cache is not None and cache.exists():
        with np.load(cache) as z:  # each z[key] reads the whole array: read each once
            index, feats, errs, offs = z["index"], z["features"], z["errors"], z["offset"]
        for i, row in enumerate(index):
            done[int(row)] = (feats[i], errs[i], float(offs[i]))
    todo = [i for i in range(samples) if i not in done]
    if todo:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        from ._procs import quiet_worker

        with ctx.Pool(max(1, workers), initializer=quiet_worker) as pool:  # leaving it terminates the workers
            it = pool.imap(_tab_one, [jobs[i] for i in todo], chunksize=4)
            for n_done, (i, r) in enumerate(
                track(zip(todo, it), progress, desc="neural-ae table", unit="sample", total=len(todo))
            ):
                done[i] = r
                if cache is not None and (n_done + 1) % 50 == 0:
                    _save_table(cache, done)
        if cache is not None:
            _save_table(cache, done)
    idx = sorted(done)
    return {
        "index": np.asarray(idx),
        "features": np.stack([done[i][0] for i in idx]),
        "errors": np.stack([done[i][1] for i in idx]),
        "offset": np.asarray([done[i][2] for i in idx], np.float32),
    }


def _video_len(path: str) -> int:
    from .data import Video

    return len(Video.open(path))


def _save_table(path: Path, done: Dict[int, Tuple]) -> None:
    from .data.io import atomic_path

    idx = sorted(done)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(
                f,
                index=np.asarray(idx),
                features=np.stack([done[i][0] for i in idx]),
                errors=np.stack([done[i][1] for i in idx]),
                offset=np.asarray([done[i][2] for i in idx], np.float32),
            )


def _interp_loss(delta, rel):
    """The tabulated relative error, linearly interpolated at delta (torch, differentiable in delta)."""

    pos = (delta - float(DELTAS[0])) / 0.5
    i0 = pos.detach().floor().clamp(0, len(DELTAS) - 2).long()
    frac = pos - i0.to(pos.dtype)
    e0 = rel.gather(1, i0[:, None])[:, 0]
    e1 = rel.gather(1, (i0 + 1)[:, None])[:, 0]
    return e0 + (e1 - e0) * frac


def fit(
    table: Dict[str, np.ndarray],
    steps: int = 3000,
    lr: float = 2e-3,
    seed: int = 0,
    holdout: float = 0.2,
    width: int = 32,
    progress: bool = True,
) -> Tuple[Any, Dict[str, float]]:
    """Trains the network on a table; returns it and held-out figures (mean relative error of the
    network's choice, of keeping the exposure, and of the per-sample best tabulated delta)."""
    import torch

    from ._progress import track

    ok = np.isfinite(table["errors"]).all(axis=1)
    feats, errs = table["features"][ok], table["errors"][ok]
    if len(feats) < 10:
        raise InvalidValueError(f"table: expected at least 10 usable samples, got {len(feats)}")
    rel = errs / np.maximum(errs.min(axis=1, keepdims=True), 1e-3)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(feats))
    n_val = max(1, int(len(feats) * holdout))
    va, tr = perm[:n_val], perm[n_val:]
    torch.manual_seed(seed)
    net = NeuralAENet(width)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    ft, rt = torch.from_numpy(feats), torch.from_numpy(rel.astype(np.float32))
    for step in track(range(steps), progress, desc="neural-ae fit", unit="step"):
        b = torch.from_numpy(rng.choice(tr, size=min(64, len(tr))))
        loss = _interp_loss(multiplier_ev(net(ft[b])), rt[b]).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()
    with torch.no_grad():
        d = multiplier_ev(net(ft[torch.from_numpy(va)]))
        ours = float(_interp_loss(d, rt[torch.from_numpy(va)]).mean())
    keep = float(rel[va, list(DELTAS).index(0.0)].mean())
    return net, {
        "val_samples": int(n_val),
        "train_samples": int(len(tr)),
        "val_rel_error_neural": round(ours, 4),
        "val_rel_error_keep": round(keep, 4),
        "val_rel_error_oracle": 1.0,
    }


def save(net, path: "str | Path", info: Dict) -> None:
    import torch

    from .data.io import atomic_path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save(
            {
                "kind": "neural_ae",
                "model": net.state_dict(),
                "width": net.head.in_features // (BINS // 16),
                "info": info,
            },
            tmp,
        )
