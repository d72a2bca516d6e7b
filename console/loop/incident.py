"""One alarm per incident (issue 22 item 3): a tug loss is one alarm with its consequences listed in it.

The loop states its conditions separately (a tug's link LOST, no force closure, the live safe state, a re-grasp
proposed); in an incident that made five rows to acknowledge for one event. `group_incidents` folds them: while a
tug's link is LOST (an `alarm` of key "link:ID"), "no force closure", the safe state and the environment's
consequence analysis ("capability", "consequence": console/loop/consequence.py) are its consequences,
written into that tug's alarm ("...; consequences: SAFE STATE ...; no force closure ..."), not alarms of their
own; the re-grasp proposal is a prompt (`info`: shown, never sounding, no acknowledgement; the dashboard's
Placement panel offers *Accept re-grasp*).
"""

from __future__ import annotations

from dataclasses import replace

from .alarms import Condition

__all__ = ["CONSEQUENCE_KEYS", "PROMPT_KEYS", "group_incidents"]

#: Conditions that are consequences of a lost tug while one is LOST (the environment's consequence analysis
#: too: after a loss the swarm's capability against the present current is the loss's story).
CONSEQUENCE_KEYS = ("safe", "closure", "capability", "consequence")
#: Conditions that ask the operator for a decision: prompts (info), not alarms.
PROMPT_KEYS = ("regrasp",)


def _is_loss(c: Condition) -> bool:
    return c.key.startswith("link:") and c.severity == "alarm"


def group_incidents(conds: list[Condition]) -> list[Condition]:
    """The conditions with a tug loss's consequences folded into the loss's alarm and proposals as prompts."""
    out = [replace(c, severity="info") if c.key in PROMPT_KEYS else c for c in conds]
    losses = [c for c in out if _is_loss(c)]
    if not losses:
        return out
    by_key = {c.key: c.text for c in out if c.key in CONSEQUENCE_KEYS}
    # The safe state's text already says there is no force closure: then it alone is the consequence.
    cons = [by_key["safe"]] if "safe" in by_key else [by_key[k] for k in ("closure",) if k in by_key]
    cons += [by_key[k] for k in ("capability", "consequence") if k in by_key]
    folded = []
    for c in out:
        if c.key in CONSEQUENCE_KEYS:
            continue
        if cons and _is_loss(c):
            c = replace(c, text=f"{c.text}; consequences: " + "; ".join(cons))
        folded.append(c)
    return folded
