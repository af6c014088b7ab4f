"""Match edits on the undo stack: each ``core.edits`` command wrapped in a QUndoCommand.

    state.undo_stack.push(EditCommand(state, core.edits.MovePoint(...)))

``redo`` applies the core command to the session's match set, ``undo`` reverts it;
both tell the pages which image changed. The edit itself is data in ``core`` — the
same commands scripts use.
"""
from __future__ import annotations

from PySide6.QtGui import QUndoCommand

from app.state import SessionState


class EditCommand(QUndoCommand):
    def __init__(self, state: SessionState, command, image_id: str):
        super().__init__(getattr(command, "text", type(command).__name__))
        self.state, self.command, self.image_id = state, command, image_id

    def redo(self) -> None:
        self.command.apply(self.state.matches)
        self.state.notify_matches(self.image_id)

    def undo(self) -> None:
        self.command.revert(self.state.matches)
        self.state.notify_matches(self.image_id)
