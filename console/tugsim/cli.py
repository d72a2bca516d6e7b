"""`tugswarm tugsim` / `python -m console.tugsim`: the command line."""

from __future__ import annotations

import argparse
import gc
import json
import math
import signal
import sys

from console.live.fleet import FleetError, load_fleet
from console.live.wire import EndpointError
from engine import ScenarioError, load_scenario

from .errors import TugsimError
from .sim import TugSim


# Command line ------------------------------------------------------------------------------------------------------
def _at(kind):
    def conv(s: str):
        try:
            sid, _, at = s.partition("@")
            v = (int(sid), float(at))
            if not (v[1] >= 0 and math.isfinite(v[1])):
                raise ValueError
            return v
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{kind}: expected SYSID@SECONDS (e.g. 3@5.0), got {s!r}") from None
    return conv


def _host_port(s: str):
    host, _, port = s.rpartition(":")
    try:
        p = int(port)
        if not 0 <= p <= 65535:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"--control: expected HOST:PORT (port 0 = any free), got {s!r}") from None
    return (host or "127.0.0.1", p)


def _seconds(s: str) -> float:
    try:
        v = float(s)
        if v >= 0 and math.isfinite(v):
            return v
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {s!r}")


def add_tugsim_parser(sub) -> argparse.ArgumentParser:
    t = sub.add_parser(
        "tugsim", help="simulate the tug fleet and the barge over MAVLink (hardware-in-the-loop tests)",
        description="Serve one MAVLink endpoint per tug of FLEET.toml and a tracker endpoint, and integrate the "
                    "scenario's barge with the thrust the tugs receive. Faults from the command line or the "
                    "control endpoint (HTTP JSON on loopback: GET /state, POST /tugs/SYSID/kill, ...).")
    t.add_argument("fleet", metavar="FLEET.toml", help="the fleet file (the same one `serve --live` uses)")
    t.add_argument("--scenario", metavar="NAME|FILE",
                   help="barge physics, start pose and camera model (default: the fleet's scenario, else paper-sim)")
    t.add_argument("--control", type=_host_port, metavar="HOST:PORT",
                   help="serve the control endpoint here (port 0: any free port; printed on start)")
    t.add_argument("--physics-hz", type=float, default=100.0, metavar="HZ", help="integration rate (default 100)")
    t.add_argument("--start", metavar="X,Y,PSI_DEG", help="initial barge pose (default: the scenario's start)")
    t.add_argument("--seed", type=int, default=0, help="seed of the camera noise and packet drops")
    t.add_argument("--kill", type=_at("kill"), action="append", default=[], metavar="SYSID@S",
                   help="kill a tug S seconds after start (repeatable)")
    t.add_argument("--restart", type=_at("restart"), action="append", default=[], metavar="SYSID@S",
                   help="restart a killed tug S seconds after start (repeatable)")
    t.add_argument("--freeze-tracker-at", type=_seconds, metavar="S", help="freeze the tracker S seconds after start")
    t.add_argument("--unfreeze-tracker-at", type=_seconds, metavar="S", help="unfreeze it again")
    t.add_argument("--drop", type=float, default=0.0, metavar="P", help="drop this share of packets (0-1) both ways")
    t.add_argument("--latency-ms", type=float, default=0.0, metavar="MS", help="delay every packet both ways")
    t.add_argument("--refuse-arm", type=int, action="append", default=[], metavar="SYSID",
                   help="answer this tug's arming with DENIED (repeatable)")
    t.add_argument("--quiet", action="store_true", help="no log lines on stderr")
    return t


def build_tugsim(a) -> TugSim:

    try:
        fleet = load_fleet(a.fleet)
    except FleetError as e:
        raise TugsimError(str(e)) from None
    try:
        sc = load_scenario(a.scenario or fleet.scenario or "paper-sim")
    except ScenarioError as e:
        raise TugsimError(str(e)) from None
    if not (0 <= a.drop <= 1):
        raise TugsimError(f"--drop must be a share between 0 and 1, got {a.drop:g}")
    if not (0 <= a.latency_ms <= 10000):
        raise TugsimError(f"--latency-ms must be between 0 and 10000, got {a.latency_ms:g}")
    if not (1 <= a.physics_hz <= 2000):
        raise TugsimError(f"--physics-hz must be between 1 and 2000, got {a.physics_hz:g}")
    start = None
    if a.start:
        try:
            x, y, p = (float(v) for v in a.start.split(","))
            start = (x, y, math.radians(p))
        except ValueError:
            raise TugsimError(f"--start: expected X,Y,PSI_DEG, got {a.start!r}") from None
    sids = set(fleet.sysids())
    sched = []
    for sid, at in a.kill:
        sched.append((at, "kill", sid))
    for sid, at in a.restart:
        sched.append((at, "restart", sid))
    for _, _, sid in sched:
        if sid not in sids:
            raise TugsimError(f"no tug with system id {sid} in {a.fleet} (system ids: {sorted(sids)})")
    for sid in a.refuse_arm:
        if sid not in sids:
            raise TugsimError(f"--refuse-arm: no tug with system id {sid} in {a.fleet}")
    if a.freeze_tracker_at is not None:
        sched.append((a.freeze_tracker_at, "freeze", None))
    if a.unfreeze_tracker_at is not None:
        sched.append((a.unfreeze_tracker_at, "unfreeze", None))
    try:
        fleet.layout(sc.hull)
    except FleetError as e:
        raise TugsimError(str(e)) from None
    return TugSim(fleet, sc, physics_hz=a.physics_hz, seed=a.seed, control=a.control, start_pose=start,
                  quiet=a.quiet, schedule=sched, drop=a.drop, latency_ms=a.latency_ms, refuse_arm=a.refuse_arm)


def run_tugsim(a) -> int:
    """The `tugswarm tugsim` command. Errors: one line on stderr, exit status 2."""

    try:
        sim = build_tugsim(a)
        sim.open()
    except (TugsimError, EndpointError, OSError) as e:
        print(f"tugswarm: error: {e}", file=sys.stderr)
        return 2
    ready = {"tugsim": "ready", "control": None if sim.control_port is None else
             f"{sim.control_addr[0]}:{sim.control_port}", "tugs": len(sim.tugs), "fleet": sim.fleet.name,
             "scenario": sim.scenario.name, "signing": sim.fleet.signing_key is not None}
    print(json.dumps(ready), flush=True)
    if not a.quiet:
        print(f"tugsim: {len(sim.tugs)} tugs of {sim.fleet.name}, scenario {sim.scenario.name}; Ctrl-C to stop",
              file=sys.stderr, flush=True)

    def _term(*_):
        sim.stop()
    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread
        pass
    gc.freeze()   # start-up's objects out of the cyclic GC's reach: its pauses would delay the tugs' heartbeats
    try:
        sim.run()
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="tugswarm")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    add_tugsim_parser(sub)
    a = p.parse_args(["tugsim", *list(sys.argv[1:] if argv is None else argv)])
    return run_tugsim(a)


if __name__ == "__main__":
    sys.exit(main())
