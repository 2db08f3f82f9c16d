"""Tests of mcqcl.report.plots on a small synthetic study (no OpenCL needed)."""
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mcqcl import analysis
from mcqcl.report import plots
from mcqcl.errors import McqclValueError

# (sampler, randomize, error exponent p)
CELLS = [("random", "none", -0.5), ("sobol", "owen", -1.5)]
INTEGRAND = "genz oscillatory"     # space: exercises filename sanitizing
DS = (2, 3)
NS = [2**k for k in range(4, 11)]
TRIALS = 8


def _trials(seed=1):
    rng = np.random.default_rng(seed)
    rows = []
    for sampler, randomize, p in CELLS:
        for d in DS:
            for n in NS:
                err = n**p * rng.standard_normal(TRIALS)
                for t, e in enumerate(err):
                    rows.append(dict(sampler=sampler, randomize=randomize, integrand=INTEGRAND,
                                     d=d, n=n, trial=t, estimate=1.0 + e, exact=1.0, error=e,
                                     seconds=1e-7 * n * (1.0 + 0.1 * rng.random())))
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def study():
    trials = _trials()
    summary = analysis.summarize(trials)
    slopes = analysis.fit_slopes(trials, n_boot=200, seed=0)
    return trials, summary, slopes


def _legend_texts(fig):
    leg = fig.axes[0].get_legend()
    assert leg is not None
    return [t.get_text() for t in leg.get_texts()]


def test_write_study_plots_files(study, tmp_path):
    _, summary, slopes = study
    out = tmp_path / "plots" / "sub"
    paths = plots.write_study_plots(summary, slopes, out)
    expected = {f"{kind}_genz_oscillatory_d{d}.png"
                for kind in ("convergence", "work_precision") for d in DS}
    assert {p.name for p in paths} == expected
    for p in paths:
        assert p.parent == out
        data = p.read_bytes()
        assert data.startswith(b"\x89PNG")
        assert len(data) > 5000


def _cell_texts(texts):
    return [t for t in texts if "/" in t.split(":")[0]]


def test_convergence_axes_and_legend(study):
    _, summary, slopes = study
    fig = plots.convergence_plot(summary, slopes, integrand=INTEGRAND, d=2)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert ax.get_title() == f"{INTEGRAND}, d = 2, {TRIALS} trials"
    texts = _legend_texts(fig)
    assert len(_cell_texts(texts)) == len(CELLS)
    assert fig.axes[0].get_legend().get_title().get_text().startswith(
        "slope [95% bootstrap CI]")
    for sampler, randomize, _ in CELLS:
        row = slopes[(slopes.sampler == sampler) & (slopes.randomize == randomize)
                     & (slopes.d == 2)].iloc[0]
        label = (f"{sampler}/{randomize}: slope {row.slope:.2f} "
                 f"[{row.ci_low:.2f}, {row.ci_high:.2f}]")
        assert label in texts
    # reference slopes are drawn and labelled
    annotations = {t.get_text() for t in ax.texts}
    assert {"N^-1/2", "N^-1", "N^-3/2"} <= annotations
    # fitted slopes are close to the synthetic exponents
    for sampler, _, p in CELLS:
        s = slopes[(slopes.sampler == sampler) & (slopes.d == 2)].slope.iloc[0]
        assert abs(s - p) < 0.25


def test_legend_hides_no_data(study, tmp_path):
    _, summary, slopes = study
    for fig in (plots.convergence_plot(summary, slopes, integrand=INTEGRAND, d=2,
                                       path=tmp_path / "c.png"),
                plots.work_precision_plot(summary, integrand=INTEGRAND, d=2,
                                          path=tmp_path / "w.png")):
        ax = fig.axes[0]
        renderer = fig.canvas.get_renderer()
        legend_box = ax.get_legend().get_window_extent(renderer)
        axes_box = ax.get_window_extent(renderer)
        assert legend_box.y1 <= axes_box.y0          # entirely below the axes
        fig_box = fig.bbox
        assert legend_box.y0 >= fig_box.y0 and legend_box.x0 >= fig_box.x0 \
            and legend_box.x1 <= fig_box.x1          # and inside the figure


