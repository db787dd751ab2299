"""``workbench serve`` – the breeding grid as a web page (trame), over the same session as evolve."""

from __future__ import annotations

import argparse
import sys

from workbench.cli.options import non_negative_int, positive_int

_HELP = "breed surfaces in a web browser: the evolve grid as a page (click to rank, breed)"

_EPILOG = """\
The page shows the current generation; a click chooses a tile (the order of the clicks is the
ranking: badges 1, 2, 3 … inside the tiles, a border around each chosen one), a second click
unchooses.  Buttons: breed, back, forward, clear, save, 3-D (the first chosen surface in an
interactive view rendered on this machine).  The session is autosaved after every click and
every generation, in the same session.json `workbench evolve` reads: the two can take turns.

The server binds 127.0.0.1 (this machine) unless --host says otherwise; --port 0 lets the
system choose a free port; the address is printed on stdout once the server listens.

examples:
  workbench serve --session my-session                 then open http://127.0.0.1:8080/
  workbench serve --port 0 --session s --exit-after 600
In a notebook: see examples/workbench_tour.ipynb (WebApp(session); await app.ui.ready; app.ui).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("serve", help=_HELP, description=_HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--port", type=non_negative_int, default=8080, metavar="P",
                   help="TCP port (default: 8080; 0: a free one, printed)")
    p.add_argument("--host", default="127.0.0.1", metavar="ADDR",
                   help="address to bind (default: 127.0.0.1, this machine only; 0.0.0.0: every interface)")
    p.add_argument("--exit-after", type=positive_int, default=None, metavar="SECONDS",
                   help="stop the server after this many seconds (default: run until Ctrl-C)")
    p.add_argument("--population", type=positive_int, default=20, metavar="N",
                   help="surfaces per generation, up to 100 (default: 20)")
    p.add_argument("--seed", type=non_negative_int, default=0, metavar="S", help="seed of all random choices (default: 0)")
    p.add_argument("--session", metavar="DIR",
                   help="session directory: resumed if it holds a session, else created "
                        "(default: a new directory under ./sessions)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--from", dest="source", metavar="FILE",
                        help="first generation from an equation-renderer or genetic-breeder file, "
                             "a session.json, or library names (torus,heart)")
    source.add_argument("--random", action="store_true", help="first generation of random equations")
    p.add_argument("--grid", type=positive_int, default=40, metavar="G", help="voxels per axis (default: 40)")
    p.add_argument("--tile", type=positive_int, default=200, metavar="PX", help="tile size in pixels (default: 200)")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.cli.commands.evolve import open_session
    from workbench.errors import WorkbenchError

    if args.port > 65535:
        raise WorkbenchError(f"--port must be between 0 and 65535, got {args.port}")
    session, resumed = open_session(args)
    from workbench.evolve.web import WebApp

    print(f"serve: {'resumed' if resumed else 'new'} session {session.directory} "
          f"(generation {session.current_id} of {len(session.generations)}); rendering it",
          file=sys.stderr, flush=True)
    app = WebApp(session, progress=True)

    def ready(url: str) -> None:
        print(url, flush=True)  # stdout: the one line a script or test reads
        print(f"serve: open {url} in a browser; Ctrl-C stops", file=sys.stderr, flush=True)

    try:
        app.start(port=args.port, host=args.host, on_ready=ready, timeout=args.exit_after)
    except OSError as exc:
        raise WorkbenchError(f"cannot serve on {args.host}:{args.port}: {exc.strerror or exc}") from None
    session.autosave()
    print(f"serve: session saved in {session.directory}", file=sys.stderr)
    return 0
