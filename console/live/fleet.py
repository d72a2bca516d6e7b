"""FLEET.toml: the real (or simulated) tugs, the tracker and the console's link settings.

Every error names the file and the field (`fleet.toml: tug[2].endpoint: ...`); unknown fields are refused.
A commented example: fleets/paper-sim-loopback.toml. The fields:

    name = "..."                   # required
    description = "..."
    scenario = "paper-sim"         # default scenario (a built-in name or a path relative to this file)

    [area]                         # the operating area (optional; engine.zones), replacing the scenario's
    polygon = [[x, y], ...]        # world m: the barge's centre stays inside, the hull's half-diagonal in
    [[nogo]]                       # a no-go zone (any number; with [area] or alone, they replace the scenario's)
    name = "quay"; polygon = [[x, y], ...]; margin_m = 0.5

    [console]                      # the console as a ground station (all optional)
    system_id = 255                # GCS system id (a stock Rover takes MANUAL_CONTROL only from MAV_GCS_SYSID)
    component_id = 190
    heartbeat_hz = 2.0             # GCS heartbeat, 2-10 Hz
    setpoint_hz = 20.0             # setpoint stream per tug (10-50): with the heartbeat, the tugs' keep-alive
    stale_s = 0.5                  # heartbeat age from which a tug is STALE (still in the allocation)
    lost_s = 0.8                   # heartbeat age from which it is LOST (out of the allocation, no commands)
    liveness = "heartbeat"         # or "any": any packet from the tug counts (for 1 Hz heartbeats)
    ack_timeout_s = 0.3            # every link's default (else 0.3 s on loopback UDP, 1 s on radio links)
    retries = 4                    # resends after the first attempt (every link's default)
    safe_action = "hold"           # when a loss leaves no force closure: "hold" with what remains, or "zero"
    tug_speed = 0.5                # m/s: a tug's transit speed along the hull in a re-grasp (tugsim moves at it)
    startup_grace_s = 5.0          # a tug not heard since start-up raises its alarm only after this (0-120 s)

    allow_unsigned = false         # (top level) an unsigned fleet with any link beyond loopback (a radio, a
                                   # network) is refused unless this is true; then a standing alarm says so

    [signing]                      # MAVLink 2 signing on every link
    key_file = "fleet.key"         # 64 hex characters or 32 raw bytes (relative to this file)
    create_key = false             # true: a missing key file is created (random, mode 0600) on first use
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
    system_id = 1                  # also the tug's id everywhere in the console (REST /api/tugs/{id}, state,
                                   # events, alarms, viewer, recording) and in tugsim (/tugs/{id}/kill)
    endpoint = "udpout:127.0.0.1:15101"   # or "udpin:HOST:PORT" (a router), "serial:/dev/ttyUSB0:57600" (a radio;
                                   # several tugs on one radio are told apart by system id)
    r = 1.2; theta_deg = 0.0       # contact: polar (r, theta_deg), body (x, y), or theta_deg on the hull
    alpha_deg = 180.0              # push direction (default: the inward normal)
    u_max = 50.0                   # N
    thrust_curve = [[0.0, 0.0], [50.0, 1.0]]   # bollard pull: [newtons, normalized command], increasing
    heartbeat_hz = 5.0             # how often the tug sends HEARTBEAT (tugsim: this; a stock Rover: 1)
    deadman_s = 1.0                # the tug's own dead-man: thrust zero after this long without a setpoint or
                                   # any packet from the console (tugsim honours it; mirror the firmware's)
    ack_timeout_s = 1.0            # this link's COMMAND_ACK wait and resends (default: [console]'s, else
    retries = 4                    # 0.3 s on loopback UDP, 1 s on radio links)
    profile = "actuator"           # custom firmware: SET_ACTUATOR_CONTROL_TARGET controls[0] = command
                                   # "rover": stock ArduPilot Rover, MANUAL mode, MANUAL_CONTROL z = 1000 command
    component_id = 1
    name = "tug-1"
    sim_endpoint = "..."           # where tugsim serves this tug (default: the mirror of a UDP endpoint;
                                   # for a serial one e.g. "pty:/dev/..." : tugsim makes the radio's far end)

Margins, checked here: a single lost packet must not trip a timeout. stale_s against every tug's heartbeat, each
tug's deadman_s against the setpoint stream and the tracker's timeout_s against its rate must be at least 2.5
periods (one lost packet makes a 2-period gap, plus half a period of jitter). A serial radio must carry its
traffic: the setpoints, heartbeats (and tracker) on it within 80 % of the baud rate, each way.
"""

