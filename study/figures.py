"""The paper's figures from the sweep (matplotlib, Agg backend, PNG): Fig. 8 (time and average
best cost per algorithm), Fig. 9 (convergence per map) and Fig. 6c (convergence on map2d),
each as mean over seeds with a ± std band or error bars."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .paper import PAPER_ALGORITHMS


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    """Lay out, write the PNG and free the figure."""
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    _plt().close(fig)
    return path


def _longest_setting(groups: dict, m: str) -> tuple[int, int] | None:
    s = sorted({k[1:3] for k in groups if k[0] == m}, key=lambda s: (s[1], s[0]))
    return s[-1] if s else None


def _algorithms(groups: dict) -> list[str]:
    present = {k[3] for k in groups}
    return [a for a in PAPER_ALGORITHMS if a in present] + sorted(present - set(PAPER_ALGORITHMS))


def figure8(groups: dict, out: Path) -> Path | None:
    """Bars per map and algorithm: (a) overall time, (b) average best cost (mean of vehicles)."""
    maps = [m for m in ("map1", "map2", "map3", "map4") if any(k[0] == m for k in groups)]
    if not maps:
        return None
    plt = _plt()
    algs = _algorithms(groups)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.5))
    width = 0.8 / len(algs)
    x = np.arange(len(maps))
    for j, a in enumerate(algs):
        t_mean, t_std, c_mean, c_std = [], [], [], []
        for m in maps:
            p, i = _longest_setting(groups, m)
            g = groups.get((m, p, i, a))
            t = g.time if g is not None else np.array([np.nan])
            c = g.cost.mean(axis=1) if g is not None else np.array([np.nan])
            t_mean.append(t.mean())
            t_std.append(t.std())
            c_mean.append(c.mean())
            c_std.append(c.std())
        pos = x - 0.4 + (j + 0.5) * width
        ax1.bar(pos, t_mean, width, yerr=t_std, label=a.upper(), capsize=2)
        ax2.bar(pos, c_mean, width, yerr=c_std, label=a.upper(), capsize=2)
    labels = [f"{m}\n{_longest_setting(groups, m)[0]}/{_longest_setting(groups, m)[1]}"
              for m in maps]
    for ax, title, unit in ((ax1, "(a) Time taken", "overall time [s]"),
                            (ax2, "(b) Average best cost", "mean over vehicles [map units]")):
        ax.set_xticks(x, labels)
        ax.set_title(title)
        ax.set_ylabel(unit)
    ax2.legend(ncol=3, fontsize=8)
    fig.suptitle("Fig. 8: time and cost per algorithm (mean ± std over seeds)")
    return _save(fig, out / "fig8_time_cost.png")


def _convergence_axes(ax, groups: dict, m: str) -> None:
    p, i = _longest_setting(groups, m)
    for a in _algorithms(groups):
        g = groups.get((m, p, i, a))
        if g is None:
            continue
        per_seed = g.history.mean(axis=1)  # (seeds, iters): average over vehicles
        mean, std = per_seed.mean(axis=0), per_seed.std(axis=0)
        it = np.arange(1, len(mean) + 1)
        (line,) = ax.plot(it, mean, label=a.upper(), lw=1.8 if a == "ssa" else 1.0)
        ax.fill_between(it, mean - std, mean + std, color=line.get_color(), alpha=0.08)
    ax.set_title(f"{m} (pop {p}, {i} iterations)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("average best cost")


def figure9(groups: dict, out: Path) -> Path | None:
    maps = [m for m in ("map1", "map2", "map3", "map4") if any(k[0] == m for k in groups)]
    if not maps:
        return None
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), squeeze=False)
    for ax, m in zip(axes.flat, maps, strict=False):
        _convergence_axes(ax, groups, m)
    for ax in list(axes.flat)[len(maps):]:
        ax.axis("off")
    axes.flat[0].legend(ncol=3, fontsize=8)
    fig.suptitle("Fig. 9: convergence per map (mean ± std over seeds)")
    return _save(fig, out / "fig9_convergence.png")


def figure6c(groups: dict, out: Path) -> Path | None:
    if not any(k[0] == "map2d" for k in groups):
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _convergence_axes(ax, groups, "map2d")
    ax.set_yscale("log")
    ax.legend(ncol=3, fontsize=8)
    return _save(fig, out / "fig6c_map2d_convergence.png")


def convergence_curves(groups: dict) -> dict[str, dict[str, np.ndarray]]:
    """map -> algorithm -> mean best-cost curve (longest setting): what Fig. 9 draws."""
    curves: dict[str, dict[str, np.ndarray]] = {}
    for m in sorted({k[0] for k in groups}):
        p, i = _longest_setting(groups, m)
        for a in _algorithms(groups):
            g = groups.get((m, p, i, a))
            if g is not None:
                curves.setdefault(m, {})[a] = g.mean_curve
    return curves


def write_figures(groups: dict, out: Path) -> list[Path]:
    paths = [figure8(groups, out), figure9(groups, out), figure6c(groups, out)]
    return [p for p in paths if p is not None]
