#!/usr/bin/env bash
# Reproduces the shipped compact weights on a CPU: single-exposure training, then dual-exposure
# fine-tuning on small renders, then on small and larger renders, then with wider exposure gaps and
# scene contrasts, then with the inference flows, then with large renders for real scenes' disparities,
# then as inference runs them: image warp, fused context and a weight floor (stages 1-12: the scenes
# without street furniture, generator version 2's), then on the scenes with street furniture (stage 13)
# (about 5.5 hours on 2 cores, rendering included).
# Resumable: rerun after an interruption.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-.train_data}
OUT=${OUT:-train_out}
.venv/bin/dualexpo train --config compact --stage single --steps ${SINGLE_STEPS:-2500} --data "$DATA" --out "$OUT/single" --no-progress \
  --no-furniture
.venv/bin/dualexpo train --config compact --stage dual --steps ${DUAL_STEPS:-2000} --data "$DATA" --out "$OUT/dual" \
  --init "$OUT/single/final.pt" --no-progress --no-furniture
# Stage 3: dual-exposure fine-tuning with larger renders too (640x192, disparities up to ~40 px).
.venv/bin/python - "$DATA" "${DATA}2" "$OUT" "${STAGE3_STEPS:-1200}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import get_config
from dualexpo.stereo.train import TrainConfig, train
small, large, out, steps = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
data.generate(large, "train", videos=60, frames=8, size=(640, 192), seed=10, progress=False, furniture=False)
vids = list(data.open_dataset(small, "train")) + list(data.open_dataset(large, "train"))
train(vids, f"{out}/dual2", get_config("compact"), TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual",
      lr=2e-4, seed=1), init=f"{out}/dual/final.pt", progress=False)
PY
# Stage 4: exposure gaps up to 3 EV (ADEC's range) and scenes of wider DR (contrast augmentation).
.venv/bin/python - "$DATA" "${DATA}2" "$OUT" "${STAGE4_STEPS:-1000}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import get_config
from dualexpo.stereo.train import TrainConfig, train
small, large, out, steps = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
vids = list(data.open_dataset(small, "train")) + list(data.open_dataset(large, "train"))
train(vids, f"{out}/dual3", get_config("compact"), TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual",
      lr=1e-4, seed=3, gap_ev=(0.0, 3.0), contrast_max=2.5), init=f"{out}/dual2/final.pt", progress=False)
PY
# Stage 5: the same, 3000 steps more.
.venv/bin/python - "$DATA" "${DATA}2" "$OUT" "${STAGE5_STEPS:-3000}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import get_config
from dualexpo.stereo.train import TrainConfig, train
small, large, out, steps = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
vids = list(data.open_dataset(small, "train")) + list(data.open_dataset(large, "train"))
train(vids, f"{out}/dual4", get_config("compact"), TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual",
      lr=1e-4, seed=4, gap_ev=(0.0, 3.0), contrast_max=2.5), init=f"{out}/dual3/final.pt", progress=False)
PY
# Stages 6 and 7: the same with the inference flows (DIS medium, forward-backward checked: frame 2 gets no
# weight where it has no match), 1000 steps each.
for st in 6 7; do
  prev=$([ $st = 6 ] && echo dual4 || echo dual6)
  .venv/bin/python - "$DATA" "${DATA}2" "$OUT" "${STAGE67_STEPS:-1000}" "$st" "$prev" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import FusionConfig, get_config
FLOWS = FusionConfig(flow_preset=2, flow_check=True)  # DIS as inference runs it
from dualexpo.stereo.train import TrainConfig, train
small, large, out, steps, st, prev = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
vids = list(data.open_dataset(small, "train")) + list(data.open_dataset(large, "train"))
train(vids, f"{out}/dual{st}", get_config("compact"), TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual",
      lr=1e-4, seed=st, gap_ev=(0.0, 3.0), contrast_max=2.5, fusion=FLOWS),
      init=f"{out}/{prev}/final.pt", progress=False)