from __future__ import annotations

import math
import os
import secrets
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import overload

import numpy as np

from engine import Layout, force_closure
from engine.fields import FieldReader, read_toml_file
from engine.zones import Chart, parse_chart

from .. import data_dir
from .signing import SigningError, load_key
from .wire import EndpointError, is_loopback, mavlink, mirror_url, parse_url

__all__ = ["PROFILES", "ConsoleSpec", "Fleet", "FleetError", "TrackerSpec", "TugSpec", "load_fleet", "parse_fleet"]

PROFILES = ("actuator", "rover")
TUG_FIELDS = ("system_id", "component_id", "endpoint", "sim_endpoint", "r", "theta_deg", "x", "y", "alpha_deg",
              "u_max", "thrust_curve", "profile", "name", "heartbeat_hz", "deadman_s", "ack_timeout_s", "retries")
MARGIN_PERIODS = 2.5      # a timeout must span this many periods of the stream it watches (see the docstring)
RADIO_BUDGET = 0.8        # share of a serial line's capacity the planned traffic may use
LOOPBACK_ACK_S, RADIO_ACK_S = 0.3, 1.0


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

    @overload
    def url(self, k, *, sim: bool = False) -> str: ...
    @overload
    def url(self, k, default: None, *, sim: bool = False) -> str | None: ...

    def url(self, k, default=..., *, sim: bool = False) -> str | None:
        v = self.get(k, default)
        if v is None:
            return None
        try:
            kind = parse_url(v)[0]
        except EndpointError as e:
            raise self.err(k, str(e)) from None
        if kind == "pty" and not sim:
            raise self.err(k, f"{v!r}: a pty is tugsim's end of a simulated radio; the console opens serial:PATH")
        return v

    def table(self, key, *, optional=True) -> _T | None:   # None if absent: each caller says what that means
        return super().table(key, optional=optional)


@dataclass(frozen=True)
class ConsoleSpec:
    system_id: int = 255
    component_id: int = 190
    heartbeat_hz: float = 2.0
    setpoint_hz: float = 20.0
    stale_s: float = 0.5
    lost_s: float = 0.8
    liveness: str = "heartbeat"
    ack_timeout_s: float | None = None   # None: per link (0.3 s loopback UDP, 1 s radio)
    retries: int | None = None           # None: 4
    safe_action: str = "hold"
    tug_speed: float = 0.5               # m/s along the hull: a re-grasp's transits (planned and simulated)
    startup_grace_s: float = 5.0         # s: a never-heard tug's alarm waits this long after start-up


