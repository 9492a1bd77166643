"""The paper's figures from the sweep (matplotlib, Agg backend, PNG): Fig. 8 (time and average
best cost per algorithm, every map and setting), Fig. 9 (convergence per map) and Fig. 6c
(convergence on map2d). Spreads are quantile bands over seeds (25-75 %, median line), which
stay positive on log axes; penalised results are marked (hatched bars, hollow markers)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .paper import PAPER_ALGORITHMS

# one colour per algorithm everywhere (figures and the Rerun recording): matplotlib's tab10
COLOURS = {
    "ssa": "#d62728", "woa": "#1f77b4", "sca": "#ff7f0e", "gso": "#2ca02c", "pso": "#9467bd",
    "iba": "#8c564b", "bbo": "#e377c2", "gwo": "#7f7f7f", "hssa": "#17becf",
}
BAND = (25, 75)  # [%] quantiles of the bands and error bars


def colour(algorithm: str) -> str:
    return COLOURS.get(algorithm, "#bcbd22")


def rgb(algorithm: str) -> tuple[int, int, int]:
    h = colour(algorithm).lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    """Lay out, write the PNG (temp file + rename) and free the figure."""
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    tmp.replace(path)
    _plt().close(fig)
    return path


def _longest_setting(groups: dict, m: str) -> tuple[int, int] | None:
    s = sorted({k[1:3] for k in groups if k[0] == m}, key=lambda s: (s[1], s[0]))
    return s[-1] if s else None


def _algorithms(groups: dict) -> list[str]:
    present = {k[3] for k in groups}
    return [a for a in PAPER_ALGORITHMS if a in present] + sorted(present - set(PAPER_ALGORITHMS))


def _quantiles(x: np.ndarray, axis=0):
    lo, hi = np.percentile(x, BAND, axis=axis)
    return np.median(x, axis=axis), lo, hi


def figure8(groups: dict, out: Path) -> Path | None:
    """Bars per map, setting and algorithm: (a) overall time, (b) average best cost (mean over
    the vehicles): medians over seeds with 25-75 % quantile error bars, log axes. Hatched:
    some runs penalised; cross-hatched and pale: every run penalised (penalty values)."""
    maps = [m for m in ("map2d", "map1", "map2", "map3", "map4") if any(k[0] == m for k in groups)]
    if not maps:
        return None
    plt = _plt()
    from matplotlib.patches import Patch

    settings = [(m, p, i) for m in maps for (p, i) in sorted({k[1:3] for k in groups if k[0] == m})]
    algs = _algorithms(groups)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(max(10, 1.6 * len(settings)), 8.5))
    width = 0.8 / len(algs)
    x = np.arange(len(settings))
    for j, a in enumerate(algs):
        pos = x - 0.4 + (j + 0.5) * width
        for s, (m, p, i) in enumerate(settings):
            g = groups.get((m, p, i, a))
            if g is None:
                continue
            rate = float(g.success.mean())
            hatch = "" if rate == 1.0 else ("xxx" if rate == 0.0 else "//")
            alpha = 0.35 if rate == 0.0 else 1.0
            for ax, v in ((ax1, g.time), (ax2, g.cost.mean(axis=1))):
                med, lo, hi = _quantiles(v)
                ax.bar(pos[s], med, width, yerr=[[med - lo], [hi - med]], capsize=1.5,
                       color=colour(a), alpha=alpha, hatch=hatch, edgecolor="black", lw=0.3)
    labels = [f"{m}\n{p}/{i}" for m, p, i in settings]
    for ax, title, unit in ((ax1, "(a) Time taken", "overall CPU time [s]"),
                            (ax2, "(b) Average best cost", "mean over vehicles [map units]")):
        ax.set_xticks(x, labels)
        ax.set_title(title)
        ax.set_ylabel(unit)
        ax.set_yscale("log")
    handles = [Patch(color=colour(a), label=a.upper()) for a in algs] + [
        Patch(facecolor="white", edgecolor="black", hatch="//", label="some runs penalised"),
        Patch(facecolor="white", edgecolor="black", hatch="xxx",
              label="every run penalised (penalty values)")]
    ax2.legend(handles=handles, ncol=6, fontsize=7)
    fig.suptitle("Fig. 8: time and cost per algorithm, every map and setting (median, "
                 "25-75 % over seeds; every update as numpy)")
    return _save(fig, out / "fig8_time_cost.png")


def _convergence_axes(ax, groups: dict, m: str) -> None:
    p, i = _longest_setting(groups, m)
    for a in _algorithms(groups):
        g = groups.get((m, p, i, a))
        if g is None:
            continue
        per_seed = g.history.mean(axis=1)  # (seeds, iters): average over vehicles
        med, lo, hi = _quantiles(per_seed)
        it = np.arange(1, len(med) + 1)
        rate = float(g.success.mean())
        label = a.upper() + ("" if rate == 1.0 else " (penalised)" if rate == 0 else
                             f" ({100 * rate:.0f}% ok)")
        ax.plot(it, med, label=label, lw=1.8 if a == "ssa" else 1.0, color=colour(a),
                ls="-" if rate > 0 else ":")
        ax.fill_between(it, lo, hi, color=colour(a), alpha=0.12)
    ax.set_title(f"{m} (pop {p}, {i} iterations)")
    ax.set_xlabel("iteration")
    ax.set_ylabel("average best cost")
    _log_y(ax)


def _log_y(ax) -> None:
    """Log y axis with plain numbers on its ticks (no 2 x 10^2)."""
    from matplotlib.ticker import FormatStrFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))


def figure9(groups: dict, out: Path) -> Path | None:
    maps = [m for m in ("map1", "map2", "map3", "map4") if any(k[0] == m for k in groups)]
    if not maps:
        return None
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), squeeze=False)
    for ax, m in zip(axes.flat, maps, strict=False):
        _convergence_axes(ax, groups, m)
        ax.legend(ncol=2, fontsize=7)
    for ax in list(axes.flat)[len(maps):]:
        ax.axis("off")
    fig.suptitle("Fig. 9: convergence per map (median and 25-75 % over seeds; dotted = every "
                 "run penalised)")
    return _save(fig, out / "fig9_convergence.png")


def figure6c(groups: dict, out: Path) -> Path | None:
    if not any(k[0] == "map2d" for k in groups):
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _convergence_axes(ax, groups, "map2d")
    try:
        from .tables import reference_length

        ref = reference_length("map2d", 0)
    except Exception:  # noqa: BLE001 - the line is a guide only
        ref = None
    if ref is not None:
        ax.axhline(ref, color="black", lw=0.8, ls="--", label=f"optimum {ref:.2f}")
    ax.legend(ncol=3, fontsize=8)
    ax.set_title("Fig. 6c: map2d convergence (median, 25-75 % over seeds)")
    return _save(fig, out / "fig6c_map2d_convergence.png")


def convergence_curves(groups: dict) -> dict[str, dict[str, np.ndarray]]:
    """map -> algorithm -> mean best-cost curve (longest setting): the Tables 11-14 curve."""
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
