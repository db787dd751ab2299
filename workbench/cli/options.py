"""argparse value types and bound checks shared by the subcommands."""

from __future__ import annotations

import argparse

from workbench.errors import WorkbenchError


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


def _ints(text: str, count: int, separators: str, what: str, low: int, high: int) -> tuple[int, ...]:
    parts = text.lower().replace("×", "x")
    for sep in separators[1:]:
        parts = parts.replace(sep, separators[0])
    try:
        values = [int(p) for p in parts.split(separators[0])]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
    if len(values) == 1:
        values = values * count
    if len(values) != count or min(values) < low or max(values) > high:
        raise argparse.ArgumentTypeError(f"{what} with {low} <= N <= {high}, got {text!r}")
    return tuple(values)


def image_size(low: int = 1, high: int = 16384):
    """An argparse type for ``N`` or ``WxH`` (pixels, each in ``[low, high]``) → ``(W, H)``."""

    def parse(text: str) -> tuple[int, int]:
        return _ints(text, 2, "x", "size must be N or WxH", low, high)  # type: ignore[return-value]

    return parse


def grid_shape(high: int = 2048):
    """An argparse type for ``N`` or ``NX,NY,NZ`` (voxels, each in ``[2, high]``) → a 3-tuple."""

    def parse(text: str) -> tuple[int, int, int]:
        return _ints(text, 3, ",x", "grid must be N or NX,NY,NZ", 2, high)  # type: ignore[return-value]

    return parse


def check_bounds(args, **bounds) -> None:
    """Raise :class:`WorkbenchError` naming the first option of ``args`` outside its bounds.

    ``bounds`` maps an attribute of ``args`` to ``(low, high)`` (``None``: unbounded), e.g.
    ``check_bounds(args, count=(1, None), grid=(2, 2048))``; the message is
    "--grid must be >= 2, got 1", so the user knows which option to change.
    """
    for name, (low, high) in bounds.items():
        value = getattr(args, name)
        if (low is not None and value < low) or (high is not None and value > high):
            option = "--" + name.replace("_", "-")
            if low is not None and high is not None:
                rule = f"between {low} and {high}"
            elif low is not None:
                rule = f">= {low}"
            else:
                rule = f"<= {high}"
            raise WorkbenchError(f"{option} must be {rule}, got {value}")
