"""FLEET.toml: the real (or simulated) tugs, the tracker and the console's link settings.

Every error names the file and the field (`fleet.toml: tug[2].endpoint: ...`); unknown fields are refused.
A commented example: fleets/paper-sim-loopback.toml. The fields:

    name = "..."                   # required
    description = "..."
    scenario = "paper-sim"         # default scenario (a built-in name or a path relative to this file)

    [console]                      # the console as a ground station (all optional)
    system_id = 255                # GCS system id (a stock Rover takes MANUAL_CONTROL only from MAV_GCS_SYSID)
    component_id = 190
    heartbeat_hz = 2.0             # GCS heartbeat, 2-10 Hz (the tugs' dead-man trips after 1 s without one)
    setpoint_hz = 20.0             # setpoint stream per tug (10-50)
    stale_s = 0.5                  # heartbeat age from which a tug is STALE (still in the allocation)
    lost_s = 0.8                   # heartbeat age from which it is LOST (out of the allocation, no commands)
    liveness = "heartbeat"         # or "any": any packet from the tug counts (for 1 Hz heartbeats)
    ack_timeout_s = 0.3            # COMMAND_ACK wait per attempt; resent with confirmation + 1
    retries = 4                    # resends after the first attempt
    safe_action = "hold"           # when a loss leaves no force closure: "hold" with what remains, or "zero"

    [signing]                      # optional: MAVLink 2 signing on every link
    key_file = "fleet.key"         # 64 hex characters or 32 raw bytes (relative to this file)
    link_id = 0

    [tracker]                      # the barge pose (overhead camera / motion capture)
    endpoint = "udpin:127.0.0.1:15100"
    system_id = 200                # optional: required when the endpoint is shared with tugs
    message = "ODOMETRY"           # or "ATT_POS_MOCAP" (pose only)
    velocity = "tracker"           # ODOMETRY's velocities, or "estimate" (from timestamped poses)
    timeout_s = 0.5                # no new sample for this long: the console is blind (zero thrust, alarm)
    filter_tau = 0.3               # s, low-pass of the estimated velocity
    rate_hz = 50.0                 # what tugsim publishes at
    sim_endpoint = "..."           # where tugsim serves it (default: the mirror of endpoint)

    [defaults]                     # any [[tug]] field, for every tug that does not set it
    u_max = 50.0

    [[tug]]                        # one per tug, in allocation order
    system_id = 1
    endpoint = "udpout:127.0.0.1:15101"
    r = 1.2; theta_deg = 0.0       # contact: polar (r, theta_deg), body (x, y), or theta_deg on the hull
    alpha_deg = 180.0              # push direction (default: the inward normal)
    u_max = 50.0                   # N
    thrust_curve = [[0.0, 0.0], [50.0, 1.0]]   # bollard pull: [newtons, normalized command], increasing
    profile = "actuator"           # custom firmware: SET_ACTUATOR_CONTROL_TARGET controls[0] = command
                                   # "rover": stock ArduPilot Rover, MANUAL mode, MANUAL_CONTROL z = 1000 command
    component_id = 1
    name = "tug-1"
    sim_endpoint = "..."           # where tugsim serves this tug (default: the mirror of endpoint)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engine.fields import FieldReader, read_toml_file

from .signing import SigningError, load_key
from .wire import EndpointError, mirror_url, parse_url

__all__ = ["Fleet", "FleetError", "TugSpec", "TrackerSpec", "ConsoleSpec", "load_fleet", "parse_fleet", "PROFILES"]

PROFILES = ("actuator", "rover")
TUG_FIELDS = ("system_id", "component_id", "endpoint", "sim_endpoint", "r", "theta_deg", "x", "y", "alpha_deg",
              "u_max", "thrust_curve", "profile", "name")


class FleetError(ValueError):
    """A fleet file that cannot be used; the message names the file and the field."""


class _T(FieldReader):
    """A fleet table: engine.fields.FieldReader raising FleetError; keys filled in from [defaults] are named there."""

    def __init__(self, data, path: str, where: str, error: type[Exception] | None = None) -> None:
        super().__init__(data, path, where, FleetError)
        self.inherited: set = set()   # keys that came from [defaults]: errors name them there

    @property
    def d(self) -> dict:
        return self.data

    def name(self, k) -> str:
        if str(k).split("[")[0] in self.inherited:
            return f"defaults.{k} (for {self.path})"
        return super().name(k)

    def url(self, k, default=...) -> str:
        v = self.get(k, default)
        if v is None:
            return None
        try:
            parse_url(v)
        except EndpointError as e:
            raise self.err(k, str(e)) from None
        return v

    def table(self, k) -> "_T | None":
        return super().table(k, optional=True)


@dataclass(frozen=True)
class ConsoleSpec:
    system_id: int = 255
    component_id: int = 190
    heartbeat_hz: float = 2.0
    setpoint_hz: float = 20.0
    stale_s: float = 0.5
    lost_s: float = 0.8
    liveness: str = "heartbeat"
    ack_timeout_s: float = 0.3
    retries: int = 4
    safe_action: str = "hold"


@dataclass(frozen=True)
class TrackerSpec:
    endpoint: str
    sim_endpoint: str
    system_id: int | None = None
    component_id: int = 197          # MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY (used by tugsim)
    message: str = "ODOMETRY"
    velocity: str = "tracker"
    timeout_s: float = 0.5
    filter_tau: float = 0.3
    rate_hz: float = 50.0


@dataclass(frozen=True)
class TugSpec:
    index: int
    system_id: int
    endpoint: str
    sim_endpoint: str
    u_max: float
    curve: tuple[tuple[float, float], ...]   # (newtons, normalized command), both increasing
    profile: str = "actuator"
    component_id: int = 1
    name: str = ""
    contact: tuple = ()                      # ("polar", r, theta) | ("point", x, y) | ("hull", theta) (rad)
    alpha: float | None = None               # rad; None: the hull's inward normal

    def command(self, u: float) -> float:
        """Normalized command in [0, 1] for u newtons (0 N -> exactly 0, whatever the curve's deadband)."""
        if not u > 0.0:
            return 0.0
        n, c = self._nc
        return float(min(1.0, max(0.0, np.interp(u, n, c))))

    def thrust(self, command: float) -> float:
        """Newtons for a normalized command (the curve inverted; below the first point: 0)."""
        if not command > 0.0:
            return 0.0
        n, c = self._nc
        if command < c[0]:
            return 0.0
        return float(np.interp(command, c, n))

    @property
    def _nc(self):
        a = np.asarray(self.curve, dtype=float)
        return a[:, 0], a[:, 1]


@dataclass(frozen=True)
class Fleet:
    name: str
    description: str
    console: ConsoleSpec
    tracker: TrackerSpec
    tugs: tuple[TugSpec, ...]
    scenario: str | None = None
    signing_key: bytes | None = field(default=None, repr=False)
    signing_key_file: str | None = None
    signing_link_id: int = 0
    source: str = "fleet"

    @property
    def n(self) -> int:
        return len(self.tugs)

    def layout(self, hull):
        """The tug layout (contacts resolved on `hull`); FleetError if it has no force closure."""
        from engine import Layout, force_closure

        pts, al = [], []
        for t in self.tugs:
            kind = t.contact[0]
            if kind == "polar":
                r, th = t.contact[1], t.contact[2]
                p = (r * math.cos(th), r * math.sin(th))
            elif kind == "point":
                p = (t.contact[1], t.contact[2])
                th = math.atan2(p[1], p[0])
            else:
                th = t.contact[1]
                p = tuple(float(a) for a in hull.boundary_point(th))
            pts.append(p)
            al.append(hull.inward_normal(th) if t.alpha is None else t.alpha)
        layout = Layout(np.array(pts, dtype=float).reshape(-1, 2), np.array(al), np.array([t.u_max for t in self.tugs]))
        if not force_closure(layout.B):
            raise FleetError(f"{self.source}: tug: the fleet's layout has no force closure (its pushes do not "
                             f"positively span every wrench direction)")
        return layout

    def apply(self, scenario):
        """The scenario with this fleet's tugs as its layout."""
        return scenario.with_(layout=self.layout(scenario.hull))

    def sysids(self) -> list[int]:
        return [t.system_id for t in self.tugs]


def _curve(t: _T, key: str, u_max: float):
    v = t.get(key, None)
    if v is None:
        return ((0.0, 0.0), (u_max, 1.0))
    if not isinstance(v, list) or len(v) < 2:
        raise t.err(key, "expected a list of at least 2 [newtons, command] pairs")
    pts = []
    for i, p in enumerate(v):
        if (not isinstance(p, list) or len(p) != 2 or
                any(isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) for a in p)):
            raise t.err(f"{key}[{i}]", f"expected [newtons, command] (two finite numbers), got {p!r}")
        pts.append((float(p[0]), float(p[1])))
    if pts[0][0] != 0.0:
        raise t.err(f"{key}[0]", f"must start at 0 N, got {pts[0][0]:g} N")
    for i in range(1, len(pts)):
        if pts[i][0] <= pts[i - 1][0]:
            raise t.err(f"{key}[{i}]", "newtons must increase strictly")
        if pts[i][1] <= pts[i - 1][1]:
            raise t.err(f"{key}[{i}]", "commands must increase strictly (the curve is inverted by the simulator)")
    for i, (_, c) in enumerate(pts):
        if not 0.0 <= c <= 1.0:
            raise t.err(f"{key}[{i}]", f"a normalized command is between 0 and 1, got {c:g}")
    if pts[-1][0] < u_max * (1 - 1e-9):
        raise t.err(key, f"must reach u_max = {u_max:g} N (it ends at {pts[-1][0]:g} N)")
    return tuple(pts)


