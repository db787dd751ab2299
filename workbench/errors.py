"""The workbench's one user-facing error.

:class:`WorkbenchError` is an *expected* failure – a bad argument, a request too large for the
machine, a file that cannot be used – whose message is meant for the user as it stands.  Any layer
may raise it; the command line (:mod:`workbench.cli`) prints it as one line and exits with
status 2.  Anything else that escapes a command is a bug and keeps its traceback.
"""

__all__ = ["WorkbenchError"]


class WorkbenchError(Exception):
    """An expected failure: its message is the whole report (one line, exit status 2 in the CLI)."""
