"""Statistics over the sweep's runs and the paper-shaped tables (Tables 6-14) in Markdown and
CSV, each with the paper's number beside ours and a plain statement where we disagree."""

from __future__ import annotations

import csv
import functools
import logging
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .paper import (
    CONVERGENCE_ITERATIONS,
    PAPER_ALGORITHMS,
    TABLE6,
    TABLES_7_10,
    TABLES_11_14,
)

log = logging.getLogger(__name__)

TABLE_NUMBERS = {"map1": (7, 11), "map2": (8, 12), "map3": (9, 13), "map4": (10, 14)}


@dataclass(kw_only=True, eq=False)
class Group:
    """All seeds of one (map, pop, iters, algorithm), as arrays over seeds."""

    map: str
    pop: int
    iters: int
    algorithm: str
    cost: np.ndarray  # (seeds, vehicles) best cost per vehicle
    fuel: np.ndarray  # (seeds, vehicles) length flown
    success: np.ndarray  # (seeds, vehicles) collision-free and arrived (gap == 0)
    time: np.ndarray  # (seeds,) overall CPU time [s], summed over vehicles
    history: np.ndarray  # (seeds, vehicles, iters) best-so-far per iteration
    nfev: np.ndarray  # (seeds,)

    @property
    def total(self) -> np.ndarray:
        return self.cost.sum(axis=1)

    @property
    def mean_curve(self) -> np.ndarray:
        """Average best cost per iteration (the paper's Tables 11-14): vehicles, then seeds."""
        return self.history.mean(axis=(0, 1))


def group_runs(records: dict[str, dict]) -> dict[tuple[str, int, int, str], Group]:
    raw = defaultdict(list)
    for rec in records.values():
        t = rec["task"]
        raw[(t["map"], t["pop"], t["iters"], t["algorithm"])].append(rec)
    out = {}
    for key, recs in raw.items():
        recs.sort(key=lambda r: r["task"]["seed"])
        veh = [r["vehicles"] for r in recs]
        out[key] = Group(
            map=key[0], pop=key[1], iters=key[2], algorithm=key[3],
            cost=np.array([[v["cost"] for v in vs] for vs in veh]),
            fuel=np.array([[v["fuel"] for v in vs] for vs in veh]),
            success=np.array([[v["success"] for v in vs] for vs in veh]),
            time=np.array([r["time"] for r in recs]),
            history=np.array([[v["history"] for v in vs] for vs in veh]),
            nfev=np.array([sum(v["nfev"] for v in vs) for vs in veh]),
        )
    return out


