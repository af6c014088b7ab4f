"""Match edits on the undo stack: each ``core.edits`` command wrapped in a QUndoCommand.

    state.undo_stack.push(EditCommand(state, core.edits.MovePoint(...)))

``redo`` applies the core command to the session's match set, ``undo`` reverts it;
both tell the pages which image changed. The edit itself is data in ``core`` — the
same commands scripts use. Use :func:`push_edit`: it applies the command first, so an
edit the core refuses (``EditError``) never reaches the stack.
"""
from __future__ import annotations

from PySide6.QtGui import QUndoCommand

from app.state import SessionState


class EditCommand(QUndoCommand):
    def __init__(self, state: SessionState, command, image_id: str, applied: bool = False):
        super().__init__(getattr(command, "text", type(command).__name__))
        self.state, self.command, self.image_id = state, command, image_id
        self._applied = applied  # the first redo() (from push) has nothing left to do

    def redo(self) -> None:
        if self._applied:
            self._applied = False
        else:
            self.command.apply(self.state.matches)
        self.state.notify_matches(self.image_id)

    def undo(self) -> None:
        self.command.revert(self.state.matches)
        self.state.notify_matches(self.image_id)


def push_edit(state: SessionState, command, image_id: str) -> None:
    """Apply ``command`` to the match set and push it; ``core.edits.EditError`` (set unchanged) if refused."""
    command.apply(state.matches)
    state.undo_stack.push(EditCommand(state, command, image_id, applied=True))
