"""REST endpoints for recordings: list, download, delete, and load one into the viewer for replay."""

from __future__ import annotations

import asyncio
import struct
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import FileResponse

from console.loop.commands import DeleteRecording
from console.recording.store import BadName, NotFound, RecordingStore

from .. import models as m
from ..models import RecordingInfo

__all__ = ["recordings_router"]


def recordings_router(store: RecordingStore, *, need_token, read_token, active: Callable[[], set[str]] = set,
                      replay: Callable[[str, str], dict] | None = None,
                      run: Callable[[Any], Awaitable[Any]] | None = None) -> APIRouter:
    """`replay(path, station)` shows a recording in that station's viewer clients only; `run(cmd)` submits a
    command to the loop (deleting a recording is one: the station in command, recorded as an event)."""
    r = APIRouter()

    def _resolve(name: str):
        try:
            return store.resolve(name)
        except BadName as e:
            raise HTTPException(400, str(e)) from None
        except NotFound as e:
            raise HTTPException(404, str(e)) from None

    @r.get("/api/recordings", dependencies=[Depends(read_token)], response_model=list[RecordingInfo],
           summary="Recordings: name, start, duration, size, scenario, message count, damaged")
    async def list_recordings() -> list[dict]:
        infos = await asyncio.to_thread(store.list)
        now = active()
        return [i.as_dict() | {"recording_now": i.name in now} for i in infos]

    @r.get("/api/recordings/{name}", dependencies=[Depends(read_token)], summary="Download a recording",
           response_class=FileResponse)
    async def download(name: str):
        p = _resolve(name)
        return FileResponse(p, media_type="application/octet-stream", filename=p.name)

    @r.delete("/api/recordings/{name}", response_model=m.Deleted, summary="Delete a recording (the station in command; an event; 409 for "
                                                "the recording being written)")
    async def delete(name: str, station: str = Depends(need_token)) -> dict:
        p = _resolve(name)
        if name in active():
            raise HTTPException(409, f"{name} is being recorded now")
        if run is None:   # no loop to ask (a bare store): plain deletion
            try:
                store.delete(name, protect=active())
            except PermissionError as e:
                raise HTTPException(409, str(e)) from None
            except (BadName, NotFound) as e:
                raise HTTPException(400 if isinstance(e, BadName) else 404, str(e)) from None
            return {"deleted": name}
        return await run(DeleteRecording(name=name, path=str(p), station=station, source=station))

    @r.post("/api/replay/{name}", response_model=m.ReplayStarted,
            summary="Replay a recording in the caller's own viewer clients (other viewers stay live)")
    async def replay_endpoint(name: str, station: str = Depends(need_token)) -> dict:
        p = _resolve(name)
        if replay is None:
            raise HTTPException(409, "no viewer is running (serve was started with --no-viewer)")
        try:
            return await asyncio.to_thread(replay, str(p), station)
        except (OSError, ValueError, EOFError, LookupError, struct.error) as e:
            # Not a readable MCAP recording (garbage, empty, truncated, a sparse huge file): the reason, no
            # traceback (RecordingError is an OSError and a ValueError).
            raise HTTPException(422, f"{name}: not a readable recording: {e}") from None

    return r
