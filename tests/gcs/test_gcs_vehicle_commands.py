"""`gcs status`, `upload`, `download` and `clear` against our simulator (ArduPilot and PX4
dialects) and MAVSDK's vehicle side (generic dialect), over real UDP."""

from __future__ import annotations

import contextlib
import io

import pytest
from gcs_simproc import map2_missions
from mavsdk_fleet import mavsdk_fleet
from ports import HeldPorts
from sim_process import listening_sim

from gcs.cli import Env, main
from gcs.export import read_mission_file, to_waypoints
from gcs.mission_items import compare_items


def _run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue()


@contextlib.contextmanager
def _vehicle(kind, tmp_path):
    if kind in ("sim", "sim-px4"):
        extra = ["--autopilot", "px4"] if kind == "sim-px4" else []
        with listening_sim("map2", 1, *extra) as urls:  # the vehicle's own port (udpout)
            yield urls[0], "PX4" if extra else "ArduPilot"
    else:  # MAVSDK's HEARTBEAT comes once a second, and each command waits for one
        with mavsdk_fleet(1, tmp_path, heartbeat_period=0.05) as fleet:
            yield fleet.urls[0], "generic"


def _status_row(out):
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["sys", "autopilot", "mode"]
    return lines[1].split()


@pytest.mark.parametrize("kind", ["sim", "sim-px4", "mavsdk"])
def test_status_upload_download_clear(tmp_path, kind, monkeypatch):
    # 0.3 s is ~30 of our simulator's position reports at 10x (it stops at the first);
    # MAVSDK's vehicle sends no position nor HOME_POSITION, asked or not (no ACK either):
    # `status` listens its full LISTEN (1 s) for them each time and `download` its full
    # HOME_WAIT (0.5 s), then goes on without (the test asserts neither the position nor
    # the waits)
    mavsdk = kind == "mavsdk"
    monkeypatch.setattr("gcs.cmd_status.LISTEN", 0.05 if mavsdk else 0.3)
    if mavsdk:
        monkeypatch.setattr("gcs.cmd_download.HOME_WAIT", 0.05)
    items = map2_missions()[1].missions[0].items
    src = tmp_path / "m.waypoints"
    src.write_text(to_waypoints(items))
    with _vehicle(kind, tmp_path) as (url, dialect):
        code, out, err = _run("status", "--connect", url)
        assert code == 0, err
        row = _status_row(out)
        assert row[:2] == ["1", dialect] and "disarmed" in row and row[4] == "0"

        code, out, err = _run("upload", str(src), "--connect", url)
        assert code == 0 and "uploaded and verified" in out, err
        code, out, err = _run("status", "--connect", url)
        assert _status_row(out)[4] == str(len(items) - 1)  # mission items, home aside

        for name in ("back.plan", "back.waypoints"):
            code, out, err = _run("download", "--connect", url, "--out", str(tmp_path / name))
            assert code == 0, err
            back = read_mission_file(tmp_path / name)
            assert compare_items(items, back, home_item=True) == []

        code, out, err = _run("clear", "--connect", url)
        assert code == 0 and "mission cleared" in out, err
        code, out, err = _run("status", "--connect", url)
        assert _status_row(out)[4] == "0"


def test_commands_name_what_is_wrong(tmp_path):
    code, _, err = _run("download", "--connect", "udpin:127.0.0.1:0", "--out",
                        str(tmp_path / "x.txt"))
    assert code == 2 and "must end in .plan or .waypoints" in err
    code, _, err = _run("status", "--connect", "udpin:127.0.0.1:99999")
    assert code == 2 and "port 99999 is outside" in err
    code, _, err = _run("clear", "--connect", "udpin:127.0.0.1:0", "--timeout", "0.3")
    assert code == 1 and "no HEARTBEAT" in err and "--timeout" in err


def test_status_over_udpout_to_a_listening_vehicle(tmp_path, monkeypatch):
    """A vehicle that listens (MAVSDK on udpin) hears our HEARTBEAT first, then answers."""
    monkeypatch.setattr("gcs.cmd_status.LISTEN", 0.05)  # for a position MAVSDK never sends
    held = HeldPorts(1)
    port = held.release()[0]  # MAVSDK's vehicle binds it
    with mavsdk_fleet(1, tmp_path, listen_ports=[port], heartbeat_period=0.05):
        code, out, err = _run("status", "--connect", f"udpout:127.0.0.1:{port}",
                              "--timeout", "5")
    assert code == 0, err
    assert _status_row(out)[:2] == ["1", "generic"]
