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
                           "--force", "--fly", "--speedup", "100", "--rrd", str(rrd),
                           "--no-replan"])  # as planned: re-planning may save it, or not
    assert code == 1
    assert "the flight did not go as planned (vehicles 1, 2); separation violated" in err
    rows = [ln.split() for ln in out.splitlines() if ln[:3].strip() in ("1", "2")]
    assert [r[1] for r in rows[-2:]] == ["CRASH", "CRASH"]
    paths = {ch.entity_path for ch in RrdReader(str(rrd)).stream()}
    assert "/flight/violations/separation" in paths


def test_every_command_is_registered_and_a_misspelt_module_is_not_dropped(monkeypatch):
    from gcs import cli

    _, modules = cli.build_parser()
    assert set(modules) == set(cli.COMMANDS)
    monkeypatch.setitem(cli.COMMANDS, "typo", ("gcs.cmd_no_such_module", "a typo"))
    with pytest.raises(ModuleNotFoundError, match="gcs.cmd_no_such_module"):
        cli.build_parser()


def test_a_missing_third_party_module_fails_only_its_command(monkeypatch, tmp_path):
    from gcs import cli

    (tmp_path / "cmd_needs_extra.py").write_text("import no_such_third_party_module\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.COMMANDS, "extra", ("cmd_needs_extra", "needs an extra"))
    code, out, err = _run(["extra", "--any", "thing"])
    assert code == 1 and out == ""
    assert err == ("gcs: error: gcs extra needs the Python module 'no_such_third_party_module',"
                   " which is not installed here (python -m pip install -e . installs it)\n")
    code, out, err = _run(["export", "--help"])  # the others still work
    assert code == 0 and "usage: gcs export" in out


def test_status_line_rewrites_on_a_terminal_and_throttles_elsewhere(monkeypatch):
    from gcs import progress

    clock = [100.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])

    class Tty(io.StringIO):
        def isatty(self):
            return True

    log, tty = io.StringIO(), Tty()
    lines = [progress.StatusLine(s, every=5.0, tty_every=0.2) for s in (log, tty)]
    for t, text in [(100.0, "a"), (100.1, "b"), (103.0, "c"), (105.5, "d")]:
        clock[0] = t
        for line in lines:
            line.show(text)
    for line in lines:
        line.show("end", final=True)
        progress.StatusLine(None, every=1.0).show("nothing", final=True)  # no stream: silent
    assert log.getvalue() == "a\nd\nend\n"
    assert tty.getvalue() == "\ra\rc\rd\rend\n"
