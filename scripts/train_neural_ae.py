"""Trains the shipped NeuralAE weights (python/dualexpo/weights/neural_ae.pt) on a CPU: tabulates the
compact stereo backbone's error over exposure changes on the synthetic training videos (the same
renders as the stereo model: seed 0 at 320x96 and seed 10 at 640x192), then fits the network.
Resumable (the table is cached in train_out/neural_ae_table.npz).

    .venv/bin/python scripts/train_neural_ae.py [--samples 800] [--steps 3000]
"""

import argparse
import glob
import json
import time
from pathlib import Path

from dualexpo import data, neural_ae


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=800)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--data", default=".train_data")
    ap.add_argument("--cache", default="train_out/neural_ae_table.npz")
    ap.add_argument("--out", default=str(neural_ae.weights_path()))
    a = ap.parse_args()
    data.generate(a.data, "train", videos=60, frames=8, size=(320, 96), seed=0, progress=False)
    data.generate(a.data + "2", "train", videos=60, frames=8, size=(640, 192), seed=10, progress=False)
    paths = sorted(glob.glob(f"{a.data}/train/video_*")) + sorted(glob.glob(f"{a.data}2/train/video_*"))
    Path(a.cache).parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    table = neural_ae.tabulate(paths, a.samples, seed=0, workers=a.workers, cache=a.cache)
    t1 = time.time()
    net, info = neural_ae.fit(table, steps=a.steps)
    info.update(samples=int(len(table["index"])), table_s=round(t1 - t0, 1), fit_s=round(time.time() - t1, 1),
                deltas=[float(d) for d in neural_ae.DELTAS], videos=len(paths))
    neural_ae.save(net, a.out, info)
    Path("docs/models/neural_ae.json").write_text(json.dumps(info, indent=1) + "\n")
    print(json.dumps(info, indent=1))


if __name__ == "__main__":
    main()
