"""What the vehicles say during a flight, as data: `VehicleFlight` per vehicle (track,
mode, armed, mission progress, events, fence breaches) and `Flight`, filled by `observe` from
HEARTBEAT, GLOBAL_POSITION_INT, MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT and
FENCE_STATUS. Nothing here sends or prints (commanding: gcs.fly; terminal output:
gcs.flight_progress).

Fence breaches: a STATUSTEXT "... fence breached ..." is one (its kind from the words:
"exclusion", "Max Alt", else "inclusion"); FENCE_STATUS.breach_count counts them on the
vehicle, so breaches it counts that no text announced (a lost STATUSTEXT, a vehicle that
sends none) are added from breach_type (MAXALT: "altitude"; BOUNDARY cannot say inclusion
from exclusion: "inclusion").

Times are the vehicles' own clocks (GLOBAL_POSITION_INT.time_boot_ms): for our simulator that
is simulation time, shared by all vehicles of one `sim serve`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from gcs.link import VehicleLink, is_armed
from missions import World, from_geodetic
from missions.mavlink import MissionState, Severity

BREACH_TEXT = re.compile(r"fence breach", re.IGNORECASE)
FENCE_BREACH_MINALT, FENCE_BREACH_MAXALT = 1, 2  # FENCE_STATUS.breach_type


@dataclass(frozen=True, kw_only=True)
class Breach:
    """A fence breach: when (vehicle clock [s]), which kind ("inclusion" | "exclusion" |
    "altitude"), and what the vehicle said."""

    t: float
    kind: str
    text: str


def breach_kind(text: str) -> str:
    low = text.lower()
    return "exclusion" if "exclusion" in low else "altitude" if "alt" in low else "inclusion"


@dataclass(kw_only=True, eq=False)
class VehicleFlight:
    """What one vehicle did, as its telemetry said."""

    id: int
    name: str
    last_seq: int
    t: list[float] = field(default_factory=list)  # [s] vehicle clock
    xyz: list[np.ndarray] = field(default_factory=list)  # [map units]
    mode: str = "?"
    armed: bool = False
    current: int = 0
    reached: list[int] = field(default_factory=list)
    goal_time: float | None = None  # [s] vehicle clock when the last item was reached
    complete: bool = False
    crashed: bool = False
    lost: bool = False  # silent or off its mission on its own (gcs.replanning says when)
    events: list[tuple[float, str]] = field(default_factory=list)  # (t [s], text)
    breaches: list[Breach] = field(default_factory=list)
    fence_base: int | None = None  # FENCE_STATUS.breach_count before the first breach seen
    untold: int = 0  # trailing breaches known from FENCE_STATUS only, awaiting their text

    @property
    def track(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.t, float)
        x = np.asarray(self.xyz, float).reshape(-1, 3)
        # strictly increasing times (duplicated or reordered telemetry dropped)
        keep = np.r_[True, np.diff(t) > 0] if len(t) else np.zeros(0, bool)
        return t[keep], x[keep]

    @property
    def now(self) -> float:
        return self.t[-1] if self.t else 0.0

    @property
    def done(self) -> bool:
        return self.complete or self.crashed or self.lost


@dataclass(kw_only=True, eq=False)
class Flight:
    vehicles: list[VehicleFlight]
    t0: float  # [s] vehicle clock of the synchronised start (the latest before the burst)
    aborted: bool = False
    timed_out: bool = False
    wall_time: float = 0.0  # [s]

    @property
    def events(self) -> list[tuple[float, int, str]]:
        out = [(t, v.id, text) for v in self.vehicles for t, text in v.events]
        return sorted(out, key=lambda e: e[0])

    @property
    def now(self) -> float:
        """The latest vehicle clock heard."""
        return max((v.now for v in self.vehicles), default=self.t0)


def observe(v: VehicleFlight, m, world: World, link: VehicleLink) -> None:
    """Update `v` with one message from its vehicle (`world`: the embedded 3D world)."""
    t = m.get_type()
    if t == "GLOBAL_POSITION_INT":
        v.t.append(m.time_boot_ms / 1000.0)
        v.xyz.append(from_geodetic(world.geo, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0))
    elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
        mode, armed = link.dialect.mode_name(m.custom_mode), is_armed(m)
        if v.t and (mode != v.mode or armed != v.armed):
            v.events.append((v.now, f"{'armed' if armed else 'disarmed'}, mode {mode}"))
        if v.armed and not armed and v.goal_time is None and v.t:
            v.crashed = True
        v.mode, v.armed = mode, armed
    elif t == "MISSION_CURRENT":
        v.current = m.seq
        if getattr(m, "mission_state", 0) == MissionState.COMPLETE and v.current == v.last_seq:
            if not v.complete:  # (its MISSION_ITEM_REACHED may have been lost)
                v.events.append((v.now, "mission complete"))
            v.complete = True
    elif t == "MISSION_ITEM_REACHED":
        if m.seq not in v.reached:
            v.reached.append(m.seq)
            v.events.append((v.now, f"item {m.seq} reached"))
        if m.seq == v.last_seq and v.goal_time is None:
            v.goal_time = v.now
            v.complete = True
            v.events.append((v.now, "goal reached"))
    elif t == "STATUSTEXT":
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        text = text.rstrip("\x00")
        v.events.append((v.now, f"STATUSTEXT: {text}"))
        if BREACH_TEXT.search(text):
            told = Breach(t=v.now, kind=breach_kind(text), text=text)
            if v.untold:  # FENCE_STATUS came first: this is the text of that breach
                v.breaches[-v.untold] = told
                v.untold -= 1
            else:
                v.breaches.append(told)
        low = text.lower()
        if m.severity <= Severity.CRITICAL and ("crash" in low or "collision" in low):
            v.crashed = True
    elif t == "FENCE_STATUS":
        if v.fence_base is None:
            v.fence_base = m.breach_count - max(len(v.breaches), int(bool(m.breach_status)))
        for _ in range(m.breach_count - v.fence_base - len(v.breaches)):
            kind = "altitude" if m.breach_type in (FENCE_BREACH_MINALT, FENCE_BREACH_MAXALT) \
                else "inclusion"
            v.breaches.append(Breach(t=v.now, kind=kind, text=(
                f"FENCE_STATUS: breach {m.breach_count} (type {m.breach_type}), no text")))
            v.untold += 1
