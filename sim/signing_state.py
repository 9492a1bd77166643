"""Signing timestamps that survive a restart (mavlink.io "Message Signing"): the local
timestamp starts at the larger of the system clock and the stored one, and is stored at least
once a minute and at exit, so the clock going back cannot make old frames new again.

Stricter than the spec, we also store each stream's last timestamp (per vehicle, per
(link id, system, component)) for the streams heard within the last minute: a frame captured
before a restart is refused right after it too, not only once it is more than a minute old
(the spec's rule for new streams, which sim.link applies as well).

The file is JSON: {"timestamp": T, "vehicles": {"1": {"0,255,190": T1, ...}, ...}}, T in
signing units (10 us since 2015-01-01). Default: next to the key file, KEY.state.json.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)

STORE_INTERVAL = 30.0  # [s wall] the state is written at least this often (spec: 1 minute)
STREAM_KEEP = 6_000_000  # [10 us] streams older than 1 minute are covered by the new-stream rule

Stream = tuple[int, int, int]  # (link id, system id, component id), as pymavlink keys them


class SigningState:
    """The stored local timestamp and recent stream timestamps, read at start, written by
    `store()`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.timestamp = 0
        self.streams: dict[int, dict[Stream, int]] = {}
        if self.path.exists():
            try:
                data = json.loads(self.path.read_text())
                self.timestamp = int(data.get("timestamp", 0))
                for vid, streams in data.get("vehicles", {}).items():
                    self.streams[int(vid)] = {
                        tuple(int(x) for x in k.split(",")): int(t) for k, t in streams.items()}
            except (OSError, ValueError, TypeError, AttributeError) as e:
                raise ValueError(f"{self.path}: unreadable signing state ({e})") from None
        self.store_now({})  # fails early (one-line error) if the file cannot be written

    def store_now(self, links: dict[int, tuple[int, dict[Stream, int]]]) -> None:
        """Write {vehicle id: (local timestamp, stream timestamps)} (atomically)."""
        for vid, (ts, streams) in links.items():
            self.timestamp = max(self.timestamp, ts)
            keep = {k: t for k, t in streams.items() if t + STREAM_KEEP >= ts}
            self.streams[vid] = keep
        data = {"timestamp": self.timestamp,
                "vehicles": {str(v): {",".join(map(str, k)): t for k, t in s.items()}
                             for v, s in self.streams.items()}}
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            tmp.write_text(json.dumps(data))
            os.replace(tmp, self.path)
        except OSError as e:
            raise ValueError(f"{self.path}: cannot write signing state ({e.strerror or e})") \
                from None
