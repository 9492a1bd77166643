"""Loopback ports for tests and benchmarks, never free-then-hope: a port is either bound by the
program that uses it (port 0, reported back: tests/peers/sim_process.py, gcs `udpin:...:0`)
or held here, bound, until the moment its user binds it."""

from __future__ import annotations

import socket


class HeldPorts:
    """n distinct loopback UDP ports (`ports`), bound here so that no other program is handed
    them, until `release()`: call it right before their user binds them (the same process,
    a few statements later). Also a context manager that releases on exit."""

    def __init__(self, n: int, kind: int = socket.SOCK_DGRAM):
        self._socks: list[socket.socket] = []
        try:
            for _ in range(n):
                s = socket.socket(socket.AF_INET, kind)
                self._socks.append(s)
                s.bind(("127.0.0.1", 0))
        except OSError:
            self.release()
            raise
        self.ports = [s.getsockname()[1] for s in self._socks]

    def release(self) -> list[int]:
        """Close the sockets (idempotent); the ports, for their user to bind now."""
        for s in self._socks:
            s.close()
        self._socks = []
        return self.ports

    def __enter__(self) -> HeldPorts:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
