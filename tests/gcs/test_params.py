"""gcs.params.set_param against a scripted vehicle over an in-memory link (real pymavlink on
the vehicle's side): the PARAM_VALUE echo, a refusal, no answer at all, and PARAM_ERROR, the
answer of a vehicle without the parameter (MAVSDK's vehicle side), taken at once."""

from __future__ import annotations

import contextlib
import select
import threading

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import MEMORY, VehicleLink, memory_pair
from gcs.params import PARAM_TYPE_INT8, ParamError, set_param


class _Out:
    def __init__(self, sock):
        self.sock = sock

    def write(self, buf: bytes) -> None:
        self.sock.send(buf)


@contextlib.contextmanager
def _vehicle(answer):
    """(link, sets): a vehicle (system 1) whose reply to each PARAM_SET is
    `answer(mav, msg)`; `sets` lists the PARAM_SETs it received."""
    ours, theirs = memory_pair()
    mav = mavlink.MAVLink(_Out(theirs), srcSystem=1, srcComponent=1)
    stop, sets = threading.Event(), []

    def run():
        while True:  # until stopped with nothing left to read
            if not select.select([theirs], [], [], 0.02)[0]:
                if stop.is_set():
                    return
                continue
            for m in mav.parse_buffer(theirs.recv(65535)) or []:
                if m.get_type() == "PARAM_SET":
                    sets.append(m)
                    answer(mav, m)

    peer = threading.Thread(target=run, daemon=True)
    peer.start()
    link = VehicleLink(MEMORY, sysid=1, sock=ours)
    try:
        yield link, sets
    finally:
        stop.set()
        peer.join()
        link.close()
        theirs.close()


def _echo(mav, m, value=None):
    mav.param_value_send(m.param_id.encode(), m.param_value if value is None else value,
                         m.param_type, 3, 0)


def test_the_echo_sets_the_parameter():
    with _vehicle(_echo) as (link, sets):
        set_param(link, "FENCE_ACTION", 4, param_type=PARAM_TYPE_INT8)
    assert len(sets) == 1 and sets[0].param_value == 4


def test_an_echo_of_another_value_is_a_refusal():
    with _vehicle(lambda mav, m: _echo(mav, m, 1.0)) as (link, _), \
            pytest.raises(ParamError, match=r"vehicle 1: refused FENCE_ACTION = 4 \(keeps 1\)"):
        set_param(link, "FENCE_ACTION", 4)


def test_a_vehicle_without_the_parameter_that_says_so_is_not_asked_again():
    def no_such(mav, m):
        mav.param_error_send(255, 190, m.param_id.encode(), -1,
                             mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)

    with _vehicle(no_such) as (link, sets), pytest.raises(ParamError) as e:
        set_param(link, "FENCE_ACTION", 4, timeout=5.0)  # no wait for a re-send
    assert str(e.value) == ("vehicle 1: has no parameter FENCE_ACTION"
                            " (PARAM_ERROR DOES_NOT_EXIST)")
    assert len(sets) == 1


def test_a_param_error_names_the_refusal():
    def out_of_range(mav, m):
        mav.param_error_send(255, 190, m.param_id.encode(), -1,
                             mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)

    with _vehicle(out_of_range) as (link, _), pytest.raises(
            ParamError, match=r"refused FENCE_ALT_MAX = 9999 \(PARAM_ERROR VALUE_OUT_OF_RANGE\)"):
        set_param(link, "FENCE_ALT_MAX", 9999, timeout=5.0)


def test_a_param_error_for_another_ground_station_or_parameter_is_passed_over():
    def others_then_echo(mav, m):
        mav.param_error_send(7, 190, m.param_id.encode(), -1,
                             mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)  # to system 7
        mav.param_error_send(255, 190, b"FENCE_TYPE", -1,
                             mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST)  # another parameter
        _echo(mav, m)

    with _vehicle(others_then_echo) as (link, sets):
        set_param(link, "FENCE_ENABLE", 1, timeout=5.0)
    assert len(sets) == 1


def test_a_silent_vehicle_is_asked_tries_times():
    with _vehicle(lambda mav, m: None) as (link, sets), pytest.raises(
            ParamError, match="no PARAM_VALUE for FENCE_ENABLE after 3 PARAM_SET"):
        set_param(link, "FENCE_ENABLE", 1, timeout=0.05, tries=3)
    assert len(sets) == 3
