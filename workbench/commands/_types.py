"""argparse value types shared by the subcommands (a ``_`` module: ``cli.py`` does not load it
as a command)."""

from __future__ import annotations

import argparse


def positive_int(text: str) -> int:
    """An integer >= 1, else an ``argparse`` error naming the text."""
    return _int_at_least(text, 1, "a positive integer")


def samples_per_pixel(text: str) -> int:
    """Samples per pixel: 1 to ``dsr.MAX_SAMPLES`` (256), else an ``argparse`` error."""
    value = _int_at_least(text, 1, "a positive integer")
    if value > 256:  # dsr.scene.MAX_SAMPLES, without importing dsr at parser build time
        raise argparse.ArgumentTypeError(f"at most 256 samples per pixel, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds, generation numbers), else an ``argparse`` error."""
    return _int_at_least(text, 0, "a non-negative integer")


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value
