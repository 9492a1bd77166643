"""The shared MAVLink core against pymavlink's own definitions, and its value conversions."""

from __future__ import annotations

import hashlib
import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from missions import mavlink as core  # noqa: E402


@pytest.mark.parametrize("enum, prefix", [
    (core.Autopilot, "MAV_AUTOPILOT_"), (core.MavType, "MAV_TYPE_"),
    (core.Result, "MAV_RESULT_"), (core.ModeFlag, "MAV_MODE_FLAG_"),
    (core.Severity, "MAV_SEVERITY_"), (core.MissionResult, "MAV_MISSION_"),
    (core.MissionType, "MAV_MISSION_TYPE_"), (core.MissionState, "MISSION_STATE_"),
    (core.Frame, "MAV_FRAME_"), (core.Cmd, "MAV_CMD_"),
])
def test_every_number_matches_pymavlink(enum, prefix):
    for member in enum:
        name = prefix + member.name
        if enum is core.Cmd and not hasattr(mavlink, name):
            name = "MAV_CMD_" + member.name
        assert getattr(mavlink, name) == member.value, name


def test_copter_modes_match_pymavlink():
    modes = mavlink.enums["COPTER_MODE"]
    for m in core.CopterMode:
        assert modes[m.value].name == f"COPTER_MODE_{m.name}"


def test_px4_mode_encoding():
    auto_mission = core.px4_custom_mode(core.Px4MainMode.AUTO, core.Px4AutoMode.MISSION)
    assert auto_mission == 0x04040000  # main 4 in byte 2, sub 4 in byte 3
    assert core.px4_mode_name(auto_mission) == "AUTO.MISSION"
    assert core.px4_mode_name(core.px4_custom_mode(core.Px4MainMode.POSCTL)) == "POSCTL"
    assert core.px4_mode_of(auto_mission) == (4, 4)
    # ArduCopter's AUTO (3) read as a PX4 main mode is POSCTL: why dialects matter
    assert core.Px4MainMode(core.CopterMode.AUTO) == core.Px4MainMode.POSCTL


def test_float32_and_degree_rounding():
    assert core.f32(0.1) != 0.1 and abs(core.f32(0.1) - 0.1) < 1e-8
    assert core.f32(1e39) == math.inf and core.f32(-1e39) == -math.inf
    assert core.same_f32(float("nan"), float("nan"))
    assert core.deg_e7(-35.3632621) == -353632621


class _Msg:
    def __init__(self, kind, **fields):
        self.kind = kind
        self.__dict__.update(fields)

    def get_type(self):
        return self.kind


def _item_msg(kind, **kw):
    base = dict(seq=3, frame=core.Frame.GLOBAL_RELATIVE_ALT, command=16, current=0,
                autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0, x=0, y=0, z=5.0)
    base.update(kw)
    return _Msg(kind, **base)


def test_item_from_int_and_float_messages():
    it = core.MissionItem.from_message(_item_msg("MISSION_ITEM_INT", x=-353632621, y=1491652370))
    assert (it.x, it.y, it.float_position) == (-353632621, 1491652370, False)
    fl = core.MissionItem.from_message(_item_msg("MISSION_ITEM", x=-35.3632621, y=149.165237))
    assert fl.float_position and fl.x == -353632621 and fl == it.__class__(**{
        **{k: getattr(fl, k) for k in fl.fields()}})
    local = core.MissionItem.from_message(_item_msg("MISSION_ITEM", frame=core.Frame.LOCAL_NED,
                                                    x=1.5, y=-2.0))
    assert (local.x, local.y) == (15000, -20000)  # metres x 1e4 outside global frames
    for bad in (math.nan, math.inf, 1e30):
        with pytest.raises(core.BadItem) as e:
            core.MissionItem.from_message(_item_msg("MISSION_ITEM", x=bad))
        assert e.value.result == core.MissionResult.INVALID_PARAM5_X
    # fields() are exactly MISSION_ITEM_INT's, less the target ids
    names = set(mavlink.MAVLink_mission_item_int_message.fieldnames)
    assert set(it.fields()) == names - {"target_system", "target_component"}


@pytest.mark.parametrize("content, key", [
    (bytes(range(32)), bytes(range(32))),
    (("ab" * 32).encode(), bytes.fromhex("ab" * 32)),
    (b"  my secret\n", hashlib.sha256(b"my secret").digest()),
    # a Latin-1 passphrase: the key is the hash of the file's bytes, whatever their encoding
    ("gr\xfc\xdfe\n".encode("latin-1"), hashlib.sha256("gr\xfc\xdfe".encode("latin-1")).digest()),
])
def test_one_signing_key_reader(tmp_path, content, key):
    f = tmp_path / "key"
    f.write_bytes(content)
    assert core.read_signing_key(f) == key


def test_signing_key_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="cannot read signing key"):
        core.read_signing_key(tmp_path / "missing")
    (tmp_path / "empty").write_text("  \n")
    with pytest.raises(ValueError, match="empty signing key file"):
        core.read_signing_key(tmp_path / "empty")


def test_signing_timestamp_counts_10us_since_2015():
    assert core.signing_timestamp(core.SIGNING_EPOCH + 1.5) == 150_000
    assert core.signing_timestamp(0) == 0


def test_terrain_frames_carry_latitude_and_longitude():
    m = _item_msg("MISSION_ITEM", frame=core.Frame.GLOBAL_TERRAIN_ALT, x=-35.3632621, y=149.1652)
    it = core.MissionItem.from_message(m)
    assert (it.x, it.y) == (-353632621, 1491652000)
    assert core.xy_scale(core.Frame.GLOBAL_TERRAIN_ALT_INT) == 1e7
    assert core.xy_scale(core.Frame.LOCAL_NED) == 1e4
