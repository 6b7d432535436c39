"""Does the learned refinement (``dualexpo.stereo.refine``) beat SGM alone (issue 35)? Each checkpoint on
(a) the rendered validation samples of a cache (``refine_train cache`` of a held-out split: SGM's
inputs as training saw them), and (b) the original images of the Middlebury scenes in ../shared,
single exposure, SGM searching SGBM's range: EPE and bad-2 per scene, on the declared validation
scenes (``VALIDATION``), the ten test scenes and all 15, refined minus SGM with a 95% interval from
resampling scenes (samples, on the renders), and split by pixel class (SGM's valid pixels, its holes).

    .venv/bin/python experiments/refine_sgm.py --refine NAME=CKPT [...] [--val-cache DIR]
        [--out experiments/results/refine_sgm.json]
"""

import argparse

import numpy as np
import torch

from dualexpo.data.middlebury import VALIDATION, load_scene, scene_names
from dualexpo.evaluation.metrics import image_values
from dualexpo.evaluation.paired import paired_difference
from dualexpo.stereo import DualExposureSGM, SGMConfig
from dualexpo.stereo.refine import RefinedSGM, refine_inputs

from stamp import write_result

KEYS = ("epe_px", "bad2")


def renders(net, cache):
    from dualexpo.stereo.refine_train import load_cache

    samples, _ = load_cache(cache)
    rows = []
    for s in samples:
        x = torch.from_numpy(s["x"].astype(np.float32))[None]
        with torch.inference_mode():
            d = net(x)[0, 0].numpy()
        v = s["valid"]
        d0 = s["x"][3].astype(np.float32) * net.cfg.disp_scale
        rows.append((float(np.abs(d0 - s["gt"])[v].mean()), float(np.abs(d - s["gt"])[v].mean())))
    a = np.array(rows)
    return {
        "samples": len(rows),
        "sgm_epe": round(float(a[:, 0].mean()), 4),
        "refined_epe": round(float(a[:, 1].mean()), 4),
        "refined_minus_sgm": paired_difference(list(a[:, 1] - a[:, 0]), [str(i) for i in range(len(a))]),
    }


def middlebury(net):
    rows = {}
    for name in scene_names():
        left, right, gt, _ = load_scene(name)
        top = int(np.ceil(np.nanmax(gt)))
        sgm = DualExposureSGM(SGMConfig(max_disp=int(np.ceil(top / 16) * 16)))
        res = sgm.match(left, right, parts=True)
        x = torch.from_numpy(refine_inputs(res, net.cfg))[None]
        with torch.inference_mode():
            d = np.clip(net(x)[0, 0].numpy(), 0.0, sgm.config.max_disp - 1)
        v = np.isfinite(gt)
        row = {}
        for m, pred in (("sgm", res.disparity), ("refined", d)):
            row[m] = {k: round(val, 4) for k, val in image_values(pred, gt, v).items() if k in KEYS}
            for cls, mask in (("sgm_valid", v & res.valid), ("sgm_holes", v & ~res.valid)):
                row[m][f"epe_{cls}"] = round(float(np.abs(pred - gt)[mask].mean()), 4) if mask.any() else None
        row["holes_share"] = round(float((v & ~res.valid).sum() / v.sum()), 4)
        rows[name] = row
        print(name, "(validation)" if name in VALIDATION else "(test)", row, flush=True)

    def part(names):
        out = {"scenes": len(names)}
        for m in ("sgm", "refined"):
            out[m] = {
                k: round(float(np.mean([rows[n][m][k] for n in names if rows[n][m][k] is not None])), 4)
                for k in (*KEYS, "epe_sgm_valid", "epe_sgm_holes")
            }
        out["refined_minus_sgm"] = {
            k: paired_difference([rows[n]["refined"][k] - rows[n]["sgm"][k] for n in names], names) for k in KEYS
        }
        return out

    names = list(rows)
    val = [n for n in names if n in VALIDATION]
    test = [n for n in names if n not in VALIDATION]
    return {"validation": part(val), "test": part(test), "all": part(names), "per_scene": rows}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--refine", action="append", required=True, help="NAME=CHECKPOINT (repeatable)")
    ap.add_argument("--val-cache", default=None, help="a refine_train cache of held-out renders")
    ap.add_argument("--out", default="experiments/results/refine_sgm.json")
    a = ap.parse_args()
    res = {}
    for spec in a.refine:
        name, _, ckpt = spec.partition("=")
        model = RefinedSGM.from_pretrained(ckpt)
        r = {"checkpoint": ckpt, "step": model.record.get("step"), "config": model.net.cfg.as_dict()}
        if a.val_cache:
            r["renders_validation"] = renders(model.net, a.val_cache)
            print(name, "renders", r["renders_validation"], flush=True)
        r["middlebury"] = middlebury(model.net)
        for p in ("validation", "test", "all"):
            m = r["middlebury"][p]
            print(name, p, m["sgm"], m["refined"], m["refined_minus_sgm"], flush=True)
        res[name] = r
    write_result(a.out, res, ";".join(s.partition("=")[2] for s in a.refine))


if __name__ == "__main__":
    main()
