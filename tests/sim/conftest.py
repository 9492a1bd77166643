"""pytest fixtures for tests/sim (helpers live in sim_harness.py, a unique module name)."""

from __future__ import annotations

import socket

import pytest
from sim_harness import sim_factory

__all__ = ["mavsdk_ground", "sim_factory"]


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.fixture
def mavsdk_ground():
    """MAVSDK's ground side listening on a free UDP port: (Mavsdk, port)."""
    mavsdk = pytest.importorskip("mavsdk")
    port = free_udp_port()
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
    try:
        yield m, port
    finally:
        m.destroy()


