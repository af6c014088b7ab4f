"""``raycal gui [SESSION] [--demo [SET]]``: open the workbench.

On a session it opens straight at that session; with ``--demo`` on the bundled demo;
otherwise (and after a crash, once the recovery copy is declined) on the welcome page.
"""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("gui", help="open the workbench (the welcome page without SESSION)")
    p.add_argument("session", nargs="?", help="a NAME.raycal session folder")
    p.add_argument("--demo", nargs="?", const="", metavar="SET",
                   help="open the bundled demo (set SET, default the fisheye one) instead of "
                        "the welcome page")
    p.set_defaults(func=run)


def run(args) -> int:
    from app.main_window import launch  # Qt is imported only here

    return launch(args.session, args.demo)
