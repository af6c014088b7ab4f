"""Progress reporting and cancellation shared by every long ``core`` function.

A long function takes ``progress=None, cancel=None``:

* ``progress(done: int, total: int, message: str)`` is called as work advances;
* ``cancel`` is a callable returning True, or an object with ``is_set()`` (a
  ``threading.Event``), checked between work items; when set, :class:`Cancelled`
  is raised and no partial result is returned.

    from core.jobs import Reporter
    rep = Reporter(progress, cancel, total=len(items))
    for it in items:
        rep.check()            # raises Cancelled
        ...
        rep.step(f"image {it}")
"""
from __future__ import annotations

from typing import Callable

ProgressFn = Callable[[int, int, str], None]


class Cancelled(Exception):
    """The user cancelled the operation."""


def is_cancelled(cancel) -> bool:
    if cancel is None:
        return False
    if hasattr(cancel, "is_set"):
        return bool(cancel.is_set())
    return bool(cancel())


class Reporter:
    """Counts work items, forwards progress and checks the cancel flag."""

    def __init__(self, progress: ProgressFn | None, cancel=None, total: int = 0):
        self.progress, self.cancel, self.total, self.done = progress, cancel, int(total), 0

    def check(self) -> None:
        if is_cancelled(self.cancel):
            raise Cancelled("cancelled")

    def step(self, message: str = "", n: int = 1) -> None:
        self.done += n
        if self.progress is not None:
            self.progress(self.done, self.total, message)
        self.check()
