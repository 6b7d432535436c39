"""Which paths and which weights, once the other settings are chosen (experiments/sgm_settings.py)?
Per validation scene, the objective of sgm_settings.py (mean EPE of the original image, the unrelit
capture and the relit ADEC pair) of 8 and 4 paths, and of the paper's weights and the contrast
weights, with paired 95% intervals over the five scenes. The rule: the cheaper setting unless the
interval excludes 0.

    .venv/bin/python experiments/sgm_paths_and_weights.py
"""

import sys

import numpy as np

sys.path.insert(0, "experiments")
import sgm_settings as S

from dualexpo.data.middlebury import VALIDATION, load_scene
from dualexpo.evaluation.metrics import image_values
from dualexpo.evaluation.paired import paired_difference
from dualexpo.stereo import DualExposureSGM, SGMConfig

from stamp import write_result

scenes = [load_scene(n)[:3] for n in VALIDATION]
caps = S.make_captures(100)


def per_scene(cfg):
    out = []
    for (l, r, gt), cap in zip(scenes, caps):
        m = DualExposureSGM(cfg.variant(max_disp=S.search_range(gt)))
        clean = image_values(m(l, r), gt, np.isfinite(gt))["epe_px"]
        m = DualExposureSGM(cfg)
        cond = {
            k: np.mean([image_values(m(*imgs, **kw), g, v)["epe_px"] for imgs, kw, g, v in items])
            for k, items in cap.items()
        }
        out.append({"clean": clean, **cond, "objective": (clean + cond["unrelit"] + cond["relit_dual"]) / 3})
    return out


base = SGMConfig().variant(paths=8, lr_max_diff=2, speckle_size=400, weight_smooth=9)
variants = {
    "chosen_8": base,
    "chosen_4": base.variant(paths=4),
    "contrast_8": base.variant(weights="contrast"),
    "contrast_4": base.variant(paths=4, weights="contrast"),
    "contrast_8_c4": base.variant(weights="contrast", contrast_levels=4.0),
    "contrast_8_c16": base.variant(weights="contrast", contrast_levels=16.0),
}
res = {k: per_scene(v) for k, v in variants.items()}
for k, rows in res.items():
    print(k, {q: round(float(np.mean([r[q] for r in rows])), 4) for q in rows[0]})


def diff(a, b, q="objective"):
    return paired_difference([x[q] - y[q] for x, y in zip(res[a], res[b])], list(VALIDATION))


for a, b in (("chosen_8", "chosen_4"), ("contrast_8", "chosen_8"), ("contrast_4", "chosen_4")):
    print(a, "-", b, "objective", diff(a, b), "relit_dual", diff(a, b, "relit_dual"))
write_result(
    "experiments/results/sgm_paths_and_weights.json",
    {
        "base": base.as_dict(),
        "scenes": list(VALIDATION),
        "seed": 100,
        "per_scene": res,
        "differences": {
            f"{a} - {b}": {"objective": diff(a, b), "relit_dual": diff(a, b, "relit_dual")}
            for a, b in (("chosen_8", "chosen_4"), ("contrast_8", "chosen_8"), ("contrast_4", "chosen_4"))
        },
    },
)
