"""The live fleet's controls in the operator scene (issue 22 item 1): Arm / Disarm the fleet and one tug, and
Accept a tug whose link came back, as the dashboard's fleet table offers them.

Built for an authorized client of a console on a live plant (`serve --live`). What moves thrust (arming, and
accepting a tug back while the fleet is armed: it is re-armed) asks for a confirmation in a modal first;
disarming never waits. The loop checks the authority (the station in command) and answers each like a REST call
(`POST /api/arm`, `/api/disarm`, `/api/tugs/{id}/arm|disarm|accept`); results come back as notifications.
"""

from __future__ import annotations

from concurrent.futures import Future

from console.api.models import ArmResult
from console.loop.commands import AcceptTug, ArmAll, DisarmAll

__all__ = ["build_fleet_controls", "fleet_answer"]


def fleet_answer(result) -> str:
    """One line of what the loop answered an arm, disarm or accept (the tugs' own answers)."""
    if isinstance(result, dict) and isinstance(result.get("tugs"), list):
        return ArmResult.model_validate(result).text()
    if isinstance(result, dict) and "accepted" in result:
        tid = result.get("id")
        if not result.get("changed", True):
            return f"tug {tid} is in the allocation already"
        return f"tug {tid} rejoins the allocation" + (" (armed)" if result.get("armed") else "")
    return "done"


def build_fleet_controls(cv) -> None:
    """The Live fleet folder of an authorized ClientView `cv` on a live plant (see the module)."""
    gui = cv.client.gui
    with gui.add_folder("Live fleet", order=22):
        cv.arm_all_btn = gui.add_button("Arm all", color="orange", hint="Arm every tug (asks first: thrust follows)")
        cv.disarm_all_btn = gui.add_button("Disarm all", hint="Disarm every tug (at once)")
        cv.arm_tug_btn = gui.add_button("Arm selected tug", hint="The tug of the Selected tug folder (asks first)")
        cv.disarm_tug_btn = gui.add_button("Disarm selected tug")
        cv.accept_tug_btn = gui.add_button("Accept selected tug", color="green",
                                           hint="Let a tug whose link came back rejoin the allocation (re-armed "
                                                "if the fleet is armed: asks first)")

    def confirm(title: str, text: str, label: str, then) -> None:
        """A modal with the consequence and two buttons; `then()` only on the confirming one."""
        with cv.client.gui.add_modal(title) as modal:
            cv.client.gui.add_markdown(text)
            yes = cv.client.gui.add_button(f"Confirm: {label}", color="orange")
            no = cv.client.gui.add_button("Cancel")

        async def on_yes(ev):
            modal.close()
            then()

        async def on_no(ev):
            modal.close()

        yes.on_click(on_yes)
        no.on_click(on_no)
        cv.modal = modal

    def arm(tid: int | None) -> Future:
        what = "Arm all" if tid is None else f"Arm tug {tid}"
        return cv._submit(cv._cmd(ArmAll, id=tid), "fleet", None, what)

    def disarm(tid: int | None) -> Future:
        what = "Disarm all" if tid is None else f"Disarm tug {tid}"
        return cv._submit(cv._cmd(DisarmAll, id=tid), "fleet", None, what)

    def accept(tid: int) -> Future:
        return cv._submit(cv._cmd(AcceptTug, id=tid), "fleet", None, f"Accept tug {tid}")

    cv.fleet_arm, cv.fleet_disarm, cv.fleet_accept = arm, disarm, accept

    async def on_arm_all(ev):
        n = len(cv.loop.snapshot.tugs)
        confirm("Arm every tug?", f"All {n} tugs will push as the mission commands.", "Arm all", lambda: arm(None))

    async def on_disarm_all(ev):
        disarm(None)

    def selected(action: str):
        tid = cv._selected_id()
        if tid is None:
            cv.notify(action, "no tug selected")
        return tid

    async def on_arm_tug(ev):
        tid = selected("Arm tug")
        if tid is not None:
            confirm(f"Arm tug {tid}?", f"Tug {tid} will push as the mission commands.", f"Arm tug {tid}",
                    lambda: arm(tid))

    async def on_disarm_tug(ev):
        tid = selected("Disarm tug")
        if tid is not None:
            disarm(tid)

    async def on_accept(ev):
        tid = selected("Accept tug")
        if tid is None:
            return
        armed = any(t.armed for t in cv.loop.snapshot.tugs if t.id != tid)
        if armed:
            confirm(f"Accept tug {tid}?", f"Tug {tid} rejoins the allocation and is re-armed (the fleet is armed): "
                                          f"it will push at once.", f"Accept tug {tid}", lambda: accept(tid))
        else:
            accept(tid)

    cv.arm_all_btn.on_click(on_arm_all)
    cv.disarm_all_btn.on_click(on_disarm_all)
    cv.arm_tug_btn.on_click(on_arm_tug)
    cv.disarm_tug_btn.on_click(on_disarm_tug)
    cv.accept_tug_btn.on_click(on_accept)
