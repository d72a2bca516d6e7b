"""`tugswarm ctl`: short commands to a running console, as MAVProxy or QGroundControl users type them.

    tugswarm ctl state | watch | tugs | recordings | command [take]
    tugswarm ctl goal X Y HDG [--psi] [--regulate] [--wait] [--timeout S]   (HDG compass; --psi: math angle)
    tugswarm ctl hold | estop [--reset] | arm | disarm [--force]
    tugswarm ctl alarms [--history] | ack [ID ...]      (no ID: every alarm in the list)
    tugswarm ctl route load FILE.json | status | pause | resume | skip | abort

Built on `console.client.Console`. Common options: --url (default $TUGSWARM_URL, else http://127.0.0.1:8000),
--token-file (the token otherwise from $TUGSWARM_TOKEN, else the token serve keeps), --station NAME (sign in as
station NAME with its own credential, signed out when the command ends), --json (machine-readable output). Errors are one line on stderr. Exit status: 0 done (`goal --wait`: on station); 1 the console refused
(its reason is printed); 2 bad usage; 3 the console cannot be reached; 4 a wait ended without reaching the goal
(e-stopped, goal replaced, safe state); 5 timed out.

Before `tugswarm ctl` is registered in the CLI: `python -m console.ctl ...` takes the same arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from engine.heading import hdg_text, pose_text, psi_of_compass

from .config import DEFAULT_URL, ConsoleError

if TYPE_CHECKING:
    from .client import Console

__all__ = ["EXIT", "add_parser", "main", "run", "status_line"]

#: exit status per ConsoleError kind
EXIT = {"http": 1, "token": 2, "usage": 2, "unreachable": 3, "estop": 4, "superseded": 4, "safe": 4, "timeout": 5}


def _finite(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {s!r}")
    return v


def _positive(s: str) -> float:
    v = _finite(s)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {s!r}")
    return v


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--url", default=None, help=f"the console (default: $TUGSWARM_URL, else {DEFAULT_URL})")
    p.add_argument("--token-file", metavar="FILE",
                   help="read the API token from FILE (serve's --token-file), unless $TUGSWARM_TOKEN is set; "
                        "without either, the token serve keeps ($XDG_CONFIG_HOME/tugswarm/token)")
    p.add_argument("--station", metavar="NAME",
                   help="sign in as this station (its own credential for this command; signed out at the end; "
                        "refused while a live station holds the name). Default: the shared station 'api'")
    p.add_argument("--json", action="store_true", help="print answers as JSON")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add `ctl` to the `tugswarm` subcommands (`subparsers` from `add_subparsers`); dispatch with `run(args)`."""
    p = subparsers.add_parser("ctl", help="command a running console: state, watch, goal, hold, estop, ...",
                              description="Short commands to a running console over its REST API (token from "
                                          "$TUGSWARM_TOKEN or --token-file). Exit status: 0 done, 1 refused by "
                                          "the console, 2 bad usage, 3 console unreachable, 4 a wait ended "
                                          "without reaching the goal (e-stop, goal replaced, safe state), "
                                          "5 timed out.")
    _common(p)
    sub = p.add_subparsers(dest="ctl", metavar="CMD")
    sub.required = True
    par = argparse.ArgumentParser(add_help=False)
    _common(par)
    # Options are accepted before and after CMD (`ctl --url U state` and `ctl state --url U`).
    for q in (p, par):
        for a in q._actions:
            if a.dest in ("url", "token_file", "station", "json"):
                a.default = argparse.SUPPRESS if q is par else a.default
    sub.add_parser("state", parents=[par], help="the console's state, once")
    w = sub.add_parser("watch", parents=[par], help="a live one-line status (2 Hz) until Ctrl-C")
    w.add_argument("--hz", type=_positive, default=2.0, help="updates per second (default: 2)")
    w.add_argument("--count", type=int, default=None, help=argparse.SUPPRESS)  # for tests: stop after N lines
    g = sub.add_parser("goal", parents=[par], help="go to X Y (m, world) on compass heading HDG (deg; --psi: "
                                                   "the math angle instead)",
                       description="Go to X Y (m, world frame) on heading HDG: a compass heading in degrees, "
                                   "clockwise from north (+y): 000 north, 090 east (+x). With --psi the third "
                                   "number is the math angle psi_deg of the API (counter-clockwise from +x).")
    g.add_argument("x", type=_finite, metavar="X")
    g.add_argument("y", type=_finite, metavar="Y")
    g.add_argument("heading", type=_finite, metavar="HDG", help="compass heading (deg), e.g. 075")
    g.add_argument("--psi", action="store_true",
                   help="read the third number as the math angle psi_deg (until this release, ctl's only form)")
    g.add_argument("--regulate", action="store_true", help="regulate at the goal instead of planning a trapezoid")
    g.add_argument("--wait", action="store_true",
                   help="wait until on station (exit 0), or exit non-zero with the reason when refused, "
                        "e-stopped or timed out")
    g.add_argument("--timeout", type=_positive, metavar="S",
                   help="with --wait: give up after S seconds (default: the plan's duration + 60 s)")
    g.add_argument("--tolerance", type=_positive, default=0.25, metavar="M",
                   help="with --wait: on station within M metres (default: 0.25), 3 deg, 0.05 m/s")
    sub.add_parser("hold", parents=[par], help="hold position here")
    e = sub.add_parser("estop", parents=[par], help="E-STOP: zero all thrust next tick, latched (any station)")
    e.add_argument("--reset", action="store_true", help="release the e-stop (then hold)")
    sub.add_parser("arm", parents=[par], help="arm every live tug")
    d = sub.add_parser("disarm", parents=[par], help="disarm every live tug")
    d.add_argument("--force", action="store_true", help="even if a tug objects")
    sub.add_parser("tugs", parents=[par], help="the tug set")
    sub.add_parser("recordings", parents=[par], help="the console's recordings")
    al = sub.add_parser("alarms", parents=[par], help="the alarm list (active, newest first)")
    al.add_argument("--history", action="store_true", help="every alarm of the history instead")
    ak = sub.add_parser("ack", parents=[par], help="acknowledge alarms by id (none given: all in the list)")
    ak.add_argument("ids", nargs="*", type=int, metavar="ID")
    c = sub.add_parser("command", parents=[par], help="who is in command; `command take` takes it")
    c.add_argument("action", nargs="?", choices=["take"], help="take command from whichever station has it")
    rt = sub.add_parser("route", parents=[par], help="routes: load FILE.json | status | pause | resume | skip | abort")
    rt.add_argument("action", choices=["load", "status", "pause", "resume", "skip", "abort"])
    rt.add_argument("file", nargs="?", metavar="FILE.json",
                    help='load: {"waypoints": [{"x", "y", "psi_deg", "speed_mps"?, "hold_s"?}, ...], "name"?}')
    return p


