"""Bad input on the command line, in-process through `gcs.cli.main` with injected streams:
every number checked by one helper, output paths that cannot leave or miss their directory,
accepted nonsense refused, one line and exit 2 each, nothing written."""

import io
import json

import pytest
from gcs_synthetic import CLOSE

from gcs.cli import Env, ExitStatus, main

WALLED = """
name = "walled"
[bounds]
min = [0, 0, 0]
max = [10, 10, 10]
[vehicles]
starts = [[1, 1, 1]]
goals = [[5, 5, 5]]
""" + "".join(f"[[obstacles]]\nmin = {lo}\nmax = {hi}\n" for lo, hi in [
    ([3, 3, 3], [7, 7, 4]), ([3, 3, 6], [7, 7, 7]), ([3, 3, 4], [4, 7, 6]),
    ([6, 3, 4], [7, 7, 6]), ([4, 3, 4], [6, 4, 6]), ([4, 6, 4], [6, 7, 6])])
HOME = "0\t1\t0\t16\t0\t0\t0\t0\t-35.3632620\t149.1652370\t584\t1"


def run(argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(argv, Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue()


def one_line_exit_2(argv, message):
    code, out, err = run(argv)
    assert code == ExitStatus.BAD_INPUT, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gcs: error: "), err
    assert message in err and "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def plan_doc(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    code, _, err = run(["plan", "--map", "map2", "--quiet", "--out", str(d / "p.json"),
                        "--rrd", str(d / "p.rrd")])
    assert code == 0, err
    return json.loads((d / "p.json").read_text())


@pytest.mark.parametrize("args, message", [
    (["--seed", "-1"], "--seed must be at least 0, got -1"),
    (["--speed", "nan"], "--speed must be a finite number, got 'nan'"),
    (["--speed", "inf"], "--speed must be a finite number"),
    (["--speed", "0"], "--speed must be > 0"),
    (["--separation", "0"], "--separation must be at least 0.01"),
    (["--separation", "nan"], "--separation must be a finite number"),
    (["--separation", "inf"], "--separation must be a finite number"),
    (["--separation", "1e-9"], "--separation must be at least 0.01"),
    (["--separation", "0.1"], "--separation 0.1 is less than twice the vehicle radius 0.1"),
    (["--pop", "2.5"], "--pop must be an integer"),
    (["--pop", "1000", "--iters", "10000"], "evaluations per vehicle: at most 1,000,000"),
    (["--speed", "0.0001"], "needs a separation grid of"),
])
def test_plan_numbers(tmp_path, args, message):
    one_line_exit_2(["plan", "--map", "map2", *args, "--out", str(tmp_path / "p.json"),
                     "--rrd", str(tmp_path / "p.rrd")], message)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, message", [
    (["--tolerance", "nan"], "--tolerance must be a finite number"),
    (["--timeout", "nan"], "--timeout must be a finite number"),
    (["--item-timeout", "nan"], "--item-timeout must be a finite number"),
    (["--speedup", "inf"], "--speedup must be a finite number"),
    (["--port-step", "-10000"], "--port-step must be at least -1000"),
    (["--connect-base", "udpin:127.0.0.1:99999"], "port 99999 is outside 1..65535"),
    (["--connect-base", "udpin:127.0.0.1:65530"], "vehicle 5's port 65570 is outside 1..65535"),
    (["--rrd", "nowhere/x.rrd"], "its directory nowhere does not exist"),
    (["--connect", "udpin:127.0.0.1:99999", *["--connect", "udpin:127.0.0.1:14560"] * 4],
     "--connect 'udpin:127.0.0.1:99999': port 99999 is outside 0..65535"),
])
def test_plan_and_upload_numbers_and_addresses(args, message):
    one_line_exit_2(["plan-and-upload", "--map", "map2", *args], message)


