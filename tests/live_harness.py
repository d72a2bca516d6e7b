"""Hardware-in-the-loop harness on one machine: fleet files on free loopback ports, tugsim and MAVProxy as real
processes, the console (loop + REST API) in-process. Used by tests/test_live_*.py and benchmarks/link.py.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

from serverutil import wait_until

from console.server import free_port

__all__ = [
    "REPO",
    "TANK6",
    "TANK12",
    "Mavproxy",
    "Tugsim",
    "UdpRelay",
    "arm_all",
    "fleet_toml",
    "free_udp_ports",
    "mavproxy_path",
    "running_live_console",
    "wait_until",
    "write_fleet",
]

REPO = Path(__file__).resolve().parents[1]
FLEETS = REPO / "fleets"
TANK_SCENARIO = FLEETS / "tank-hil-scenario.toml"

_TANK = [(0.60, 0.0, 180.0), (0.27, 45.0, 270.0), (0.19, 90.0, 270.0),
         (0.60, 180.0, 0.0), (0.27, 315.0, 90.0), (0.19, 270.0, 90.0)]
#: The paper's tank layout (Section VI, the same as (23)): polar contacts and push directions, one per pump.
TANK6 = [{"r": r, "theta_deg": th, "alpha_deg": a} for r, th, a in _TANK]


def _twins(gap=0.03):
    out = []
    for r, th, a in _TANK:
        x, y = r * math.cos(math.radians(th)), r * math.sin(math.radians(th))
        px, py = -math.sin(math.radians(a)), math.cos(math.radians(a))
        for s in (-gap, gap):
            out.append({"x": round(x + s * px, 4) + 0.0, "y": round(y + s * py, 4) + 0.0, "alpha_deg": a})
    return out


#: Two tugs per push direction of TANK6, 6 cm apart; keeps force closure after any single loss.
TANK12 = _twins()


def free_udp_ports(n: int) -> list[int]:
    """n distinct ports free for UDP and TCP (the control endpoint may want the same number), outside the
    ephemeral range (see console.server.free_port)."""
    ports: list[int] = []
    while len(ports) < n:
        ports.append(free_port(udp=True, exclude=set(ports)))
    return ports


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(a) for a in v) + "]"
    raise TypeError(v)


def fleet_toml(d: dict) -> str:
    """A fleet dict as TOML (scalars and tables at the top, `tug` as [[tug]] tables)."""
    lines = []
    for k, v in d.items():
        if not isinstance(v, dict) and k != "tug":
            lines.append(f"{k} = {_val(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{a} = {_val(b)}" for a, b in v.items()]
    for t in d.get("tug", []):
        lines.append("\n[[tug]]")
        lines += [f"{a} = {_val(b)}" for a, b in t.items()]
    return "\n".join(lines) + "\n"


def write_fleet(path: Path, *, layout=TANK6, name="hil", scenario: str | Path = TANK_SCENARIO, profile="actuator",
                u_max=5.0, key_file: str | Path | None = None, router: tuple[int, int] | None = None,
                console: dict | None = None, tracker: dict | None = None, ports=None, thrust_curve=None,
                radios: dict | None = None, baud: int = 921600, create_key: bool = False, tug: dict | None = None,
                allow_unsigned: bool | None = None) -> dict:
    """Write a loopback fleet; returns {"path", "ports": {...}}. router=(console_port, master_port) routes every tug
    and the tracker through one router (MAVProxy): the console listens on console_port, tugsim sends to master_port.
    radios={PATH: [tug indices]} puts those tugs on a serial radio at PATH (`serial:PATH:baud`), whose far end
    tugsim makes as a pty (`pty:PATH`); several tugs on one radio share it. `tug`: extra fields for every tug.
    """
    n = len(layout)
    ports = ports or free_udp_ports(n + 1)
    tr_port, tug_ports = ports[0], ports[1:]
    tugs = []
    for i, c in enumerate(layout):
        t = {"system_id": i + 1}
        radio = next((p for p, idx in (radios or {}).items() if i in idx), None)
        if radio is not None:
            t["endpoint"] = f"serial:{radio}:{baud}"
            t["sim_endpoint"] = f"pty:{radio}"
        elif router is None:
            t["endpoint"] = f"udpout:127.0.0.1:{tug_ports[i]}"
        else:
            t["endpoint"] = f"udpin:127.0.0.1:{router[0]}"
            t["sim_endpoint"] = f"udpout:127.0.0.1:{router[1]}"
        t.update(c)
        t.update(tug or {})
        tugs.append(t)
    trk = {"endpoint": f"udpin:127.0.0.1:{tr_port if router is None else router[0]}", "system_id": 200,
           "message": "ODOMETRY", "velocity": "tracker", "timeout_s": 0.5, "rate_hz": 50.0}
    if router is not None:
        trk["sim_endpoint"] = f"udpout:127.0.0.1:{router[1]}"
    trk.update(tracker or {})
    d = {"name": name, "description": "written by live_harness", "scenario": str(scenario),
         "console": {"system_id": 255, "heartbeat_hz": 2.0, "setpoint_hz": 20.0, "stale_s": 0.5, "lost_s": 0.8,
                     "ack_timeout_s": 0.3, "retries": 4, "safe_action": "hold"} | (console or {}),
         "tracker": trk,
         "defaults": {"u_max": float(u_max), "profile": profile} | (
             {} if thrust_curve is None else {"thrust_curve": [list(p) for p in thrust_curve]}),
         "tug": tugs}
    if key_file is not None:
        d["signing"] = {"key_file": str(key_file)} | ({"create_key": True} if create_key else {})
    if allow_unsigned is not None:
        d = {"allow_unsigned": allow_unsigned} | d
    Path(path).write_text(fleet_toml(d))
    return {"path": Path(path), "ports": {"tracker": tr_port, "tugs": tug_ports}}


def _http(url: str, method="GET", body=None, timeout=5.0) -> dict:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return json.loads(r.read())


class Tugsim:
    """`python -m console.tugsim FLEET --control 127.0.0.1:0` as a subprocess, with its control endpoint."""

    def __init__(self, fleet: Path, *args: str, scenario: str | Path | None = None):
        cmd = [sys.executable, "-m", "console.tugsim", str(fleet), "--control", "127.0.0.1:0", "--quiet", *args]
        if scenario is not None:
            cmd += ["--scenario", str(scenario)]
        env = os.environ | {"PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)
        self.ready = None
        line = self.proc.stdout.readline()
        if not line:
            err = self.proc.stderr.read()
            raise RuntimeError(f"tugsim did not start: {err.strip()}")
        self.ready = json.loads(line)
        self.base = f"http://{self.ready['control']}"

    def get(self, path: str) -> dict:
        return _http(self.base + path)

    def post(self, path: str, body=None) -> dict:
        return _http(self.base + path, "POST", body if body is not None else {})

    def state(self) -> dict:
        return self.get("/state")

    def kill(self, sysid: int) -> float:
        return self.post(f"/tugs/{sysid}/kill")["mono"]

    def restart(self, sysid: int) -> float:
        return self.post(f"/tugs/{sysid}/restart")["mono"]

    def unplug(self, endpoint: str | None = None) -> float:
        """A simulated radio (pty) goes away: all, or the one at `endpoint` ("pty:PATH")."""
        return self.post("/serial/unplug", {"endpoint": endpoint})["mono"]

    def replug(self, endpoint: str | None = None) -> float:
        return self.post("/serial/replug", {"endpoint": endpoint})["mono"]

    def cpu_seconds(self) -> float:
        with open(f"/proc/{self.proc.pid}/stat") as f:
            parts = f.read().rsplit(")", 1)[1].split()
        tck = os.sysconf("SC_CLK_TCK")
        return (int(parts[11]) + int(parts[12])) / tck

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.post("/stop")
            except Exception:
                pass
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def mavproxy_path() -> str | None:
    p = Path(sys.executable).parent / "mavproxy.py"
    return str(p) if p.exists() else shutil.which("mavproxy.py")


class Mavproxy:
    """MAVProxy as a plain router, exactly as docs/paper-notes.md gives it: master udpin:A (the fleet sends there), out
    udpout:B (the console listens there), no heartbeat of its own."""

    def __init__(self, master_port: int, out_port: int, cwd: Path | None = None):
        exe = mavproxy_path()
        if exe is None:
            raise RuntimeError("mavproxy.py not found: pip install pymavlink pyserial && pip install --no-deps MAVProxy")
        cmd = [sys.executable, exe, f"--master=udpin:127.0.0.1:{master_port}", f"--out=udpout:127.0.0.1:{out_port}",
               "--daemon", "--non-interactive", "--no-state", "--nowait", "--heartbeat-rate=0",
               "--default-modules=link"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=str(cwd) if cwd else None)
        self.lines: list[str] = []
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def arm_all(c, timeout: float = 10.0):
    """POST /api/arm (with the httpx client `c`) until every tug answers ACCEPTED; returns that response. On a
    loaded machine a link can blink LOST for a moment just after start-up, and the arm then skips that tug (as it
    must: "link LOST"), and a starved tugsim can miss the API's 10 s for its COMMAND_ACKs (504): both are asked
    again, as an operator would (arming is idempotent); any other answer (DENIED, FAILED, another HTTP error)
    fails at once."""
    def once():
        r = c.post("/api/arm")
        if r.status_code == 504:
            return None
        assert r.status_code == 200, r.text
        res = r.json()["tugs"]
        assert all(t["result"] == "ACCEPTED" or (t["result"] == "SKIPPED" and t.get("reason") == "link LOST")
                   for t in res), r.text
        return r if all(t["result"] == "ACCEPTED" for t in res) else None
    return wait_until(once, timeout, 0.2, what="every tug armed")


@contextlib.contextmanager
def running_live_console(fleet_path: Path, tmp: Path, *, scenario=None, rate_hz=50.0, token="live-test-token-0123",
                         viewer=False):
    """The console with a MavlinkPlant (server.build(live=...)) and uvicorn on a free port, in this process.
    Yields (services, httpx client with the token, base URL)."""
    import httpx

    from console.live.fleet import load_fleet
    from console.server import ApiThread, build, close_services
    from engine import load_scenario

    fleet = load_fleet(fleet_path)
    sc = load_scenario(scenario or fleet.scenario or "paper-sim")
    svc = build(sc, rate_hz=rate_hz, host="127.0.0.1", viewer_port=0, recordings_dir=tmp / "recordings",
                record=True, viewer=viewer, token=token, live=fleet)
    api = ApiThread(svc.app)
    base = api.base
    client = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=15)
    try:
        yield svc, client, base
    finally:
        client.close()
        api.stop()
        close_services(svc)


class UdpRelay:
    """A man in the middle on loopback: listens on `listen_port` for one side (A, who sends first) and forwards
    to 127.0.0.1:`target_port` (B) from its own socket, and B's replies back to A. Records every datagram
    A -> B (`captured`), so a test can replay or tamper with real traffic."""

    def __init__(self, listen_port: int, target_port: int):
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind(("127.0.0.1", listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", target_port)
        self.peer_a = None
        self.captured: list[bytes] = []
        self.back: list[bytes] = []
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self):
        import selectors
        sel = selectors.DefaultSelector()
        sel.register(self.a, selectors.EVENT_READ, "a")
        sel.register(self.b, selectors.EVENT_READ, "b")
        while not self._stop.is_set():
            for key, _ in sel.select(0.1):
                try:
                    if key.data == "a":
                        data, addr = self.a.recvfrom(65536)
                        self.peer_a = addr
                        self.captured.append(data)
                        self.b.sendto(data, self.target)
                    else:
                        data, _ = self.b.recvfrom(65536)
                        self.back.append(data)
                        if self.peer_a is not None:
                            self.a.sendto(data, self.peer_a)
                except OSError:
                    pass
        sel.close()

    def close(self):
        self._stop.set()
        self._th.join(2)
        self.a.close()
        self.b.close()

