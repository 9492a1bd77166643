"""`gcs compare`: identical runs whatever the executor (inline, process pool, Dask on
127.0.0.1), resume after an interruption, the paper's numbers transcribed right, and the CLI
end to end (tables, CSV, figures, recording) with one-line errors on bad input."""

import csv
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from gcs.cli import Env, ExitStatus, main
from study import sweep as compare
from study.paper import TABLE6, TABLES_7_10, TABLES_11_14
from study.sweep import Task, execute, load_results, make_tasks, run_task, sweep
from study.tables import mann_whitney

TINY = {"map1": ((6, 4),), "map2d": ((8, 5),)}
# the paper's Tables 6-14, verbatim from its LaTeX source
PAPER_TEXT = Path(__file__).parent.parent / "fixtures" / "paper_tables_6_14.tex"


def tiny_tasks(seeds=2):
    return make_tasks(["ssa", "gwo", "gso"], ["map2d", "map1"], seeds, settings=TINY)


def essentials(records):
    """What must not depend on the executor: everything but the timings."""
    out = {}
    for r in records:
        out[r["key"]] = [(v["cost"], v["x"], v["history"], v["success"]) for v in r["vehicles"]]
    return out


@pytest.fixture(scope="module")
def inline_records():
    return essentials(execute(tiny_tasks(), workers=1))


def test_process_pool_gives_the_inline_results(inline_records):
    assert essentials(execute(tiny_tasks(), workers=2)) == inline_records


