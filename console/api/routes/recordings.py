"""REST endpoints for recordings: list, download, delete, and load one into the viewer for replay."""

from __future__ import annotations

import asyncio
import struct
from typing import Callable

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import FileResponse

from console.recording.store import BadName, NotFound, RecordingStore

from ..models import RecordingInfo

__all__ = ["recordings_router"]


def recordings_router(store: RecordingStore, *, need_token, read_token, active: Callable[[], set[str]] = set,
                      replay: Callable[[str, str], dict] | None = None) -> APIRouter:
    """`replay(path, station)` shows a recording in that station's viewer clients only."""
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

    @r.delete("/api/recordings/{name}", dependencies=[Depends(need_token)], summary="Delete a recording")
    async def delete(name: str) -> dict:
        _resolve(name)
        try:
            store.delete(name, protect=active())
        except PermissionError as e:
            raise HTTPException(409, str(e)) from None
        except (BadName, NotFound) as e:
            raise HTTPException(400 if isinstance(e, BadName) else 404, str(e)) from None
        return {"deleted": name}

    @r.post("/api/replay/{name}",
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