# Output ----------------------------------------------------------------------------------------------------
def status_line(s, you: str | None = None) -> str:
    """One line, MAVProxy style: time, pose, mode, distance to the goal, e-stop, alarms, who is in command."""
    x, y, psi = s.pose
    parts = [f"t {s.t:8.2f}s", f"pose ({x:8.2f}, {y:8.2f}, {hdg_text(psi)})", f"{s.speed:5.2f} m/s",
             f"mode {s.mode:<8}"]
    if s.goal is not None:
        parts.append(f"goal {s.distance_to(s.goal[0], s.goal[1]):7.2f} m")
    else:
        parts.append("goal       -  ")
    parts.append("E-STOP" if s.estop else "estop off")
    parts.append(f"alarms {len(s.alarms)}")
    st = s.command.station
    if st is None:
        parts.append("cmd none")
    else:
        parts.append(f"cmd {st}" + (" (you)" if you is not None and st == you else ""))
    if not s.watchdog.ok:
        parts.append(f"STALLED {s.watchdog.age_s:.1f}s")
    return "  ".join(parts)


def _print_state(s, as_json: bool) -> None:
    if as_json:
        print(json.dumps(s.model_dump(mode="json")))
        return
    x, y, psi = s.pose
    print(f"t {s.t:.2f} s   mode {s.mode}   plant {s.plant}   e-stop {'LATCHED' if s.estop else 'off'}")
    print(f"pose      x {x:.3f} m  y {y:.3f} m  {hdg_text(psi, 2)}   speed {s.speed:.3f} m/s")
    if s.goal is not None:
        g = s.goal
        print(f"goal      x {g[0]:.3f} m  y {g[1]:.3f} m  {hdg_text(g[2], 2)}   "
              f"distance {s.distance_to(g[0], g[1]):.3f} m")
    print(f"closure   {'ok' if s.closure.ok else 'LOST'} (margin {s.closure.margin:.3g})   tugs "
          + " ".join(f"{t.id}:{t.thrust:.1f}N{'*' if t.saturated else ''}{'' if t.available else '(out)'}"
                     for t in s.tugs))
    lp = s.loop
    print(f"loop      {lp.rate_hz:g} Hz  ticks {lp.ticks}  late {lp.late_ticks}  p99 {lp.tick_ms_p99:.2f} ms   "
          f"watchdog {'ok' if s.watchdog.ok else 'STALLED: ' + (s.watchdog.reason or '')}")
    print(f"command   {s.command.station or 'nobody'}" + (f" (since t {s.command.since_t:.2f} s)"
                                                          if s.command.since_t is not None else ""))
    for a in s.alarms:
        print(f"ALARM     {a}")


