"""tugsim's control endpoint (HTTP on loopback, JSON): the faults and the state of the simulated fleet, for
tests (see console/tugsim/sim.py for the routes)."""

from __future__ import annotations

import json
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import TYPE_CHECKING

from .errors import _Bad

if TYPE_CHECKING:
    from .sim import TugSim


class _ControlServer(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, sim: TugSim, host: str, port: int):
        self.sim = sim
        super().__init__((host, port), _Handler)


class _Handler(BaseHTTPRequestHandler):
    server: _ControlServer

    def log_message(self, *a):  # quiet
        pass

    def _reply(self, code: int, obj) -> None:
        b = json.dumps(obj).encode()
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(b)))
        self.end_headers()
        self.wfile.write(b)

    def _body(self) -> dict:
        n = int(self.headers.get("Content-Length") or 0)
        if not n:
            return {}
        try:
            d = json.loads(self.rfile.read(n))
        except ValueError:
            raise _Bad("the body must be JSON") from None
        if not isinstance(d, dict):
            raise _Bad("the body must be a JSON object")
        return d

    def do_GET(self):
        sim = self.server.sim
        path, _, query = self.path.partition("?")
        try:
            if path == "/state":
                return self._reply(200, sim.call(sim.state_dict))
            if path == "/latency":
                return self._reply(200, sim.call(lambda: sim.latency("reset=1" in query)))
            self._reply(404, {"error": f"no such resource {path}"})
        except Exception as e:
            self._reply(500, {"error": f"{type(e).__name__}: {e}"})

    def do_POST(self):
        sim = self.server.sim
        parts = [p for p in self.path.split("?")[0].split("/") if p]
        try:
            body = self._body()
            if len(parts) == 3 and parts[0] == "tugs" and parts[2] in ("kill", "restart", "refuse_arm"):
                try:
                    sid = int(parts[1])
                except ValueError:
                    raise _Bad(f"tug system id must be a number, got {parts[1]!r}") from None
                if sid not in sim.by_sysid:
                    return self._reply(404, {"error": f"no tug with system id {sid}"})
                if parts[2] == "refuse_arm":
                    on = bool(body.get("on", True))

                    def f():
                        sim.by_sysid[sid].refuse_arm = on
                        return {"ok": True, "mono": time.monotonic()}
                    return self._reply(200, sim.call(f))
                return self._reply(200, sim.call(lambda: sim._fault(parts[2], sid)))
            if parts in (["serial", "unplug"], ["serial", "replug"]):
                url = body.get("endpoint")
                if url is not None and not isinstance(url, str):
                    raise _Bad("endpoint: a pty:PATH endpoint or null (all)")
                return self._reply(200, sim.call(lambda: sim._serial(parts[1], url)))
            if parts == ["tracker", "freeze"] or parts == ["tracker", "unfreeze"]:
                return self._reply(200, sim.call(lambda: sim._fault(parts[1], None)))
            if parts == ["faults"]:
                drop = body.get("drop")
                lat = body.get("latency_ms")
                sids = body.get("tugs")
                if drop is not None and not (isinstance(drop, (int, float)) and 0 <= drop <= 1):
                    raise _Bad("drop: a share between 0 and 1")
                if lat is not None and not (isinstance(lat, (int, float)) and 0 <= lat <= 10000):
                    raise _Bad("latency_ms: between 0 and 10000")
                if sids is not None and (not isinstance(sids, list) or any(s not in sim.by_sysid for s in sids)):
                    raise _Bad("tugs: a list of tug system ids, or null for all")

                def f():
                    for t in sim.tugs:
                        if sids is None or t.spec.system_id in sids:
                            if drop is not None:
                                t.drop = float(drop)
                            if lat is not None:
                                t.latency = float(lat) / 1000.0
                    return {"ok": True, "mono": time.monotonic()}
                return self._reply(200, sim.call(f))
            if parts == ["stop"]:
                self._reply(200, {"ok": True, "mono": time.monotonic()})
                sim.stop()
                return
            self._reply(404, {"error": f"no such action {self.path}"})
        except _Bad as e:
            self._reply(400, {"error": str(e)})
        except Exception as e:
            self._reply(500, {"error": f"{type(e).__name__}: {e}"})
