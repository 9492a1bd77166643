"""Mission files other ground stations load: QGroundControl `.plan` (JSON) and QGC WPL 110
`.waypoints` (QGroundControl, Mission Planner, MAVProxy), written and read back.

Latitude and longitude are written with every digit of the 1e-7 degree integers the mission
carries (pymavlink's mavwp writes only 6 decimals, about 11 cm), so a file read back uploads
exactly the mission that was checked. Files name positions in the non-INT frames (GLOBAL,
GLOBAL_RELATIVE_ALT) as both tools do; reading turns them back into the *_INT frames of
MISSION_ITEM_INT.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from gcs.mission_build import FILE_FRAME, INT_FRAME
from gcs.mission_items import MissionItem
from missions.mavlink import POSITION_FRAMES, Frame
from missions.schema import SchemaError, check_keys

WPL_HEADER = "QGC WPL 110"
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_QUADROTOR = 2
QGC_ALT_RELATIVE, QGC_ALT_ABSOLUTE = 1, 2  # QGroundControl's AltitudeMode


def _deg(e7: int) -> str:
    """Degrees x 1e7 as an exact decimal string."""
    return f"{e7 / 1e7:.7f}"


def _num(v: float) -> str:
    v = float(v)
    return repr(int(v)) if v.is_integer() else repr(v)


def _file_frame(frame: int) -> int:
    return int(FILE_FRAME.get(frame, frame))


def _int_frame(frame: int) -> int:
    return int(INT_FRAME.get(frame, frame))


def to_waypoints(items: list[MissionItem]) -> str:
    """QGC WPL 110 text: header, then INDEX CURRENT FRAME COMMAND P1-P4 LAT LON ALT
    AUTOCONTINUE tab-separated; row 0 is home. ValueError for an item no vehicle can take."""
    check_items(items, "mission")
    lines = [WPL_HEADER]
    for k, it in enumerate(items):
        positional = it.frame in POSITION_FRAMES or k == 0
        lat, lon = (_deg(it.x), _deg(it.y)) if positional else ("0", "0")
        lines.append("\t".join([
            str(k), "1" if k == 0 else "0", str(_file_frame(it.frame)), str(it.command),
            _num(it.param1), _num(it.param2), _num(it.param3), _num(it.param4),
            lat, lon, _num(it.z), str(it.autocontinue),
        ]))
    return "\n".join(lines) + "\n"


def to_qgc_plan(items: list[MissionItem], *, cruise_speed: float) -> dict:
    """QGroundControl .plan document; item 0 becomes plannedHomePosition. cruise_speed [m/s].
    ValueError for an item no vehicle can take."""
    check_items(items, "mission")
    home = items[0]
    out = []
    for k, it in enumerate(items[1:], start=1):
        frame = _file_frame(it.frame)
        positional = it.frame in POSITION_FRAMES
        params = [it.param1, it.param2, it.param3, it.param4,
                  it.x / 1e7 if positional else 0, it.y / 1e7 if positional else 0, it.z]
        item = {
            "type": "SimpleItem",
            "autoContinue": bool(it.autocontinue),
            "command": int(it.command),
            "doJumpId": k,
            "frame": frame,
            "params": [None if isinstance(p, float) and math.isnan(p) else float(p)
                       for p in params],
        }
        if positional:
            item["Altitude"] = float(it.z)
            item["AltitudeMode"] = (QGC_ALT_RELATIVE if frame == Frame.GLOBAL_RELATIVE_ALT
                                    else QGC_ALT_ABSOLUTE)
            item["AMSLAltAboveTerrain"] = None
        out.append(item)
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "salpgcs",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "cruiseSpeed": float(cruise_speed),
            "hoverSpeed": float(cruise_speed),
            "globalPlanAltitudeMode": QGC_ALT_ABSOLUTE,
            "plannedHomePosition": [home.x / 1e7, home.y / 1e7, float(home.z)],
            "items": out,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }


FLOAT32_MAX = 3.4028234e38
MAX_ALT = 1e6  # [m] largest |altitude| of an item
MAX_FRAME = 21  # MAV_FRAME values are 0..21 in the common dialect
QGC_PLAN_KEYS = ("fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints")
QGC_MISSION_KEYS = ("version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
                    "globalPlanAltitudeMode", "plannedHomePosition", "items")
QGC_ITEM_KEYS = ("type", "autoContinue", "command", "doJumpId", "frame", "params", "Altitude",
                 "AltitudeMode", "AMSLAltAboveTerrain")


def _check_fields(frame: int, command: int, params, lat: float, lon: float, alt: float,
                  global_position: bool) -> None:
    """ValueError with a one-line reason for a value no vehicle can take."""
    if not 0 <= command <= 65535:
        raise ValueError(f"command {command} is outside 0..65535")
    if not 0 <= frame <= MAX_FRAME:
        raise ValueError(f"frame {frame} is not a MAVLink frame (0..{MAX_FRAME})")
    for i, p in enumerate(params, start=1):
        if math.isinf(p) or abs(p) > FLOAT32_MAX:
            raise ValueError(f"param{i} {p!r} does not fit a float32")
    for what, v, lim in (("latitude", lat, 90), ("longitude", lon, 180)):
        if not math.isfinite(v) or (global_position and abs(v) > lim):
            raise ValueError(f"{what} {v!r} is outside +-{lim} deg")
        if not global_position and abs(v) * 1e7 > 2**31:
            raise ValueError(f"{what} field {v!r} does not fit MISSION_ITEM_INT")
    if not math.isfinite(alt) or abs(alt) > MAX_ALT:
        raise ValueError(f"altitude {alt!r} is outside +-{MAX_ALT:g} m")


def check_items(items: list[MissionItem], name: str) -> None:
    """Every item is one a vehicle can take (ValueError naming the item otherwise)."""
    for k, it in enumerate(items):
        try:
            _check_fields(it.frame, it.command, [it.param1, it.param2, it.param3, it.param4],
                          it.x / 1e7, it.y / 1e7, it.z, it.frame in POSITION_FRAMES or k == 0)
        except ValueError as e:
            raise ValueError(f"{name}: item {k}: {e}") from None


def _item(seq: int, frame: int, command: int, params, lat, lon, alt, autocontinue) -> MissionItem:
    try:
        p = [float("nan") if v is None else float(v) for v in params]
        lat, lon, alt = (float(v or 0) for v in (lat, lon, alt))
    except OverflowError:
        raise ValueError("a number too large for a mission item") from None
    _check_fields(int(frame), int(command), p, lat, lon, alt,
                  _int_frame(int(frame)) in POSITION_FRAMES or seq == 0)
    if autocontinue not in (0, 1, True, False):
        raise ValueError(f"autocontinue {autocontinue!r} is not 0 or 1")
    return MissionItem(seq=seq, command=int(command), frame=_int_frame(int(frame)),
                       param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                       x=round(lat * 1e7), y=round(lon * 1e7),
                       z=alt, autocontinue=int(bool(autocontinue)))


def read_waypoints(text: str, name: str = "file") -> list[MissionItem]:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise ValueError(f"{name}: not a QGC WPL file (first line must be '{WPL_HEADER}')")
    if lines[0].split()[-1] != "110":
        raise ValueError(f"{name}: unsupported WPL version {lines[0].split()[-1]!r} (need 110)")
    items = []
    for n, ln in enumerate(lines[1:], start=2):
        f = ln.split("\t") if "\t" in ln else ln.split()
        if len(f) != 12:
            raise ValueError(f"{name}: line {n}: expected 12 fields, got {len(f)}")
        try:
            idx, current, frame, cmd = int(f[0]), int(f[1]), int(f[2]), int(f[3])
            vals = [float(v) for v in f[4:11]]
            auto = int(f[11])
        except ValueError:
            raise ValueError(f"{name}: line {n}: not a number in {ln.strip()[:80]!r}") from None
        if idx != len(items):
            raise ValueError(f"{name}: line {n}: index {idx}, expected {len(items)}")
        if current not in (0, 1):
            raise ValueError(f"{name}: line {n}: current {current} is not 0 or 1")
        try:
            items.append(_item(idx, frame, cmd, vals[:4], vals[4], vals[5], vals[6], auto))
        except ValueError as e:
            raise ValueError(f"{name}: line {n}: {e}") from None
    if not items:
        raise ValueError(f"{name}: no mission items")
    return items


def read_qgc_plan(doc: dict, name: str = "file") -> list[MissionItem]:
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise ValueError(f"{name}: not a QGroundControl plan (fileType must be \"Plan\")")
    _keys(doc, QGC_PLAN_KEYS, "", name)
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise ValueError(f"{name}: no mission in the plan")  # noqa: TRY004 - bad file content
    _keys(mission, QGC_MISSION_KEYS, "mission.", name)
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3 and all(_is_num(h) for h in home)):
        raise ValueError(f"{name}: mission.plannedHomePosition must be [lat, lon, alt]")
    try:
        items = [_item(0, Frame.GLOBAL, 16, [0, 0, 0, 0], *home, True)]
    except ValueError as e:
        raise ValueError(f"{name}: mission.plannedHomePosition: {e}") from None
    raw_items = mission.get("items", [])
    if not isinstance(raw_items, list):
        raise ValueError(f"{name}: mission.items must be a list")
    for k, it in enumerate(raw_items, start=1):
        if isinstance(it, dict) and it.get("type") == "SimpleItem":
            _keys(it, QGC_ITEM_KEYS, f"mission item {k}: ", name)
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            kind = it.get("complexItemType", it.get("type")) if isinstance(it, dict) else it
            raise ValueError(f"{name}: mission item {k} is a {kind!r}; only SimpleItem is"
                             " supported (convert complex items to waypoints in QGC)")
        params = it.get("params")
        if not (isinstance(params, list) and len(params) == 7
                and all(p is None or _is_num(p) for p in params)):
            raise ValueError(f"{name}: mission item {k}: params must be a list of 7 numbers")
        if not all(_is_num(it.get(key), integer=True) for key in ("frame", "command")):
            raise ValueError(f"{name}: mission item {k}: frame and command must be integers")
        try:
            items.append(_item(len(items), it["frame"], it["command"], params[:4], params[4],
                               params[5], params[6], it.get("autoContinue", True)))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{name}: mission item {k}: bad field ({e})") from None
    return items


def _is_num(v, integer: bool = False) -> bool:
    return (not isinstance(v, bool) and isinstance(v, int)) or (
        not integer and isinstance(v, float))


def _keys(doc: dict, known, prefix: str, name: str) -> None:
    try:
        check_keys(doc, known)
    except SchemaError as e:
        raise ValueError(f"{name}: {prefix}{e}") from None


def read_mission_file(path: str | Path) -> list[MissionItem]:
    """A .plan or .waypoints file -> mission items (seq 0 = home). Raises ValueError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})") from None
    if p.suffix == ".plan" or text.lstrip().startswith("{"):
        try:
            doc = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as e:
            raise ValueError(f"{path}: not JSON ({e})") from None
        except ValueError as e:  # an integer of more than 4300 digits
            raise ValueError(f"{path}: not usable JSON ({e})") from None
        return read_qgc_plan(doc, str(path))
    return read_waypoints(text, str(path))
