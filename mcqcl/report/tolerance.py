"""Integration to a tolerance in pictures and in report.md: seconds per tolerance,
coverage per criterion, the report's section."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd


def _label(r) -> str:
    return f"{r['tolerance']:g} {'abs' if r['tolerance_kind'] == 'absolute' else 'rel'}"


def write_tolerance_plots(summary: pd.DataFrame, plots: Path) -> list[Path]:
    """``tolerance_coverage.png`` (coverage and its 95% interval per cell and tolerance,
    one panel per criterion, the nominal level dashed) and, per integrand and d,
    ``tolerance_seconds_<integrand>_d<d>.png`` (measured median seconds per tolerance,
    one line per sampler and criterion)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # deferred: heavy
    from matplotlib.figure import Figure

    from ..report.plots import save_figure

    written = []
    crits = list(dict.fromkeys(summary["criterion"]))
    widest = int(summary["criterion"].value_counts().max())   # a panel's cells
    fig = Figure(figsize=(max(7.0, 0.22 * widest + 3), 3.2 * len(crits)))
    FigureCanvasAgg(fig)
    for k, crit in enumerate(crits):
        ax = fig.add_subplot(len(crits), 1, k + 1)
        g = summary[summary["criterion"] == crit].reset_index(drop=True)
        x = np.arange(len(g))
        cov = g["coverage"].to_numpy()
        err = [cov - g["coverage_low"].to_numpy(), g["coverage_high"].to_numpy() - cov]
        below = g["below_nominal"].astype(bool).to_numpy()
        ax.errorbar(x[~below], cov[~below], yerr=[e[~below] for e in err], fmt="o",
                    color="C0", capsize=2, label="coverage, 95% CI")
        ax.errorbar(x[below], cov[below], yerr=[e[below] for e in err], fmt="s",
                    color="C3", capsize=2, label="below nominal")
        for nominal in sorted(set(g["nominal"])):
            ax.axhline(nominal, color="k", ls="--", lw=0.8)
        ax.set_xticks(x)
        ax.set_xticklabels([f"{r['integrand']} d={r['d']} {r['sampler']}/{r['randomize']} "
                            f"{_label(r)}" for _, r in g.iterrows()], rotation=80,
                           fontsize=6)
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("coverage")
        ax.set_title(f"{crit}: share of runs with |error| <= tolerance")
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = plots / "tolerance_coverage.png"
    save_figure(fig, path)
    written.append(path)
    for (integrand, d), g in summary.groupby(["integrand", "d"], sort=False):
        fig = Figure(figsize=(7.0, 4.5))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        labels = list(dict.fromkeys(_label(r) for _, r in g.iterrows()))
        for i, (key, line) in enumerate(g.groupby(["sampler", "randomize", "criterion"],
                                                  sort=False)):
            xs = [labels.index(_label(r)) for _, r in line.iterrows()]
            ax.plot(xs, line["median_seconds"], marker="osD^v<>pX*h"[i % 10],
                    label="/".join(key))
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels)
        ax.set_yscale("log")
        ax.set_xlabel("tolerance")
        ax.set_ylabel("median seconds to stop (measured)")
        ax.set_title(f"{integrand}, d = {d}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        name = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(integrand))
        path = plots / f"tolerance_seconds_{name}_d{d}.png"
        save_figure(fig, path)
        written.append(path)
    return written


def _g(v, digits: int = 3) -> str:
    return "—" if v != v else f"{v:.{digits}g}"


def report_section(out: Path) -> list[str]:
    """report.md's 'Integration to a tolerance' section ([] without the files)."""
    path = Path(out) / "tolerance_summary.csv"
    if not path.exists():
        return []
    s = pd.read_csv(path)
    lines = ["## Integration to a tolerance", "",
             "Each criterion run `runs` times with independent randomizations "
             "(tolerance.csv). *coverage*: the share of runs whose true error is within "
             "the tolerance, with its 95% Clopper-Pearson interval; **below** marks an "
             "interval entirely below the nominal level 1 - alpha. n and seconds are "
             "medians, measured (not extrapolated); *n_max*: runs that hit the budget "
             "(their bound is what was reached). See docs/integrate.md for what each "
             "criterion assumes.", ""]
    if s.empty:
        return lines + ["No criterion applies to any cell.", ""]
    if (Path(out) / "plots" / "tolerance_coverage.png").exists():
        lines += ["![coverage per criterion](plots/tolerance_coverage.png)", ""]
    for (integrand, d), g in s.groupby(["integrand", "d"], sort=False):
        lines += [f"### {integrand}, d = {d}", "",
                  "| cell | criterion | tolerance | coverage [95% CI] | nominal | median n "
                  "| median s | median bound | n_max |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for _, r in g.iterrows():
            cell = f"{r['sampler']}/{r['randomize']}" + (
                "" if r["estimator"] == "mc" else f" [{r['estimator']}]")
            tol = f"{r['tolerance']:g} ({'abs' if r['tolerance_kind'] == 'absolute' else 'rel'})"
            cov = (f"{r['coverage']:.3f} [{r['coverage_low']:.3f}, {r['coverage_high']:.3f}]"
                   + (" **below**" if r["below_nominal"] else ""))
            lines.append(f"| {cell} | {r['criterion']} | {tol} | {cov} | "
                         f"{r['nominal']:g} | {_g(r['median_n'])} | "
                         f"{_g(r['median_seconds'])} | {_g(r['median_bound'])} | "
                         f"{int(r['stopped_by_n_max'])}/{int(r['runs'])} |")
        lines.append("")
        name = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(integrand))
        if (Path(out) / "plots" / f"tolerance_seconds_{name}_d{d}.png").exists():
            lines += [f"![seconds per tolerance](plots/tolerance_seconds_{name}_d{d}.png)",
                      ""]
    skip = Path(out) / "tolerance_skipped.csv"
    if skip.exists():
        k = pd.read_csv(skip)
        if not k.empty:
            reasons = sorted(set(k["reason"]))
            lines += [f"Not run ({len(k)} cell x criterion pairs): "
                      + "; ".join(reasons) + ".", ""]
    return lines