def _alarm_line(x) -> str:
    when = time.strftime("%H:%M:%S", time.localtime(x.raised_wall))
    by = f"  ack. {x.acked_by}" if x.acked_by else ""
    return f"{x.id:>4} {when} t {x.raised_t:8.1f} s  {x.severity.upper():<7} {x.state:<15} {x.source}: {x.text}{by}"


def _dump(obj, as_json: bool, text: str) -> None:
    if as_json:
        if isinstance(obj, list):
            print(json.dumps([o.model_dump(mode="json") for o in obj]))
        else:
            print(json.dumps(obj.model_dump(mode="json")))
    else:
        print(text)


# Commands --------------------------------------------------------------------------------------------------
def _watch(c: Console, a) -> int:
    try:
        you = c.command().you
    except ConsoleError:
        you = None
    tty = sys.stdout.isatty()
    n = 0
    try:
        for s in c.stream(hz=a.hz):
            line = status_line(s, you)
            if tty:
                sys.stdout.write("\r\x1b[2K" + line)
                sys.stdout.flush()
            else:
                print(line, flush=True)
            n += 1
            if a.count is not None and n >= a.count:
                break
    except KeyboardInterrupt:
        pass
    finally:
        if tty:
            print()
    return 0


def _goal(c: Console, a) -> int:
    psi = math.radians(a.heading) if a.psi else psi_of_compass(a.heading)
    plan = c.goal(a.x, a.y, math.degrees(psi), regulate=a.regulate)
    how = "regulating" if plan.regulate else f"plan {plan.duration_s:.1f} s" + (
        f" (slowed for capability: scale {plan.scale:.3g})" if plan.slowed and plan.scale is not None else "")
    if a.json and not a.wait:
        print(json.dumps(plan.model_dump(mode="json")))
        return 0
    if not a.json:
        print(f"goal {pose_text(a.x, a.y, psi)}: {how}", flush=True)
    if not a.wait:
        return 0
    t0 = time.monotonic()
    from .client import OnStation

    s = c.wait_on_station(plan, timeout=a.timeout, on_station=OnStation(position_m=a.tolerance))
    if a.json:
        print(json.dumps({"plan": plan.model_dump(mode="json"), "state": s.model_dump(mode="json"),
                          "waited_s": time.monotonic() - t0}))
    else:
        print(f"on station at t {s.t:.2f} s: {pose_text(*s.pose, digits=3)}, "
              f"{s.distance_to(a.x, a.y):.3f} m from the goal, after {time.monotonic() - t0:.1f} s")
    return 0


def run(a) -> int:
    """Run one parsed `ctl` command; ConsoleError becomes one line on stderr and its exit status."""
    from .client import Console

    try:
        with Console(a.url, token_file=a.token_file, station=a.station) as c:
            return _dispatch(c, a)
    except ConsoleError as e:
        print(f"tugswarm ctl: {'error ' + str(e.status) + ': ' if e.status is not None else ''}{e.error}",
              file=sys.stderr)
        return EXIT.get(e.kind, 1)
    except ValueError as e:  # a bad station name
        print(f"tugswarm ctl: {e}", file=sys.stderr)
        return 2


