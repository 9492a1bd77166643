"""What a reviewer checks in the report, on a small sweep: Holm-corrected p beside the raw
ones, spread and tests at every iteration of Tables 11-14, the average ranks, the K and
budget tables with their cause on map 2, the marks on penalised results, and the paper's
own Eq. 15-16 and anomalies recomputed."""

import csv
import math

import numpy as np
import pytest

from missions import load_map
from study import sensitivity
from study.figures import _convergence_axes, _plt
from study.reference import reference_bends
from study.sweep import Task, execute, make_tasks, run_task
from study.tables import (
    MARK_ALL,
    MARK_SOME,
    build_tables,
    eq15_16,
    group_runs,
    holm,
    paper_anomalies,
    table_paper_check,
)

ALGS = ["ssa", "gwo", "pso"]


@pytest.fixture(scope="module")
def map2_records():
    """Map 2 at the paper's 30/40 with K = 6 and K = 12, and a 2x budget at K = 6."""
    k = sensitivity.k_tasks(ALGS, ["map2"], 2, [6, 12])
    b = sensitivity.budget_tasks(ALGS, ["map2"], 2, [2])
    recs = {r["key"]: r for r in execute(k + b, workers=1)}
    return ({t.key: recs[t.key] for t in k}, {t.key: recs[t.key] for t in b})


@pytest.fixture(scope="module")
def tables(map2_records):
    tiny = make_tasks(ALGS, ["map1"], 3, settings={"map1": ((8, 6), (10, 8))})
    recs = {r["key"]: r for r in execute(tiny, workers=1)}
    k_recs, _ = map2_records
    recs.update({key: r for key, r in k_recs.items() if r["task"]["k"] == 6})
    return {t.name: t for t in build_tables(group_runs(recs))}


def test_holm_adjusts_in_order_and_skips_nan():
    got = holm([0.01, 0.04, math.nan, 0.03, 0.005])
    np.testing.assert_allclose(got[[0, 1, 3, 4]], [0.03, 0.06, 0.06, 0.02])
    assert math.isnan(got[2])


def test_every_comparison_table_has_holm_beside_raw(tables):
    for name in ("table07_map1", "table08_map2"):
        t = tables[name]
        assert "p (SSA vs, total) raw / Holm" in t.header
        col = t.csv_header.index("p_ssa_vs_total")
        hcol = t.csv_header.index("p_ssa_vs_total_holm")
        pairs = [(r[col], r[hcol]) for r in t.csv_rows if r[0] != "ssa"]
        assert pairs and all(h >= p for p, h in pairs)
        assert any("after correction" in n for n in t.notes)


def test_convergence_tables_give_spread_and_a_test_at_every_iteration(tables):
    t = tables["table11_map1_convergence"]
    iteration_rows = [r for r in t.rows if r[0].isdigit()]
    assert [r[0] for r in iteration_rows] == ["1", "5"]  # the iterations this run reaches
    for r in iteration_rows:
        assert sum("±" in c for c in r) == len(ALGS)  # mean ± std of every algorithm
        assert sum("/" in c for c in r) == len(ALGS) - 1  # SSA vs each peer
    std = t.csv_header.index("std")
    for row in t.csv_rows:
        assert row[t.csv_header.index("seeds")] == 3 and row[std] > 0
    assert "ddof = 1" in t.notes[0] and "Holm" in t.notes[0]


def test_average_ranks_and_posthoc_over_all_algorithms(tables):
    t = tables["ranks"]
    assert [r[0] for r in t.rows] == ["map1 8/6", "map1 10/8", "map2 30/40", "mean over settings"]
    for r in t.rows[:-1]:
        ranks = [float(c.strip("*†‡")) for c in r[1:1 + len(ALGS)]]
        assert sum(ranks) == pytest.approx(len(ALGS) * (len(ALGS) + 1) / 2)
    pairs = tables["posthoc_nemenyi"].csv_rows
    assert len(pairs) == 3 * 3  # settings x pairs of three algorithms
    assert all(0 <= r[-1] <= 1 for r in pairs)


def test_penalised_results_are_marked_in_tables_and_figures(tables, map2_records):
    t = tables["table08_map2"]
    assert all(MARK_ALL in c for r in t.rows for c in r[3:13:2])  # every UAV cost cell
    assert any("rank penalties, not routes" in n for n in t.notes)
    map1 = tables["table07_map1"]
    assert any(MARK_SOME in c or MARK_ALL in c for r in map1.rows for c in r[3:13:2])
    fig, ax = _plt().subplots()
    k_recs, _ = map2_records
    _convergence_axes(ax, group_runs({k: r for k, r in k_recs.items() if r["task"]["k"] == 6}),
                      "map2")
    assert "SSA (penalised)" in ax.get_legend_handles_labels()[1]
    _plt().close(fig)


def test_k_and_budget_tables_state_the_cause_on_map2(map2_records, tmp_path):
    k_recs, b_recs = map2_records
    auto = {"map2": tuple(reference_bends(load_map("map2"), v) for v in range(5))}
    assert auto["map2"] == (12,) * 5
    t = sensitivity.table_k(k_recs, auto)
    assert t.header == ["Map", "Algorithm", "K = 6", "K = 12"]
    assert all(MARK_ALL in r[2] for r in t.rows)  # 0 % success at K = 6
    cause = next(n for n in t.notes if n.startswith("map2:"))
    assert "0 of the 4620 6-point subsets" in cause and "K = 6 is too small" in cause
    with open(t.write_csv(tmp_path)) as f:
        rows = list(csv.DictReader(f))
    assert {r["k"] for r in rows} == {"6", "12"} and len(rows) == 2 * len(ALGS)
    b = sensitivity.table_budget(b_recs)
    assert b.rows[0][2].startswith("42×57 (2×)")
    assert any("still give 0% success" in n for n in b.notes)
    assert sensitivity.figure(k_recs, b_recs, tmp_path).stat().st_size > 0


def test_k_per_vehicle():
    rec = run_task(Task(algorithm="ssa", map="map1", pop=4, iters=2, seed=0, k=(1, 2, 3, 4, 5)))
    assert [len(v["x"]) for v in rec["vehicles"]] == [3, 6, 9, 12, 15]
    assert [v["k"] for v in rec["vehicles"]] == [1, 2, 3, 4, 5]
    assert "k1-2-3-4-5" in rec["key"]


def test_the_papers_headline_figures_recomputed():
    paper = table_paper_check({})
    avg = dict(zip(paper.csv_header, paper.csv_rows[-1], strict=True))
    assert avg["eq15_stated"] == 1.25 and avg["eq16_stated"] == 6.035
    assert avg["eq15_paper"] == pytest.approx(1.25, abs=0.005)  # without the 1/5
    assert avg["eq15_paper_fifth"] == pytest.approx(0.25, abs=0.005)  # with it, as printed
    assert avg["eq16_paper"] == pytest.approx(6.03, abs=0.005)
    cost, time = eq15_16({"m": {1: {"gwo": 200.0, "ssa": 190.0}}},
                         {"m": {1: {"gwo": 10.0, "ssa": 9.0}}}, fifth=False)
    assert cost == {"m": 5.0} and time == {"m": 10.0}
    found = "\n".join(paper_anomalies())
    assert "Table 9 (map3): BBO's 25/40 row repeats its 20/25 row" in found
    assert "Table 10 (map4) GWO 20/25: time 92.46 s repeats Table 9 (map3) GWO 20/25" in found
