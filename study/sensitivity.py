"""K and budget, measured: success rate and cost against the number of free waypoints K and
against the evaluation budget, per algorithm and map, at the paper's longer setting.

The paper fixes K = 6. Its map 2 cannot be flown with so few bends: every vehicle's shortest
route there bends 12 times (study.reference.reference_bends), so at K = 6 every algorithm
ranks penalty values, whatever the budget. These sweeps show it: success against K (6 ... 14
and `auto`, each vehicle's reference bends) at the paper's budget, and against budgets of 1 to
100 times the paper's at K = 6 (population and iterations each scaled by the square root of
the factor, so a run keeps the paper's shape).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .paper import PAPER_ALGORITHMS
from .sweep import PAPER_SETTINGS, Task, make_tasks
from .tables import MARK_LEGEND, Table, _sd, mark

K_VALUES = (6, 8, 10, 12, 14)
BUDGETS = (1, 3, 10, 30, 100)
MAPS = ("map1", "map2", "map3", "map4")  # map2d (pop 150 x 500) is left out: 100 % at K = 6


def longest(m: str) -> tuple[int, int]:
    """The paper's longer setting of a map (Tables 11-14 use it)."""
    return max(PAPER_SETTINGS[m], key=lambda s: (s[1], s[0]))


def scaled(m: str, factor: float) -> tuple[int, int]:
    """(pop, iters) of `factor` times the paper's longer budget of map m."""
    p, i = longest(m)
    r = math.sqrt(factor)
    return max(2, round(p * r)), max(1, round(i * r))


def k_tasks(algorithms: Iterable[str], maps: Iterable[str], seeds: int,
            k_values: Sequence[int], auto: dict[str, tuple[int, ...]] | None = None) -> list[Task]:
    """Runs at the paper's longer setting for each K (and each map's per-vehicle `auto`)."""
    algorithms, maps = list(algorithms), [m for m in maps if m in MAPS]
    settings = {m: (longest(m),) for m in maps}
    out = []
    for k in k_values:
        out += make_tasks(algorithms, maps, seeds, k, settings=settings)
    if auto:
        out += make_tasks(algorithms, maps, seeds, {m: auto[m] for m in maps}, settings=settings)
    return out


def budget_tasks(algorithms: Iterable[str], maps: Iterable[str], seeds: int,
                 budgets: Sequence[float], k: int = 6) -> list[Task]:
    algorithms, maps = list(algorithms), [m for m in maps if m in MAPS]
    out = []
    for f in budgets:
        out += make_tasks(algorithms, maps, seeds, k, settings={m: (scaled(m, f),) for m in maps})
    return out


@dataclass(kw_only=True)
class Cell:
    success: np.ndarray  # (seeds, vehicles)
    total: np.ndarray  # (seeds,)
    nfev: int  # evaluations per vehicle and run


def cells(records: dict[str, dict], by: str) -> dict[tuple[str, str, object], Cell]:
    """(map, algorithm, K label or budget (pop, iters)) -> the runs, over seeds. by: "k" or
    "budget"."""
    raw = defaultdict(list)
    for rec in records.values():
        t = rec["task"]
        k = t["k"] if isinstance(t["k"], int) else "auto"
        x = k if by == "k" else (t["pop"], t["iters"])
        raw[(t["map"], t["algorithm"], x)].append(rec)
    out = {}
    for key, recs in raw.items():
        recs.sort(key=lambda r: r["task"]["seed"])
        out[key] = Cell(
            success=np.array([[v["success"] for v in r["vehicles"]] for r in recs]),
            total=np.array([sum(v["cost"] for v in r["vehicles"]) for r in recs]),
            nfev=int(recs[0]["vehicles"][0]["nfev"]))
    return out


def _size(setting: tuple[int, int]) -> int:
    return setting[0] * setting[1]


def _algs(keys) -> list[str]:
    present = {k[1] for k in keys}
    return [a for a in PAPER_ALGORITHMS if a in present] + sorted(present - set(PAPER_ALGORITHMS))


def _cell_text(c: Cell | None) -> str:
    if c is None:
        return "—"
    return f"{100 * c.success.mean():.0f}% · {c.total.mean():.0f}{mark(c.success)}"


def table_k(records: dict[str, dict], auto: dict[str, tuple[int, ...]] | None = None) -> Table | None:
    cs = cells(records, "k")
    if not cs:
        return None
    ks = sorted({k[2] for k in cs if k[2] != "auto"}) + (["auto"] if any(
        k[2] == "auto" for k in cs) else [])
    maps = [m for m in MAPS if any(k[0] == m for k in cs)]
    rows, csv_rows = [], []
    for m in maps:
        for a in _algs([k for k in cs if k[0] == m]):
            rows.append([m, a.upper()] + [_cell_text(cs.get((m, a, k))) for k in ks])
            for k in ks:
                c = cs.get((m, a, k))
                if c is not None:
                    csv_rows.append([m, a, k, len(c.total), c.success.mean(), c.total.mean(),
                                     _sd(c.total), mark(c.success)])
    notes = ["Cell: share of vehicle routes that are collision-free and arrive · mean total "
             "cost (sum over the vehicles), over seeds, at the paper's longer setting and "
             "budget. " + MARK_LEGEND]
    if auto:
        notes.append("auto = each vehicle's K is the bends of its reference shortest route: "
                     + "; ".join(f"{m} {list(auto[m])}" for m in maps if m in auto) + ".")
    notes += k_statements(cs, auto, _checks(auto, ks) if auto else {})
    n = len(next(iter(cs.values())).total)
    return Table(name="k_sweep", title=f"Success and cost against K (free waypoints), {n} seeds",
                 header=["Map", "Algorithm"] + [f"K = {k}" for k in ks], rows=rows,
                 csv_header=["map", "algorithm", "k", "seeds", "success_rate", "cost_mean",
                             "cost_std", "penalty_mark"], csv_rows=csv_rows, notes=notes)