PY
done
# Stages 8 to 10: disparities as large as real scenes' (Middlebury at third size: median 42 px, up to
# 77; the renders above reach 46 px): 48 more videos at 1280x384 (seed 12; about 12 minutes to render),
# 2000 steps with them drawn twice as often, 1000 steps at half the rate with every video alike, then
# 1000 steps at 3e-5 with the 320x96 videos drawn twice as often (the test split's size).
.venv/bin/python - "$DATA" "${DATA}2" "${DATA}3" "$OUT" "${STAGE8_STEPS:-2000}" "${STAGE9_STEPS:-1000}" "${STAGE10_STEPS:-1000}" "${STAGE12_STEPS:-1000}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import FusionConfig, get_config
FLOWS = FusionConfig(flow_preset=2, flow_check=True)  # DIS as inference runs it
AS_INFERENCE = FLOWS.variant(warp="images", context="fused", weight_floor=0.1)  # stage 12
from dualexpo.stereo.train import TrainConfig, train
small, large, wide, out = sys.argv[1:5]
steps8, steps9, steps10, steps12 = (int(v) for v in sys.argv[5:9])
data.generate(wide, "train", videos=48, frames=8, size=(1280, 384), seed=12, progress=False, furniture=False)
small, large, big = (list(data.open_dataset(d, "train")) for d in (small, large, wide))
for st, steps, lr, prev, mix in ((8, steps8, 1e-4, "dual7", small + large + big + big),
                                 (9, steps9, 5e-5, "dual8", small + large + big),
                                 (10, steps10, 3e-5, "dual9", small + small + large + big)):
    train(mix, f"{out}/dual{st}", get_config("compact"), TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual",
          lr=lr, seed=st + 3, gap_ev=(0.0, 3.0), contrast_max=2.5, fusion=FLOWS),
          init=f"{out}/{prev}/final.pt", progress=False)
# Stage 12: the stage-10 recipe as inference runs it: frame 2's image warped before encoding, the
# context encoder fed the fused left images (FusionConfig.context = "fused") and a floor of 0.1 on the
# fusion weights, 1000 steps from stage 10. (Stage 11, shipped before it, was the same with no floor
# and seed 15.)
train(small + small + large + big, f"{out}/dual12",
      get_config("compact"),
      TrainConfig(steps=steps12, batch=4, crop=(96, 320), stage="dual", lr=3e-5, seed=16, gap_ev=(0.0, 3.0),
                  contrast_max=2.5, fusion=AS_INFERENCE), init=f"{out}/dual10/final.pt", progress=False)
PY
# Stage 13: the stage-12 variant on the same three sets rendered with street furniture (generator
# version 3; about 36 minutes to render), 1500 steps at 6e-5 from stage 12 (about 47 minutes).
.venv/bin/python - "${DATA}_f" "${DATA}_f2" "${DATA}_f3" "$OUT" "${STAGE13_STEPS:-1500}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import FusionConfig, get_config
AS_INFERENCE = FusionConfig(flow_preset=2, flow_check=True, warp="images", context="fused", weight_floor=0.1)
from dualexpo.stereo.train import TrainConfig, train
small, large, wide, out, steps = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
for d, n, size, seed in ((small, 60, (320, 96), 0), (large, 60, (640, 192), 10), (wide, 48, (1280, 384), 12)):
    data.generate(d, "train", videos=n, frames=8, size=size, seed=seed, progress=False)
small, large, big = (list(data.open_dataset(d, "train")) for d in (small, large, wide))
train(small + small + large + big, f"{out}/dual13",
      get_config("compact"),
      TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual", lr=6e-5, seed=19, gap_ev=(0.0, 3.0),
                  contrast_max=2.5, fusion=AS_INFERENCE), init=f"{out}/dual12/final.pt", progress=False)
PY
mkdir -p python/dualexpo/stereo/weights
.venv/bin/python - "$OUT/dual13/final.pt" python/dualexpo/stereo/weights/compact.pt <<'PY'
import sys, torch
state = torch.load(sys.argv[1], map_location="cpu", weights_only=True)
# Ship the weights and configs only (no optimizer state): a few MB. "fusion": the switches these weights
# run with, the shipped preset (training's plus the inference-only choices: flow confidence 0.5 and
# DIS on images enlarged to 640 px; docs/models/compact.md).
from dualexpo.stereo.config import PRESETS
out = {k: state[k] for k in ("model", "config", "train", "step")}
out["fusion"] = PRESETS["shipped"].as_dict()
torch.save(out, sys.argv[2])
PY
echo "wrote python/dualexpo/stereo/weights/compact.pt"
