#!/usr/bin/env bash
# A CPU-budget training of the `realtime` configuration (RAFT-Stereo's realtime setting: shared
# backbone, features at 1/8, two GRU levels, slow-fast, 7 iterations; 4.9M parameters here), so that its
# accuracy can be stated on this project's 2-core machine: single-exposure training on the furnished
# 320x96 renders, then dual-exposure fine-tuning on those and the 640x192 renders, as inference runs
# it (frame 2's image warped before encoding, DIS medium with the forward-backward check, a weight
# floor of 0.1). A single-exposure step is about 2.5 s here (batch 4, crops 96x320): 1600 + 250 steps are about
# 1.6 hours, a tenth of compact's 19,200-step recipe for a network 4.6x its size, so the weights are
# under-trained and do not ship (docs/stereo_model.md, "Realtime configuration on a CPU budget"); on a GPU give
# SINGLE_STEPS / DUAL_STEPS the compact recipe's sizes or more.
# Resumable: rerun after an interruption.
set -euo pipefail
cd "$(dirname "$0")/.."
# The furnished renders of train_compact.sh's stage 13 (${DATA}_f and ${DATA}_f2 there, DATA=.train_data):
# the same videos (320x96 seed 0, 640x192 seed 10), rendered once for both scripts.
DATA=${DATA:-.train_data_f}
OUT=${OUT:-train_out/realtime}
.venv/bin/dualexpo train --config realtime --stage single --steps "${SINGLE_STEPS:-1600}" --batch 4 --crop 96x320 \
  --data "$DATA" --out "$OUT/single" --seed 30 --checkpoint-every 100 --no-progress
.venv/bin/python - "$DATA" "${DATA}2" "$OUT" "${DUAL_STEPS:-250}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import get_config
from dualexpo.stereo.train import TrainConfig, train
small, large, out, steps = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
data.generate(large, "train", videos=60, frames=8, size=(640, 192), seed=10, progress=False)
vids = list(data.open_dataset(small, "train")) + list(data.open_dataset(large, "train"))
train(vids, f"{out}/dual", get_config("realtime").variant(warp="images", weight_floor=0.1),
      TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual", lr=1e-4, seed=31, gap_ev=(0.0, 3.0),
                  contrast_max=2.5, flow_preset=2, flow_check=True, checkpoint_every=100),
      init=f"{out}/single/final.pt", progress=False)
PY
echo "wrote $OUT/dual/final.pt"
