"""SOURCE arguments: a file, or the name of a shipped surface (``ga.library``)."""

from __future__ import annotations

from workbench.errors import WorkbenchError

__all__ = ["library_or_file"]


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
