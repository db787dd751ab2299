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


def library_or_file(source: str, *, what: str = "FILE"):
    """``source`` as an equation file, where it may also be a library name (``torus``).

    A path that exists is read as it is (:func:`ga.files.read_file`: an equation-renderer or a
    genetic-breeder file).  Otherwise a name of :mod:`ga.library` becomes a one-equation
    equation-renderer file: ``f - iso`` (so the surface is its zero level), the library's
    domain, a 60³ grid (the paper's), layout 1×1.

    Returns
    -------
    ga.files.EquationFile or ga.files.BreederFile

    Raises
    ------
    FileNotFoundError
        ``source`` looks like a path (a separator or an extension) and does not exist.
    WorkbenchError
        Neither a file nor a library name (naming the closest library name, if any).
    """
    import errno
    import os

    from ga import files, library

    if os.path.exists(source):
        return files.read_file(source)
    if source in library.LIBRARY:
        surface = library.get(source)
        expr = surface.expr
        if surface.iso != 0.0:
            from ga import const

            expr = (expr - const("tau", surface.iso)).renamed_constants()
        return files.EquationFile(grid=(60, 60, 60), layout=(1, 1), equations=(expr,), domain=surface.domain,
                                  domains=(None,))
    if os.sep in source or "/" in source or os.path.splitext(source)[1]:
        # A path, not a surface name: "no such file" helps more than the library's names.
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", source)
    import difflib

    close = difflib.get_close_matches(source, library.names(), n=1)
    hint = f"did you mean {close[0]!r}?" if close else "`workbench library` lists them"
    raise WorkbenchError(f"{what} {source!r}: no such file, and not a library surface ({hint})")
