"""The experiments' shared arguments (experiments/_split.py)."""

import argparse
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _split import add_split_arguments, parse_seeds  # noqa: E402


def test_middlebury_seeds_parse_lists_and_ranges():
    assert parse_seeds("0") == [0]
    assert parse_seeds("1,3") == [1, 3]
    assert parse_seeds("100-103") == [100, 101, 102, 103]
    assert parse_seeds("0-1, 7") == [0, 1, 7]
    for bad in ("a", "", "3-x", "-1"):
        with pytest.raises(argparse.ArgumentTypeError, match="seeds"):
            parse_seeds(bad)


def test_split_arguments_default_to_the_test_videos():
    ap = argparse.ArgumentParser()
    add_split_arguments(ap, seed=1, data_dir=".test_data", middlebury=15)
    a = ap.parse_args([])
    assert (a.middlebury, a.middlebury_seeds, a.middlebury_frames, a.middlebury_warmup) == (15, [0], 8, 4)
    a = ap.parse_args(["--middlebury-seeds", "100-101", "--middlebury-frames", "24", "--middlebury-warmup", "14"])
    assert (a.middlebury_seeds, a.middlebury_frames, a.middlebury_warmup) == ([100, 101], 24, 14)
    with pytest.raises(SystemExit):
        ap.parse_args(["--middlebury-seeds", "x"])