@dataclass(frozen=True)
class TrackerSpec:
    endpoint: str
    sim_endpoint: str | None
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
    sim_endpoint: str | None                 # None: a serial endpoint without a simulated far end
    u_max: float
    curve: tuple[tuple[float, float], ...]   # (newtons, normalized command), both increasing
    profile: str = "actuator"
    component_id: int = 1
    name: str = ""
    contact: tuple = ()                      # ("polar", r, theta) | ("point", x, y) | ("hull", theta) (rad)
    alpha: float | None = None               # rad; None: the hull's inward normal
    heartbeat_hz: float = 5.0                # the tug's HEARTBEAT rate
    deadman_s: float = 1.0                   # the tug's own dead-man (tugsim honours it)
    ack_timeout_s: float = LOOPBACK_ACK_S    # this link's COMMAND_ACK wait per attempt
    retries: int = 4

    @property
    def id(self) -> int:
        """The tug's one identity in the console (REST paths, state, events, alarms, viewer, recording): its
        MAVLink system id, the number the fleet file, tugsim's endpoints and the tug itself use."""
        return self.system_id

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
    allow_unsigned: bool = False
    warnings: tuple[str, ...] = ()           # standing alarms for the console (unsigned links, a readable key)
    chart: Chart | None = None               # [area] / [[nogo]] of the fleet file (None: the scenario's)

    @property
    def beyond_loopback(self) -> list[str]:
        """The console's endpoints that reach past this machine (radios, networks)."""
        urls = dict.fromkeys([t.endpoint for t in self.tugs] + [self.tracker.endpoint])
        return [u for u in urls if not is_loopback(u)]

    @property
    def n(self) -> int:
        return len(self.tugs)

    def layout(self, hull):
        """The tug layout (contacts resolved on `hull`); FleetError if it has no force closure."""

        pts, al = [], []
        for t in self.tugs:
            kind = t.contact[0]
            if kind == "polar":
                p, th = hull.contact(r=t.contact[1], theta=t.contact[2])
            elif kind == "point":
                p, th = hull.contact(x=t.contact[1], y=t.contact[2])
            else:
                p, th = hull.contact(theta=t.contact[1])
            pts.append(p)
            al.append(hull.inward_normal(th) if t.alpha is None else t.alpha)
        layout = Layout(np.array(pts, dtype=float).reshape(-1, 2), np.array(al), np.array([t.u_max for t in self.tugs]))
        if not force_closure(layout.B):
            raise FleetError(f"{self.source}: tug: the fleet's layout has no force closure (its pushes do not "
                             f"positively span every wrench direction)")
        return layout

    def apply(self, scenario):
        """The scenario with this fleet's tugs as its layout (and the fleet's own operating area and no-go
        zones, where the file gives them: the harbour is the fleet's, the mission the scenario's)."""
        changes = {"layout": self.layout(scenario.hull)}
        if self.chart is not None:
            changes["chart"] = self.chart
        return scenario.with_(**changes)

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
            c.num("ack_timeout_s", None, lo=0.01, hi=10.0) if c.has("ack_timeout_s") else None,
            c.int("retries", None, lo=0, hi=20) if c.has("retries") else None,
            c.text("safe_action", "hold", ("hold", "zero")),
            c.num("tug_speed", 0.5, positive=True, hi=20.0),
            c.num("startup_grace_s", 5.0, lo=0.0, hi=120.0))
        if con.stale_s >= con.lost_s:
            raise c.err("stale_s", f"must be below lost_s = {con.lost_s:g} s, got {con.stale_s:g}")
        c.done()

    key, key_file, link_id = None, None, 0
    warnings: list[str] = []
    s = root.table("signing")
    if s is not None:
        kf = s.text("key_file")
        create = s.get("create_key", False)
        if not isinstance(create, bool):
            raise s.err("create_key", f"must be true or false, got {create!r}")
        p = Path(kf)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if create and not p.exists() and not os.access(p.parent, os.W_OK):
            # An example fleet inside an installed package (read-only): its key goes to the user's config folder,
            # where the console and tugsim, loading the same fleet file, both find it.
            p = user_key_dir() / f"{Path(where).stem}-{p.name}"
            p.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        if create and not p.exists():
            try:
                create_key_file(p)
            except OSError as e:
                raise s.err("key_file", f"{p}: cannot create the key ({e.strerror or e})") from None
        try:
            key = load_key(p)
        except SigningError as e:
            raise s.err("key_file", str(e)) from None
        key_file = str(p)
        try:
            mode = p.stat().st_mode & 0o777
        except OSError:
            mode = 0
        if mode & 0o077:
            warnings.append(f"signing key {p} is readable by other users (mode {mode:04o}): chmod 600 it")
        link_id = s.int("link_id", 0, lo=0, hi=255)
        s.done()
    allow_unsigned = root.get("allow_unsigned", False)
    if not isinstance(allow_unsigned, bool):
        raise root.err("allow_unsigned", f"must be true or false, got {allow_unsigned!r}")

    tr = root.table("tracker")
    if tr is None:
        raise root.err("tracker", "missing (the barge pose comes from a tracker endpoint)")
    ep = tr.url("endpoint")
    tracker = TrackerSpec(
        ep, tr.url("sim_endpoint", None, sim=True) or mirror_url(ep),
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
        radio = not is_loopback(ep)
        u_max = g.num("u_max", positive=True)
        if g.has("r"):
            contact: tuple = ("polar", g.num("r", positive=True), math.radians(g.num("theta_deg")))
        elif g.has("x") or g.has("y"):
            contact = ("point", g.num("x"), g.num("y"))
        elif g.has("theta_deg"):
            contact = ("hull", math.radians(g.num("theta_deg")))
        else:
            raise g.err("theta_deg", "missing contact: give r and theta_deg, x and y, or theta_deg (on the hull)")
        alpha = math.radians(g.num("alpha_deg")) if g.has("alpha_deg") else None
        ack = (con.ack_timeout_s if con.ack_timeout_s is not None else (RADIO_ACK_S if radio else LOOPBACK_ACK_S))
        tugs.append(TugSpec(
            i, sid, ep, g.url("sim_endpoint", None, sim=True) or mirror_url(ep), u_max,
            _curve(g, "thrust_curve", u_max), g.text("profile", "actuator", PROFILES),
            g.int("component_id", 1, lo=0, hi=255), g.text("name", f"tug-{sid}"), contact, alpha,
            g.num("heartbeat_hz", 5.0, lo=0.2, hi=100.0), g.num("deadman_s", 1.0, lo=0.05, hi=60.0),
            g.num("ack_timeout_s", ack, lo=0.01, hi=10.0),
            g.int("retries", 4 if con.retries is None else con.retries, lo=0, hi=20)))
        _check_deadman(g, tugs[-1], con)
        g.done()
    if len(tugs) < 4:
        raise FleetError(f"{where}: tug: force closure needs at least 4 tugs, got {len(tugs)}")
    _check_sharing(where, tracker, tugs)
    _check_margins(root, c, tr, con, tracker, tugs)
    _check_radio_budget(where, con, tracker, tugs, key is not None)
    area, nogo = root.get("area", None), root.get("nogo", None)
    chart = None if area is None and nogo is None else parse_chart(area, nogo, where, FleetError)
    root.done()
    fleet = Fleet(name, description, con, tracker, tuple(tugs), scenario, key, key_file, link_id, where,
                  allow_unsigned, chart=chart)
    far = fleet.beyond_loopback
    if key is None and far:
        if not allow_unsigned:
            raise FleetError(f"{where}: signing: missing, and {', '.join(far)} reach{'es' if len(far) == 1 else ''} "
                             f"beyond loopback: anyone who can reach a radio or network link could command the "
                             f"tugs. Add [signing] key_file (with create_key = true to make one), or set "
                             f"allow_unsigned = true to accept the risk (a standing alarm says so)")
        warnings.insert(0, f"UNSIGNED MAVLink beyond loopback ({', '.join(far)}): anyone on those links can "
                           f"command the tugs (allow_unsigned = true)")
    return replace(fleet, warnings=tuple(warnings))


def create_key_file(p: Path) -> bool:
    """Create a random signing key at p (64 hex characters, mode 0600) unless it exists. Atomic (the console
    and tugsim may both start first): written to a private temporary file, then linked into place. True if
    this call created it."""
    tmp = p.with_name(f".{p.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, (secrets.token_hex(32) + "\n").encode())
        os.fsync(fd)
    finally:
        os.close(fd)
    try:
        os.link(tmp, p)
        return True
    except FileExistsError:
        return False
    finally:
        os.unlink(tmp)


def _need(hz: float) -> float:
    return MARGIN_PERIODS / hz


def _check_deadman(g: _T, t: TugSpec, con: ConsoleSpec) -> None:
    need = _need(con.setpoint_hz)
    if t.deadman_s < need - 1e-9:
        raise g.err("deadman_s", f"{t.deadman_s:g} s: a single lost setpoint (console.setpoint_hz = "
                                 f"{con.setpoint_hz:g}, one every {1 / con.setpoint_hz:g} s) leaves a "
                                 f"{2 / con.setpoint_hz:g} s gap; the tug's dead-man needs at least {need:g} s "
                                 f"({MARGIN_PERIODS:g} setpoint periods)")


def _check_margins(root, c, tr, con: ConsoleSpec, tracker: TrackerSpec, tugs) -> None:
    worst = min(tugs, key=lambda t: t.heartbeat_hz)
    need = _need(worst.heartbeat_hz)
    if con.stale_s < need - 1e-9:
        where = c if c is not None else root
        msg = (f"{con.stale_s:g} s: a single lost heartbeat from tug[{worst.index}] (heartbeat_hz = "
               f"{worst.heartbeat_hz:g}, one every {1 / worst.heartbeat_hz:g} s) leaves a "
               f"{2 / worst.heartbeat_hz:g} s gap; stale_s needs at least {need:g} s ({MARGIN_PERIODS:g} heartbeat "
               f"periods), and lost_s more")
        raise (where.err("stale_s", msg) if c is not None else root.err("console.stale_s", msg))
    need = _need(tracker.rate_hz)
    if tracker.timeout_s < need - 1e-9:
        raise tr.err("timeout_s", f"{tracker.timeout_s:g} s: a single lost sample (rate_hz = {tracker.rate_hz:g}) "
                                  f"leaves a {2 / tracker.rate_hz:g} s gap; needs at least {need:g} s")


def _frame_len(msg, signed: bool) -> int:
    return len(msg.pack(mavlink.MAVLink(None, 1, 1))) + (13 if signed else 0)


def _check_radio_budget(where, con: ConsoleSpec, tracker: TrackerSpec, tugs, signed: bool) -> None:
    M = mavlink
    hb = _frame_len(M.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 0), signed)
    sp = {"actuator": _frame_len(M.MAVLink_set_actuator_control_target_message(1, 0, 1, 1, [1.0] * 8), signed),
          "rover": _frame_len(M.MAVLink_manual_control_message(1, 1000, 1000, 1000, 1000, 0xFFFF), signed)}
    odo = _frame_len(M.MAVLink_odometry_message(1, 1, 1, 1, 1, 1, [1] * 4, 1, 1, 1, 1, 1, 1, [1.0] * 21,
                                                [1.0] * 21, 1, 1, 100), signed)
    by: dict[str, list] = {}
    for t in tugs:
        if parse_url(t.endpoint)[0] == "serial":
            by.setdefault(t.endpoint, []).append(t)
    for url, ts in by.items():
        baud = parse_url(url)[2]
        cap = RADIO_BUDGET * baud / 10.0          # 8N1: 10 bits a byte
        out = sum(con.setpoint_hz * sp[t.profile] for t in ts) + con.heartbeat_hz * hb
        back = sum(t.heartbeat_hz * hb for t in ts)
        if tracker.endpoint == url:
            back += tracker.rate_hz * (odo if tracker.message == "ODOMETRY" else odo // 2)
        worst = max(out, back)
        if worst > cap:
            way = "to the tugs" if out >= back else "from the tugs (heartbeats, tracker)"
            raise FleetError(f"{where}: tug[{ts[0].index}].endpoint: {url} carries {len(ts)} tug(s): about "
                             f"{worst:.0f} bytes/s {way}, more than {RADIO_BUDGET:.0%} of what {baud} baud carries "
                             f"({baud / 10:.0f} bytes/s): lower console.setpoint_hz, raise the baud rate, or give "
                             f"tugs their own radios")


def _check_sharing(where, tracker, tugs) -> None:
    """Endpoints may be shared (a router), but then the systems on it must be told apart by system id."""
    by_url: dict[str, list[str]] = {}
    for t in tugs:
        by_url.setdefault(t.endpoint, []).append(f"tug[{t.index}]")
    if tracker.endpoint in by_url and tracker.system_id is None:
        raise FleetError(f"{where}: tracker.system_id: required, the tracker shares its endpoint with "
                         f"{by_url[tracker.endpoint][0]}")
    # The same udpin port (or serial device) under two spellings would be two sockets on one port.
    ports: dict[int | str, str] = {}   # a udpin port, or a serial device's path
    for url in [*list(by_url), tracker.endpoint]:
        kind, host, port = parse_url(url)
        if kind == "udpin":
            other = ports.get(port)
            if other is not None and other != url:
                raise FleetError(f"{where}: endpoint {url!r} and {other!r} bind the same port {port}")
            ports[port] = url
        elif kind == "serial":
            other = ports.get(host)
            if other is not None and other != url:
                raise FleetError(f"{where}: endpoint {url!r} and {other!r} open the same device {host}")
            ports[host] = url


def user_key_dir() -> Path:
    """Where keys of read-only fleet files are kept: $XDG_CONFIG_HOME/tugswarm/keys (default ~/.config)."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "tugswarm" / "keys"


def load_fleet(path: str | Path) -> Fleet:
    """A fleet file by path, or an example fleet by name (`tank-loopback`: fleets/tank-loopback.toml, also when
    installed with pip)."""
    p = Path(path)
    if not p.is_file() and p.parent == Path(".") and p.suffix in ("", ".toml"):
        example = data_dir("fleets") / (p.name if p.suffix else p.name + ".toml")
        if example.is_file():
            p = example
    if not p.is_file():
        raise FleetError(f"fleet {str(path)!r}: no such file")
    data, _ = read_toml_file(p, FleetError, f"fleet {p}")
    return parse_fleet(data, str(p), p.resolve().parent)
