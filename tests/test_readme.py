"""The Python examples of README.md and docs/usage.md run as written (each file's fenced blocks in
order, in one namespace, in a folder holding the images they read)."""

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _blocks(path: Path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/usage.md"])
def test_the_python_examples_run(doc, tmp_path, monkeypatch):
    blocks = _blocks(ROOT / doc)
    assert blocks, f"{doc} has no Python example"
    rng = np.random.default_rng(0)
    left = rng.integers(20, 200, (48, 96, 3), dtype=np.uint8)
    images = {"l1": left, "r1": np.roll(left, -3, axis=1), "l2": left // 2, "r2": np.roll(left, -3, axis=1) // 2}
    for name, img in images.items():
        cv2.imwrite(str(tmp_path / f"{name}.png"), img)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, code in enumerate(blocks):
        exec(compile(code, f"{doc} block {i + 1}", "exec"), namespace)
    if "disparity" in namespace:  # the depth example: a disparity map of the images' size
        assert namespace["disparity"].shape == left.shape[:2] and np.isfinite(namespace["disparity"]).all()