def _dispatch(c: Console, a) -> int:
    j = a.json
    cmd = a.ctl
    if cmd == "state":
        _print_state(c.state(), j)
    elif cmd == "watch":
        return _watch(c, a)
    elif cmd == "goal":
        return _goal(c, a)
    elif cmd == "hold":
        h = c.hold()
        g = h.goal
        _dump(h, j, f"holding at {pose_text(*g, digits=3)}")
    elif cmd == "estop":
        e = c.estop(reset=a.reset)
        _dump(e, j, "e-stop released: holding position" if a.reset else "E-STOP latched: all thrust zero "
                                                                        "(release with `ctl estop --reset`)")
    elif cmd in ("arm", "disarm"):
        ar = c.arm() if cmd == "arm" else c.disarm(force=a.force)
        _dump(ar, j, f"{cmd}: {ar.text()}")
    elif cmd == "tugs":
        ts = c.tugs()
        rows = [f"{'id':>3} {'name':<12} {'x':>8} {'y':>8} {'alpha':>7} {'u_max':>7} {'thrust':>7}  link   avail"]
        for t in ts:
            rows.append(f"{t.id:>3} {(t.name or ''):<12} {t.x:8.2f} {t.y:8.2f} {t.alpha_deg:7.1f} {t.u_max:7.1f} "
                        f"{t.thrust:7.2f}  {t.link:<6} {'yes' if t.available else 'NO'}"
                        + ("  SATURATED" if t.saturated else ""))
        _dump(ts, j, "\n".join(rows))
    elif cmd == "recordings":
        rs = c.recordings()
        rows = [f"{'name':<44} {'duration':>9} {'size':>10}  scenario"]
        for rec in rs:
            dur = f"{rec.duration_s:.1f}s" if rec.duration_s is not None else "-"
            rows.append(f"{rec.name:<44} {dur:>9} {rec.size_bytes:>10}  {rec.scenario or '-'}"
                        + ("  (recording now)" if rec.recording_now else "") + ("  DAMAGED" if rec.damaged and
                                                                                 not rec.recording_now else ""))
        _dump(rs, j, "\n".join(rows) if rs else "no recordings")
    elif cmd == "alarms":
        al = c.alarms()
        shown = al.history if a.history else al.active
        text = "\n".join(_alarm_line(x) for x in shown) or ("no alarms yet" if a.history else "no active alarms")
        _dump(al, j, text if a.history else f"{al.unacked} unacknowledged\n{text}")
    elif cmd == "ack":
        ack = c.ack_alarms(a.ids or None)
        _dump(ack, j, f"acknowledged {', '.join(map(str, ack.acknowledged)) or 'nothing'} as {ack.station}"
                      + (f" (already: {', '.join(map(str, ack.already))})" if ack.already else ""))
    elif cmd == "command":
        if a.action == "take":
            r = c.take_command()
            _dump(r, j, f"in command: {r.station}" + (f" (from {r.previous})" if r.previous else ""))
        else:
            r = c.command()
            _dump(r, j, f"in command: {r.station or 'nobody'}" + (f"   you: {r.you}" if r.you else
                                                                   "   you: not signed in (no token)"))
    elif cmd == "route":
        return _route(c, a)
    return 0


def _route(c: Console, a) -> int:
    if a.action == "load":
        if not a.file:
            raise ConsoleError(None, "route load: give the route file (FILE.json)", kind="usage")
        try:
            data = json.loads(Path(a.file).read_text())
        except (OSError, ValueError) as e:
            raise ConsoleError(None, f"route load: {a.file}: {e}", kind="usage") from None
        if isinstance(data, list):
            data = {"waypoints": data}
        if not isinstance(data, dict) or not isinstance(data.get("waypoints"), list):
            raise ConsoleError(None, f"route load: {a.file}: expected {{\"waypoints\": [...], \"name\"?}} or a "
                                     f"list of waypoints", kind="usage")
        r = c.route(data["waypoints"], name=data.get("name"))
    elif a.action == "status":
        r = c.route()
    else:
        r = c.route_control(a.action)
    if r.state is None:
        text = "no route"
    else:
        eta = f", eta {r.eta_s:.0f} s" if r.eta_s is not None else ""
        togo = f", {r.distance_to_go_m:.1f} m to go" if r.distance_to_go_m is not None else ""
        text = f"route {r.name!r}: {r.state}, leg {r.leg} of {len(r.legs)}{togo}{eta}"
        if a.action == "load":
            text += "".join(f"\n  leg {g['leg']}: ({g['from']['x']:g}, {g['from']['y']:g}) -> ({g['to']['x']:g}, "
                            f"{g['to']['y']:g}) m, {g['length_m']:.1f} m, {g['duration_s']:.1f} s" for g in r.legs)
    _dump(r, a.json, text)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tugswarm")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    add_parser(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] != "ctl":  # `python -m console.ctl state` == `tugswarm ctl state`
        argv = ["ctl", *argv]
    a = p.parse_args(argv)
    return run(a)


if __name__ == "__main__":
    sys.exit(main())
