"""`gcs plan-and-upload --scenario FILE`: checked against the map before planning (a bad
scenario is one line and exit 2, nothing planned nor written)."""

import io

import pytest

from gcs.cli import Env, ExitStatus, main


@pytest.mark.parametrize("scenario, message", [
    ("nope", "gcs: error: nope: unknown scenario name (shipped scenarios: map2-lost, "),
    ("missing.toml", "gcs: error: missing.toml: no such scenario file"),
    ("BAD", "events[0].vehicle: vehicle 7 is not in map map2 (vehicles 1-5)"),
])
def test_a_bad_scenario_is_one_line_and_exit_2_before_planning(tmp_path, scenario, message):
    if scenario == "BAD":
        scenario = str(tmp_path / "bad.toml")
        (tmp_path / "bad.toml").write_text('[[events]]\nat = 1\nkind = "lost"\nvehicle = 7\n')
    out, err = io.StringIO(), io.StringIO()
    code = main(["plan-and-upload", "--map", "map2", "--scenario", scenario, "--out",
                 str(tmp_path / "p.json")], Env(stdout=out, stderr=err))
    assert code == ExitStatus.BAD_INPUT
    assert len(err.getvalue().splitlines()) == 1 and message in err.getvalue()
    assert "planning" not in err.getvalue() + out.getvalue()
    assert not (tmp_path / "p.json").exists()