@pytest.mark.parametrize("sysid", ["-1", "300", "x"])
def test_upload_sysid(tmp_path, sysid):
    one_line_exit_2(["upload", "f.plan", "--connect", "udpin:127.0.0.1:0", "--sysid", sysid],
                    "--sysid must be")


def test_output_under_a_regular_file_is_refused_before_planning(tmp_path):
    (tmp_path / "somefile").write_text("")
    for opt in ("--rrd", "--out"):
        one_line_exit_2(["plan", "--map", "map2", opt, str(tmp_path / "somefile" / "x.rrd")],
                        f"its directory {tmp_path / 'somefile'} is not a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["somefile"]


def test_no_plan_file_is_left_when_the_recording_cannot_be_written(tmp_path, plan_doc):
    from gcs.cmd_plan import write_outputs
    from missions import load_map
    from planner.plan import Plan

    (tmp_path / "somefile").write_text("")
    rrd = str(tmp_path / "somefile" / "x.rrd")
    with pytest.raises(OSError) as e:
        write_outputs(load_map("map2"), Plan.from_json(plan_doc), str(tmp_path / "p.json"), rrd)
    assert e.value.filename == rrd  # the path given, not the temporary file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["somefile"]


def test_a_vehicle_whose_goal_is_its_start_is_refused_before_planning(tmp_path):
    m = tmp_path / "parked.toml"
    m.write_text(CLOSE.replace("goals = [[3.5, 2, 1]", "goals = [[0.5, 1, 1]"))
    one_line_exit_2(["plan", "--map", str(m), "--out", str(tmp_path / "p.json")],
                    f"gcs: error: {m}: vehicles.goals[0]: vehicle 1 goal (0.5, 1, 1) is 0 from"
                    " its start: nothing to plan")
    assert not (tmp_path / "p.json").exists()


def test_a_failed_plan_names_each_vehicle_and_pair_even_when_quiet(tmp_path):
    for name, text in (("close", CLOSE), ("walled", WALLED)):
        (tmp_path / f"{name}.toml").write_text(text)
    code, out, err = run(["plan", "--map", str(tmp_path / "close.toml"), "--quiet", "--pop", "5",
                          "--iters", "3", "--out", str(tmp_path / "c.json"),
                          "--rrd", str(tmp_path / "c.rrd")])
    assert code == ExitStatus.ERROR and out == ""
    assert "gcs: error: vehicles 1 and 2: 0.3" in err and "(required 0.5)" in err
    code, out, err = run(["plan", "--map", str(tmp_path / "walled.toml"), "--quiet", "--pop", "5",
                          "--iters", "3", "--out", str(tmp_path / "w.json"),
                          "--rrd", str(tmp_path / "w.rrd")])
    assert code == ExitStatus.ERROR and out == ""
    assert err.splitlines()[0] == ("gcs: error: vehicle 1: its goal is unreachable: no passage"
                                   " leads there for a vehicle of radius 0.1 (grid search)")
    assert "separation" not in err


def write_plan(tmp_path, doc, name="p.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return str(p)


def test_export_creates_its_directory_and_writes_every_file(tmp_path, plan_doc):
    out = tmp_path / "new" / "dir"
    code, stdout, err = run(["export", write_plan(tmp_path, plan_doc), "--out", str(out)])
    assert code == 0, err
    assert len(list(out.glob("map2-uav*.plan"))) == 5 and len(list(out.glob("*.waypoints"))) == 5
    assert not list(out.glob(".*"))  # no temporary files left


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(map="../escaped"), "map: '../escaped' is not a usable name"),
    (lambda d: d.update(cruise_speed=0), "cruise_speed: must be > 0, got 0"),
    (lambda d: d.update(vehicles=[]), "vehicles: no vehicles"),
    (lambda d: d["vehicles"][0]["trajectory"].update(t=[], xyz=[]), "expected at least 2"),
    (lambda d: d["vehicles"][0]["trajectory"]["xyz"][9].__setitem__(1, 300.0),
     "outside the map's bounds"),
    (lambda d: d["vehicles"][1].update(id=1), "vehicle id 1 appears twice"),
])
def test_export_refuses_nonsense_plans(tmp_path, plan_doc, change, message):
    import copy

    doc = copy.deepcopy(plan_doc)
    change(doc)
    out = tmp_path / "out"
    one_line_exit_2(["export", write_plan(tmp_path, doc), "--out", str(out)], message)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["p.json"]


