#!/usr/bin/env bash
# A CPU-budget training of a paper-size configuration (CONFIG=realtime or default), so that its accuracy
# can be stated on this project's 2-core machine: single-exposure training on the furnished 320x96
# renders, then dual-exposure fine-tuning on those and the 640x192 renders, as inference runs it (frame
# 2's image warped before encoding, DIS medium with the forward-backward check, a weight floor of 0.1).
# Step times here (batch 4, crops 320x96 = WxH): realtime about 2.5-3.3 s single / 3.7-4.8 s dual, default
# about 7.3-7.9 s single / 8-12 s dual (2026-12-19: 1.9 hours in all). Both are far below compact's
# 19,200-step recipe for networks several times its size, so the weights are under-trained and do not
# ship (experiments/stereo_model_history.md, "Realtime configuration on a CPU budget" and "Default configuration on a
# CPU budget"); on a GPU give SINGLE_STEPS / DUAL_STEPS the compact recipe's sizes or more.
# Resumable: rerun after an interruption.
set -euo pipefail
cd "$(dirname "$0")/.."
CONFIG=${CONFIG:-realtime}
case "$CONFIG" in
  realtime) seed=30; single_steps=1600; dual_steps=250 ;;
  default) seed=40; single_steps=600; dual_steps=100 ;;
  *) echo "CONFIG: expected realtime or default, got '$CONFIG'" >&2; exit 2 ;;
esac
# The furnished renders of train_compact.sh's stage 13 (${DATA}_f and ${DATA}_f2 there, DATA=.train_data):
# the same videos (320x96 seed 0, 640x192 seed 10), rendered once for every script.
DATA=${DATA:-.train_data_f}
OUT=${OUT:-train_out/$CONFIG}
.venv/bin/dualexpo train --config "$CONFIG" --stage single --steps "${SINGLE_STEPS:-$single_steps}" --batch 4 --crop 320x96 \
  --data "$DATA" --out "$OUT/single" --seed "$seed" --checkpoint-every "${CHECKPOINT_EVERY:-100}" --no-progress
.venv/bin/python - "$DATA" "${DATA}2" "$OUT" "${DUAL_STEPS:-$dual_steps}" "$CONFIG" "$((seed + 1))" "${CHECKPOINT_EVERY:-100}" <<'PY'
import sys
from dualexpo import data
from dualexpo.stereo.config import FusionConfig, get_config
FLOWS = FusionConfig(warp="images", weight_floor=0.1, flow_preset=2, flow_check=True)
from dualexpo.stereo.train import TrainConfig, train
small, large, out, steps, config, seed, every = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5], int(sys.argv[6]), int(sys.argv[7])
data.generate(large, "train", videos=60, frames=8, size=(640, 192), seed=10, progress=False)
vids = list(data.open_dataset(small, "train")) + list(data.open_dataset(large, "train"))
train(vids, f"{out}/dual", get_config(config),
      TrainConfig(steps=steps, batch=4, crop=(96, 320), stage="dual", lr=1e-4, seed=seed, gap_ev=(0.0, 3.0),
                  contrast_max=2.5, fusion=FLOWS, checkpoint_every=every),
      init=f"{out}/single/final.pt", progress=False)
PY
echo "wrote $OUT/dual/final.pt"
