"""FLEET.toml: the example fleets parse and keep closure, bad files give one error naming the field, thrust curves."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from live_harness import TANK6, TANK12, fleet_toml, write_fleet

from console.live.fleet import FleetError, load_fleet, parse_fleet
from console.live.wire import EndpointError, mirror_url, parse_url, split_frames
from engine import effectiveness_matrix, force_closure, load_scenario

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p for p in (ROOT / "fleets").glob("*.toml") if not p.name.endswith("-scenario.toml"))


@pytest.mark.unit
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_fleets_parse_with_closure(path):
    f = load_fleet(path)
    sc = load_scenario(f.scenario or "paper-sim")
    lay = f.apply(sc).layout
    assert lay.n == f.n >= 6 and force_closure(lay.B)
    assert len(set(f.sysids())) == f.n


@pytest.mark.unit
def test_redundant_example_survives_every_single_loss_and_paper_layout_does_not():
    f = load_fleet(ROOT / "fleets/tank-redundant-loopback.toml")
    B = f.apply(load_scenario(f.scenario)).layout.B
    assert B.shape == (3, 12)
    assert all(force_closure(np.delete(B, i, axis=1)) for i in range(12))
    f6 = load_fleet(ROOT / "fleets/tank-loopback.toml")
    B6 = f6.apply(load_scenario(f6.scenario)).layout.B
    assert not any(force_closure(np.delete(B6, i, axis=1)) for i in range(6))   # docs/paper-notes.md: no redundancy


@pytest.mark.unit
def test_harness_layouts_match_the_examples():
    B12 = effectiveness_matrix([(t["x"], t["y"]) for t in TANK12], np.radians([t["alpha_deg"] for t in TANK12]))
    assert all(force_closure(np.delete(B12, i, axis=1)) for i in range(12))
    assert len(TANK6) == 6


def _base(tmp_path) -> dict:
    p = write_fleet(tmp_path / "f.toml")["path"]
    return tomllib.loads(p.read_text())


@pytest.mark.unit
@pytest.mark.parametrize(("edit", "needle"), [
    (lambda d: d.pop("name"), "name: missing"),
    (lambda d: d.update(colour="red"), "colour: unknown field"),
    (lambda d: d["tug"][2].update(endpoint="tcp:127.0.0.1:5760"), "tug[2].endpoint: 'tcp:127.0.0.1:5760': unsupported kind"),
    (lambda d: d["tug"][1].update(endpoint="udpout:127.0.0.1:99999"), "tug[1].endpoint"),
    (lambda d: d["tug"][3].update(system_id=1), "tug[3].system_id: 1 is also tug[0]'s"),
    (lambda d: d["tug"][0].update(system_id=255), "tug[0].system_id: must be an integer 1-254"),
    (lambda d: d["tug"][4].update(system_id=200), "tug[4].system_id: 200 is the tracker's"),
    (lambda d: d["tug"][0].update(u_max=-1.0), "tug[0].u_max: must be > 0"),
    (lambda d: d["tug"][0].update(u_max=float("nan")), "tug[0].u_max: must be a finite number"),
    (lambda d: d["tug"][5].update(profile="px4"), "tug[5].profile: must be one of actuator, rover"),
    (lambda d: d["tug"][0].update(thrust_curve=[[0, 0], [3, 1]]), "tug[0].thrust_curve: must reach u_max = 5"),
    (lambda d: d["tug"][0].update(thrust_curve=[[0, 0], [2, 0.5], [1, 0.6], [5, 1]]),
     "tug[0].thrust_curve[2]: newtons must increase"),
    (lambda d: d["tug"][0].update(thrust_curve=[[0, 0], [5, 1.5]]), "tug[0].thrust_curve[1]: a normalized command"),
    (lambda d: d["tug"][0].update(thrust_curve=[[1, 0], [5, 1]]), "tug[0].thrust_curve[0]: must start at 0 N"),
    (lambda d: [d["tug"][0].pop(k) for k in ("r", "theta_deg")], "tug[0].theta_deg: missing contact"),
    (lambda d: d["tug"][0].update(wheels=4), "tug[0].wheels: unknown field"),
    (lambda d: d.pop("tracker"), "tracker: missing"),
    (lambda d: d["tracker"].update(message="VISION_POSITION_ESTIMATE"), "tracker.message: must be one of"),
    (lambda d: d["tracker"].update(message="ATT_POS_MOCAP"), "tracker.velocity: ATT_POS_MOCAP carries no velocity"),
    (lambda d: d["console"].update(stale_s=0.9), "console.stale_s: must be below lost_s"),
    (lambda d: d["console"].update(setpoint_hz=100.0), "console.setpoint_hz: must be between 10 and 50"),
    (lambda d: d["console"].update(heartbeat_hz=1.0), "console.heartbeat_hz: must be between 2 and 10"),
    (lambda d: d["console"].update(safe_action="drift"), "console.safe_action: must be one of hold, zero"),
    (lambda d: d["console"].update(startup_grace_s=-1.0), "console.startup_grace_s: must be between 0 and 120"),
    (lambda d: d.update(tug=d["tug"][:3]), "force closure needs at least 4 tugs"),
    (lambda d: d.update(signing={"key_file": "/nonexistent/key"}), "signing.key_file: /nonexistent/key: cannot read"),
    (lambda d: d["tug"][0].update(endpoint=d["tracker"]["endpoint"]) or d["tracker"].pop("system_id"),
     "tracker.system_id: required, the tracker shares its endpoint"),
])
def test_bad_fleet_names_the_field(tmp_path, edit, needle):
    d = _base(tmp_path)
    edit(d)
    with pytest.raises(FleetError) as e:
        parse_fleet(d, "fleet.toml", tmp_path)
    assert needle in str(e.value) and str(e.value).startswith("fleet.toml: "), str(e.value)


@pytest.mark.unit
def test_layout_without_closure_is_refused(tmp_path):
    d = _base(tmp_path)
    for t in d["tug"]:
        t["alpha_deg"] = 0.0
    f = parse_fleet(d, "fleet.toml", tmp_path)
    with pytest.raises(FleetError, match="no force closure"):
        f.layout(load_scenario(f.scenario).hull)


@pytest.mark.unit
def test_key_file_forms(tmp_path):
    d = _base(tmp_path)
    (tmp_path / "hex.key").write_text("ab" * 32 + "\n")
    (tmp_path / "raw.key").write_bytes(bytes(range(32)))
    (tmp_path / "bad.key").write_text("too short")
    d["signing"] = {"key_file": "hex.key"}
    assert parse_fleet(d, "f", tmp_path).signing_key == b"\xab" * 32
    d["signing"] = {"key_file": "raw.key", "link_id": 3}
    f = parse_fleet(d, "f", tmp_path)
    assert f.signing_key == bytes(range(32)) and f.signing_link_id == 3
    d["signing"] = {"key_file": "bad.key"}
    with pytest.raises(FleetError, match=r"signing.key_file: .*64 hexadecimal characters or 32 raw bytes"):
        parse_fleet(d, "f", tmp_path)


@pytest.mark.unit
def test_thrust_curve_maps_and_inverts(tmp_path):
    d = _base(tmp_path)
    d["tug"][0]["thrust_curve"] = [[0.0, 0.08], [1.0, 0.35], [2.5, 0.6], [5.0, 1.0]]
    f = parse_fleet(d, "f", tmp_path)
    t, lin = f.tugs[0], f.tugs[1]
    assert t.command(0.0) == 0.0 and t.command(-1.0) == 0.0      # 0 N is exactly 0, never the deadband's 8 %
    assert t.command(1.0) == pytest.approx(0.35) and t.command(5.0) == pytest.approx(1.0)
    assert t.command(9.0) == 1.0
    for u in (0.3, 1.0, 2.0, 4.9):
        assert t.thrust(t.command(u)) == pytest.approx(u)
    assert t.thrust(0.05) == 0.0                                 # below the deadband: no thrust
    assert lin.command(2.5) == pytest.approx(0.5)                # the default: u / u_max
    assert lin.thrust(0.5) == pytest.approx(2.5)


@pytest.mark.unit
def test_urls_and_framing():
    assert parse_url("udpin:0.0.0.0:14550") == ("udpin", "0.0.0.0", 14550)
    assert parse_url("udp:127.0.0.1:1") == ("udpin", "127.0.0.1", 1)
    assert mirror_url("udpin:0.0.0.0:14550") == "udpout:127.0.0.1:14550"
    assert mirror_url("udpout:10.0.0.2:14551") == "udpin:10.0.0.2:14551"
    assert parse_url("serial:/dev/ttyUSB0:57600") == ("serial", "/dev/ttyUSB0", 57600)
    assert parse_url("serial:/dev/serial/by-id/usb-radio") == ("serial", "/dev/serial/by-id/usb-radio", 57600)
    assert mirror_url("serial:/dev/ttyUSB0:57600") is None
    for bad in ("udpout:127.0.0.1", "serial:ttyUSB0:57600", "serial:/dev/ttyUSB0:12345", "pty:/tmp/a:9600",
                "udpout::5", 14550):
        with pytest.raises(EndpointError):
            parse_url(bad)
    from console.live.wire import mavlink
    mav = mavlink.MAVLink(None, 1, 1)
    a = mavlink.MAVLink_heartbeat_message(11, 0, 0, 0, 3, 3).pack(mav)
    b = mavlink.MAVLink_statustext_message(6, b"hello").pack(mav)
    frames, junk = split_frames(b"\x00\x01" + a + b + a[:5])
    assert frames == [a, b] and junk == 2 + 5


@pytest.mark.unit
def test_fleet_toml_round_trip(tmp_path):
    d = _base(tmp_path)
    assert tomllib.loads(fleet_toml(d)) == d
    assert math.isclose(d["tug"][0]["r"], 0.6)


# Margins, signing and radios (issue 12) -------------------------------------------------------------------------
def _radio(d, url="serial:/dev/ttyUSB0:57600", tugs=None):
    for k in ("ack_timeout_s", "retries"):      # per-link defaults (the harness sets loopback's 0.3 s)
        d["console"].pop(k, None)
    for t in (d["tug"] if tugs is None else [d["tug"][i] for i in tugs]):
        t["endpoint"] = url
    d["signing"] = {"key_file": "k.key", "create_key": True}
    return d


@pytest.mark.unit
@pytest.mark.parametrize(("edit", "needle"), [
    (lambda d: d["console"].update(stale_s=0.3),
     "console.stale_s: 0.3 s: a single lost heartbeat from tug[0] (heartbeat_hz = 5, one every 0.2 s) leaves a "
     "0.4 s gap; stale_s needs at least 0.5 s"),
    (lambda d: d["tug"][3].update(heartbeat_hz=1.0),
     "console.stale_s: 0.5 s: a single lost heartbeat from tug[3] (heartbeat_hz = 1"),
    (lambda d: d["defaults"].update(heartbeat_hz=2.0), "needs at least 1.25 s"),
    (lambda d: d["tug"][2].update(deadman_s=0.1),
     "tug[2].deadman_s: 0.1 s: a single lost setpoint (console.setpoint_hz = 20, one every 0.05 s) leaves a 0.1 s "
     "gap; the tug's dead-man needs at least 0.125 s"),
    (lambda d: d["console"].update(setpoint_hz=10.0) or d["defaults"].update(deadman_s=0.2),
     "defaults.deadman_s (for tug[0]): 0.2 s: a single lost setpoint (console.setpoint_hz = 10"),
    (lambda d: d["tracker"].update(timeout_s=0.04), "tracker.timeout_s: 0.04 s: a single lost sample (rate_hz = 50)"),
    (lambda d: _radio(d), "tug[0].endpoint: serial:/dev/ttyUSB0:57600 carries 6 tug(s): about 8"),
    (lambda d: d["tug"][0].update(endpoint="pty:/tmp/x"), "tug[0].endpoint: 'pty:/tmp/x': a pty is tugsim's end"),
    (lambda d: d["tug"][0].update(endpoint="udpout:10.1.2.3:14550"),
     "signing: missing, and udpout:10.1.2.3:14550 reaches beyond loopback"),
    (lambda d: d["tug"][0].update(endpoint="serial:/dev/ttyUSB0:57600"),
     "signing: missing, and serial:/dev/ttyUSB0:57600 reaches beyond loopback"),
    (lambda d: d.update(allow_unsigned="yes"), "allow_unsigned: must be true or false"),
    (lambda d: d["tug"][1].update(endpoint="serial:/dev/ttyUSB0:57600") or
     d["tug"][2].update(endpoint="serial:/dev/ttyUSB0:115200") or d.update(allow_unsigned=True),
     "open the same device /dev/ttyUSB0"),
])
def test_margins_radios_and_signing_refusals_name_the_field(tmp_path, edit, needle):
    d = _base(tmp_path)
    edit(d)
    with pytest.raises(FleetError) as e:
        parse_fleet(d, "fleet.toml", tmp_path)
    assert needle in str(e.value) and str(e.value).startswith("fleet.toml: "), str(e.value)


@pytest.mark.unit
def test_radio_budget_per_link_acks_and_unsigned_alarm(tmp_path):
    d = _radio(_base(tmp_path), "serial:/dev/ttyUSB0:115200")   # 6 tugs at 20 Hz signed: about 8.4 kB/s: fits
    f = parse_fleet(d, "f", tmp_path)
    assert all(t.ack_timeout_s == 1.0 and t.retries == 4 for t in f.tugs)      # radio links: 1 s
    assert f.beyond_loopback == ["serial:/dev/ttyUSB0:115200"] and f.signing_key is not None
    d["console"]["setpoint_hz"] = 10.0                                           # 57600 at 10 Hz fits too
    for t in d["tug"]:
        t["endpoint"] = "serial:/dev/ttyUSB0:57600"
    parse_fleet(d, "f", tmp_path)
    d = _base(tmp_path)
    d["console"].pop("ack_timeout_s")
    assert all(t.ack_timeout_s == 0.3 for t in parse_fleet(d, "f", tmp_path).tugs)   # loopback UDP: 0.3 s
    d["tug"][0].update(ack_timeout_s=2.0, retries=7)
    d["tug"][1].update(endpoint="udpout:192.0.2.7:14550")
    d["allow_unsigned"] = True
    f = parse_fleet(d, "f", tmp_path)
    assert (f.tugs[0].ack_timeout_s, f.tugs[0].retries) == (2.0, 7) and f.tugs[1].ack_timeout_s == 1.0
    assert f.warnings and f.warnings[0].startswith("UNSIGNED MAVLink beyond loopback (udpout:192.0.2.7:14550)")
    d["console"]["ack_timeout_s"] = 0.5                                          # [console] sets every link's
    assert parse_fleet(d, "f", tmp_path).tugs[1].ack_timeout_s == 0.5


@pytest.mark.unit
def test_key_created_on_first_use_with_mode_0600_once(tmp_path):
    import os
    import stat
    d = _base(tmp_path)
    d["signing"] = {"key_file": "new.key", "create_key": True}
    f1 = parse_fleet(d, "f", tmp_path)
    p = tmp_path / "new.key"
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600 and len(p.read_text().strip()) == 64
    assert parse_fleet(d, "f", tmp_path).signing_key == f1.signing_key          # the second user reads it
    assert not [x for x in tmp_path.iterdir() if x.name.endswith(".tmp")] and not f1.warnings
    os.chmod(p, 0o644)
    assert "readable by other users (mode 0644)" in parse_fleet(d, "f", tmp_path).warnings[0]
    d["signing"] = {"key_file": "absent.key"}                                    # without create_key: refused
    with pytest.raises(FleetError, match=r"signing.key_file: .*absent.key: cannot read"):
        parse_fleet(d, "f", tmp_path)


@pytest.mark.process
def test_examples_sign_and_their_key_is_ignored_by_git():
    import subprocess
    for p in EXAMPLES:
        text = p.read_text()
        assert 'key_file = "fleet.key"' in text and "create_key = true" in text, p.name
        load_fleet(p)
    r = subprocess.run(["git", "check-ignore", "-q", str(ROOT / "fleets" / "fleet.key")], cwd=ROOT)
    assert r.returncode == 0, "fleets/fleet.key must be git-ignored"


@pytest.mark.unit
def test_example_fleet_by_name_and_a_read_only_fleet_folder(tmp_path, monkeypatch):
    """`serve --live tank-loopback` finds the example (also when installed); an example inside a read-only package
    keeps its created key in the user's config folder, where tugsim loading the same file finds the same key."""
    import os
    import shutil
    import stat

    from console.live.fleet import load_fleet

    fl = load_fleet("tank-loopback")
    assert fl.source.endswith("tank-loopback.toml")
    ro = tmp_path / "site" / "fleets"
    ro.mkdir(parents=True)
    shutil.copy(fl.source, ro / "tank-loopback.toml")
    for sib in ("tank-hil-scenario.toml",):
        src = os.path.join(os.path.dirname(fl.source), sib)
        if os.path.exists(src):
            shutil.copy(src, ro / sib)
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    try:
        if os.access(ro, os.W_OK):  # root ignores the mode bits: make the folder look read-only the portable way
            monkeypatch.setattr(os, "access", lambda p, m, *a, **k: str(p) != str(ro))
        a = load_fleet(ro / "tank-loopback.toml")
        b = load_fleet(ro / "tank-loopback.toml")
    finally:
        ro.chmod(stat.S_IRWXU)
    assert a.signing_key is not None and a.signing_key == b.signing_key
    assert a.signing_key_file.startswith(str(tmp_path / "cfg" / "tugswarm" / "keys"))
    assert not (ro / "fleet.key").exists()