def test_theory_rates_drawn_per_cell(study):
    _, summary, slopes = study
    sl = slopes.copy()
    sl["theory_slope"] = np.where(sl.sampler == "random", -0.5, -1.5)
    fig = plots.convergence_plot(summary, sl, integrand=INTEGRAND, d=2)
    ax = fig.axes[0]
    dotted = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"
              and len(ln.get_xdata()) == 2]
    assert len(dotted) == len(CELLS)
    got = sorted(np.diff(np.log(ln.get_ydata())) / np.diff(np.log(ln.get_xdata()))
                 for ln in dotted)
    assert np.allclose(np.ravel(got), [-1.5, -0.5])
    texts = _legend_texts(fig)
    row = sl[(sl.sampler == "sobol") & (sl.d == 2)].iloc[0]
    assert (f"sobol/owen: slope {row.slope:.2f} [{row.ci_low:.2f}, {row.ci_high:.2f}], "
            "theory -1.50") in texts
    assert any(t.startswith("theory rate of each cell") for t in texts)
    # a cell without a theory rate gets no dotted line
    sl.loc[sl.sampler == "random", "theory_slope"] = np.nan
    ax = plots.convergence_plot(summary, sl, integrand=INTEGRAND, d=2).axes[0]
    assert len([ln for ln in ax.get_lines() if ln.get_linestyle() == ":"
                and len(ln.get_xdata()) == 2]) == 1


def test_titles_carry_parameters_and_trials(study):
    _, summary, slopes = study
    params = plots.integrand_params({"name": "g", "a": 5.0, "u": 0.5, "dims": [2]})
    assert params == "a = 5, u = 0.5"
    fig = plots.convergence_plot(summary, slopes, integrand=INTEGRAND, d=3, params=params)
    assert fig.axes[0].get_title() == f"{INTEGRAND} (a = 5, u = 0.5), d = 3, 8 trials"
    fig = plots.work_precision_plot(summary, integrand=INTEGRAND, d=3, params=params)
    assert fig.axes[0].get_title() == \
        f"{INTEGRAND} (a = 5, u = 0.5)\nd = 3, 8 trials: work-precision"
    assert plots.integrand_params({"name": "w", "expr": "x[0]  *  x[1]", "exact": 0.25}) \
        == "x[0] * x[1]"
    assert plots.integrand_params({"name": "s", "strategy": "bsdf",
                                   "scene": {"point": {}}}) == "strategy bsdf"
    mixed = summary.copy()
    mixed.loc[mixed.sampler == "random", "trials"] = 64
    assert plots.convergence_plot(mixed, slopes, integrand=INTEGRAND, d=2).axes[0] \
        .get_title().endswith("d = 2, 8–64 trials")


def test_legend_omits_nan_interval(study):
    _, summary, slopes = study
    sl = slopes.copy()
    sl.loc[sl.sampler == "random", ["ci_low", "ci_high"]] = np.nan
    texts = _legend_texts(plots.convergence_plot(summary, sl, integrand=INTEGRAND, d=3))
    row = sl[(sl.sampler == "random") & (sl.d == 3)].iloc[0]
    assert f"random/none: slope {row.slope:.2f}" in texts
    # without slopes the label is the bare cell name
    texts = _legend_texts(plots.convergence_plot(summary, None, integrand=INTEGRAND, d=3))
    assert sorted(texts) == ["random/none", "sobol/owen"]


def test_fit_window_shaded(study):
    trials, summary, _ = study
    slopes = analysis.fit_slopes(trials, n_min=64, n_boot=50)
    fig = plots.convergence_plot(summary, slopes, integrand=INTEGRAND, d=2)
    ax = fig.axes[0]
    assert len(ax.patches) == 1
    assert f"fit window N = 64 .. {NS[-1]}" in _legend_texts(fig)
    # full-range window: nothing shaded
    _, _, full = study
    fig = plots.convergence_plot(summary, full, integrand=INTEGRAND, d=2)
    assert len(fig.axes[0].patches) == 0
    assert not any(t.startswith("fit window") for t in _legend_texts(fig))


def test_zero_rmse_row(study, tmp_path):
    trials, _, _ = study
    tr = trials.copy()
    hit = (tr.sampler == "sobol") & (tr.d == 2) & (tr.n == NS[-1])
    tr.loc[hit, "error"] = 0.0
    tr.loc[hit, "estimate"] = 1.0
    # a whole cell of exact hits
    tr.loc[(tr.sampler == "random") & (tr.d == 3), "error"] = 0.0
    summary = analysis.summarize(tr)
    slopes = analysis.fit_slopes(tr, n_boot=50)
    assert (summary.rmse == 0).any()
    fig = plots.convergence_plot(summary, slopes, integrand=INTEGRAND, d=2,
                                 path=tmp_path / "c.png")
    sobol = [ln for ln in fig.axes[0].get_lines()
             if ln.get_label().startswith("sobol/owen")][0]
    assert len(sobol.get_xdata()) == len(NS) - 1
    paths = plots.write_study_plots(summary, slopes, tmp_path / "out")
    assert len(paths) == 4 and all(p.stat().st_size > 0 for p in paths)


def test_empty_selection_does_not_crash():
    trials = _trials()
    summary = analysis.summarize(trials)
    fig = plots.convergence_plot(summary, None, integrand="nope", d=2)
    assert fig.axes[0].get_legend() is None
    plots.work_precision_plot(summary, integrand="nope", d=2)


