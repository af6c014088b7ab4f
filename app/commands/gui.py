"""``raycal gui [SESSION]``: open the workbench (on the bundled demo without a session)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("gui", help="open the workbench (the bundled demo without SESSION)")
    p.add_argument("session", nargs="?", help="a NAME.raycal session folder")
    p.set_defaults(func=run)


def run(args) -> int:
    from app.main_window import launch  # Qt is imported only here

    return launch(args.session)
