"""pytest fixtures for tests/sim (helpers live in sim_harness.py, a unique module name)."""

from __future__ import annotations

import pytest
from ports import HeldPorts
from sim_harness import sim_factory

__all__ = ["mavsdk_ground", "sim_factory"]


@pytest.fixture
def mavsdk_ground():
    """MAVSDK's ground side listening on a free UDP port: (Mavsdk, port)."""
    mavsdk = pytest.importorskip("mavsdk")
    held = HeldPorts(1)
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    port = held.release()[0]  # MAVSDK binds it in the next statement
    assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
    try:
        yield m, port
    finally:
        m.destroy()