# The harbour in the fleet file (issue 21 item 3) ---------------------------------------------------------------
@pytest.mark.unit
def test_fleet_area_and_nogo_zones_replace_the_scenarios_and_bad_ones_name_the_field(tmp_path):
    d = _base(tmp_path)
    fl = parse_fleet(d, "fleet.toml", tmp_path)
    assert fl.chart is None                                   # no [area] / [[nogo]]: the scenario's chart stays
    sc = load_scenario(fl.scenario or "paper-sim")
    assert fl.apply(sc).chart == sc.chart
    d["area"] = {"polygon": [[-5.0, -5.0], [30.0, -5.0], [30.0, 20.0], [-5.0, 20.0]]}
    d["nogo"] = [{"name": "quay", "polygon": [[10.0, 8.0], [14.0, 8.0], [14.0, 12.0], [10.0, 12.0]],
                  "margin_m": 0.5}]
    fl = parse_fleet(d, "fleet.toml", tmp_path)
    got = fl.apply(sc).chart
    assert not got.empty and got.as_dict() == fl.chart.as_dict()
    assert [z["name"] for z in got.as_dict()["nogo"]] == ["quay"]
    assert fl.apply(sc).layout.B.shape[1] == len(d["tug"])   # (the tugs are still the fleet's)
    d["area"] = {"polygon": [[0.0, 0.0], [1.0, 0.0]]}
    with pytest.raises(FleetError, match=r"area.polygon"):
        parse_fleet(d, "fleet.toml", tmp_path)
    d["area"] = {"polygon": [[-5.0, -5.0], [30.0, -5.0], [30.0, 20.0]], "colour": "red"}
    with pytest.raises(FleetError, match="area"):
        parse_fleet(d, "fleet.toml", tmp_path)
