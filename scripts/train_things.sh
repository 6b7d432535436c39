#!/usr/bin/env bash
# The backbone on the FlyingThings-style world (python/dualexpo/data/things.py): renders the things
# split, then trains the compact layers at 1/4 resolution (config compact4) from the shipped compact
# weights, single exposure (the paper's recipe: single-exposure pretraining first; the dual-exposure
# fine-tune follows on top of it). Resumable: rerun after an interruption (finished scenes and
# last.pt are kept). About 20 min of rendering and 1 hour per 1000 steps on 2 CPU cores.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-.things_data}
OUT=${OUT:-train_out/things}
VIDEOS=${VIDEOS:-360}
.venv/bin/dualexpo dataset generate --split things --videos "$VIDEOS" --out "$DATA" --no-progress
.venv/bin/dualexpo train --world things --config compact4 --stage single --data "$DATA" --videos "$VIDEOS" \
  --init python/dualexpo/stereo/weights/compact.pt --out "$OUT/single4" --steps "${STEPS:-2000}" \
  --crop 128x256 --lr 2e-4 --checkpoint-every 100 --no-progress
