"""Commands to tugs that a COMMAND_ACK answers (arm, disarm, set mode): per tug a queue of jobs, each a chain
of steps sent as COMMAND_LONG, retried after the tug's ack_timeout_s up to its retries, and resolved by the
tug's answer (ACCEPTED, refused with its result, TIMEOUT, or FAILED when the link is LOST meanwhile). Composed
into `FleetLink` (console/live/link.py); everything here runs on its I/O thread except `submit`."""

from __future__ import annotations

import queue
import time
from collections import deque
from concurrent.futures import Future
from typing import TYPE_CHECKING

from .wire import mavlink

if TYPE_CHECKING:
    from .link import FleetLink, _Tug

__all__ = ["CMD_NAMES", "RESULTS", "AckedCommands"]

M = mavlink
RESULTS = {M.MAV_RESULT_ACCEPTED: "ACCEPTED", M.MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED",
           M.MAV_RESULT_DENIED: "DENIED", M.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED", M.MAV_RESULT_FAILED: "FAILED",
           M.MAV_RESULT_IN_PROGRESS: "IN_PROGRESS"}
CMD_NAMES = {M.MAV_CMD_COMPONENT_ARM_DISARM: "ARM_DISARM", M.MAV_CMD_DO_SET_MODE: "SET_MODE"}


class _Step:
    __slots__ = ("attempts", "cmd", "deadline", "label", "params", "started")

    def __init__(self, cmd, params, label):
        self.cmd, self.params, self.label = cmd, params, label
        self.attempts = 0
        self.deadline = 0.0
        self.started = 0.0


class _Job:
    """A chain of commands to one tug (e.g. set MANUAL, then arm) and the Future it resolves."""

    __slots__ = ("future", "steps", "t0", "what")

    def __init__(self, steps, what):
        self.steps = deque(steps)
        self.future: Future = Future()
        self.what = what
        self.t0 = time.monotonic()


class AckedCommands:
    """The acknowledged commands of one FleetLink: `submit` from any thread, the rest on the link's I/O thread."""

    def __init__(self, link: FleetLink) -> None:
        self.link = link
        self._requests: queue.SimpleQueue = queue.SimpleQueue()

    def submit(self, t: _Tug, job: _Job) -> None:
        self._requests.put((t, job))

    def take_requests(self) -> None:
        while True:
            try:
                t, job = self._requests.get_nowait()
            except queue.Empty:
                return
            t.jobs.append(job)

    def next_deadline(self, now) -> float:
        d = now + 1.0
        for t in self.link.tugs:
            if t.jobs:
                st = t.jobs[0].steps[0] if t.jobs[0].steps else None
                d = min(d, st.deadline if st is not None and st.attempts else now)
        return d

    def service(self, now) -> None:
        for t in self.link.tugs:
            retries, timeout = t.spec.retries, t.spec.ack_timeout_s
            while t.jobs:
                job = t.jobs[0]
                if not job.steps:
                    self.finish(t, job, "ACCEPTED")
                    continue
                st = job.steps[0]
                if self.link.link_state(t, now) == "LOST":   # console.live.link.LOST (link imports this module)
                    self.finish(t, job, "FAILED", f"link LOST during {st.label}")
                    continue
                if st.attempts == 0 or now >= st.deadline:
                    if st.attempts > retries:
                        self.finish(t, job, "TIMEOUT", f"no COMMAND_ACK to {st.label} after {st.attempts} attempts")
                        continue
                    p = st.params + (0.0,) * (7 - len(st.params))
                    s = t.spec
                    msg = M.MAVLink_command_long_message(s.system_id, s.component_id, st.cmd, st.attempts, *p)
                    if st.attempts == 0:
                        st.started = now
                    st.attempts += 1
                    st.deadline = now + timeout
                    t.ep.send(msg, s.system_id)
                break

    def ack(self, t: _Tug, msg, now) -> None:
        name = CMD_NAMES.get(msg.command, str(msg.command))
        res = RESULTS.get(msg.result, str(msg.result))
        t.last_ack = f"{name} {res}"
        if not t.jobs or not t.jobs[0].steps:
            return
        job = t.jobs[0]
        st = job.steps[0]
        if msg.command != st.cmd or msg.target_system not in (0, self.link.fleet.console.system_id):
            return
        if msg.result == M.MAV_RESULT_IN_PROGRESS:
            st.deadline = now + t.spec.ack_timeout_s * 4
            return
        if msg.result == M.MAV_RESULT_ACCEPTED:
            job.steps.popleft()
            if st.cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
                # The tug said yes: armed (disarmed) from now; its next heartbeat confirms or revokes it.
                t.armed = st.params[0] >= 0.5
                t.unconfirmed = t.armed
            elif st.cmd == M.MAV_CMD_DO_SET_MODE:
                t.custom_mode = int(st.params[1])
            if job.steps:
                return
            self.finish(t, job, "ACCEPTED", attempts=st.attempts)
        else:
            self.finish(t, job, res, f"{st.label} refused: {res}", attempts=st.attempts)
        self.service(now)

    def finish(self, t: _Tug, job: _Job, result: str, reason: str | None = None, attempts: int | None = None):
        t.jobs.popleft()
        s = t.spec
        d = {"id": s.id, "name": s.name, "system_id": s.system_id, "result": result,
             "attempts": attempts, "seconds": round(self.link.clock() - job.t0, 3)}
        if reason:
            d["reason"] = reason
        if result == "ACCEPTED":
            self.link.events.append(("command", 2, f"tug {s.id} ({s.name}): {job.what} accepted"
                                              + (f" after {attempts} attempts" if attempts and attempts > 1 else "")))
        else:
            self.link.events.append(("command", 3, f"tug {s.id} ({s.name}): {job.what} failed: {reason or result}"))
        if not job.future.done():
            job.future.set_result(d)
