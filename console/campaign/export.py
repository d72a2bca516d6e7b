"""A campaign row as a scenario file (`export_row`), written by the one TOML writer of the console
(`toml_dumps`)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from .spec import Campaign, CampaignError
from .summary import _fmt

# --------------------------------------------------------------------------------------------------------------
# export a row as a scenario file


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_val(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def toml_dumps(d: dict) -> str:
    """TOML for scenario-like data (tables, arrays of inline tables, numbers, strings); floats round-trip."""
    lines: list[str] = []

    def table(t: dict, path: str):
        scal = [(k, v) for k, v in t.items() if not isinstance(v, dict)]
        subs = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        if path and (scal or not subs):
            lines.append(f"\n[{path}]")
        for k, v in scal:
            if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                lines.append(f"{_key(k)} = [")
                lines.extend(f"  {_val(x)}," for x in v)
                lines.append("]")
            else:
                lines.append(f"{_key(k)} = {_val(v)}")
        for k, v in subs:
            table(v, f"{path}.{_key(k)}" if path else _key(k))

    table(d, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def export_row(c: Campaign, i: int, path: str | Path) -> Path:
    """Write run i's scenario as a TOML file that `tugswarm simulate --scenario FILE` runs (and records)."""
    p = Path(path)
    params = c.params(i)
    data = c.scenario_data(i, params)
    c.scenario(i, params)  # it must be valid (raises ScenarioError otherwise)
    head = [f"# Run {i} of campaign {c.name} ({c.source}), exported for replay:",
            f"#   tugswarm simulate --scenario {p}",
            "# Its parameters: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in params.items()),
            "# (the campaign's batch engine and `simulate` agree on its trajectory to rounding; see tests)", ""]
    try:
        p.write_text("\n".join(head) + toml_dumps(data))
    except OSError as e:
        raise CampaignError(f"{p}: cannot write it ({e.strerror or e})") from None
    return p