def parse_fleet(data: dict, where: str = "fleet", base_dir: Path | None = None) -> Fleet:
    root = _T(data, "", where)
    name = root.text("name")
    description = root.text("description", "")
    scenario = root.get("scenario", None)
    if scenario is not None:
        if not isinstance(scenario, str) or not scenario:
            raise root.err("scenario", f"must be a scenario name or path, got {scenario!r}")
        if base_dir is not None and (scenario.endswith(".toml") or "/" in scenario):
            scenario = str((base_dir / scenario).resolve()) if not Path(scenario).is_absolute() else scenario

    c = root.table("console")
    if c is None:
        con = ConsoleSpec()
    else:
        con = ConsoleSpec(
            c.int("system_id", 255, lo=1, hi=255), c.int("component_id", 190, lo=0, hi=255),
            c.num("heartbeat_hz", 2.0, lo=2.0, hi=10.0), c.num("setpoint_hz", 20.0, lo=10.0, hi=50.0),
            c.num("stale_s", 0.5, positive=True), c.num("lost_s", 0.8, positive=True),
            c.text("liveness", "heartbeat", ("heartbeat", "any")),
            c.num("ack_timeout_s", 0.3, lo=0.01, hi=10.0), c.int("retries", 4, lo=0, hi=20),
            c.text("safe_action", "hold", ("hold", "zero")))
        if con.stale_s >= con.lost_s:
            raise c.err("stale_s", f"must be below lost_s = {con.lost_s:g} s, got {con.stale_s:g}")
        c.done()

    key, key_file, link_id = None, None, 0
    s = root.table("signing")
    if s is not None:
        kf = s.text("key_file")
        p = Path(kf)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        try:
            key = load_key(p)
        except SigningError as e:
            raise s.err("key_file", str(e)) from None
        key_file = str(p)
        link_id = s.int("link_id", 0, lo=0, hi=255)
        s.done()

    tr = root.table("tracker")
    if tr is None:
        raise root.err("tracker", "missing (the barge pose comes from a tracker endpoint)")
    ep = tr.url("endpoint")
    tracker = TrackerSpec(
        ep, tr.url("sim_endpoint", None) or mirror_url(ep),
        tr.int("system_id", None, lo=1, hi=255) if tr.has("system_id") else None,
        tr.int("component_id", 197, lo=0, hi=255),
        tr.text("message", "ODOMETRY", ("ODOMETRY", "ATT_POS_MOCAP")),
        tr.text("velocity", "tracker", ("tracker", "estimate")),
        tr.num("timeout_s", 0.5, positive=True), tr.num("filter_tau", 0.3, lo=0.0, hi=10.0),
        tr.num("rate_hz", 50.0, lo=1.0, hi=500.0))
    if tracker.message == "ATT_POS_MOCAP" and tracker.velocity == "tracker":
        raise tr.err("velocity", "ATT_POS_MOCAP carries no velocity: use velocity = \"estimate\"")
    tr.done()

    d = root.table("defaults")
    defaults = {}
    if d is not None:
        for k in list(d.d):
            if k not in TUG_FIELDS or k in ("system_id", "endpoint", "sim_endpoint", "name"):
                raise d.err(k, "unknown field (or not one that can be defaulted)")
            defaults[k] = d.get(k)
        d.done()

    raw = root.get("tug", None)
    if not isinstance(raw, list) or not raw:
        raise FleetError(f"{where}: tug: expected [[tug]] tables (one per tug)")
    tugs = []
    seen_ids: dict[int, int] = {}
    for i, r in enumerate(raw):
        if not isinstance(r, dict):
            raise FleetError(f"{where}: tug[{i}]: expected a table")
        g = _T(defaults | r, f"tug[{i}]", where)
        g.inherited = set(defaults) - set(r)
        sid = g.int("system_id", lo=1, hi=254)
        if sid in seen_ids:
            raise g.err("system_id", f"{sid} is also tug[{seen_ids[sid]}]'s")
        if sid == con.system_id:
            raise g.err("system_id", f"{sid} is the console's own system id")
        if tracker.system_id is not None and sid == tracker.system_id:
            raise g.err("system_id", f"{sid} is the tracker's system id")
        seen_ids[sid] = i
        ep = g.url("endpoint")
        u_max = g.num("u_max", positive=True)
        if g.has("r"):
            contact = ("polar", g.num("r", positive=True), math.radians(g.num("theta_deg")))
        elif g.has("x") or g.has("y"):
            contact = ("point", g.num("x"), g.num("y"))
        elif g.has("theta_deg"):
            contact = ("hull", math.radians(g.num("theta_deg")))
        else:
            raise g.err("theta_deg", "missing contact: give r and theta_deg, x and y, or theta_deg (on the hull)")
        alpha = math.radians(g.num("alpha_deg")) if g.has("alpha_deg") else None
        tugs.append(TugSpec(
            i, sid, ep, g.url("sim_endpoint", None) or mirror_url(ep), u_max, _curve(g, "thrust_curve", u_max),
            g.text("profile", "actuator", PROFILES), g.int("component_id", 1, lo=0, hi=255),
            g.text("name", f"tug-{sid}"), contact, alpha))
        g.done()
    if len(tugs) < 4:
        raise FleetError(f"{where}: tug: force closure needs at least 4 tugs, got {len(tugs)}")
    _check_sharing(where, tracker, tugs)
    root.done()
    return Fleet(name, description, con, tracker, tuple(tugs), scenario, key, key_file, link_id, where)


def _check_sharing(where, tracker, tugs) -> None:
    """Endpoints may be shared (a router), but then the systems on it must be told apart by system id."""
    by_url: dict[str, list[str]] = {}
    for t in tugs:
        by_url.setdefault(t.endpoint, []).append(f"tug[{t.index}]")
    if tracker.endpoint in by_url and tracker.system_id is None:
        raise FleetError(f"{where}: tracker.system_id: required, the tracker shares its endpoint with "
                         f"{by_url[tracker.endpoint][0]}")
    # The same udpin port under two spellings would be two sockets on one port.
    ports: dict[tuple, str] = {}
    for url in list(by_url) + [tracker.endpoint]:
        kind, host, port = parse_url(url)
        if kind == "udpin":
            other = ports.get(port)
            if other is not None and other != url:
                raise FleetError(f"{where}: endpoint {url!r} and {other!r} bind the same port {port}")
            ports[port] = url


def load_fleet(path: str | Path) -> Fleet:
    p = Path(path)
    if not p.is_file():
        raise FleetError(f"fleet {str(path)!r}: no such file")
    data, _ = read_toml_file(p, FleetError, f"fleet {p}")
    return parse_fleet(data, str(p), p.resolve().parent)