def test_work_precision(study):
    _, summary, _ = study
    fig = plots.work_precision_plot(summary, integrand=INTEGRAND, d=3)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert sorted(_legend_texts(fig)) == ["random/none", "sobol/owen"]
    for ln in ax.get_lines():
        assert len(ln.get_xdata()) == len(NS)


def test_point_set_plot(tmp_path):
    pts = np.random.default_rng(0).random((64, 2))
    path = tmp_path / "pts.png"
    fig = plots.point_set_plot(pts, path=path, title="random")
    ax = fig.axes[0]
    assert ax.get_xlim() == (0.0, 1.0) and ax.get_ylim() == (0.0, 1.0)
    assert len(ax.get_xticks(minor=True)) == 7       # 1/8 grid for n = 64
    assert path.read_bytes().startswith(b"\x89PNG")
    plots.point_set_plot(np.random.default_rng(1).random((10, 3)), dims=(1, 2))
    with pytest.raises(ValueError):
        plots.point_set_plot(pts, dims=(0, 2))


def test_sanitize():
    assert plots.safe_name("genz/oscillatory (a=1.5)") == "genz_oscillatory__a_1_5_"
    assert plots.safe_name("ok-name_1") == "ok-name_1"


def test_import_leaves_pyplot_alone():
    code = ("import sys, mcqcl.report.plots; "
            "assert 'matplotlib.pyplot' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_study_plots_in_worker_processes_are_the_same_files(study, tmp_path):
    # start_study_plots renders in spawned worker processes while the caller goes on;
    # the PNGs are byte for byte those drawn in this process
    _, summary, slopes = study
    inline = plots.write_study_plots(summary, slopes, tmp_path / "inline", workers=0)
    job = plots.start_study_plots(summary, slopes, tmp_path / "pool", workers=2)
    seen = []
    pooled = job.wait(on_plot=lambda k, n: seen.append((k, n)))
    assert [p.name for p in pooled] == [p.name for p in inline]
    assert seen == [(k, len(inline)) for k in range(1, len(inline) + 1)]
    for a, b in zip(inline, pooled):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_plot_workers(monkeypatch):
    monkeypatch.delenv("MCQCL_PLOT_WORKERS", raising=False)
    assert plots.plot_workers(2) == 0          # too few figures to pay for a process
    assert 1 <= plots.plot_workers(40) <= 4
    monkeypatch.setenv("MCQCL_PLOT_WORKERS", "0")
    assert plots.plot_workers(40) == 0
    monkeypatch.setenv("MCQCL_PLOT_WORKERS", "3")
    assert plots.plot_workers(40) == 3 and plots.plot_workers(2) == 2
    monkeypatch.setenv("MCQCL_PLOT_WORKERS", "many")
    with pytest.raises(McqclValueError, match="MCQCL_PLOT_WORKERS"):
        plots.plot_workers(40)


def test_importing_plots_does_not_import_matplotlib():
    code = ("import sys, mcqcl.report.plots, mcqcl.report; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cli_help_and_list_import_neither_matplotlib_nor_scipy():
    code = ("import sys, io, contextlib\n"
            "from mcqcl.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    main(['list'])\n"
            "    try:\n"
            "        main(['--help'])\n"
            "    except SystemExit:\n"
            "        pass\n"
            "heavy = [m for m in ('matplotlib', 'scipy') if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_script_without_a_main_guard_runs_its_study_once(tmp_path):
    # plot workers are started by multiprocessing, which runs the parent's __main__
    # again in each worker unless it is hidden: an unguarded script calling run_study
    # would run the study once more per worker, into the same directory
    import os
    import subprocess
    import sys

    marks = tmp_path / "marks.txt"
    script = tmp_path / "study_script.py"
    script.write_text(
        "import os, mcqcl\n"
        f"open({str(marks)!r}, 'a').write(f'{{os.getpid()}}\\n')\n"
        "mcqcl.run_study({'name': 's', 'seed': 1, 'trials': 2, 'n': [16, 32, 64],\n"
        "                 'dims': [2, 3], 'samplers': ['random', 'halton'],\n"
        "                 'integrands': [{'name': 'genz_gaussian', 'a': 2.0}]},\n"
        f"                {str(tmp_path / 'out')!r}, quiet=True)\n")
    env = dict(os.environ, MCQCL_PLOT_WORKERS="2")
    subprocess.run([sys.executable, str(script)], check=True, env=env, cwd=tmp_path,
                   timeout=600)
    assert len(marks.read_text().split()) == 1
    assert len(list((tmp_path / "out" / "plots").glob("*.png"))) == 4
