"""Mission items and transfer results: the value types of the mission protocol
(MISSION_ITEM_INT fields, MAV_MISSION_RESULT with what each means for the operator, the one
exception type), and the item-by-item comparison used to verify an upload."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from missions.mavlink import MissionItem, f32, same_f32
from missions.mavlink import MissionResult as SpecResult

__all__ = ["Difference", "MissionError", "MissionItem", "MissionResult", "compare_items",
           "result_of"]

# MAV_MISSION_RESULT (0-15) plus the outcomes only the ground station sees (100+): TIMEOUT,
# the vehicle stopped answering; MISMATCH, the downloaded mission differs from the uploaded
# one; UNKNOWN, a result code this ground station does not know; CANCELLED, stopped by us.
MissionResult = IntEnum(
    "MissionResult",
    [(r.name, r.value) for r in SpecResult]
    + [("TIMEOUT", 100), ("MISMATCH", 101), ("UNKNOWN", 102), ("CANCELLED", 103)],
    module=__name__,
)

# what each result means for the operator: (meaning, what to do)
_ADVICE = {
    MissionResult.ERROR: ("the vehicle reported a generic error",
                          "check the vehicle's STATUSTEXT messages and retry"),
    MissionResult.UNSUPPORTED_FRAME: ("the vehicle does not support this item's coordinate frame",
                                      "use MAV_FRAME_GLOBAL_INT or GLOBAL_RELATIVE_ALT_INT"),
    MissionResult.UNSUPPORTED: ("the vehicle does not support this item's command",
                                "remove the item or use a command the firmware knows"),
    MissionResult.NO_SPACE: ("the mission has more items than the vehicle can store",
                             "simplify the mission (larger tolerance) or split it"),
    MissionResult.INVALID: ("the vehicle found an item invalid", "check the item's fields"),
    MissionResult.INVALID_PARAM1: ("param1 is out of range", "check the item's param1"),
    MissionResult.INVALID_PARAM2: ("param2 is out of range", "check the item's param2"),
    MissionResult.INVALID_PARAM3: ("param3 is out of range", "check the item's param3"),
    MissionResult.INVALID_PARAM4: ("param4 is out of range", "check the item's param4"),
    MissionResult.INVALID_PARAM5_X: ("the latitude (x) is out of range", "check the latitude"),
    MissionResult.INVALID_PARAM6_Y: ("the longitude (y) is out of range", "check the longitude"),
    MissionResult.INVALID_PARAM7: ("the altitude (z) is out of range", "check the altitude"),
    MissionResult.INVALID_SEQUENCE: ("an item arrived out of sequence",
                                     "retry; if it persists the link reorders heavily"),
    MissionResult.DENIED: (("the vehicle refused the transfer (busy, armed in a mission, or"
                           " another ground station is transferring)"),
                           "wait for the other transfer to finish or disarm, then retry"),
    MissionResult.OPERATION_CANCELLED: ("the vehicle cancelled the transfer (it waited too"
                                        " long for an item, or was told to stop)",
                                        "retry; if it persists the link loses too much"),
    MissionResult.TIMEOUT: ("the vehicle stopped answering",
                            "check the link (address, port, --signing-key); on a slow or lossy"
                            " link raise --transfer-timeout"),
    MissionResult.MISMATCH: ("the mission read back differs from the one uploaded",
                             "retry the upload; if it persists the vehicle alters items"),
    MissionResult.UNKNOWN: ("the vehicle answered with an unknown result code",
                            "check the vehicle's firmware"),
    MissionResult.CANCELLED: ("the transfer was stopped (Ctrl-C or a signal)",
                              "the vehicle keeps its previous mission until a transfer completes"),
}


class MissionError(Exception):
    """A mission transfer that failed: `result` says why, `operation` what was being done
    ("upload", "download", "clear", "verify"), `vehicle` to whom, `item` at which seq."""

    def __init__(
        self,
        result: MissionResult,
        operation: str,
        vehicle: str,
        *,
        item: int | None = None,
        detail: str = "",
        ack_missing: bool = False,
    ):
        self.result, self.operation, self.vehicle = result, operation, vehicle
        self.item, self.detail, self.ack_missing = item, detail, ack_missing
        super().__init__(self.describe())

    def describe(self) -> str:
        meaning, todo = _ADVICE.get(self.result, ("failed", "retry"))
        where = f" at item {self.item}" if self.item is not None else ""
        detail = f" ({self.detail})" if self.detail else ""
        return (f"{self.vehicle}: mission {self.operation} failed{where}: {meaning}"
                f" [{self.result.name}]{detail}; {todo}")


@dataclass(frozen=True, kw_only=True)
class Difference:
    seq: int | None  # the item, None for the item count
    text: str

    def __str__(self) -> str:
        return self.text


def compare_items(sent: list[MissionItem], got: list[MissionItem], *,
                  home_item: bool = True) -> list[Difference]:
    """Differences between an uploaded and a downloaded mission; [] if they are equal.

    Tolerated: lat/lon off by one unit of 1e-7 deg (a vehicle storing floats rounds twice)
    and float32 rounding of params and altitude (MAVLink carries them as float32). With
    `home_item` (ArduPilot), item 0 is home: the vehicle replaces its position with its own
    home, so there only the command is compared. `current` is the vehicle's to change and is
    not compared. Items a vehicle returned as float MISSION_ITEM are compared at float32
    precision (~0.4 m): all that message can carry."""
    out = []
    if len(sent) != len(got):
        out.append(Difference(seq=None,
                              text=f"item count: uploaded {len(sent)}, vehicle has {len(got)}"))
    for a, b in zip(sent, got):
        if a.seq != b.seq:
            out.append(Difference(seq=a.seq, text=f"item {a.seq}: vehicle returned seq {b.seq}"))
            continue
        is_home = home_item and a.seq == 0
        names = ("command",) if is_home else (
            "command", "frame", "autocontinue", "mission_type")
        for name in names:
            if getattr(a, name) != getattr(b, name):
                out.append(Difference(seq=a.seq, text=f"item {a.seq}: {name} uploaded"
                                      f" {getattr(a, name)}, vehicle has {getattr(b, name)}"))
        if is_home:
            continue
        for name in ("param1", "param2", "param3", "param4", "z"):
            if not same_f32(getattr(a, name), getattr(b, name)):
                out.append(Difference(seq=a.seq, text=f"item {a.seq}: {name} uploaded"
                                      f" {getattr(a, name)!r}, vehicle has {getattr(b, name)!r}"))
        for name in ("x", "y"):
            want = getattr(a, name)
            if b.float_position:  # what float32 degrees can carry of what we sent
                want = round(f32(want / 1e7) * 1e7)
            if abs(want - getattr(b, name)) > 1:
                out.append(Difference(seq=a.seq, text=f"item {a.seq}: {name} uploaded"
                                      f" {getattr(a, name)}, vehicle has {getattr(b, name)}"
                                      " (1e-7 deg units)"))
    return out


def result_of(code: int) -> MissionResult:
    try:
        return MissionResult(code)
    except ValueError:
        return MissionResult.UNKNOWN
