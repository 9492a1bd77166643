"""A QGroundControl `.plan` read as QGC uploads it to ArduPilot: plannedHomePosition as seq 0,
then every SimpleItem, with a ComplexItem (survey) expanded into its TransectStyleComplexItem
Items; JSON null (QGC's NaN) becomes NaN."""

from __future__ import annotations

import json
import math
from pathlib import Path


def _num(x) -> float:
    return math.nan if x is None else float(x)


def simple_items(items: list[dict]) -> list[dict]:
    out = []
    for it in items:
        if it["type"] == "ComplexItem":
            out += simple_items(it["TransectStyleComplexItem"]["Items"])
        else:
            out.append(it)
    return out


def plan_items(path: Path) -> list[dict]:
    """MISSION_ITEM_INT fields (pymavlink names) of the plan's mission, seq 0 = home."""
    mission = json.loads(Path(path).read_text())["mission"]
    lat, lon, alt = mission["plannedHomePosition"]
    rows = [{"command": 16, "frame": 0, "params": [0, 0, 0, 0, lat, lon, alt],
             "autoContinue": True}] + simple_items(mission["items"])
    out = []
    for seq, it in enumerate(rows):
        p = [_num(x) for x in it["params"]]
        positional = it["frame"] in (0, 3, 5, 6, 10, 11)
        out.append({"seq": seq, "frame": it["frame"], "command": it["command"], "current": 0,
                    "autocontinue": int(it["autoContinue"]), "param1": p[0], "param2": p[1],
                    "param3": p[2], "param4": p[3],
                    "x": round(p[4] * 1e7) if positional else int(p[4]),
                    "y": round(p[5] * 1e7) if positional else int(p[5]), "z": p[6],
                    "mission_type": 0})
    return out
