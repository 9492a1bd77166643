"""A seeded lossy UDP proxy between a ground station and its vehicles (loss, duplication,
reordering, latency per direction, decided by sim.faults' seeded channels), on loopback.

Per vehicle it binds two ephemeral sockets: `vehicle_port`, where the vehicle sends (it
learns the vehicle's address from its first datagram), and one that talks to the ground
station's fixed address. Runs in a thread until `close()`.
"""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from sim.faults import FaultConfig, FaultyChannel


@dataclass(kw_only=True)
class _Pair:
    vehicle_sock: socket.socket
    gcs_sock: socket.socket
    gcs_addr: tuple[str, int]
    up: FaultyChannel  # vehicle -> ground station
    down: FaultyChannel  # ground station -> vehicle
    vehicle_addr: tuple[str, int] | None = None


class LossyProxy:
    def __init__(self, gcs_ports: list[int], faults: FaultConfig, *, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.pairs: list[_Pair] = []
        for port in gcs_ports:
            socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
            for s in socks:
                s.bind(("127.0.0.1", 0))
                s.setblocking(False)
            up, down = (FaultyChannel(faults, np.random.default_rng(rng.integers(2**32)))
                        for _ in range(2))
            self.pairs.append(_Pair(vehicle_sock=socks[0], gcs_sock=socks[1],
                                    gcs_addr=("127.0.0.1", port), up=up, down=down))
        self._heap: list[tuple[float, int, socket.socket, tuple, bytes]] = []
        self._tie = itertools.count()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def vehicle_ports(self) -> list[int]:
        return [p.vehicle_sock.getsockname()[1] for p in self.pairs]

    def _forward(self, channel: FaultyChannel, sock, addr, data: bytes, now: float) -> None:
        for d in channel.push(data, now):
            self._send(sock, addr, d)
        for d in channel.pop_ready(now):
            self._send(sock, addr, d)
        if channel.next_due is not None:  # delayed copies: released by the loop
            while channel.next_due is not None:
                due = channel.next_due
                for d in channel.pop_ready(due):
                    heapq.heappush(self._heap, (due, next(self._tie), sock, addr, d))

    @staticmethod
    def _send(sock, addr, data: bytes) -> None:
        try:
            sock.sendto(data, addr)
        except OSError:
            pass

    def _run(self) -> None:
        socks = {}
        for p in self.pairs:
            socks[p.vehicle_sock] = (p, True)
            socks[p.gcs_sock] = (p, False)
        while not self._stop.is_set():
            now = time.monotonic()
            while self._heap and self._heap[0][0] <= now:
                _, _, sock, addr, d = heapq.heappop(self._heap)
                self._send(sock, addr, d)
            wait = 0.05 if not self._heap else max(0.0, min(0.05, self._heap[0][0] - now))
            ready, _, _ = select.select(list(socks), [], [], wait)
            now = time.monotonic()
            for s in ready:
                p, from_vehicle = socks[s]
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if from_vehicle:
                    p.vehicle_addr = addr
                    self._forward(p.up, p.gcs_sock, p.gcs_addr, data, now)
                elif p.vehicle_addr is not None:
                    self._forward(p.down, p.vehicle_sock, p.vehicle_addr, data, now)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        for p in self.pairs:
            p.vehicle_sock.close()
            p.gcs_sock.close()

    def __enter__(self) -> LossyProxy:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