def mann_whitney(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Mann-Whitney U p-value (scipy.stats.mannwhitneyu); nan if undefined."""
    from scipy.stats import mannwhitneyu

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return math.nan
    if np.all(a == a[0]) and np.all(b == a[0]):
        return 1.0
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


@functools.cache
def reference_length(map_name: str, vehicle: int) -> float | None:
    """The shortest-path reference (study.reference), None if it fails."""
    try:
        from missions import load_map

        from .reference import reference_length as ref
    except ImportError:
        return None
    try:
        return float(ref(load_map(map_name), vehicle))
    except Exception as e:  # noqa: BLE001 - a failing reference must not sink the report
        log.warning("reference length for %s vehicle %d failed: %s", map_name, vehicle, e)
        return None


def length_ratio(g: Group) -> float | None:
    """Mean over vehicles and successful seeds of length / reference; None without one."""
    refs = [reference_length(g.map, v) for v in range(g.cost.shape[1])]
    if any(r is None or r <= 0 for r in refs):
        return None
    ratio = g.fuel / np.array(refs)[None, :]
    ok = g.success
    return float(ratio[ok].mean()) if ok.any() else math.nan


def _ms(x: np.ndarray, digits: int = 2) -> str:
    return f"{np.mean(x):.{digits}f} ± {np.std(x):.{digits}f}"


def _f(x: float | None, digits: int) -> str:
    return "—" if x is None or math.isnan(x) else f"{x:.{digits}f}"


def _p(p: float) -> str:
    return "—" if math.isnan(p) else (f"{p:.1e}" if p < 1e-3 else f"{p:.3g}")


def _rank(value: float, values: list[float]) -> int:
    return 1 + sum(v < value for v in values)


@dataclass(kw_only=True)
class Table:
    """One table: Markdown header + rows, the same rows as CSV, and the statements."""

    name: str
    title: str
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str]
    csv_rows: list[list]
    notes: list[str]

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", "| " + " | ".join(self.header) + " |",
                 "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        lines += [""] + [f"- {n}" for n in self.notes] + [""]
        return "\n".join(lines)

    def write_csv(self, out: Path) -> Path:
        path = out / f"{self.name}.csv"
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(self.csv_header)
            w.writerows(self.csv_rows)
        return path


def _order(groups: dict, m: str, p: int, i: int) -> list[str]:
    present = {k[3] for k in groups if k[:3] == (m, p, i)}
    paper = [a for a in PAPER_ALGORITHMS if a in present]
    return paper + sorted(present - set(paper))


def table6(groups: dict) -> Table | None:
    keys = [k for k in groups if k[0] == "map2d"]
    if not keys:
        return None
    m, p, i = keys[0][:3]
    algs = _order(groups, m, p, i)
    ssa = groups.get((m, p, i, "ssa"))
    rows, csv_rows = [], []
    has_ref = reference_length(m, 0) is not None
    for a in algs:
        g = groups[(m, p, i, a)]
        pv = mann_whitney(ssa.total, g.total) if ssa is not None and a != "ssa" else math.nan
        lr = length_ratio(g)
        paper = TABLE6.get(a)
        rows.append([a.upper(), str(p), str(i), _ms(g.total, 4), f"{g.total.min():.4f}",
                     f"{100 * g.success.mean():.0f}%", _p(pv)]
                    + ([_f(lr, 4)] if has_ref else [])
                    + [_ms(g.time, 3), "—" if paper is None else f"{paper[0]:.4f}",
                       "—" if paper is None else f"{paper[1]:.4f}"])
        csv_rows.append([a, p, i, len(g.total), g.total.mean(), g.total.std(), g.total.min(),
                         g.success.mean(), pv, lr, g.time.mean(), g.time.std(),
                         paper[0] if paper else None, paper[1] if paper else None])
    notes = _statements(groups, m, p, i, algs,
                        {a: v[0] for a, v in TABLE6.items()}, {a: v[1] for a, v in TABLE6.items()})
    ref = reference_length("map2d", 0)
    if ref is not None:
        notes.append(f"The shortest collision-free path is {ref:.4f} long; the paper's SSA "
                     f"reports a best cost of 7.9340.")
    n = len(ssa.total) if ssa is not None else len(groups[(m, p, i, algs[0])].total)
    header = (["Algorithm", "Pop", "Iter", f"Best cost, mean ± std ({n} seeds)", "Best",
               "Success", "p (SSA vs)"] + (["Length / ref"] if has_ref else [])
              + ["CPU time [s]", "Paper best cost", "Paper time [units]"])
    csv_header = ["algorithm", "pop", "iters", "seeds", "cost_mean", "cost_std", "cost_best",
                  "success_rate", "p_ssa_vs", "length_over_ref", "time_mean", "time_std",
                  "paper_cost", "paper_time"]
    return Table(name="table06_map2d", title="Table 6: static 2D map (map2d)", header=header,
                 rows=rows, csv_header=csv_header, csv_rows=csv_rows, notes=notes)


def table_map(groups: dict, m: str) -> Table | None:
    settings = sorted({k[1:3] for k in groups if k[0] == m})
    if not settings:
        return None
    n_veh = next(g for k, g in groups.items() if k[0] == m).cost.shape[1]
    has_ref = all(reference_length(m, v) is not None for v in range(n_veh))
    rows, csv_rows, notes = [], [], []
    for p, i in settings:
        algs = _order(groups, m, p, i)
        ssa = groups.get((m, p, i, "ssa"))
        paper = TABLES_7_10.get(m, {}).get((p, i), {})
        for a in algs:
            g = groups[(m, p, i, a)]
            pv = mann_whitney(ssa.total, g.total) if ssa is not None and a != "ssa" else math.nan
            lr = length_ratio(g)
            pc, pt = paper.get(a, (None, None))
            row = [a.upper(), str(p), str(i)]
            for v in range(n_veh):
                row += [_ms(g.cost[:, v], 1), "—" if pc is None else f"{pc[v]:g}"]
            row += [_ms(g.time, 3), "—" if pt is None else f"{pt:g}",
                    f"{100 * g.success.mean():.0f}%", _p(pv)] + ([_f(lr, 3)] if has_ref else [])
            rows.append(row)
            for v in range(n_veh):
                csv_rows.append([a, p, i, v + 1, len(g.total), g.cost[:, v].mean(),
                                 g.cost[:, v].std(), g.cost[:, v].min(),
                                 g.success[:, v].mean(), g.time.mean(), pv, lr,
                                 None if pc is None else pc[v], pt])
        notes += _statements(groups, m, p, i, algs,
                             {a: sum(v[0]) for a, v in paper.items()},
                             {a: v[1] for a, v in paper.items()})
    header = ["Algorithm", "Pop", "Iter"]
    for v in range(n_veh):
        header += [f"UAV{v + 1} cost", "paper [cm]"]
    header += ["Overall CPU time [s]", "paper [s]", "Success", "p (SSA vs, total)"]
    header += ["Length / ref"] if has_ref else []
    csv_header = ["algorithm", "pop", "iters", "vehicle", "seeds", "cost_mean", "cost_std",
                  "cost_best", "success_rate", "time_mean", "p_ssa_vs_total",
                  "length_over_ref", "paper_cost_cm", "paper_time_s"]
    t = TABLE_NUMBERS.get(m, ("?", "?"))[0]
    notes.append("Our costs are Eq. 12 in map units with our weights (README); the paper's are "
                 "'cm' with unstated weights from single runs, so compare ranks, not values.")
    return Table(name=f"table{t:02d}_{m}" if isinstance(t, int) else f"table_{m}",
                 title=f"Table {t}: {m}, best cost per vehicle and overall time", header=header,
                 rows=rows, csv_header=csv_header, csv_rows=csv_rows, notes=notes)


def table_convergence(groups: dict, m: str) -> Table | None:
    settings = sorted({k[1:3] for k in groups if k[0] == m}, key=lambda s: (s[1], s[0]))
    if not settings:
        return None
    p, i = settings[-1]  # the longer run, as the paper's Tables 11-14 (iterations to 35)
    algs = _order(groups, m, p, i)
    its = [it for it in CONVERGENCE_ITERATIONS if it <= i]
    paper = TABLES_11_14.get(m, {})
    header = ["Iteration"]
    for a in algs:
        header += [a.upper(), "paper"]
    rows, csv_rows = [], []
    curves = {a: groups[(m, p, i, a)].mean_curve for a in algs}
    for k, it in enumerate(its):
        row = [str(it)]
        for a in algs:
            pv = paper.get(a)
            row += [f"{curves[a][it - 1]:.2f}", "—" if pv is None else f"{pv[k]:.2f}"]
            csv_rows.append([a, p, i, it, curves[a][it - 1], None if pv is None else pv[k]])
        rows.append(row)
    notes = []
    last = its[-1] if its else None
    if last is not None and "ssa" in curves:
        ours = sorted((curves[a][last - 1], a) for a in algs if a in PAPER_ALGORITHMS)
        theirs = sorted((v[CONVERGENCE_ITERATIONS.index(last)], a) for a, v in paper.items())
        our_best, their_best = ours[0][1], theirs[0][1] if theirs else None
        verdict = "agrees" if our_best == their_best else "disagrees"
        notes.append(f"At iteration {last} the lowest average best cost among the paper's eight "
                     f"is {our_best.upper()} here and {str(their_best).upper()} in the paper: "
                     f"our result {verdict}.")
    t = TABLE_NUMBERS.get(m, ("?", "?"))[1]
    return Table(name=f"table{t:02d}_{m}_convergence" if isinstance(t, int) else f"conv_{m}",
                 title=f"Table {t}: {m}, average best cost per iteration (pop {p}, {i} iterations)",
                 header=header, rows=rows, csv_header=["algorithm", "pop", "iters", "iteration",
                                                       "avg_best_cost", "paper_cm"],
                 csv_rows=csv_rows, notes=notes)


def _statements(groups, m, p, i, algs, paper_cost: dict, paper_time: dict) -> list[str]:
    """Plain sentences: where SSA ranks in cost, time and success, ours against the paper."""
    eight = [a for a in algs if a in PAPER_ALGORITHMS]
    if "ssa" not in eight:
        return []
    g = {a: groups[(m, p, i, a)] for a in eight}
    cost = {a: float(g[a].total.mean()) for a in eight}
    tim = {a: float(g[a].time.mean()) for a in eight}
    out = []
    r_ours = _rank(cost["ssa"], list(cost.values()))
    best = min(cost, key=cost.get)
    if paper_cost:
        r_paper = _rank(paper_cost["ssa"], list(paper_cost.values()))
        verdict = "agrees with" if r_ours == r_paper else "disagrees with"
        s = (f"{m} {p}/{i}: SSA ranks {r_ours}/{len(eight)} by mean total cost here "
             f"(best: {best.upper()}), {r_paper}/{len(paper_cost)} in the paper; ours {verdict} "
             f"the paper.")
        if best != "ssa":
            pv = mann_whitney(g["ssa"].total, g[best].total)
            s += f" SSA vs {best.upper()}: p = {_p(pv)}" + (
                " (significant at 5%)." if pv < 0.05 else " (not significant at 5%).")
        out.append(s)
    if paper_time:
        rt_ours = _rank(tim["ssa"], list(tim.values()))
        rt_paper = _rank(paper_time["ssa"], list(paper_time.values()))
        verdict = "agrees" if rt_ours == rt_paper else "disagrees"
        out.append(f"{m} {p}/{i}: SSA is {rt_ours}/{len(eight)} by time here, {rt_paper}/"
                   f"{len(paper_time)} in the paper: {verdict}. Equal budgets make the times "
                   f"differ only by each update rule's overhead.")
    succ = {a: float(g[a].success.mean()) for a in eight}
    failing = [a.upper() for a, s in succ.items() if s < 1.0]
    if failing:
        out.append(f"{m} {p}/{i}: not every run is collision-free and arrives "
                   f"(success < 100% for {', '.join(failing)}; SSA {100 * succ['ssa']:.0f}%)"
                   + ("; the paper reports collision-free paths for all algorithms on maps 1-3."
                      if m in ("map1", "map2", "map3") else
                      "; the paper reports SSA collision-free in all runs on map 4."
                      if m == "map4" else "."))
    return out


def build_tables(groups: dict) -> list[Table]:
    maps = sorted({k[0] for k in groups})
    tables = [table6(groups)] if "map2d" in maps else []
    tables += [table_map(groups, m) for m in maps if m != "map2d"]
    tables += [table_convergence(groups, m) for m in maps if m != "map2d"]
    return [t for t in tables if t is not None]


def write_report(groups: dict, out: Path, extra: list[str] | None = None) -> Path:
    """report.md with every table and statement, and one CSV per table."""
    tables = build_tables(groups)
    parts = ["# Saxena & Dewangan, Section 5, reproduced", ""] + (extra or []) + [""]
    for t in tables:
        t.write_csv(out)
        parts.append(t.markdown())
    path = out / "report.md"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
