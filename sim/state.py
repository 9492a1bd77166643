"""A simulated vehicle's state as plain values, and what is derived from them alone
(geodetic position, home altitude, whether there is a mission to fly).

sim.vehicle's `Vehicle` is a `VehicleState` with behaviour; sim.telemetry reads a
`VehicleState` and sim.inbox drives the actions it declares (`inbox.Commandable`), so
neither imports sim.vehicle: imports run one way, vehicle -> inbox -> telemetry -> state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from missions import World, to_geodetic

from .fence import FenceState
from .physics import heading_deg
from .protocol import CopterMode, LandedState, MissionState

if TYPE_CHECKING:
    from .mission import MissionProtocol
    from .params import Parameters
    from .personality import PX4, ArduPilot


class VehicleState:
    """Vehicle `id` (1-based = system id) of `world` (3D): where it is, how it moves, its
    mode and mission progress. Positions in map units, times in sim seconds."""

    protocol: MissionProtocol  # the stored missions (set by the vehicle)
    params: Parameters  # (set by the vehicle)

    def __init__(self, *, vid: int, world: World, send: Callable[..., None],
                 personality: ArduPilot | PX4):
        self.id = vid
        self.world = world
        self.send = send  # send(name, **fields): one MAVLink message (sim.link encodes)
        self.scale = world.geo.scale  # [m per map unit]
        start = np.array(world.vehicles[vid - 1].start, float)
        self.pos = start.copy()
        self.prev = start.copy()
        self.velocity = (0.0, 0.0, 0.0)  # [map units/s] over the last step (python floats)
        self.origin = start.copy()  # LOCAL_POSITION_NED origin (EKF origin at boot)
        self.home = start.copy()
        self.mode = CopterMode.STABILIZE
        self.armed = False
        self.crashed = False
        self.landed_state = LandedState.ON_GROUND
        self._heading = 0.0  # [deg]
        self._heading_of: tuple[float, float] | None = None  # a velocity not turned into it
        self.time = 0.0  # [s sim] at the start of the current step
        self.dt = 0.02  # [s sim] physics step (set by the server)
        self.armed_time = 0.0  # [s sim] spent armed (the battery model)
        self.current = 0  # mission item being executed (MISSION_CURRENT.seq)
        self.mission_state = MissionState.NO_MISSION
        self.personality = personality
        self.first = personality.first_item  # seq of the first flown item (0 or 1)
        self.fence = FenceState()  # the fence list's zones and the breaches (sim.fence)
        self._geodetic: dict[bytes, tuple[float, float, float]] = {}  # of pos and home

    @property
    def vel(self) -> np.ndarray:
        """[map units/s] velocity over the last step."""
        return np.array(self.velocity)

    @property
    def heading(self) -> float:
        """[deg] compass heading of the last step that moved across (kept at rest): worked
        out when asked (telemetry at its rate), not every step."""
        if self._heading_of is not None:
            self._heading = heading_deg(self._heading_of)  # across: not None
            self._heading_of = None
        return self._heading

    def geodetic(self, xyz=None) -> tuple[float, float, float]:
        if xyz is not None:
            return to_geodetic(self.world.geo, xyz)
        return self._cached(self.pos)

    def _cached(self, p: np.ndarray) -> tuple[float, float, float]:
        """to_geodetic of the own position or home: telemetry asks for it several times a
        step (positions, GPS, HUD, relative altitudes); the last few points are kept."""
        key = p.tobytes()
        g = self._geodetic.get(key)
        if g is None:
            if len(self._geodetic) > 4:
                self._geodetic.clear()
            g = self._geodetic[key] = to_geodetic(self.world.geo, p)
        return g

    @property
    def home_alt(self) -> float:
        return self._cached(self.home)[2]  # [m AMSL]

    @property
    def has_mission(self) -> bool:
        """Is there an item to fly (beyond ArduPilot's home item)?"""
        return len(self.protocol.mission) > self.first
