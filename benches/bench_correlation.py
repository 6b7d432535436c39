"""Speed of the Rust band correlation against RAFT-Stereo's CorrBlock1D form in torch, same process.

Features at 1/4 resolution, 256 channels, 4 levels, radius 4, a band of 48 disparities at 1/4
(192 px at full resolution). Prints times and ratios (torch / Rust): > 1 means Rust is faster.
    python benches/bench_correlation.py [--quick]
"""

from __future__ import annotations

import argparse

import torch

from dualexpo.stereo.corr import CorrBlock1D, CorrPyramid

from _timing import bench


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    t = 0.3 if a.quick else 1.5
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    for W, H in [(1280, 384), (1440, 928)]:
        w, h, c, d = W // 4, H // 4, 256, 48
        g = torch.Generator().manual_seed(0)
        f1, f2 = torch.randn(1, c, h, w, generator=g), torch.randn(1, c, h, w, generator=g)
        disp = torch.rand(1, h, w, generator=g) * 40
        with torch.no_grad():
            ref_build = bench(lambda: CorrBlock1D(f1, f2, 4, 4)(disp), t)
            ours_build = bench(lambda: CorrPyramid(f1, f2, d, 4, 4, impl="rust")(disp), t)
            blk, pyr = CorrBlock1D(f1, f2, 4, 4), CorrPyramid(f1, f2, d, 4, 4, impl="rust")
            ref_look = bench(lambda: blk(disp), t)
            ours_look = bench(lambda: pyr(disp), t)
            band_torch = bench(lambda: CorrPyramid(f1, f2, d, 4, 4, impl="torch")(disp), t)
        print(
            f"{W}x{H} (features {w}x{h}x{c}, band {d}): volume+pyramid+lookup: CorrBlock1D {ref_build * 1e3:7.1f} ms, "
            f"Rust {ours_build * 1e3:6.1f} ms, ratio {ref_build / ours_build:4.1f}x "
            f"(plain-torch band {band_torch * 1e3:6.1f} ms)"
            f" | one lookup: CorrBlock1D {ref_look * 1e3:6.2f} ms, Rust {ours_look * 1e3:5.2f} ms, "
            f"ratio {ref_look / ours_look:4.1f}x"
            f" | 32 lookups: {32 * ref_look:5.2f} s vs {32 * ours_look:5.2f} s"
        )
        # Training: forward and backward of volume + lookup.
        a1, a2 = f1.clone().requires_grad_(True), f2.clone().requires_grad_(True)

        def train(impl):
            if impl == "block":
                out = CorrBlock1D(a1, a2, 4, 4)(disp)
            else:
                out = CorrPyramid(a1, a2, d, 4, 4, impl="rust")(disp)
            out.sum().backward()

        tr_ref, tr_ours = bench(lambda: train("block"), t), bench(lambda: train("rust"), t)
        print(
            f"   forward+backward: CorrBlock1D {tr_ref * 1e3:7.1f} ms, Rust {tr_ours * 1e3:7.1f} ms, "
            f"ratio {tr_ref / tr_ours:4.1f}x"
        )


if __name__ == "__main__":
    main()
