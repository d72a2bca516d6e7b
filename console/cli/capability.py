"""`tugswarm capability`: the DP capability table of a scenario (the limiting current per direction, intact and
after the worst single tug loss; engine.capability), as text, JSON or a polar PNG."""

from __future__ import annotations

import json
import sys

__all__ = ["CLI_FIELDS", "CapabilityError", "add_capability_parser", "polar_figure", "run_capability"]

#: The fields of `tugswarm capability --json`, exactly (public contract).
CLI_FIELDS = ("heading_deg", "direction_deg", "limit_mps", "limit_worst_loss_mps", "worst_tug_id")


class CapabilityError(Exception):
    """A user error: one line on stderr, exit status 2."""


def add_capability_parser(sub) -> None:
    from engine import list_scenarios  # lazy: a command loads only what it needs

    p = sub.add_parser(
        "capability", help="the limiting current per direction the swarm can hold (DP capability plot)",
        description="For the scenario's layout, thrust limits and drag (vessel.drag) with the barge at rest at a "
                    "compass heading: per compass direction the current sets toward (36, 10 deg apart), the "
                    "largest current speed the swarm can balance (the drag law's wrench inside the attainable "
                    "set), intact and after the worst single tug loss (0 where a loss breaks force closure), "
                    "and which tug that is.")
    p.add_argument("--scenario", default="paper-sim", metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(list_scenarios())}) or a TOML file (default: paper-sim)")
    p.add_argument("--heading", type=float, metavar="DEG",
                   help="the barge's compass heading (deg, clockwise from north; default: the mission goal's)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: heading_deg, direction_deg, limit_mps, limit_worst_loss_mps, "
                        "worst_tug_id")
    p.add_argument("--out", metavar="FILE.png", help="also write the polar plot as a PNG")


def polar_figure(cap, path: str, *, title: str = "", present=None) -> None:
    """The capability polar to a PNG (console.recording.report.capability_polar, which `report` draws too)."""
    from console.recording.report import capability_polar  # lazy: matplotlib only when a figure is asked for
    capability_polar(cap, path, title=title, present=present)


def run_capability(a) -> int:
    import math as _m

    from engine import ScenarioError, load_scenario
    from engine.capability import current_capability, math_to_compass

    try:
        sc = load_scenario(a.scenario)
    except ScenarioError as e:
        raise CapabilityError(str(e)) from None
    if a.heading is not None and not _m.isfinite(a.heading):
        raise CapabilityError(f"--heading must be a finite number of degrees, got {a.heading!r}")
    heading = float(math_to_compass(sc.mission.goal[2])) if a.heading is None else float(a.heading) % 360.0
    lay = sc.layout
    cap = current_capability(lay.B, lay.u_max, sc.vessel.drag, heading)
    if a.out:
        try:
            polar_figure(cap, a.out, title=f"{sc.name}: limiting current (m/s), heading {cap.heading_deg:05.1f}")
        except OSError as e:
            raise CapabilityError(f"--out: cannot write {a.out}: {e}") from None
    if a.json:
        d = cap.as_dict()
        print(json.dumps({k: d[k] for k in CLI_FIELDS}))
        return 0
    out = sys.stdout
    print(f"{sc.name}: limiting current at rest, heading {cap.heading_deg:05.1f} (compass), drag "
          f"X_u {sc.vessel.drag[0]:g} N s/m, Y_v {sc.vessel.drag[1]:g} N s/m, {lay.n} tugs", file=out)
    print("toward   intact m/s   worst loss m/s   worst tug", file=out)
    for d, li, lw, t in zip(cap.direction_deg, cap.limit_mps, cap.limit_worst_loss_mps, cap.worst_tug_id):
        tug = "-" if t == 0 else str(int(t))
        print(f"  {d:05.1f}   {li:10.3f}   {lw:14.3f}   {tug:>9}", file=out)
    broken = [str(i) for i, c in cap.loss_closure.items() if not c]
    if broken:
        print(f"loss of tug(s) {', '.join(broken)} breaks force closure: no current can be held after it",
              file=out)
    if a.out:
        print(f"wrote {a.out}", file=out)
    return 0
