"""Commands to the mission: goal, hold, e-stop and its reset, gains, sim reset and environment; command
authority."""

from __future__ import annotations

import math

from fastapi import APIRouter, Depends, Request

from console.loop.commands import EStop, EStopReset, Hold, ResetSim, SetEnvironment, SetGains, SetGoal, TakeCommand

from .. import models as m
from ..deps import ApiDeps
from ..models import EnvironmentIn, GainsIn, GoalIn

__all__ = ["mission_router"]


def mission_router(d: ApiDeps) -> APIRouter:
    r = APIRouter(tags=["mission"])

    @r.get("/api/command", dependencies=[Depends(d.read_token)], response_model=m.CommandInfo,
             summary="Which station is in command (and `you`: the caller's station, if signed in)")
    async def command(request: Request) -> dict:
        return dict(d.loop.snapshot.command) | {"you": d.auth.station_of(request)}

    @r.post("/api/command/take", response_model=m.CommandInfo,
              summary="Take command from whichever station has it (an event and an alarm "
                                           "on the station that lost it)")
    async def take_command(st: str = Depends(d.need_token)) -> dict:
        return await d.run(TakeCommand(station=st, source=st))

    @r.post("/api/goal", response_model=m.Plan,
              summary="Plan from the current state to a goal; 422 with the reason if refused, "
                                   "409 if another station is in command or the e-stop is latched")
    async def goal(g: GoalIn, st: str = Depends(d.need_token)) -> dict:
        return await d.run(SetGoal(x=g.x, y=g.y, psi=math.radians(g.psi_deg), regulate=g.regulate, station=st,
                                 source=st))

    @r.post("/api/hold", response_model=m.HoldResult, summary="Regulate at the current pose")
    async def hold(st: str = Depends(d.need_token)) -> dict:
        return await d.run(Hold(station=st, source=st))

    @r.post("/api/estop", response_model=m.EStopResult,
              summary="Zero every thrust next tick; latches. Any signed-in station, always")
    async def estop(st: str = Depends(d.need_token)) -> dict:
        return await d.run(EStop(station=st, source=st))

    @r.post("/api/estop/reset", response_model=m.EStopResult,
              summary="Release the e-stop and hold (the station in command)")
    async def estop_reset(st: str = Depends(d.need_token)) -> dict:
        return await d.run(EStopReset(station=st, source=st))

    @r.post("/api/gains", response_model=m.Gains, summary="Set controller gains")
    async def gains(g: GainsIn, st: str = Depends(d.need_token)) -> dict:
        return await d.run(SetGains(kp=g.kp, kr=g.kr, gamma=None if g.gamma is None else tuple(g.gamma),
                                  station=st, source=st))

    @r.post("/api/sim/reset", response_model=m.ResetResult, summary="Reset the simulation to the scenario's start (refused while the e-stop "
                                        "is latched); starts a new recording file")
    async def sim_reset(st: str = Depends(d.need_token)) -> dict:
        return await d.run(ResetSim(station=st, source=st))

    @r.post("/api/sim/environment", response_model=m.EnvironmentSet, summary="Set the simulated plant's current and wind (world frame; the sim "
                                               "plant only, 409 live)")
    async def sim_environment(e: EnvironmentIn, st: str = Depends(d.need_token)) -> dict:
        return await d.run(SetEnvironment(current=tuple(e.current), wind=tuple(e.wind), station=st, source=st))

    return r