def _checks(auto: dict, ks: list) -> dict[str, list[tuple[tuple | None, tuple | None]]]:
    """map -> per vehicle (K0-subsets of its reference bends that are valid, the bends
    themselves as a route) where a vehicle's route needs more bends than the smallest K."""
    from missions import load_map

    k0 = min(k for k in ks if k != "auto")
    out = {}
    for m, bends in auto.items():
        if m in MAPS and max(bends) > k0:
            w = load_map(m)
            out[m] = [(representable(w, v, k0), representable(w, v, b))
                      for v, b in enumerate(bends)]
    return out


def k_statements(cs: dict, auto: dict | None, checks: dict | None = None) -> list[str]:
    """Per map: the success at the paper's K, the first K where any algorithm succeeds, and
    whether the smallest K can make the reference route at all."""
    out = []
    for m in MAPS:
        keys = [k for k in cs if k[0] == m]
        if not keys:
            continue
        ks = sorted({k[2] for k in keys if k[2] != "auto"})
        best = {k: max(cs[kk].success.mean() for kk in keys if kk[2] == k) for k in ks}
        first = next((k for k in ks if best[k] > 0), None)
        s = f"{m}: at K = {ks[0]} the best algorithm's success is {100 * best[ks[0]]:.0f}%"
        s += (f"; no K up to {ks[-1]} gives any successful route" if first is None else
              f"; the first K with a successful route is {first} "
              f"(best success {100 * best[first]:.0f}%), at K = {ks[-1]} "
              f"{100 * best[ks[-1]]:.0f}%")
        if auto and m in auto:
            s += f". Its reference routes bend {', '.join(map(str, auto[m]))} times"
            a_best = [cs[kk].success.mean() for kk in keys if kk[2] == "auto"]
            if a_best:
                s += (f"; with K = auto (each vehicle's bends) the best success is "
                      f"{100 * max(a_best):.0f}%")
        chk = (checks or {}).get(m)
        if chk and all(c[0] is not None and c[1] is not None for c in chk):
            n_ok = sum(c[0][0] for c in chk)
            n_all = sum(c[0][1] for c in chk)
            own = sum(c[1][0] > 0 for c in chk)
            s += (f". Taken as K = {ks[0]} routes, {n_ok} of the {n_all} {ks[0]}-point subsets "
                  f"of the vehicles' reference bends are collision-free and arrive, while "
                  f"the bends themselves are a valid route for {own} of {len(chk)} vehicles "
                  f"at K = their bends")
            if n_ok == 0 and best[ks[0]] == 0:
                s += (f": K = {ks[0]} is too small for this map, the cause of 0% success at "
                      f"the paper's K whatever the budget (budget table), so every cost there "
                      f"ranks penalties. A larger K is needed but not enough from random "
                      f"initial populations at these budgets")
        out.append(s + ".")
    return out


def table_budget(records: dict[str, dict], k: int = 6) -> Table | None:
    cs = cells(records, "budget")
    if not cs:
        return None
    maps = [m for m in MAPS if any(kk[0] == m for kk in cs)]
    rows, csv_rows = [], []
    factors: dict[str, list[tuple[int, int]]] = {
        m: sorted({kk[2] for kk in cs if kk[0] == m}, key=lambda s: s[0] * s[1]) for m in maps}
    width = max(len(v) for v in factors.values())
    for m in maps:
        base = longest(m)[0] * longest(m)[1]
        for a in _algs([kk for kk in cs if kk[0] == m]):
            row = [m, a.upper()]
            for s in factors[m]:
                c = cs.get((m, a, s))
                row.append(f"{s[0]}×{s[1]} ({s[0] * s[1] / base:.0f}×): {_cell_text(c)}")
                if c is not None:
                    csv_rows.append([m, a, s[0], s[1], s[0] * s[1] / base, len(c.total),
                                     c.success.mean(), c.total.mean(), _sd(c.total),
                                     mark(c.success)])
            rows.append(row + [""] * (width - len(factors[m])))
    notes = [f"K = {k}. Cell: pop×iters (budget over the paper's longer setting): success · "
             f"mean total cost. " + MARK_LEGEND]
    for m in maps:
        top = factors[m][-1]
        base = longest(m)[0] * longest(m)[1]
        zero = [a.upper() for a in _algs([kk for kk in cs if kk[0] == m])
                if (m, a, top) in cs and cs[(m, a, top)].success.mean() == 0]
        if zero:
            notes.append(f"{m}: at {top[0] * top[1] / base:.0f}× the paper's budget "
                         f"{', '.join(zero)} still give 0% success.")
    return Table(name="budget_sweep", title=f"Success and cost against the budget (K = {k})",
                 header=["Map", "Algorithm"] + [f"budget {j + 1}" for j in range(width)],
                 rows=rows, csv_header=["map", "algorithm", "pop", "iters", "factor", "seeds",
                                        "success_rate", "cost_mean", "cost_std",
                                        "penalty_mark"], csv_rows=csv_rows, notes=notes)


