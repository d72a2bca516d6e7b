"""The `tugswarm` command line."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import sys
from pathlib import Path

__all__ = ["main"]


class _Version(argparse.Action):
    """--version, read only when asked (console.__version__ loads importlib.metadata)."""

    def __call__(self, parser, namespace, values, option_string=None):
        import console

        print(f"tugswarm {console.__version__}")   # on stdout, as argparse's own version action
        parser.exit()


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _finite_positive(name):
    def conv(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} must be a positive finite number, got {s!r}")
        return v
    return conv


def _fraction(name):
    def conv(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not (math.isfinite(v) and 0.0 <= v < 10.0):
            raise argparse.ArgumentTypeError(f"{name} must be in [0, 10), got {s!r}")
        return v
    return conv


#: The allocators' names (engine.ALLOCATORS, checked equal by tests/cli/test_cli_startup.py): `tugswarm --help`
#: and `tugswarm ctl` import neither the engine nor scipy.
ALLOCATORS = ("bvls", "commutation", "daqp", "osqp")

#: The commands defined in other modules (their parsers are built only when that command runs) and their help
#: lines, the same as those modules give (checked by tests/cli/test_cli_startup.py).
_ELSEWHERE = {
    "campaign": ("console.campaign.campaign", "add_campaign_parser",
                 "run thousands of simulated runs with parameters varied (batched, parallel, resumable)"),
    "tugsim": ("console.tugsim.cli", "add_tugsim_parser",
               "simulate the tug fleet and the barge over MAVLink (hardware-in-the-loop tests)"),
    "place": ("console.cli.place", "add_place_parser",
              "design a tug layout (where each tug pushes) for a scenario's hull"),
    "capability": ("console.cli.capability", "add_capability_parser",
                   "the limiting current per direction the swarm can hold (DP capability plot)"),
    "ctl": ("console.client.ctl", "add_parser", "command a running console: state, watch, goal, hold, estop, ..."),
}


def list_scenarios() -> list[str]:
    """The built-in scenarios' names (engine.list_scenarios) from the package's files, without importing it."""
    spec = importlib.util.find_spec("engine")
    for d in (spec.submodule_search_locations or []) if spec is not None else []:
        folder = Path(d) / "scenarios"
        if folder.is_dir():
            return sorted(f.name[:-5] for f in folder.iterdir() if f.name.endswith(".toml"))
    return []


def _command_of(argv) -> str | None:
    """The subcommand named on the command line (its first word that is not an option), if any."""
    for arg in sys.argv[1:] if argv is None else argv:
        if not arg.startswith("-"):
            return arg
    return None


def _parser(argv=None) -> argparse.ArgumentParser:
    """The whole command line; of the commands defined elsewhere only the one being run (`argv`'s) is built in
    full, the others are listed by name and help (so `--help` and `ctl` load only what they need)."""
    p = argparse.ArgumentParser(
        prog="tugswarm",
        description="Tugswarm: cooperative manipulation of a barge by a swarm of one-way-pushing tugboats "
                    "(Esposito, Feemster, Smith, ICRA 2008).",
    )
    p.add_argument("--version", action=_Version, nargs=0, help="show the version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("simulate", help="run a scenario headless, faster than real time, and record it to MCAP",
                       description="Run a scenario headless (faster than real time, with a progress bar on "
                                   "stderr), record it to MCAP and print a summary.")
    s.add_argument("--scenario", default="paper-sim", metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(list_scenarios())}) or a TOML file (default: paper-sim)")
    s.add_argument("--allocator", choices=sorted(ALLOCATORS), metavar="NAME",
                   help=f"thrust allocator: {', '.join(sorted(ALLOCATORS))} (default: the scenario's)")
    s.add_argument("--duration", type=_finite_positive("--duration"), metavar="S",
                   help="simulated seconds (default: the scenario's)")
    s.add_argument("--rate", type=_finite_positive("--rate"), metavar="HZ",
                   help="control and integration rate (default: the scenario's)")
    s.add_argument("--out", metavar="FILE.mcap",
                   help="recording path (default: recordings/<scenario>-<timestamp>.mcap)")
    s.add_argument("--no-record", action="store_true", help="do not write a recording")
    s.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    s.add_argument("--quiet", action="store_true", help="no progress bar")

    v = sub.add_parser("serve", help="run the live console: control loop, REST API and 3D viewer",
                       description="Run the control loop (the simulated barge by default) with the REST API "
                                   "(uvicorn) and the Viser 3D operator scene. Prints the URLs and the API token "
                                   "(from $TUGSWARM_TOKEN, else --token-file, else the token kept in $XDG_CONFIG_HOME/tugswarm/token "
                                   "(~/.config/tugswarm/token), generated there on first use, mode 0600). Records "
                                   "to recordings/.")
    v.add_argument("--scenario", default=None, metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(list_scenarios())}) or a TOML file (default: paper-sim, "
                        f"or with --live the fleet's scenario)")
    v.add_argument("--live", metavar="FLEET.toml",
                   help="drive real tugs over MAVLink (or `tugswarm tugsim`): the fleet file names each tug's "
                        "system id, endpoint, contact, u_max, thrust curve and profile, and the tracker; or the "
                        "name of an example fleet (e.g. tank-loopback: fleets/tank-loopback.toml)")
    v.add_argument("--rate", type=_finite_positive("--rate"), default=50.0, metavar="HZ",
                   help="control loop rate, 1-200 Hz (default: 50)")
    v.add_argument("--speed", type=_finite_positive("--speed"), default=1.0, metavar="X",
                   help="run the simulated mission X times faster than real time, 0.1-100 (default: 1); for "
                        "training, demos and planning runs; not with --live. The dashboard and the viewer show it")
    v.add_argument("--allocator", choices=sorted(ALLOCATORS), metavar="NAME",
                   help=f"thrust allocator: {', '.join(sorted(ALLOCATORS))} (default: the scenario's)")
    v.add_argument("--host", default="127.0.0.1", help="bind address (default: 127.0.0.1, loopback only)")
    v.add_argument("--allow-remote", action="store_true",
                   help="allow binding beyond loopback (then reads and the viewer need the credential too)")
    v.add_argument("--tls-cert", metavar="FILE",
                   help="serve the API, dashboard and viewer over HTTPS with this certificate (PEM; with --tls-key): "
                        "the session cookie is then Secure and named __Host-tugswarm_session. Use it beyond loopback")
    v.add_argument("--tls-key", metavar="FILE", help="the private key (PEM) of --tls-cert")
    v.add_argument("--api-port", type=int, default=8000, metavar="PORT", help="REST API and dashboard (default: 8000)")
    v.add_argument("--viewer-port", type=int, default=0, metavar="PORT",
                   help="the Viser 3D viewer's internal port, on 127.0.0.1 only (default: 0, any free port); "
                        "browsers open it at http://HOST:API_PORT/viewer/, where the credential is checked")
    v.add_argument("--foxglove", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                   help="publish the mission live to Foxglove (ws://127.0.0.1:PORT, default 8765): the recording's "
                        "topics and schemas, read-only; beyond loopback only with --allow-remote, and then every "
                        "client that reaches it sees the whole mission (the Foxglove protocol has no credential)")
    v.add_argument("--consequence-margin", type=_fraction("--consequence-margin"), default=0.2, metavar="FRAC",
                   help="margin on the estimated environment in the consequence analysis (default 0.2: warn while "
                        "the worst single tug loss could not hold 120 %% of it)")
    v.add_argument("--allow-host", action="append", metavar="NAME",
                   help="also accept this Host name (e.g. the DNS name operators use with --allow-remote); "
                        "requests naming any other host are refused (DNS rebinding). Repeatable")
    v.add_argument("--token-file", metavar="FILE", help="read the API token from FILE (unless $TUGSWARM_TOKEN is set)")
    v.add_argument("--new-token", action="store_true",
                   help="generate a new kept token (the old one stops working: browsers sign in again); without "
                        "$TUGSWARM_TOKEN or --token-file, serve keeps its generated token across restarts in "
                        "$XDG_CONFIG_HOME/tugswarm/token (default ~/.config/tugswarm/token, mode 0600)")
    v.add_argument("--recordings", default="recordings", metavar="DIR", help="where runs are recorded (default: recordings)")
    v.add_argument("--no-record", action="store_true", help="do not record")
    v.add_argument("--no-viewer", action="store_true", help="do not start the 3D viewer")

    r = sub.add_parser("recover", help="copy every readable message of a broken recording into a valid file",
                       description="Copy every readable message of a truncated or unfinished MCAP recording "
                                   "(e.g. from a killed process) into a valid, indexed file.")
    r.add_argument("file", metavar="BROKEN.mcap")
    r.add_argument("-o", "--out", metavar="FIXED.mcap", help="output (default: BROKEN-recovered.mcap)")

    rl = sub.add_parser("replay", help="play a recording back in the 3D operator scene",
                        description="Play a recording back in the Viser operator scene (the same drawing as the "
                                    "live console): timeline slider, play/pause, speed 0.1x-20x, jumps to events. "
                                    "Damaged (truncated) files replay what is readable.")
    rl.add_argument("file", metavar="FILE.mcap")
    rl.add_argument("--host", default="127.0.0.1", help="bind address (default: 127.0.0.1)")
    rl.add_argument("--viewer-port", type=int, default=8080, metavar="PORT", help="viewer port (default: 8080)")
    rl.add_argument("--play", action="store_true", help="start playing at once")

    rp = sub.add_parser("report", help="write the paper's figures (PNG) and a summary for a recording",
                        description="Write PNG plots of a recorded run (pose vs desired with the heading unwrapped, "
                                    "the path coloured by time with start and goal, commanded vs allocated wrench, "
                                    "drag estimates with the true drag of a simulated run, thrust per tug; events "
                                    "marked) and summary.json / summary.md.")
    rp.add_argument("file", metavar="FILE.mcap")
    rp.add_argument("-o", "--out", metavar="DIR",
                    help="output folder (default: reports/<recording name>/ in the current directory, never "
                         "inside the recordings folder)")
    rp.add_argument("--json", action="store_true", help="print the summary as JSON")

    ra = sub.add_parser("reallocate", help="re-run allocation on a recording's commanded wrenches",
                        description="Allocate every recorded commanded wrench again with another allocator "
                                    "and/or tug layout, and compare residual, effort and saturation.")
    ra.add_argument("file", metavar="FILE.mcap")
    ra.add_argument("--allocator", required=True, choices=sorted(ALLOCATORS), metavar="NAME",
                    help=f"{', '.join(sorted(ALLOCATORS))}")
    ra.add_argument("--layout", metavar="FILE", help="a scenario (name or TOML file) whose tug layout to use")
    ra.add_argument("--json", action="store_true")

    want = _command_of(argv)
    for name, (module, builder, help_line) in _ELSEWHERE.items():
        if name == want:
            getattr(importlib.import_module(module), builder)(sub)
        else:
            sub.add_parser(name, help=help_line, add_help=False)

    return p


def _simulate(a) -> int:
    # lazy: a command loads only what it needs
    from console.recording import Recorder, RecordingError, default_recording_path, open_output
    from engine import ScenarioError, Simulation, Unreachable, load_scenario  # lazy: a command loads only what it needs

    try:
        sc = load_scenario(a.scenario)
    except ScenarioError as e:
        raise CliError(str(e)) from None
    out = None
    if not a.no_record:
        try:
            out = open_output(Path(a.out)) if a.out else default_recording_path("recordings", prefix=sc.name)
        except RecordingError as e:
            raise CliError(str(e)) from None
    try:
        sim = Simulation(sc, allocator=a.allocator, rate_hz=a.rate, duration=a.duration)
    except Unreachable as e:
        raise CliError(f"scenario {sc.name}: goal refused: {e}") from None
    except ValueError as e:
        raise CliError(str(e)) from None

    rec = None
    if out is not None:
        cfg = sc.to_dict() | {"allocator": sim.autopilot.allocator_name, "rate_hz": sim.rate_hz,
                              "duration_s": sim.duration}
        try:
            rec = Recorder(out, cfg)
        except RecordingError as e:
            raise CliError(str(e)) from None

    bar = None
    if not a.quiet:
        from tqdm import tqdm  # lazy: a command loads only what it needs
        bar = tqdm(total=sim.steps + 1, unit="tick", desc=f"simulate {sc.name}", file=sys.stderr,
                   dynamic_ncols=True, mininterval=0.2, disable=None)
    n_events = 0
    n_layouts = 1   # sim.layouts[0] is the /config's layout, drawn by the Recorder itself
    from engine.capability import environment_report  # lazy: the engine loads only for the commands that need it
    env_every = max(1, int(round(sim.rate_hz / 10.0)))

    def on_block(i, j):
        nonlocal n_events, n_layouts
        L = sim.log
        if rec is not None:
            # Layout changes (each tug arriving on its re-grasp station) go on /scene at the tick they take effect,
            # before that tick's /control row, so replay and report draw each layout from then on.
            for k0, lay in sim.layouts[n_layouts:]:
                if k0 < j:
                    rec.scene(float(L.t[k0]), sc.hull.vertices.tolist(), _sim_tugs(lay, L.available[k0]))
                    n_layouts += 1
            rec.control_block(L.t[i:j], L.pose[i:j], L.pose_desired[i:j], L.velocity[i:j], L.wrench_command[i:j],
                              L.wrench_allocated[i:j], L.thrust[i:j], L.drag_estimate[i:j],
                              available=L.available[i:j])
            for k in range(i + (-i) % env_every, j, env_every):  # /environment at about 10 Hz
                psi = float(L.pose[k, 2])
                rec.environment(float(L.t[k]), environment_report(L.load_estimate[k], L.drag_estimate[k], psi),
                                sc.vessel.load(psi))
            for ev in sim.events[n_events:]:
                rec.event(ev.t, ev.message, kind=ev.kind, level=ev.level)
            n_events = len(sim.events)
        if bar is not None:
            bar.update(j - i)

    try:
        sim.run(on_block=on_block, block=200)
    finally:
        if bar is not None:
            bar.close()
        if rec is not None:
            rec.close()
    summ = sim.summary()
    summ["recording"] = None if out is None else str(out)
    if a.json:
        from engine.metrics import json_ready  # the engine loads only for the commands that need it
        print(json.dumps(json_ready(summ)))
    else:
        _print_summary(summ)
    return 0


def _sim_tugs(lay, available) -> list[dict]:
    """A simulated layout as /scene tugs: ids 1..N in the scenario's order (the /config's), `enabled` = pushing."""
    return [{"id": i + 1, "name": f"tug-{i + 1}", "x": float(p[0]), "y": float(p[1]),
             "alpha_deg": math.degrees(float(al)), "u_max": float(u), "enabled": bool(av)}
            for i, (p, al, u, av) in enumerate(zip(lay.points, lay.alpha, lay.u_max, available))]


def _print_summary(s: dict) -> None:
    print(f"scenario {s['scenario']}  allocator {s['allocator']}  {s['duration_s']:.1f} s at {s['rate_hz']:g} Hz")
    p = s["final_pose"]
    print(f"final pose            x {p[0]:.4f} m  y {p[1]:.4f} m  psi {math.degrees(p[2]):.3f} deg")
    pl = s.get("plan")
    if pl is not None:
        v, acc = pl["velocity"], pl["acceleration"]
        axes = "synchronized axes" if pl.get("synchronized", True) else "axes on their own (eq 24 per axis)"
        used = (f"V = {v[0]:.4g}/{v[1]:.4g} m/s, {v[2]:.4g} rad/s; a = {acc[0]:.4g}/{acc[1]:.4g} m/s^2, "
                f"{acc[2]:.4g} rad/s^2")
        if pl["slowed"]:
            print(f"plan                  {pl['duration_s']:.1f} s, {axes}; SLOWED for capability: scale "
                  f"{pl['scale']:.3f} (V x{pl['scale']:.3f}, a x{pl['scale'] ** 2:.3f}), {used}")
        else:
            print(f"plan                  {pl['duration_s']:.1f} s, {axes}; as asked: {used}")
        print(f"                      peak {pl['peak_utilization']:.0%} of capability")
    print(f"final error           {s['final_position_error_m'] * 1000:.3f} mm, {s['final_heading_error_deg']:.4f} deg")
    print(f"peak tracking error   {s['peak_tracking_error_m'] * 1000:.3f} mm, {s['peak_heading_tracking_error_deg']:.4f} deg")
    print("peak thrust (N)       " + "  ".join(f"{u:.2f}" for u in s["peak_thrust_per_tug_n"]))
    print("time saturated (s)    " + "  ".join(f"{u:.2f}" for u in s["saturation_time_per_tug_s"])
          + f"   (any tug: {s['saturation_time_s']:.2f})")
    print(f"peak residual |Bu-u_net|  {s['peak_residual']:.3g} (where attainable: {s['peak_residual_attainable']:.3g})")
    d = s["final_drag_estimate"]
    print(f"final drag estimate   Xu {d[0]:.3f}  Yv {d[1]:.3f}  Nr {d[2]:.3f}")
    print(f"effort sum(u) dt      {s['effort_ns']:.1f} N s")
    for r in s.get("regrasp") or []:
        done = "not finished" if r.get("done_s") is None else f"on station at {r['done_s']:.1f} s"
        print(f"re-grasp at {r['t0']:.1f} s   tugs {', '.join(map(str, r['ids']))} moved {r['transit_m']:.2f} m, {done}; capability "
              f"{r['capability_before_n']:.1f} -> {r['capability_after_n']:.1f} N")
    if s.get("recording"):
        print(f"recording             {s['recording']}")


def _recover(a) -> int:
    from console.recording import RecordingError, recover  # lazy: a command loads only what it needs
    src = Path(a.file)
    dst = Path(a.out) if a.out else src.with_name(src.stem + "-recovered.mcap")
    try:
        res = recover(src, dst)
    except RecordingError as e:
        raise CliError(str(e)) from None
    state = "was damaged" if res["damaged"] else "was intact"
    end = "" if res["end_s"] is None else f", up to t = {res['end_s']:.2f} s"
    print(f"{src} {state}: kept {res['kept']} messages{end} -> {dst}")
    for topic, n in sorted(res["topics"].items()):
        print(f"  {topic:10} {n}")
    return 0


def _tugsim(a) -> int:
    from console.tugsim.cli import run_tugsim  # lazy: a command loads only what it needs
    return run_tugsim(a)


def _ctl(a) -> int:
    from console.client.ctl import run  # lazy: a command loads only what it needs
    return run(a)


def _place(a) -> int:
    from .place import PlaceError, run_place  # lazy: a command loads only what it needs
    try:
        return run_place(a)
    except PlaceError as e:
        raise CliError(str(e)) from None


def _campaign(a) -> int:
    from console.campaign.campaign import run_campaign_command  # lazy: a command loads only what it needs
    return run_campaign_command(a)


def _replay(a) -> int:
    import time as _time  # lazy: a command loads only what it needs

    from console.recording import RecordingError  # lazy: a command loads only what it needs
    from console.server import is_loopback  # lazy: a command loads only what it needs
    from console.viewer.scene import SceneError, serve_replay  # lazy: a command loads only what it needs
    if not is_loopback(a.host):
        raise CliError(f"--host {a.host}: replay binds to loopback only")
    try:
        server, _view, rp = serve_replay(a.file, a.host, a.viewer_port)
    except (RecordingError, SceneError, ValueError) as e:
        raise CliError(str(e)) from None
    src = rp.source
    print(f"replaying {a.file} ({src.end_s - src.start_s:.1f} s{', damaged' if src.damaged else ''}) at "
          f"http://{a.host}:{server.get_port()}/  (Ctrl-C to stop)", flush=True)
    if a.play:
        rp.toggle()
    try:
        while True:
            _time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        rp.stop()
        server.stop()
    return 0


def _report(a) -> int:
    from console.recording import RecordingError  # lazy: a command loads only what it needs
    from console.recording.report import write_report  # lazy: a command loads only what it needs
    try:
        s = write_report(a.file, a.out)
    except RecordingError as e:
        raise CliError(str(e)) from None
    if a.json:
        print(json.dumps(s))
    else:
        print(f"report of {a.file} -> {s['out_dir']}/ ({', '.join(s['figures'])}, summary.md, summary.json)")
        print(f"  peak tracking error {s['peak_tracking_error_m']:.4g} m, rms {s['rms_tracking_error_m']:.4g} m; "
              f"effort {s['effort_ns']:.1f} N s; saturated " + ", ".join(f"{x:.1f}" for x in s["saturation_time_per_tug_s"]) + " s")
    return 0


def _reallocate(a) -> int:
    from console.recording import RecordingError  # lazy: a command loads only what it needs
    from console.recording.reallocate import reallocate  # lazy: a command loads only what it needs
    from engine import AllocationError, ScenarioError  # lazy: a command loads only what it needs
    try:
        res = reallocate(a.file, a.allocator, a.layout)
    except (RecordingError, ScenarioError, AllocationError) as e:
        raise CliError(str(e)) from None
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{res['ticks']} recorded wrench commands re-allocated with {res['allocator']} on the {res['layout']} layout")
    keys = [("peak_residual", "peak |Bu - u_net|"), ("rms_residual", "rms |Bu - u_net|"),
            ("effort_ns", "effort sum(u) dt (N s)"), ("saturation_time_s", "time saturated (s)"),
            ("peak_thrust_n", "peak thrust (N)")]
    rec = res.get("recorded")
    print(f"  {'':26} {'recorded':>14} {'new':>14}")
    for k, lab in keys:
        print(f"  {lab:26} {rec[k] if rec else float('nan'):>14.6g} {res['new'][k]:>14.6g}")
    return 0


def _serve(a) -> int:
    from console.server import ServeError, serve  # lazy: a command loads only what it needs
    if not 1.0 <= a.rate <= 200.0:
        raise CliError(f"--rate must be between 1 and 200 Hz, got {a.rate:g}")
    if a.speed != 1.0 and getattr(a, "live", None):
        raise CliError(f"--speed {a.speed:g}: a live fleet runs in real time only (--speed is for the simulated "
                       f"plant; drop --speed or --live)")
    if not 0.1 <= a.speed <= 100.0:
        raise CliError(f"--speed must be between 0.1 and 100, got {a.speed:g}")
    for name in ("api_port", "viewer_port"):
        if not 0 <= getattr(a, name) <= 65535:
            raise CliError(f"--{name.replace('_', '-')} must be a port number 0-65535")
    try:
        return serve(a)
    except ServeError as e:
        raise CliError(str(e)) from None


def _capability(a) -> int:
    from .capability import CapabilityError, run_capability  # lazy: a command loads only what it needs
    try:
        return run_capability(a)
    except CapabilityError as e:
        raise CliError(str(e)) from None


def main(argv=None) -> int:
    p = _parser(argv)
    a = p.parse_args(argv)
    if a.command is None:
        p.print_help()
        return 2
    try:
        return {"simulate": _simulate, "serve": _serve, "recover": _recover, "report": _report, "replay": _replay,
                "campaign": _campaign, "tugsim": _tugsim, "place": _place, "ctl": _ctl, "capability": _capability,
                "reallocate": _reallocate}[a.command](a)
    except CliError as e:
        print(f"tugswarm: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tugswarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
