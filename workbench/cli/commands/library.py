"""``workbench library`` – the shipped surfaces, by the names every SOURCE argument accepts."""

from __future__ import annotations

import argparse

_HELP = "list the library's surfaces (the names `render`, `inspect`, `validate`, `parse` ... accept)"

_EPILOG = """\
Every command that takes a surface takes these names as well as files:
  workbench render torus -o torus.png      workbench inspect heart
  workbench validate goursat -o out/g      workbench parse klein
  workbench evolve --from torus,heart      workbench atlas --from torus,heart --count 100 -o atlas
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("library", help=_HELP, description=_HELP + ".", epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", nargs="*", metavar="NAME", help="show only these surfaces")
    p.add_argument("--postfix", action="store_true",
                   help="also print each surface's postfix form, constants and domain")
    p.set_defaults(func=run)


def run(args) -> int:
    import difflib

    from ga import library
    from workbench.errors import WorkbenchError

    names = args.name or library.names()
    for name in names:
        if name not in library.LIBRARY:
            close = difflib.get_close_matches(name, library.names(), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise WorkbenchError(f"no library surface {name!r}{hint}")
    width = max(len(n) for n in names)
    for name in names:
        s = library.get(name)
        notes = [] if s.bounded else ["unbounded: its box cuts it"]
        if s.iso != 0.0:
            notes.append(f"iso {s.iso:g}")
        print(f"{name:<{width}}  {s.description}" + (f"  ({'; '.join(notes)})" if notes else ""))
        if args.postfix:
            constants = ", ".join(f"a{k} = {v!r}" for k, v in enumerate(s.constants, 1))
            (x0, x1), (y0, y1), (z0, z1) = s.domain
            print(f"{'':<{width}}  postfix {s.postfix}" + (f"   {constants}" if constants else ""))
            print(f"{'':<{width}}  domain  [{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] x [{z0:g}, {z1:g}]")
    return 0