def figure(k_records: dict, b_records: dict, out) -> object | None:
    """One figure: success and mean total cost against K (top) and against the budget
    (bottom), one panel per map, one line per algorithm; hollow markers = penalised."""
    from .figures import _plt, _save, colour

    ck, cb = cells(k_records, "k"), cells(b_records, "budget")
    maps = [m for m in MAPS if any(k[0] == m for k in list(ck) + list(cb))]
    if not maps:
        return None
    plt = _plt()
    fig, axes = plt.subplots(4, len(maps), figsize=(4.2 * len(maps), 13), squeeze=False)
    for j, m in enumerate(maps):
        base = longest(m)[0] * longest(m)[1]
        for rows, cs, xs_of, xlabel in (
            ((0, 1), ck, lambda c, m=m: sorted({k[2] for k in c if k[0] == m and k[2] != "auto"}),
             "K (free waypoints)"),
            ((2, 3), cb, lambda c, m=m: sorted({k[2] for k in c if k[0] == m}, key=_size),
             "budget × paper's"),
        ):
            xs = xs_of(cs)
            if not xs:
                axes[rows[0], j].axis("off")
                axes[rows[1], j].axis("off")
                continue
            xv = [x if isinstance(x, int) else x[0] * x[1] / base for x in xs]
            for a in _algs([k for k in cs if k[0] == m]):
                got = [(x, cs[(m, a, s)]) for x, s in zip(xv, xs) if (m, a, s) in cs]
                if not got:
                    continue
                x = [g[0] for g in got]
                succ = [100 * g[1].success.mean() for g in got]
                cost = [g[1].total.mean() for g in got]
                ok = [g[1].success.mean() == 1.0 for g in got]
                col = colour(a)
                axes[rows[0], j].plot(x, succ, "-o", color=col, label=a.upper(), ms=4)
                axes[rows[1], j].plot(x, cost, "-", color=col)
                for xx, cc, good in zip(x, cost, ok):
                    axes[rows[1], j].plot(xx, cc, "o", ms=5, color=col,
                                          mfc=col if good else "none")
            for r in rows:
                axes[r, j].set_xlabel(xlabel)
                if rows[0] == 2:
                    axes[r, j].set_xscale("log")
                    axes[r, j].minorticks_off()
                axes[r, j].set_xticks(xv, [f"{v:g}" for v in xv])
            axes[rows[0], j].set_ylim(-3, 103)
            axes[rows[0], j].set_ylabel("success [%]")
            axes[rows[1], j].set_ylabel("mean total cost")
            axes[rows[0], j].set_title(f"{m}: success vs {'K' if rows[0] == 0 else 'budget'}")
    axes[0, 0].legend(ncol=2, fontsize=7)
    fig.suptitle("Success and mean total cost against K (paper's budget) and against the budget "
                 "(K = 6)\nhollow marker = some or all runs penalised: that cost mixes in or "
                 "ranks penalty values", fontsize=10)
    return _save(fig, out / "fig_k_budget.png")


def representable(world, vehicle: int, k: int, limit: int = 5000) -> tuple[int, int] | None:
    """Can K waypoints taken from the reference route's bends make a valid route? Every
    k-subset of the bends (all of them if k >= bends, padded on the last leg) evaluated as a
    candidate of the K-waypoint route problem: (valid candidates, candidates), or None when
    the reference has no corners or there are more than `limit` subsets."""
    from itertools import combinations

    from planner.problem import RouteProblem

    from .reference import reference

    ref = reference(world, vehicle)
    if ref.corners is None:
        return None
    bends = ref.corners[1:-1]
    if math.comb(len(bends), min(k, len(bends))) > limit:
        return None
    if k >= len(bends):
        extra = ref.corners[-2] + (ref.corners[-1] - ref.corners[-2]) * np.linspace(
            0, 1, k - len(bends) + 2)[1:-1, None]
        X = np.vstack([bends, extra])[None] if len(bends) else extra[None]
    else:
        X = np.array([bends[list(c)] for c in combinations(range(len(bends)), k)])
    v = world.vehicles[vehicle]
    prob = RouteProblem(world, v.start, v.goal, k=k)
    terms = prob.terms(np.clip(X.reshape(len(X), -1), prob.lb, prob.ub))
    ok = (terms["gap"] == 0) & ~terms["collided"]
    return int(ok.sum()), len(X)
