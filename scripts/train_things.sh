#!/usr/bin/env bash
# The backbone on the FlyingThings-style world (python/dualexpo/data/things.py): renders the things
# split, then fine-tunes single-exposure stereo on it from the shipped compact weights (the paper's
# recipe: single-exposure pretraining first; the dual-exposure fine-tune follows on top of it).
#   CONFIG=compact  (default): the shipped layers at 1/8, 900 steps, crops 288x160, lr 1e-4
#   CONFIG=compact4: the same layers at 1/4 (train.adapt_state starts it from compact), 2000 steps,
#                    crops 256x128, lr 2e-4
#   WORLD=things (default, lit over 10-20 stops) or things_moderate (the same scenes, about 4-8 stops;
#                    its runs are named ..._moderate)
# Resumable: rerun after an interruption (finished scenes and last.pt are kept). Rendering about
# 15 min, training about 2.7 s (compact) / 2.3-6 s (compact4) per step on 2 CPU cores.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-.things_data}
OUT=${OUT:-train_out/things}
VIDEOS=${VIDEOS:-360}
CONFIG=${CONFIG:-compact}
WORLD=${WORLD:-things}
if [ "$CONFIG" = compact4 ]; then
  STEPS=${STEPS:-2000}; CROP=${CROP:-256x128}; LR=${LR:-2e-4}; RUN=single4
else
  STEPS=${STEPS:-900}; CROP=${CROP:-288x160}; LR=${LR:-1e-4}; RUN=single8
fi
if [ "$WORLD" != things ]; then RUN=${RUN}_${WORLD#things_}; fi
.venv/bin/dualexpo dataset generate --split "$WORLD" --videos "$VIDEOS" --out "$DATA" --no-progress
.venv/bin/dualexpo train --world "$WORLD" --config "$CONFIG" --stage single --data "$DATA" --videos "$VIDEOS" \
  --init python/dualexpo/stereo/weights/compact.pt --out "$OUT/$RUN" --steps "$STEPS" \
  --crop "$CROP" --lr "$LR" --checkpoint-every 100 --no-progress