@pytest.mark.parametrize("text", ["[]", "null", '"x"'])
def test_export_of_what_is_not_a_plan(tmp_path, text):
    p = tmp_path / "p.json"
    p.write_text(text)
    one_line_exit_2(["export", str(p), "--out", str(tmp_path)], "not a plan file")


def test_export_out_under_a_regular_file(tmp_path, plan_doc):
    (tmp_path / "somefile").write_text("")
    one_line_exit_2(["export", write_plan(tmp_path, plan_doc), "--out",
                     str(tmp_path / "somefile" / "d")], f"--out {tmp_path / 'somefile' / 'd'}:")


@pytest.mark.parametrize("row, message", [
    ("1\t0\t3\t16\t0\t0\t0\t0\t300\t149.16\t10\t1", "line 3: latitude 300.0 is outside +-90 deg"),
    ("1\t0\t3\t70000\t0\t0\t0\t0\t-35.36\t149.16\t10\t1", "line 3: command 70000 is outside 0..65535"),
    ("1\t0\t300\t16\t0\t0\t0\t0\t-35.36\t149.16\t10\t1", "line 3: frame 300 is not a MAVLink frame"),
    ("1\t0\t3\t16\t0\t0\t0\t0\t-35.36\t149.16\t1e39\t1", "line 3: altitude 1e+39 is outside"),
    ("1\t0\t3\t16\t0\t0\t0\t0\t-35.36\t1e400\t10\t1", "line 3: longitude inf is outside"),
    (None, "holds only home, no mission items: uploading it would clear the vehicle's mission"),
])
def test_mission_file_rows_and_home_only(tmp_path, row, message):
    p = tmp_path / "m.waypoints"
    p.write_text("\n".join(["QGC WPL 110", HOME, *([row] if row else [])]) + "\n")
    one_line_exit_2(["upload", str(p), "--connect", "udpin:127.0.0.1:0", "--timeout", "0.1"],
                    message)


def test_qgc_plan_keys_are_strict(tmp_path):
    doc = {"fileType": "Plan", "version": 1, "mission": {
        "plannedHomePosition": [-35.36, 149.16, 584], "items": [
            {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0] * 4 + [-35.36, 149.16, 10],
             "autoContinue": True, "altitudeMode": 1}]}}
    p = tmp_path / "m.plan"
    p.write_text(json.dumps(doc))
    one_line_exit_2(["upload", str(p), "--connect", "udpin:127.0.0.1:0"],
                    "mission item 1: altitudeMode: unknown key; did you mean AltitudeMode?")


def test_version(capsys):
    from importlib.metadata import version

    from sim.cli import main as sim_main

    code, out, err = run(["--version"])
    assert code == 0 and out == f"gcs {version('salpgcs')}\n" and err == ""
    assert sim_main(["--version"]) == 0
    assert capsys.readouterr().out == f"sim {version('salpgcs')}\n"


def test_every_option_with_a_default_says_it_in_its_help(capsys):
    import argparse

    from gcs.cli import build_parser
    from sim.cli import build_parser as sim_parser

    parser, _ = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = [(name, a.option_strings) for name, p in sub.choices.items() for a in p._actions
               if a.default not in (None, False, argparse.SUPPRESS) and "default" not in (a.help or "")]
    assert missing == []
    assert parser.description.endswith(".")
    with pytest.raises(SystemExit):
        sim_parser().parse_args(["serve", "--help"])
    assert "(default: 14550)" in capsys.readouterr().out
