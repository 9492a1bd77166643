"""`gcs plan-and-upload` and `gcs upload` on the command line: unsafe missions are refused
before anything is uploaded (--force overrides, loudly); bad input is one line and exit 2."""

import io
import re

import pytest
from gcs_synthetic import CLOSE

from gcs.cli import Env, main


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(argv, Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture()
def close_map(tmp_path):
    p = tmp_path / "close.toml"
    p.write_text(CLOSE)
    return str(p)


def test_unsafe_missions_are_refused_before_anything_is_uploaded(close_map):
    code, out, err = _run(["plan-and-upload", "--map", close_map, "--pop", "5", "--iters", "3",
                           "--no-rrd"])
    assert code == 1
    assert re.search(r"unsafe mission: vehicles 1 and 2: missions come 0\.[23]\d* apart", err)
    assert "refusing to upload unsafe missions: nothing was uploaded" in err
    assert "uploaded" not in out


def test_force_uploads_anyway_with_a_loud_warning(close_map):
    code, out, err = _run(["plan-and-upload", "--map", close_map, "--pop", "5", "--iters", "3",
                           "--no-rrd", "--force"])
    assert code == 0, err
    assert "WARNING: --force given" in err
    assert "uploaded and verified 2 of 2 missions" in out


@pytest.mark.parametrize("argv, msg", [
    (["plan-and-upload", "--map", "nosuchmap"], "unknown map name"),
    (["plan-and-upload", "--map", "map2", "--connect", "udpin:127.0.0.1:14550"],
     "5 vehicles but 1 --connect"),
    (["plan-and-upload", "--map", "map2", "--connect-base", "14550"], "expected SCHEME:HOST:PORT"),
    (["plan-and-upload", "--map", "map2", "--signing-key", "/nonexistent/key"],
     "cannot read signing key"),
    (["plan-and-upload", "--map", "map2", "--item-timeout", "0"], "--item-timeout must be > 0"),
    (["upload", "/nonexistent.plan", "--connect", "udpin:127.0.0.1:0"], "no such file"),
    (["upload", "x.waypoints"], "--connect"),
])
def test_bad_input_is_one_line_and_exit_2(argv, msg):
    code, out, err = _run(argv)
    assert code == 2
    assert msg in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) <= 2 and ("gcs: error: " in lines[-1])


BUMP = CLOSE.replace("[vehicles]", "[vehicles]\nradius = 0.2\nseparation = 0.5")


def test_forced_unsafe_flight_is_reported_with_violations_recorded(tmp_path):
    from rerun.chunk import RrdReader

    m = tmp_path / "bump.toml"
    m.write_text(BUMP)  # goals 0.3 apart, vehicles 0.2 in radius: they must touch
    rrd = tmp_path / "f.rrd"
    code, out, err = _run(["plan-and-upload", "--map", str(m), "--pop", "5", "--iters", "3",
                           "--force", "--fly", "--speedup", "100", "--rrd", str(rrd)])
    assert code == 1
    assert "the flight did not go as planned (vehicles 1, 2); separation violated" in err
    rows = [ln.split() for ln in out.splitlines() if ln[:3].strip() in ("1", "2")]
    assert [r[1] for r in rows[-2:]] == ["CRASH", "CRASH"]
    paths = {ch.entity_path for ch in RrdReader(str(rrd)).stream()}
    assert "/flight/violations/separation" in paths
