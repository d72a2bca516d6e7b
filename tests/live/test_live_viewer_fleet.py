"""The live fleet's controls in the viewer (issue 22 item 1): Arm all (after its confirmation), Disarm and Arm
one tug, Accept, pressed as the browser does, against a real console on tugsim over loopback UDP; the loop's
answer is what the dashboard's fleet table gets from REST, and a station not in command is refused."""

from __future__ import annotations

import pytest
from live_harness import TANK6, Tugsim, running_live_console, wait_until, write_fleet
from viserclient import ViserTestClient, click

pytestmark = pytest.mark.hil


def _tugs(c) -> dict:
    return {t["id"]: t for t in c.get("/api/state").json()["tugs"]}


def test_viewer_arms_disarms_and_accepts_with_confirmation(tmp_path):
    fl = write_fleet(tmp_path / "fleet.toml", layout=TANK6)
    with Tugsim(fl["path"]), running_live_console(fl["path"], tmp_path, viewer=True) as (svc, c, _base):
        wait_until(lambda: all(t["link"] == "OK" for t in _tugs(c).values()), 15, what="links up")
        assert c.post("/api/command/take").status_code == 200
        v = ViserTestClient(f"ws://127.0.0.1:{svc.scene.port}/?ticket={svc.scene.issue_ticket('api')}")
        try:
            v.wait_connected()
            # Its view is listed once built whole (every button's callback attached): a press before that, as the
            # button's message arrives, would find no handler yet.
            wait_until(lambda: svc.scene.views(), 20, what="its view built")
            # Arm all asks first: nothing is armed until the modal's confirmation.
            click(v, v.gui_uuid("Arm all"))
            v.wait_for("GuiModalMessage", lambda m: m.get("title") == "Arm every tug?")
            assert not any(t["armed"] for t in _tugs(c).values())
            click(v, v.gui_uuid("Confirm: Arm all"))
            wait_until(lambda: all(t["armed"] for t in _tugs(c).values()), 15, what="every tug armed")
            # One tug: the one selected in the Selected tug folder; disarming does not ask.
            ids = sorted(_tugs(c))
            tid = ids[1]
            cv = wait_until(lambda: (svc.scene.views() or [None])[0], 10, what="its view")   # (the only client)
            label = next(o for o in cv.tug_sel.options if o.split()[0] == str(tid))
            click(v, v.gui_uuid("tug"), label)
            wait_until(lambda: cv._selected_id() == tid, 10, what="tug selected")
            click(v, v.gui_uuid("Disarm selected tug"))
            wait_until(lambda: _tugs(c)[tid]["armed"] is False, 15, what=f"tug {tid} disarmed")
            assert all(t["armed"] for i, t in _tugs(c).items() if i != tid)
            click(v, v.gui_uuid("Arm selected tug"))
            v.wait_for("GuiModalMessage", lambda m: m.get("title") == f"Arm tug {tid}?")
            click(v, v.gui_uuid(f"Confirm: Arm tug {tid}"))
            wait_until(lambda: _tugs(c)[tid]["armed"] is True, 15, what=f"tug {tid} armed again")
            # Accept of a tug that is in the allocation: the loop's answer comes back as the notification.
            n = len(cv.notices)
            click(v, v.gui_uuid("Accept selected tug"))
            v.wait_for("GuiModalMessage", lambda m: m.get("title") == f"Accept tug {tid}?")
            click(v, v.gui_uuid(f"Confirm: Accept tug {tid}"))
            title, body = wait_until(lambda: next((x for x in list(cv.notices)[n:] if x[0].startswith("Accept")),
                                                  None), 15, what="an answer")
            assert title == f"Accept tug {tid}" and body == f"tug {tid} is in the allocation already", (title, body)
            assert v.wait_for("NotificationShowMessage", lambda m: m.get("props", m).get("title") == title
                              if isinstance(m.get("props", m), dict) else False)
            # Every answer was told, with what the tugs said.
            assert (f"Arm tug {tid}", f"tug {tid} ACCEPTED") in list(cv.notices), list(cv.notices)
            # Another station's viewer has the same buttons, but the loop answers who is in command: refused.
            other = ViserTestClient(f"ws://127.0.0.1:{svc.scene.port}/?ticket={svc.scene.issue_ticket('wing')}")
            try:
                other.wait_connected()
                ocv = wait_until(lambda: next((x for x in svc.scene.views() if x.station == "wing"), None), 10,
                                 what="wing's view")
                click(other, other.gui_uuid("Disarm all"))
                title, body = wait_until(lambda: next((x for x in list(ocv.notices) if "refused" in x[0]), None),
                                         15, what="wing's refusal")
                assert title.startswith("Disarm all: refused (409)") and "api is in command" in body, (title, body)
                assert all(t["armed"] for t in _tugs(c).values())
            finally:
                other.close()
            # Disarm all: at once.
            click(v, v.gui_uuid("Disarm all"))
            wait_until(lambda: not any(t["armed"] for t in _tugs(c).values()), 15, what="all disarmed")
        finally:
            v.close()