def test_dask_cluster_gives_the_inline_results(inline_records):
    distributed = pytest.importorskip("distributed", reason="Dask distributed not installed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  host="127.0.0.1", protocol="tcp://",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        got = essentials(execute(tiny_tasks(), scheduler=cluster.scheduler_address))
    assert got == inline_records


def test_seeding_ignores_the_global_numpy_state():
    t = Task(algorithm="ssa", map="map1", pop=6, iters=3, seed=4)
    np.random.seed(1)
    a = run_task(t)
    np.random.seed(2)
    b = run_task(t)
    assert essentials([a]) == essentials([b])
    t5 = Task(algorithm="ssa", map="map1", pop=6, iters=3, seed=5)
    assert essentials([a])[t.key] != essentials([run_task(t5)])[t5.key]


def test_budget_and_record_shape():
    rec = run_task(Task(algorithm="woa", map="map1", pop=6, iters=4, seed=0))
    assert len(rec["vehicles"]) == 5
    for v in rec["vehicles"]:
        assert v["nfev"] == 24 and len(v["history"]) == 4
        assert v["success"] == (v["gap"] == 0.0 and not v["collided"])
    json.dumps(rec)  # one JSON line per run


def test_sweep_resumes_and_repairs_a_torn_line(tmp_path, monkeypatch):
    tasks = tiny_tasks(seeds=1)
    sweep(tasks[:3], tmp_path, workers=1)
    path = tmp_path / compare.RESULTS_FILE
    with open(path, "ab") as f:
        f.write(b'{"key": "half a li')  # a write cut short by a kill
    ran = []
    real = compare.run_task

    def counting(task):
        ran.append(task.key)
        return real(task)

    monkeypatch.setattr(compare, "run_task", counting)
    records = sweep(tasks, tmp_path, workers=1)
    assert sorted(ran) == sorted(t.key for t in tasks[3:])
    assert set(records) == {t.key for t in tasks}
    assert path.read_bytes().endswith(b"\n")
    assert len(load_results(path)) == len(tasks)
    assert len(path.read_text().splitlines()) == len(tasks)


def test_mann_whitney():
    assert mann_whitney(np.ones(5), np.ones(5)) == 1.0
    assert mann_whitney(np.arange(10.0), np.arange(10.0) + 100) < 1e-3
    assert np.isnan(mann_whitney(np.ones(1), np.ones(5)))


def test_paper_numbers_are_transcribed_exactly():
    txt = PAPER_TEXT.read_text()
    labels = {"map1": "tab:12", "map2": "tab:10.1", "map3": "tab:10.2", "map4": "tab:10.3"}
    for m, lab in labels.items():
        i = txt.index(r"\label{" + lab + "}")
        seg = txt[i:txt.index(r"\end{table*}", i)]
        rows = re.findall(r"^\s*(?:\\textbf\{)?([A-Z]{3})\}?\s*&(.*?)\\\\", seg, re.MULTILINE)
        assert len(rows) == 16
        for alg, rest in rows:
            v = [float(x) for x in re.findall(r"[\d.]+", rest)]
            costs, time = TABLES_7_10[m][(int(v[0]), int(v[1]))][alg.lower()]
            assert (tuple(map(float, costs)), time) == (tuple(v[2:7]), v[7])
    for m, lab in zip(labels, ["tab:13", "tab:14", "tab:15", "tab:16"], strict=True):
        i = txt.index(r"\label{" + lab + "}")
        seg = txt[txt.rindex(r"\begin{table}", 0, i):i]
        head = re.search(r"Iteration &(.*?)\\\\", seg).group(1)
        algs = [re.sub(r"\\textbf\{|\}", "", a).strip().lower() for a in head.split("&")]
        for k, (_, rest) in enumerate(re.findall(r"^(\d+) &(.*?)\\\\", seg, re.MULTILINE)):
            for a, x in zip(algs, re.findall(r"[\d.]+", rest), strict=True):
                assert TABLES_11_14[m][a][k] == float(x)
    i = txt.index(r"\label{tab:6}")
    seg = txt[i:txt.index(r"\end{table}", i)]
    for alg, rest in re.findall(r"^(?:\\textbf\{)?([A-Z]{3})\}?\s*&(.*?)\\\\", seg, re.MULTILINE):
        v = [float(x) for x in re.findall(r"[\d.]+", rest)]
        assert TABLE6[alg.lower()] == (v[2], v[3])


def run_cli(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), Env(stdout=out, stderr=err))
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("argv, needle", [
    (["--algorithms", "ssa,nope"], "unknown algorithm 'nope'"),
    (["--maps", "map9"], "no paper setting for map 'map9'"),
    (["--seeds", "0"], "--seeds must be at least 1"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--scheduler", "localhost"], "--scheduler wants an address"),
    (["--seeds", "many"], "invalid int value"),
    (["--k", "some"], "wants an integer or 'auto'"),
    (["--budgets", "1,x"], "wants comma-separated numbers"),
    (["--budgets", "0"], "--budgets factors must be positive"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, argv, needle):
    code, _, err = run_cli("compare", "--out", str(tmp_path / "o"), *argv)
    assert code == ExitStatus.BAD_INPUT
    assert needle in err
    assert len([ln for ln in err.splitlines() if "error" in ln]) == 1


def test_cli_end_to_end(tmp_path):
    out = tmp_path / "o"
    code, _, err = run_cli("compare", "--out", str(out), "--maps", "map1",
                                "--algorithms", "ssa,gwo", "--seeds", "2", "--workers", "1")
    assert code == ExitStatus.OK, err
    assert "4/8 runs" in err or "8/8 runs" in err  # progress on stderr
    assert len((out / "runs.jsonl").read_text().splitlines()) == 8
    report = (out / "report.md").read_text()
    assert "Table 7: map1" in report and "Table 11: map1" in report
    assert "in the paper" in report  # the plain statements
    assert "raw / Holm" in report and "Eq. 15-16" in report
    with open(out / "table07_map1.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 5  # algorithms x settings x vehicles
    assert {r["paper_cost_cm"] for r in rows if r["algorithm"] == "ssa"} >= {"202", "200"}
    for png in ("fig8_time_cost.png", "fig9_convergence.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the recording read back: one coloured, named curve per algorithm, as in the figures
    from rerun.chunk import RrdReader

    from study.figures import rgb

    styles, points = {}, {}
    for chunk in RrdReader(str(out / "convergence.rrd")).stream():
        for row in chunk.to_record_batch().to_pylist():
            if "SeriesLines:colors" in row:
                styles[str(chunk.entity_path)] = row
            if "Scalars:scalars" in row:
                points[str(chunk.entity_path)] = points.get(str(chunk.entity_path), 0) + 1
    assert set(styles) == set(points) == {"/convergence/map1/ssa", "/convergence/map1/gwo"}
    assert all(n == 40 for n in points.values())  # the longer setting's 40 iterations
    r, g, b = rgb("ssa")
    assert styles["/convergence/map1/ssa"]["SeriesLines:colors"] == [(r << 24) | (g << 16) | (b << 8) | 255]
    assert styles["/convergence/map1/ssa"]["SeriesLines:names"][0].startswith("SSA")
    # a second invocation resumes: nothing left to run, same report
    code, _, err = run_cli("compare", "--out", str(out), "--maps", "map1",
                           "--algorithms", "ssa,gwo", "--seeds", "2", "--workers", "1",
                           "--no-figures", "--no-recording")
    assert code == ExitStatus.OK
    assert "8/8 runs (100%)" in err


def test_cli_k_auto_plans_each_vehicle_with_its_reference_bends(tmp_path):
    out = tmp_path / "o"
    code, _, err = run_cli("compare", "--out", str(out), "--maps", "map1", "--algorithms", "ssa",
                           "--seeds", "1", "--workers", "1", "--k", "auto", "--no-figures",
                           "--no-recording")
    assert code == ExitStatus.OK, err
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert {r["key"].split("|")[3] for r in runs} == {"k2-4-4-1-1"}
    assert [len(v["x"]) // 3 for v in runs[0]["vehicles"]] == [2, 4, 4, 1, 1]
    assert "K = each vehicle's reference bends (map1 [2, 4, 4, 1, 1])" in (
        out / "report.md").read_text()
