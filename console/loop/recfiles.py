"""Recordings are part of the mission: deleting one is a command of the station in command (ControlLoop mixin)."""

from __future__ import annotations

import os
from pathlib import Path

from .commands import DeleteRecording, Refused

__all__ = ["RecordingFiles"]


class RecordingFiles:
    """`_cmd_DeleteRecording` for ControlLoop (authority is checked by `_apply` before it runs)."""

    def _cmd_DeleteRecording(self, c: DeleteRecording):
        rec = getattr(self, "recorder", None)
        p = Path(c.path)
        if rec is not None and not getattr(rec, "closed", True):
            try:
                same = Path(rec.path).resolve() == p.resolve()
            except OSError:
                same = False
            if same:
                raise Refused(409, f"{c.name} is being recorded now")
        try:
            os.unlink(p)
        except FileNotFoundError:
            raise Refused(404, f"no recording named {c.name}") from None
        except OSError as e:
            raise Refused(500, f"cannot delete {c.name}: {e.strerror or e}") from None
        self.event("recording", f"recording {c.name} deleted by {c.station}", 3)  # type: ignore[attr-defined]
        return {"deleted": c.name, "station": c.station}
