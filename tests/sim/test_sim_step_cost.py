"""The simulator's cheaper step (issue 12) gives the same answers as the full work."""

from __future__ import annotations

import numpy as np

from sim.collision import VehicleContacts, vehicle_contacts


def test_vehicle_contacts_with_the_gap_check_finds_exactly_what_the_full_check_finds():
    rng = np.random.default_rng(12)
    radius, n = 0.1, 6
    contacts = VehicleContacts(radius)
    pos = rng.uniform(0, 3, (n, 3))
    found = skipped = 0
    for step in range(3000):
        p0 = pos.copy()
        if step % 500 == 250:  # a jump (a crash moved one back): never trusted
            p0[step % n] = rng.uniform(0, 3, 3)
        moves = rng.normal(0, 0.02, (n, 3)) * (rng.random(n) < 0.8)[:, None]
        p1 = np.clip(p0 + moves, 0, 3)
        moving = np.any(p0 != p1, axis=1)
        before = contacts._spent
        got = contacts(p0, p1, moving)
        skipped += contacts._spent > before and contacts._spent < contacts._gap
        assert got == vehicle_contacts(p0, p1, moving, radius), step
        found += len(got)
        pos = p1
    assert found > 10  # vehicles did meet
    assert skipped > 1000  # and most steps were not checked in full
