"""Regression tests of issue 36's rows that have no other natural home (each docstring names its row)."""

import numpy as np
import pytest

from dualexpo.data.io import DataFormatError


def _write_colour_pfm(path, h, w):
    data = np.zeros((h, w, 3), "<f4")
    with open(path, "wb") as f:
        f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
        f.write(data[::-1].tobytes())


def test_a_colour_pfm_as_ground_truth_is_named(tmp_path):
    """Row 23: ``score`` with a 3-channel PFM as ground truth said "pred: S is 60x40, its ground truth
    60x40"; now the ground truth's file is named as a colour PFM where a one-channel one is expected."""
    import cv2

    from dualexpo.evaluation.score import score

    scene = tmp_path / "gt" / "Toy"
    scene.mkdir(parents=True)
    img = np.random.default_rng(0).integers(0, 255, (40, 60, 3), dtype=np.uint8)
    cv2.imwrite(str(scene / "im0.png"), img)
    cv2.imwrite(str(scene / "im1.png"), img)
    _write_colour_pfm(scene / "disp0GT.pfm", 40, 60)
    pred = tmp_path / "pred"
    pred.mkdir()
    np.save(pred / "Toy.npy", np.ones((40, 60), np.float32))
    with pytest.raises(DataFormatError, match=r"gt: .*disp0GT.pfm: expected a one-channel PFM"):
        score(tmp_path / "gt", pred, progress=False)


def test_a_huge_correlation_band_is_a_named_error():
    """Issue 36 (from the earlier pass): ``corr.corr_pyramid`` with a huge ``max_disp`` raised a bare
    MemoryError; now the band volume's size is checked first and the error names max_disp."""
    import torch

    from dualexpo.errors import InvalidValueError
    from dualexpo.stereo.corr import corr_pyramid

    f = torch.zeros(1, 8, 4, 16)
    with pytest.raises(InvalidValueError, match=r"max_disp: the band volume .* 1 x 4 x 16 x 100000000"):
        corr_pyramid(f, f, 100_000_000)
    assert corr_pyramid(f, f, 16).levels[0].numel() > 0  # a sane band still builds
