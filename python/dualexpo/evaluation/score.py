"""Scores on a user's own stereo data with ground truth (``dualexpo score``): EPE, bad-1/2/3 and D1 of
each image and their means, for predictions in a folder or for the shipped model (and OpenCV's SGBM)
run on the pairs.

Layouts (``--layout``, found from the folder's contents when "auto"):

* ``middlebury2006``: ``<scene>/view1.png``, ``view5.png``, ``disp1.png`` (disparity = value /
  ``gt_scale``, 0 unknown; 3 for the third-size images, 1 for full size). Also the 2005 sets.
* ``middlebury2014``: ``<scene>/im0.png``, ``im1.png``, ``disp0GT.pfm`` (or ``disp0.pfm``; inf
  unknown).
* ``kitti2015``: ``image_2/<id>_10.png``, ``image_3/<id>_10.png``, ``disp_occ_0/<id>_10.png``
  (16-bit, value / 256, 0 unknown).

Predictions (``pred``): one file per image named after the scene (Middlebury: ``<scene>.pfm``,
``.png`` as KITTI 16-bit, or ``.npy``) or after the KITTI id (``<id>_10.png`` ...).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..data.io import DataFormatError, read_npy, read_pfm
from ..errors import InvalidValueError
from .metrics import image_values

__all__ = ["LAYOUTS", "find_layout", "samples", "score"]

LAYOUTS = ("middlebury2006", "middlebury2014", "kitti2015")
METRICS = ("epe_px", "bad1", "bad2", "bad3", "d1")


def find_layout(root: Path) -> str:
    if (root / "image_2").is_dir() and ((root / "disp_occ_0").is_dir() or (root / "disp_noc_0").is_dir()):
        return "kitti2015"
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        if (sub / "im0.png").exists() and ((sub / "disp0GT.pfm").exists() or (sub / "disp0.pfm").exists()):
            return "middlebury2014"
        if (sub / "view1.png").exists() and (sub / "disp1.png").exists():
            return "middlebury2006"
    raise InvalidValueError(
        f"gt: {str(root)!r} is none of the layouts {LAYOUTS} (Middlebury scene folders, or KITTI's image_2/ and "
        "disp_occ_0/)"
    )


def samples(root: Path, layout: str, gt_scale: float = 3.0) -> List[Dict]:
    """(name, left, right paths, ground-truth loader) of every image of ``root``."""
    import functools

    import cv2

    from ..depthio import read_kitti_png

    def png_disp(p, scale):
        def load():
            v = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if v is None or v.ndim != 2:
                raise DataFormatError(f"{p}: expected a single-channel disparity PNG")
            return np.where(v > 0, v.astype(np.float32) / scale, np.nan).astype(np.float32)

        return load

    def pfm_disp(p):
        def load():
            d = read_pfm(p)
            if d.ndim != 2:  # a colour PFM ('PF') is no disparity map
                raise DataFormatError(f"gt: {p}: expected a one-channel PFM ('Pf'), got {d.shape[2]} channels ('PF')")
            return np.where(np.isfinite(d) & (d > 0), d, np.nan).astype(np.float32)

        return load

    out = []
    if layout == "kitti2015":
        gt_dir = root / "disp_occ_0" if (root / "disp_occ_0").is_dir() else root / "disp_noc_0"
        for g in sorted(gt_dir.glob("*_10.png")):
            out.append(
                {
                    "name": g.stem,
                    "left": root / "image_2" / g.name,
                    "right": root / "image_3" / g.name,
                    "gt": functools.partial(read_kitti_png, g),
                }
            )
    else:
        for sub in sorted(p for p in root.iterdir() if p.is_dir()):
            if layout == "middlebury2014":
                g = sub / "disp0GT.pfm" if (sub / "disp0GT.pfm").exists() else sub / "disp0.pfm"
                if (sub / "im0.png").exists() and g.exists():
                    out.append({"name": sub.name, "left": sub / "im0.png", "right": sub / "im1.png", "gt": pfm_disp(g)})
            elif (sub / "view1.png").exists() and (sub / "disp1.png").exists():
                out.append(
                    {
                        "name": sub.name,
                        "left": sub / "view1.png",
                        "right": sub / "view5.png",
                        "gt": png_disp(sub / "disp1.png", gt_scale),
                    }
                )
    if not out:
        raise InvalidValueError(f"gt: no {layout} images with ground truth under {str(root)!r}")
    return out


def _read_pred(pred: Path, name: str) -> np.ndarray:
    from ..depthio import read_kitti_png

    for ext, reader in ((".pfm", read_pfm), (".npy", read_npy), (".png", read_kitti_png)):
        p = pred / f"{name}{ext}"
        if p.exists():
            d = np.asarray(reader(p), np.float32)
            return d[..., 0] if d.ndim == 3 else d
    raise InvalidValueError(f"pred: no {name}.pfm, {name}.npy or {name}.png in {str(pred)!r}")


def score(
    gt: "str | os.PathLike",
    pred: "Optional[str | os.PathLike]" = None,
    layout: str = "auto",
    gt_scale: float = 3.0,
    model=None,
    sgbm: bool = False,
    save_pred: "Optional[str | os.PathLike]" = None,
    progress: bool = True,
) -> Dict:
    """Per-image metrics and their means for the predictions in ``pred``, else for ``model`` (a
    ``DualExposureStereo``) run on each pair (its disparities saved as PFM in ``save_pred`` where
    given); ``sgbm`` adds OpenCV's SGBM (``evaluation.sgbm``, over the image's ground-truth range) on
    the same pixels. Unknown ground truth and predictions that are not finite count as they are: a
    missing prediction is an error, a NaN one is scored as 0 px."""
    from ..data.io import write_pfm
    from ..depthio import read_image

    root = Path(gt)
    if not root.is_dir():
        raise InvalidValueError(f"gt: {str(root)!r} is not a folder")
    if layout == "auto":
        layout = find_layout(root)
    if layout not in LAYOUTS:
        raise InvalidValueError(f"layout: expected auto or one of {LAYOUTS}, got {layout!r}")
    if not (np.isfinite(gt_scale) and gt_scale > 0):
        raise InvalidValueError(f"gt_scale: expected a finite number > 0, got {gt_scale!r}")
    if pred is None and model is None:
        raise InvalidValueError("pred: give a folder of predictions or a model to run")
    if pred is not None and not Path(pred).is_dir():
        raise InvalidValueError(f"pred: {str(pred)!r} is not a folder")
    items = samples(root, layout, gt_scale)
    methods = ["pred" if pred is not None else "model"] + (["sgbm"] if sgbm else [])
    rows: Dict[str, Dict[str, Dict[str, float]]] = {}
    skipped: List[str] = []
    it = items
    if progress:
        from tqdm import tqdm

        it = tqdm(items, desc="score", unit="image")
    for s in it:
        g = s["gt"]()
        valid = np.isfinite(g)
        if not valid.any():
            skipped.append(s["name"])
            continue
        if pred is None or sgbm:  # each image read once, for the model and SGBM both
            left, right = read_image(s["left"]), read_image(s["right"])
        if pred is not None:
            d = _read_pred(Path(pred), s["name"])
        else:
            from ..stereo.sgm import DualExposureSGM

            if isinstance(model, DualExposureSGM):
                # SGM searches the ground truth's range rounded up to 16, as SGBM does below (its
                # default of 128 px would miss wider scenes).
                top = int(np.ceil(max(float(np.nanmax(g)), 1.0) / 16) * 16)
                d = model.with_variant(max_disp=min(top, 4096))(left, right)
            else:
                d = model(left, right)
            if save_pred is not None:
                write_pfm(Path(save_pred) / f"{s['name']}.pfm", d)
        if d.shape != g.shape:
            raise InvalidValueError(
                f"pred: {s['name']} is {d.shape[1]}x{d.shape[0]}, its ground truth {g.shape[1]}x{g.shape[0]}"
            )
        row = {methods[0]: _values(d, g, valid)}
        if sgbm:
            from .sgbm import sgbm as run_sgbm

            if left.ndim == 2:
                left, right = (np.repeat(x[..., None], 3, 2) for x in (left, right))
            row["sgbm"] = _values(run_sgbm(left, right, int(np.ceil(np.nanmax(g)))), g, valid)
        rows[s["name"]] = row
    if not rows:
        raise InvalidValueError(f"gt: no image under {str(root)!r} has a known disparity")
    mean = {m: {k: round(float(np.mean([rows[n][m][k] for n in rows])), 4) for k in METRICS} for m in methods}
    return {
        "layout": layout,
        "root": str(root),
        "images": len(rows),
        "without_ground_truth": skipped,
        "methods": methods,
        "mean": mean,
        "per_image": rows,
    }


def _values(d, g, valid) -> Dict[str, float]:
    v = image_values(np.nan_to_num(d, nan=0.0, posinf=0.0, neginf=0.0), g, valid)
    return {k: round(v[k], 4) for k in METRICS}
