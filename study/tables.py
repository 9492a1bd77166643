"""Statistics over the sweep's runs and the paper-shaped tables (Tables 6-14) in Markdown and
CSV, each with the paper's number beside ours and a plain statement where we disagree; the
average-rank table (Friedman, Nemenyi post-hoc) and the paper's own check (Eq. 15-16, its
anomalies).

Statistics: mean ± std over seeds (ddof = 1); p = two-sided Mann-Whitney U of SSA against
each peer, Holm-corrected over the family named in each table ("significant" means after
correction, at 5 %). Marks: † some runs of the cell are penalised (collide or stop short),
so its mean mixes route costs and penalties; ‡ every run is penalised: the value ranks
penalties, not routes."""

from __future__ import annotations

import csv
import functools
import logging
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .paper import (
    CONVERGENCE_ITERATIONS,
    EQ15_STATED,
    EQ16_STATED,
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
    def evals_per_s(self) -> float:
        """Evaluations per CPU second over all seeds (budget / time)."""
        t = float(self.time.sum())
        return float(self.nfev.sum()) / t if t > 0 else math.nan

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


MARK_SOME, MARK_ALL = "†", "‡"
MARK_LEGEND = ("† = some runs are penalised (collide or stop short of the goal), so the mean "
               "mixes route costs and penalties; ‡ = every run is penalised: the value ranks "
               "penalties, not routes.")


def mark(success) -> str:
    """'' if every run succeeded, † if some did not, ‡ if none did."""
    s = float(np.mean(success))
    return "" if s == 1.0 else (MARK_ALL if s == 0.0 else MARK_SOME)


def holm(pvalues: Sequence[float]) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values, in the input order (nan entries stay nan and are
    not counted in the family): p_(i) * (m - i + 1), made monotone, capped at 1."""
    p = np.asarray(pvalues, float)
    out = np.full(p.shape, math.nan)
    ok = ~np.isnan(p)
    q = p[ok]
    order = np.argsort(q, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate((len(q) - np.arange(len(q))) * q[order]))
    res = np.empty(len(q))
    res[order] = adj
    out[ok] = res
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


def _sd(x) -> float:
    """Sample standard deviation (ddof = 1); nan for a single value."""
    x = np.asarray(x, float)
    return float(np.std(x, ddof=1)) if x.size > 1 else math.nan


def _ms(x: np.ndarray, digits: int = 2) -> str:
    sd = _sd(x)
    return f"{np.mean(x):.{digits}f} ± " + ("—" if math.isnan(sd) else f"{sd:.{digits}f}")


def _pp(p: float, ph: float) -> str:
    """Raw and Holm p side by side; bold when significant after correction."""
    if math.isnan(p):
        return "—"
    txt = f"{_p(p)} / {_p(ph)}"
    return f"**{txt}**" if ph < 0.05 else txt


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


def _settings(groups: dict, m: str) -> list[tuple[int, int]]:
    return sorted({k[1:3] for k in groups if k[0] == m})


Tests = dict[tuple[str, int, int, str], tuple[float, float]]  # -> (p raw, p Holm)


def ssa_tests(groups: dict) -> Tests:
    """SSA against every other algorithm on total cost, in every setting of Tables 6-10:
    Mann-Whitney p, Holm-corrected over this whole family (all those tests of the report)."""
    keys = [k for k in sorted(groups) if k[3] != "ssa" and (*k[:3], "ssa") in groups]
    raw = [mann_whitney(groups[(*k[:3], "ssa")].total, groups[k].total) for k in keys]
    return dict(zip(keys, zip(raw, holm(raw).tolist(), strict=True), strict=True))


def _holm_note(tests: Tests) -> str:
    return (f"p = Mann-Whitney U of SSA's total cost against each algorithm's, raw / "
            f"Holm-corrected over all {len(tests)} such tests of Tables 6-10; bold = "
            f"significant at 5% after correction.")


def table6(groups: dict, tests: Tests) -> Table | None:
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
        pv, ph = tests.get((m, p, i, a), (math.nan, math.nan))
        lr = length_ratio(g)
        paper = TABLE6.get(a)
        rows.append([a.upper(), str(p), str(i), _ms(g.total, 4) + mark(g.success),
                     f"{g.total.min():.4f}", f"{100 * g.success.mean():.0f}%", _pp(pv, ph)]
                    + ([_f(lr, 4)] if has_ref else [])
                    + [_ms(g.time, 3), f"{g.evals_per_s / 1e3:.0f} k",
                       "—" if paper is None else f"{paper[0]:.4f}",
                       "—" if paper is None else f"{paper[1]:.4f}"])
        csv_rows.append([a, p, i, len(g.total), g.total.mean(), _sd(g.total), g.total.min(),
                         g.success.mean(), pv, lr, g.time.mean(), _sd(g.time),
                         paper[0] if paper else None, paper[1] if paper else None, ph,
                         g.evals_per_s, mark(g.success)])
    notes = _statements(groups, tests, m, p, i, algs, {a: v[0] for a, v in TABLE6.items()},
                        {a: v[1] for a, v in TABLE6.items()})
    notes.append(_holm_note(tests))
    ref = reference_length("map2d", 0)
    if ref is not None:
        notes.append(f"The shortest collision-free path is {ref:.4f} long; the paper's SSA "
                     f"reports a best cost of 7.9340.")
    n = len(ssa.total) if ssa is not None else len(groups[(m, p, i, algs[0])].total)
    header = (["Algorithm", "Pop", "Iter", f"Best cost, mean ± std ({n} seeds)", "Best",
               "Success", "p (SSA vs) raw / Holm"] + (["Length / ref"] if has_ref else [])
              + ["CPU time [s]", "Evaluations/s", "Paper best cost", "Paper time [units]"])
    csv_header = ["algorithm", "pop", "iters", "seeds", "cost_mean", "cost_std", "cost_best",
                  "success_rate", "p_ssa_vs", "length_over_ref", "time_mean", "time_std",
                  "paper_cost", "paper_time", "p_ssa_vs_holm", "evals_per_s", "penalty_mark"]
    return Table(name="table06_map2d", title="Table 6: static 2D map (map2d)", header=header,
                 rows=rows, csv_header=csv_header, csv_rows=csv_rows, notes=notes)


def table_map(groups: dict, m: str, tests: Tests) -> Table | None:
    settings = _settings(groups, m)
    if not settings:
        return None
    n_veh = next(g for k, g in groups.items() if k[0] == m).cost.shape[1]
    has_ref = all(reference_length(m, v) is not None for v in range(n_veh))
    rows, csv_rows, notes = [], [], []
    for p, i in settings:
        algs = _order(groups, m, p, i)
        paper = TABLES_7_10.get(m, {}).get((p, i), {})
        for a in algs:
            g = groups[(m, p, i, a)]
            pv, ph = tests.get((m, p, i, a), (math.nan, math.nan))
            lr = length_ratio(g)
            pc, pt = paper.get(a, (None, None))
            row = [a.upper(), str(p), str(i)]
            for v in range(n_veh):
                row += [_ms(g.cost[:, v], 1) + mark(g.success[:, v]),
                        "—" if pc is None else f"{pc[v]:g}"]
            row += [_ms(g.time, 3), "—" if pt is None else f"{pt:g}",
                    f"{g.evals_per_s / 1e3:.0f} k", f"{100 * g.success.mean():.0f}%",
                    _pp(pv, ph)] + ([_f(lr, 3)] if has_ref else [])
            rows.append(row)
            for v in range(n_veh):
                csv_rows.append([a, p, i, v + 1, len(g.total), g.cost[:, v].mean(),
                                 _sd(g.cost[:, v]), g.cost[:, v].min(),
                                 g.success[:, v].mean(), g.time.mean(), pv, lr,
                                 None if pc is None else pc[v], pt, ph, g.evals_per_s,
                                 mark(g.success[:, v])])
        notes += _statements(groups, tests, m, p, i, algs,
                             {a: sum(v[0]) for a, v in paper.items()},
                             {a: v[1] for a, v in paper.items()})
    header = ["Algorithm", "Pop", "Iter"]
    for v in range(n_veh):
        header += [f"UAV{v + 1} cost", "paper [cm]"]
    header += ["Overall CPU time [s]", "paper [s]", "Evaluations/s", "Success",
               "p (SSA vs, total) raw / Holm"]
    header += ["Length / ref"] if has_ref else []
    csv_header = ["algorithm", "pop", "iters", "vehicle", "seeds", "cost_mean", "cost_std",
                  "cost_best", "success_rate", "time_mean", "p_ssa_vs_total",
                  "length_over_ref", "paper_cost_cm", "paper_time_s", "p_ssa_vs_total_holm",
                  "evals_per_s", "penalty_mark"]
    t = TABLE_NUMBERS.get(m, ("?", "?"))[0]
    notes.append("Our costs are Eq. 12 in map units with our weights (README); the paper's are "
                 "'cm' with unstated weights from single runs, so compare ranks, not values.")
    notes += [_holm_note(tests), MARK_LEGEND]
    return Table(name=f"table{t:02d}_{m}" if isinstance(t, int) else f"table_{m}",
                 title=f"Table {t}: {m}, best cost per vehicle and overall time", header=header,
                 rows=rows, csv_header=csv_header, csv_rows=csv_rows, notes=notes)


def _per_seed_curves(g: Group) -> np.ndarray:
    """(seeds, iters): each seed's best cost per iteration, averaged over vehicles."""
    return g.history.mean(axis=1)


def table_convergence(groups: dict, m: str) -> Table | None:
    settings = sorted({k[1:3] for k in groups if k[0] == m}, key=lambda s: (s[1], s[0]))
    if not settings:
        return None
    p, i = settings[-1]  # the longer run, as the paper's Tables 11-14 (iterations to 35)
    algs = _order(groups, m, p, i)
    its = [it for it in CONVERGENCE_ITERATIONS if it <= i]
    paper = TABLES_11_14.get(m, {})
    seeds = {a: _per_seed_curves(groups[(m, p, i, a)]) for a in algs}
    curves = {a: c.mean(axis=0) for a, c in seeds.items()}
    # SSA against each peer at every reported iteration: one Holm family per table
    keys = [(a, it) for it in its for a in algs if a != "ssa" and "ssa" in seeds]
    raw = [mann_whitney(seeds["ssa"][:, it - 1], seeds[a][:, it - 1]) for a, it in keys]
    tests = dict(zip(keys, zip(raw, holm(raw).tolist(), strict=True), strict=True))
    header = ["Iteration"]
    for a in algs:
        g = groups[(m, p, i, a)]
        header += [a.upper() + mark(g.success), "paper"] + (
            [] if a == "ssa" or "ssa" not in seeds else [f"p SSA vs {a.upper()} raw / Holm"])
    rows, csv_rows = [], []
    for k, it in enumerate(its):
        row = [str(it)]
        for a in algs:
            pv = paper.get(a)
            x = seeds[a][:, it - 1]
            t = tests.get((a, it))
            row += [_ms(x, 2), "—" if pv is None else f"{pv[k]:.2f}"]
            row += [] if t is None else [_pp(*t)]
            csv_rows.append([a, p, i, it, float(x.mean()), None if pv is None else pv[k],
                             _sd(x), len(x), t[0] if t else None, t[1] if t else None])
        rows.append(row)
    rows.append(["success (final)"] + sum(
        ([f"{100 * groups[(m, p, i, a)].success.mean():.0f}%", ""]
         + ([] if a == "ssa" or "ssa" not in seeds else [""]) for a in algs), []))
    notes = [f"Mean ± std (ddof = 1) over {len(next(iter(seeds.values())))} seeds of the "
             f"best cost averaged over the vehicles; p = Mann-Whitney of SSA against each "
             f"peer at that iteration, Holm-corrected over the {len(keys)} tests of this "
             f"table; bold = significant after correction. A mark on the algorithm: its final "
             f"routes are penalised in some (†) or all (‡) runs, so its curve tracks penalty "
             f"values."]
    last = its[-1] if its else None
    if last is not None and "ssa" in curves:
        ours = sorted((curves[a][last - 1], a) for a in algs if a in PAPER_ALGORITHMS)
        theirs = sorted((v[CONVERGENCE_ITERATIONS.index(last)], a) for a, v in paper.items())
        our_best, their_best = ours[0][1], theirs[0][1] if theirs else None
        verdict = "agrees" if our_best == their_best else "disagrees"
        s = (f"At iteration {last} the lowest average best cost among the paper's eight "
             f"is {our_best.upper()} here and {str(their_best).upper()} in the paper: "
             f"our result {verdict}.")
        if our_best != "ssa" and (our_best, last) in tests:
            ph = tests[(our_best, last)][1]
            s += (f" SSA vs {our_best.upper()} there: Holm p = {_p(ph)} ("
                  + ("significant)." if ph < 0.05 else "not significant)."))
        notes.append(s)
    t = TABLE_NUMBERS.get(m, ("?", "?"))[1]
    return Table(name=f"table{t:02d}_{m}_convergence" if isinstance(t, int) else f"conv_{m}",
                 title=f"Table {t}: {m}, average best cost per iteration (pop {p}, {i} iterations)",
                 header=header, rows=rows,
                 csv_header=["algorithm", "pop", "iters", "iteration", "avg_best_cost",
                             "paper_cm", "std", "seeds", "p_ssa_vs", "p_ssa_vs_holm"],
                 csv_rows=csv_rows, notes=notes)


def _statements(groups, tests, m, p, i, algs, paper_cost: dict, paper_time: dict) -> list[str]:
    """Plain sentences: where SSA ranks in cost, time and success, ours against the paper."""
    eight = [a for a in algs if a in PAPER_ALGORITHMS]
    if "ssa" not in eight:
        return []
    g = {a: groups[(m, p, i, a)] for a in eight}
    cost = {a: float(g[a].total.mean()) for a in eight}
    tim = {a: float(g[a].time.mean()) for a in eight}
    succ = {a: float(g[a].success.mean()) for a in eight}
    out = []
    if not any(succ.values()):
        out.append(f"{m} {p}/{i}: {MARK_ALL} no run of any algorithm gives a collision-free "
                   f"route that arrives: every cost here is a penalty value, so the ranks "
                   f"below rank penalties, not routes (see the K table for the cause).")
    r_ours = _rank(cost["ssa"], list(cost.values()))
    best = min(cost, key=cost.get)
    if paper_cost:
        r_paper = _rank(paper_cost["ssa"], list(paper_cost.values()))
        verdict = "agrees with" if r_ours == r_paper else "disagrees with"
        s = (f"{m} {p}/{i}: SSA ranks {r_ours}/{len(eight)} by mean total cost here "
             f"(best: {best.upper()}), {r_paper}/{len(paper_cost)} in the paper; ours {verdict} "
             f"the paper.")
        if best != "ssa":
            pv, ph = tests.get((m, p, i, best), (math.nan, math.nan))
            s += (f" SSA vs {best.upper()}: p = {_p(pv)}, Holm-corrected {_p(ph)}"
                  + (" (significant at 5% after correction)." if ph < 0.05 else
                     " (not significant at 5% after correction).")
                  + ("" if succ[best] == 1.0 and succ["ssa"] == 1.0 else
                     f" {MARK_SOME if succ[best] or succ['ssa'] else MARK_ALL} The totals "
                     f"include penalised runs."))
        out.append(s)
    if paper_time:
        rt_ours = _rank(tim["ssa"], list(tim.values()))
        rt_paper = _rank(paper_time["ssa"], list(paper_time.values()))
        verdict = "agrees" if rt_ours == rt_paper else "disagrees"
        eps = {a: g[a].evals_per_s for a in eight}
        out.append(f"{m} {p}/{i}: SSA is {rt_ours}/{len(eight)} by time here, {rt_paper}/"
                   f"{len(paper_time)} in the paper: {verdict}. Every update runs as numpy "
                   f"and the budgets are equal, so times differ by each update rule's "
                   f"overhead: {min(eps.values()) / 1e3:.0f}-{max(eps.values()) / 1e3:.0f} k "
                   f"evaluations/s (SSA {eps['ssa'] / 1e3:.0f} k).")
    failing = [a.upper() for a, s in succ.items() if s < 1.0]
    if failing:
        out.append(f"{m} {p}/{i}: not every run is collision-free and arrives "
                   f"(success < 100% for {', '.join(failing)}; SSA {100 * succ['ssa']:.0f}%)"
                   + ("; the paper reports collision-free paths for all algorithms on maps 1-3."
                      if m in ("map1", "map2", "map3") else
                      "; the paper reports SSA collision-free in all runs on map 4."
                      if m == "map4" else "."))
    return out


# ---- all algorithms at once: Friedman over blocks (seed, vehicle), Nemenyi post-hoc ------

@dataclass(kw_only=True)
class Ranking:
    setting: tuple[str, int, int]
    algorithms: list[str]
    mean_rank: np.ndarray  # (algorithms,) 1 = best
    blocks: int
    chi2: float
    p: float
    cd: float  # Nemenyi critical difference of mean ranks at 5 %
    pairs: dict[tuple[str, str], float]  # Nemenyi p of every pair
    success: np.ndarray  # (algorithms,) success rate


def friedman(groups: dict, m: str, p: int, i: int) -> Ranking | None:
    """Friedman test of all algorithms of one setting, each (seed, vehicle) a block (each
    vehicle is its own route problem; seeds replicate it), with the Nemenyi post-hoc
    (Demšar, JMLR 7, 2006: studentized range, infinite degrees of freedom)."""
    from scipy.stats import friedmanchisquare, rankdata, studentized_range

    algs = _order(groups, m, p, i)
    if len(algs) < 3:
        return None
    n = min(len(groups[(m, p, i, a)].cost) for a in algs)
    Y = np.column_stack([groups[(m, p, i, a)].cost[:n].ravel() for a in algs])
    k, N = len(algs), len(Y)
    if N < 2:
        return None
    if np.all(Y == Y[:, :1]):
        chi2, pv = 0.0, 1.0
    else:
        chi2, pv = (float(x) for x in friedmanchisquare(*Y.T))
    R = rankdata(Y, axis=1).mean(axis=0)
    se = math.sqrt(k * (k + 1) / (6.0 * N))
    q = float(studentized_range.ppf(0.95, k, np.inf)) / math.sqrt(2)
    pairs = {}
    for a in range(k):
        for b in range(a + 1, k):
            z = abs(R[a] - R[b]) / se
            pairs[(algs[a], algs[b])] = float(studentized_range.sf(z * math.sqrt(2), k, np.inf))
    succ = np.array([groups[(m, p, i, a)].success.mean() for a in algs])
    return Ranking(setting=(m, p, i), algorithms=algs, mean_rank=R, blocks=N, chi2=chi2,
                   p=pv, cd=q * se, pairs=pairs, success=succ)


def table_ranks(groups: dict) -> tuple[Table, Table] | None:
    """The average-rank table (one row per setting) and all pairwise post-hoc p-values."""
    ranks = [r for m in sorted({k[0] for k in groups}) for (p, i) in _settings(groups, m)
             if (r := friedman(groups, m, p, i)) is not None]
    if not ranks:
        return None
    algs = [a for a in PAPER_ALGORITHMS if any(a in r.algorithms for r in ranks)]
    algs += sorted({a for r in ranks for a in r.algorithms} - set(algs))
    rows, csv_rows, pair_rows = [], [], []
    for r in ranks:
        m, p, i = r.setting
        best = r.algorithms[int(np.argmin(r.mean_rank))]
        tied = [a for a in r.algorithms if a == best
                or r.pairs.get((a, best), r.pairs.get((best, a), 0.0)) >= 0.05]
        cells = []
        for a in algs:
            if a not in r.algorithms:
                cells.append("—")
                continue
            j = r.algorithms.index(a)
            cell = f"{r.mean_rank[j]:.2f}" + mark(r.success[j])
            cells.append(f"**{cell}**" if a == best else cell)
            csv_rows.append([m, p, i, a, r.mean_rank[j], r.success[j], r.blocks, r.chi2, r.p,
                             r.cd])
        rows.append([f"{m} {p}/{i}"] + cells + [
            f"{r.chi2:.1f}", _p(r.p), f"{r.cd:.2f}",
            ", ".join(a.upper() for a in tied) if r.p < 0.05 else "all (Friedman n.s.)"])
        pair_rows += [[m, p, i, a, b, pv] for (a, b), pv in r.pairs.items()]
    mean_over = {a: np.mean([r.mean_rank[r.algorithms.index(a)] for r in ranks
                             if a in r.algorithms]) for a in algs}
    rows.append(["mean over settings"] + [f"{mean_over[a]:.2f}" for a in algs] + ["", "", "", ""])
    header = (["Setting"] + [a.upper() for a in algs]
              + ["Friedman χ²", "p", "Nemenyi CD",
                 "not significantly different from the best (Nemenyi, 5%)"])
    notes = [f"Mean rank of each algorithm's best cost (1 = best), blocks = (seed, vehicle) "
             f"pairs ({ranks[0].blocks} in the first setting); Friedman over all algorithms "
             f"per setting; post-hoc Nemenyi: two mean ranks differ at 5% when they are more "
             f"than CD apart (every pair's p in posthoc_nemenyi.csv).", MARK_LEGEND]
    t1 = Table(name="ranks", title="Average ranks over all algorithms (Friedman, Nemenyi)",
               header=header, rows=rows, notes=notes,
               csv_header=["map", "pop", "iters", "algorithm", "mean_rank", "success_rate",
                           "blocks", "friedman_chi2", "friedman_p", "nemenyi_cd"],
               csv_rows=csv_rows)
    t2 = Table(name="posthoc_nemenyi", title="", header=[], rows=[], notes=[],
               csv_header=["map", "pop", "iters", "a", "b", "p_nemenyi"], csv_rows=pair_rows)
    return t1, t2


# ---- the paper checked: Eq. 15-16 and its anomalies ---------------------------------------

def eq15_16(costs: dict, times: dict, fifth: bool) -> tuple[dict, dict]:
    """Per map: Eq. 15 (cost, with or without its 1/5 factor) and Eq. 16 (time) improvement
    of SSA over GWO [%], averaged over the map's settings. costs/times: map -> setting ->
    algorithm -> total cost / time."""
    c_out, t_out = {}, {}
    for m in costs:
        cs = [(v["gwo"] - v["ssa"]) / v["gwo"] * 100 * (0.2 if fifth else 1.0)
              for v in costs[m].values()]
        ts = [(v["gwo"] - v["ssa"]) / v["gwo"] * 100 for v in times[m].values()]
        c_out[m], t_out[m] = float(np.mean(cs)), float(np.mean(ts))
    return c_out, t_out


def paper_anomalies() -> list[str]:
    """Rows of the paper's Tables 7-10 that repeat another row: a whole row across the two
    settings of a map, or an overall time that appears again in another map's table."""
    out = []
    for m, by in TABLES_7_10.items():
        (s1, r1), (s2, r2) = sorted(by.items())
        for a in r1:
            if r1[a] == r2[a]:
                out.append(f"Table {TABLE_NUMBERS[m][0]} ({m}): {a.upper()}'s {s2[0]}/{s2[1]} "
                           f"row repeats its {s1[0]}/{s1[1]} row exactly (costs {r1[a][0]}, "
                           f"time {r1[a][1]} s).")
    seen: dict[float, tuple[str, tuple[int, int], str]] = {}
    for m, by in TABLES_7_10.items():
        for s, row in sorted(by.items()):
            for a, (_, t) in row.items():
                if t in seen and seen[t][0] != m:
                    m0, s0, a0 = seen[t]
                    out.append(f"Table {TABLE_NUMBERS[m][0]} ({m}) {a.upper()} {s[0]}/{s[1]}: "
                               f"time {t} s repeats Table {TABLE_NUMBERS[m0][0]} ({m0}) "
                               f"{a0.upper()} {s0[0]}/{s0[1]}.")
                seen.setdefault(t, (m, s, a))
    return out


def table_paper_check(groups: dict) -> Table:
    paper_c = {m: {s: {a: float(sum(v[0])) for a, v in r.items()} for s, r in by.items()}
               for m, by in TABLES_7_10.items()}
    paper_t = {m: {s: {a: v[1] for a, v in r.items()} for s, r in by.items()}
               for m, by in TABLES_7_10.items()}
    pc5, pt = eq15_16(paper_c, paper_t, fifth=True)
    pc1, _ = eq15_16(paper_c, paper_t, fifth=False)
    ours_c, ours_t = {}, {}
    for m in TABLES_7_10:
        for p, i in _settings(groups, m):
            if (m, p, i, "ssa") in groups and (m, p, i, "gwo") in groups:
                ours_c.setdefault(m, {})[(p, i)] = {
                    a: float(groups[(m, p, i, a)].total.mean()) for a in ("ssa", "gwo")}
                ours_t.setdefault(m, {})[(p, i)] = {
                    a: float(groups[(m, p, i, a)].time.mean()) for a in ("ssa", "gwo")}
    oc5, ot = eq15_16(ours_c, ours_t, fifth=True)
    oc1, _ = eq15_16(ours_c, ours_t, fifth=False)
    rows, csv_rows = [], []
    for m in list(TABLES_7_10) + ["average"]:
        def val(d, m=m):
            if m == "average":
                return float(np.mean(list(d.values()))) if d else math.nan
            return d.get(m, math.nan)
        r = [EQ15_STATED.get(m, math.nan), val(pc5), val(pc1), val(oc5), val(oc1),
             EQ16_STATED.get(m, math.nan), val(pt), val(ot)]
        rows.append([m] + [_f(x, 3) for x in r])
        csv_rows.append([m] + r)
    notes = [f"Eq. 15 from the paper's own Tables 7-10 gives {val(pc1, 'average'):.2f} % only "
             f"without its 1/5 factor ({val(pc5, 'average'):.2f} % with it); the paper states "
             f"{EQ15_STATED['average']} %. Eq. 16 from its tables gives "
             f"{val(pt, 'average'):.3f} % (stated {EQ16_STATED['average']} %)."
             if TABLES_7_10 else ""]
    if ours_c:
        notes.append("Ours: the same equations on our mean totals and mean CPU times (maps "
                     "that ran); positive = SSA better than GWO.")
    notes += ["Anomalies in the paper's tables: " + a for a in paper_anomalies()]
    header = ["Map", "Eq. 15 stated [%]", "paper's tables, with 1/5", "paper's tables, without",
              "ours, with 1/5", "ours, without", "Eq. 16 stated [%]", "paper's tables",
              "ours"]
    return Table(name="paper_check", title="The paper checked: Eq. 15-16 (SSA vs GWO)",
                 header=header, rows=rows, notes=notes,
                 csv_header=["map", "eq15_stated", "eq15_paper_fifth", "eq15_paper",
                             "eq15_ours_fifth", "eq15_ours", "eq16_stated", "eq16_paper",
                             "eq16_ours"], csv_rows=csv_rows)


def build_tables(groups: dict) -> list[Table]:
    maps = sorted({k[0] for k in groups})
    tests = ssa_tests(groups)
    tables = [table6(groups, tests)] if "map2d" in maps else []
    tables += [table_map(groups, m, tests) for m in maps if m != "map2d"]
    tables += [table_convergence(groups, m) for m in maps if m != "map2d"]
    ranks = table_ranks(groups)
    tables += list(ranks) if ranks else []
    tables.append(table_paper_check(groups))
    return [t for t in tables if t is not None]


def write_report(groups: dict, out: Path, extra: list[str] | None = None,
                 more: Sequence[Table] = ()) -> Path:
    """report.md with every table and statement, and one CSV per table (`more`: further
    tables, e.g. the K and budget sweeps)."""
    tables = build_tables(groups) + list(more)
    tests = ssa_tests(groups)
    raw = np.array([p for p, _ in tests.values()])
    corr = np.array([h for _, h in tests.values()])
    parts = ["# Saxena & Dewangan, Section 5, reproduced", ""] + (extra or []) + [""]
    if len(raw):
        parts += [f"SSA against each other algorithm over Tables 6-10: {len(raw)} tests, "
                  f"{int(np.sum(raw < 0.05))} with p < 0.05, {int(np.sum(corr < 0.05))} "
                  f"significant after Holm's correction over all {len(raw)}.", ""]
    for t in tables:
        t.write_csv(out)
        if t.title:
            parts.append(t.markdown())
    path = out / "report.md"
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text("\n".join(parts), encoding="utf-8")
    tmp.replace(path)
    return path
