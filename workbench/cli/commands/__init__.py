"""One module per ``workbench`` subcommand.

Every module here defines ``register(subparsers)``, which adds its parser and sets
``func=run`` with ``run(args) -> int``.  Modules import heavy dependencies (VTK, PyVista, numba)
inside ``run`` only, so that ``workbench --help`` and light commands start fast.
"""
