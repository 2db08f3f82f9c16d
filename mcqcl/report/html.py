"""``report.html``: a study's results as one self-contained web page.

:func:`build_html_report` reads what report.md reads (:func:`mcqcl.report.read_results`:
run.json, study.yaml, the CSVs) plus the PNGs in ``plots/``, and writes one file with
nothing outside it: the CSS and the JavaScript are inline and the plots are embedded as
base64 PNG data, so the page opens from a CI artifact, a mail or a laptop with no network.

Order: the verdict first (PASS/FAIL, "k of n expectations hold", each failing
expectation with links to its cells' plots), then the tables -- slopes beside theory with
statuses, accuracy vs time, variance reduction, point-set quality, crossover -- each
sortable (click a column header) and filterable (the search box above it), then the
convergence and work-precision plots per integrand and d (anchors
``#plots-<integrand>-d<d>``), then the run's metadata. Numbers are formatted as in
report.md. Written with the standard library only (:mod:`html`, :mod:`base64`).
"""
from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

from . import markdown as rp
from ..analysis import as_flag
from ..analysis.check import describe_cell, summary_line, verdicts
from ..results.store import atomic_write_text

HTML_NAME = "report.html"


# ---- small pieces ---------------------------------------------------------------------
def _e(v) -> str:
    return html.escape(rp.plain_text(v), quote=True)


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _anchor(integrand, d) -> str:
    return f"plots-{rp.safe_name(integrand)}-d{rp.safe_name(rp.fmt_d(d))}"


def _cell_name(key: tuple, with_estimator: bool) -> str:
    text = key[0] if key[1] == "none" else f"{key[0]}/{key[1]}"
    return text + (f" · {key[4]}" if with_estimator else "")


def _td(display: str, sort=None, cls: str = "") -> dict:
    """A table cell: ``display`` is HTML already; ``sort`` a number or text to sort by."""
    return {"html": display, "sort": sort, "cls": cls}


def _num_td(v, text: str | None = None, cls: str = "num") -> dict:
    x = _num(v)
    return _td(html.escape(text if text is not None else rp.number_text(x)),
               x if math.isfinite(x) else None, cls)


def _table(tid: str, header: list[str], rows: list[tuple[list[dict], str]],
           caption: str = "", numeric: set[int] | None = None,
           toggle: str | None = None) -> str:
    """A sortable, filterable table; ``rows`` are (cells, row class)."""
    numeric = numeric or set()
    head = "".join(
        f'<th scope="col" data-col="{j}"{" class=num" if j in numeric else ""} '
        f'title="sort by {_e(h)}">{_e(h)}</th>' for j, h in enumerate(header))
    body = []
    for cells, cls in rows:
        tds = []
        for c in cells:
            sort = c["sort"]
            attr = ""
            if isinstance(sort, (int, float)) and not isinstance(sort, bool):
                attr = f' data-sort="{sort!r}"'
            elif sort is not None:
                attr = f' data-sort="{_e(sort)}"'
            klass = f' class="{c["cls"]}"' if c["cls"] else ""
            tds.append(f"<td{klass}{attr}>{c['html']}</td>")
        body.append(f'<tr{f" class={chr(34)}{cls}{chr(34)}" if cls else ""}>'
                    + "".join(tds) + "</tr>")
    tools = (f'<div class="tools"><input type="search" data-filter="{tid}" '
             f'placeholder="filter rows (text)" aria-label="filter {tid}">')
    if toggle:
        tools += (f' <label><input type="checkbox" data-only="{tid}"> {_e(toggle)}'
                  "</label>")
    tools += f' <span class="count" id="{tid}-count">{len(rows)} rows</span></div>'
    cap = f"<caption>{caption}</caption>" if caption else ""
    return (f'{tools}<div class="scroll"><table id="{tid}" class="data">{cap}<thead><tr>'
            f"{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>")


def _image(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{_e(alt)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(alt)}</figcaption></figure>")


# ---- sections -------------------------------------------------------------------------
def _verdict(res: dict, vs: list[dict]) -> str:
    study = res["study"]
    parts = ['<section id="verdict"><h2>Verdict</h2>']
    if not study.expect:
        return parts[0] + '<p class="verdict none">No expectations in this study ' \
                          "(<code>expect:</code>).</p></section>"
    if not vs:
        return parts[0] + '<p class="verdict none">The expectations could not be checked ' \
                          "(no slopes.csv).</p></section>"
    ok = all(v["passed"] for v in vs)
    parts.append(f'<p class="verdict {"pass" if ok else "fail"}" id="verdict-line">'
                 f'<b>{"PASS" if ok else "FAIL"}</b>: {_e(summary_line(vs))}</p>')
    failing = [v for v in vs if not v["passed"]]
    if failing:
        parts.append('<ul class="failing">')
        for v in failing:
            items = []
            for c in v["results"]:
                if c["passed"]:
                    continue
                text = _e(describe_cell(c))
                if c.get("integrand") is not None and c.get("d") is not None:
                    text = (f'<a href="#{_anchor(c["integrand"], c["d"])}">{text}</a>')
                items.append(f"<li>{text}</li>")
            parts.append(f'<li id="expectation-{v["number"]}">'
                         f'<b>expectation {v["number"]}</b>: {_e(v["selector"])}: '
                         f'{_e(v["condition"])} &mdash; {v["cells_passed"]} of '
                         f'{v["cells"]} cells pass<ul>{"".join(items[:12])}'
                         f'{"<li>...</li>" if len(items) > 12 else ""}</ul></li>')
        parts.append("</ul>")
    rows = []
    for v in vs:
        links = sorted({(c["integrand"], c["d"]) for c in v["results"]
                        if c.get("integrand") is not None and c.get("d") is not None},
                       key=lambda g: (str(g[0]), g[1]))
        where = ", ".join(f'<a href="#{_anchor(i, d)}">{_e(i)}, d = {d}</a>'
                          for i, d in links)
        slopes = [c["slope"] for c in v["results"] if c["slope"] is not None]
        seen = (f"{min(slopes):.2f} .. {max(slopes):.2f}" if len(slopes) > 1 else
                f"{slopes[0]:.2f}" if slopes else rp.DASH)
        rows.append(([_td(str(v["number"]), v["number"], "num"),
                      _td(_e(v["selector"])), _td(_e(v["condition"])),
                      _td(f'{v["cells_passed"]}/{v["cells"]}', v["cells_passed"], "num"),
                      _td(f'<span class="badge {"pass" if v["passed"] else "fail"}">'
                          f'{"PASS" if v["passed"] else "FAIL"}</span>',
                          "PASS" if v["passed"] else "FAIL"),
                      _td(_e(seen)), _td(where)], "" if v["passed"] else "fail"))
    parts.append("<h3>Expectations</h3>")
    parts.append(_table("expectations", ["#", "selector", "condition", "cells passed",
                                         "result", "slope(s)", "plots"], rows,
                        numeric={0, 3}, toggle="failing only"))
    return "".join(parts) + "</section>"


def _slopes(res: dict) -> str:
    slopes, summary, study = res["slopes"], res["summary"], res["study"]
    if slopes is None or slopes.empty:
        return ""
    last: dict = {}
    if summary is not None and "n" in summary.columns:
        for _, r in summary.iterrows():
            k = rp.cell_key(r)
            if k not in last or _num(r["n"]) > _num(last[k]["n"]):
                last[k] = r
    rows = []
    for integrand, d in rp.study_groups([slopes], study):
        for _, r in rp.in_study_order(rp.in_group(slopes, integrand, d), study).iterrows():
            k = rp.cell_key(r)
            v = res["verdicts"].get(k)
            lr = last.get(k)
            label = _cell_name(k, res["with_estimator"])
            quantity = rp.plain_text(r.get("quantity")) if "quantity" in r else ""
            if quantity:   # a kind study: a row per cell and quantity
                label += f" · {quantity}"
            if k in res["estimated"]:
                label += " †"
            s, lo, hi = _num(r.get("slope")), _num(r.get("ci_low")), _num(r.get("ci_high"))
            status = rp.status_text(r)
            flagged = status not in ("ok", rp.DASH) or v is False
            theory = rp.short_text(r.get("theory"), 80)
            ws = _num(r.get("window_slope"))
            if math.isfinite(ws):
                theory += f"; {ws:.2f} over the window"
            rel = lr.get("rel_rmse") if lr is not None else math.nan
            rows.append(([
                _td(_e(integrand)), _num_td(d, d),
                _td(f'<a href="#{_anchor(integrand, d)}">{_e(label)}</a>', label),
                _num_td(s, rp.slope_text(s)),
                _td(_e(f"[{rp.slope_text(lo)}, {rp.slope_text(hi)}]")
                    if math.isfinite(lo) else rp.DASH, lo if math.isfinite(lo) else None,
                    "nowrap"),
                _num_td(r.get("theory_slope"), rp.slope_text(r.get("theory_slope"))),
                _td(_e(theory), None, "theory"),
                _td(f'<span class="status {"warn" if status not in ("ok", rp.DASH) else ""}">'
                    f"{_e(status)}</span>", status, "status"),
                _td({True: '<span class="badge pass">PASS</span>',
                     False: '<span class="badge fail">FAIL</span>'}.get(v, ""),
                    {True: "PASS", False: "FAIL"}.get(v, "")),
                _num_td(lr.get("n") if lr is not None else math.nan,
                        rp.n_text(lr.get("n")) if lr is not None else rp.DASH),
                _num_td(rel),
                _td(_e(rp.short_text(r.get("note"), 140)), None, "note")],
                ("fail " if v is False else "") + ("flagged" if flagged else "")))
    note = ("Slope of log RMSE on log N over the fit window with its 95% bootstrap "
            "interval; theory is the rate expected for the cell (RMSE ~ N^p); rel. RMSE "
            "at the largest N. A cell links to its plots.")
    if res["estimated"]:
        note += " † error against an estimated reference (a long reference run)."
    return ('<section id="slopes"><h2>Convergence: slopes vs theory</h2>'
            f"<p>{_e(note)}</p>"
            + _table("slopes-table", ["integrand", "d", "cell", "slope", "95% CI",
                                      "theory slope", "theory", "status", "expect",
                                      "N max", "rel. RMSE", "note"], rows,
                     numeric={1, 3, 5, 9, 10}, toggle="failing or flagged only")
            + "</section>")


def _accuracy(res: dict) -> str:
    acc, study = res["accuracy"], res["study"]
    need = {"target_rmse", "seconds_needed", "integrand", "d"}
    if acc is None or acc.empty or not need <= set(acc.columns):
        return ""
    rows, best = [], {}
    measured = {}
    for _, r in acc.iterrows():
        sec = _num(r["seconds_needed"])
        if math.isfinite(sec):
            g = (rp.plain_text(r["integrand"]), rp.fmt_d(r["d"]), _num(r["target_rmse"]))
            real = not as_flag(r.get("extrapolated"))
            cand = measured.setdefault(g, {True: [], False: []})
            cand[real].append((sec, rp.cell_key(r)))
    for g, cand in measured.items():
        pool = cand[True] or cand[False]
        best[g] = min(pool)[1]
    for integrand, d in rp.study_groups([acc], study):
        grp = rp.in_study_order(rp.in_group(acc, integrand, d), study)
        for _, r in grp.iterrows():
            k = rp.cell_key(r)
            t, sec, n = _num(r["target_rmse"]), _num(r["seconds_needed"]), _num(r.get("n_needed"))
            extra = bool(as_flag(r.get("extrapolated")))
            fastest = best.get((integrand, d, t)) == k
            text = rp.seconds_text(sec) if math.isfinite(sec) else rp.DASH
            rows.append(([
                _td(_e(integrand)), _num_td(d, d),
                _td(_e(_cell_name(k, res["with_estimator"]))),
                _num_td(t), _td(("<b>" + _e(text) + "</b>") if fastest else _e(text),
                                sec if math.isfinite(sec) else None, "num"),
                _num_td(n, rp.n_text(n, ceil=True) if math.isfinite(n) else rp.DASH),
                _td("yes" if extra else "", "yes" if extra else ""),
                _td(_e(rp.short_text(r.get("note"))))], "best" if fastest else ""))
    return ('<section id="accuracy"><h2>Accuracy vs time</h2><p>Seconds per estimate that '
            "each cell needs for an RMSE target, and the N; extrapolated: from the fitted "
            "slope beyond the measured N. In bold the fastest cell per target (among the "
            "measured values when there are any).</p>"
            + _table("accuracy-table", ["integrand", "d", "cell", "target RMSE", "seconds",
                                        "N needed", "extrapolated", "note"], rows,
                     numeric={1, 3, 4, 5}) + "</section>")


def _variance(res: dict) -> str:
    var, study = res["variance"], res["study"]
    need = {"integrand", "d", "n", "variance_ratio", "baseline"}
    if var is None or var.empty or not need <= set(var.columns):
        return ""
    rows = []
    for integrand, d in rp.study_groups([var], study):
        grp = rp.in_group(var, integrand, d)
        by_cell: dict = {}
        for _, r in grp.iterrows():
            by_cell.setdefault(rp.cell_key(r), set()).add(_num(r["n"]))
        common = set.intersection(*by_cell.values()) if by_cell else set()
        if not common:
            continue
        n_star = max(common)
        sel = rp.in_study_order(grp[grp["n"].map(_num) == n_star], study)
        for _, r in sel.iterrows():
            k = rp.cell_key(r)
            base = rp.plain_text(r.get("baseline"))
            if not base or base == "/".join((k[0], k[1], k[4])):
                continue
            lo, hi = _num(r.get("ratio_ci_low")), _num(r.get("ratio_ci_high"))
            ci = (f"[{rp.number_text(lo)}, {rp.number_text(hi)}]"
                  if math.isfinite(lo) and math.isfinite(hi) else rp.DASH)
            rows.append(([_td(_e(integrand)), _num_td(d, d), _num_td(n_star, rp.n_text(n_star)),
                          _td(_e(_cell_name(k, res["with_estimator"]))),
                          _num_td(r.get("trials"), rp.n_text(r.get("trials"))),
                          _num_td(r.get("variance")), _num_td(r.get("variance_ratio")),
                          _td(_e(ci), lo if math.isfinite(lo) else None),
                          _num_td(r.get("efficiency_ratio")), _td(_e(base))], ""))
    if not rows:
        return ""
    return ('<section id="variance"><h2>Variance reduction</h2><p>Variance over trials '
            "relative to the baseline (plain MC) at the largest N every cell of the group "
            "has, with its 95% bootstrap interval; efficiency ratio &gt; 1: cheaper per "
            "unit accuracy.</p>"
            + _table("variance-table", ["integrand", "d", "N", "cell", "trials", "variance",
                                        "ratio", "95% CI", "efficiency ratio", "baseline"],
                     rows, numeric={1, 2, 4, 5, 6, 8}) + "</section>")


def _quality(res: dict) -> str:
    qs = res["quality_slopes"]
    need = {"sampler", "d", "metric", "slope"}
    if qs is None or qs.empty or not need <= set(qs.columns):
        return ""
    rows = []
    for _, r in qs.iterrows():
        k = rp.cell_key(r)
        s, lo, hi = _num(r.get("slope")), _num(r.get("ci_low")), _num(r.get("ci_high"))
        rows.append(([_td(_e(_cell_name(k, False))), _num_td(r.get("d"), rp.fmt_d(r.get("d"))),
                      _td(_e(r.get("metric"))), _num_td(s, rp.slope_text(s)),
                      _td(_e(f"[{rp.slope_text(lo)}, {rp.slope_text(hi)}]")
                          if math.isfinite(lo) else rp.DASH)], ""))
    figs = "".join(_image(p, f"{p.stem.replace('discrepancy_', '')} discrepancy vs N")
                   for p in sorted((res["out"] / "plots").glob("discrepancy_*.png")))
    return ('<section id="quality"><h2>Point-set quality</h2><p>Slope of the mean '
            "discrepancy over trials on N, with its 95% interval.</p>"
            + _table("quality-table", ["point set", "d", "metric", "slope", "95% CI"], rows,
                     numeric={1, 3})
            + (f'<div class="figs">{figs}</div>' if figs else "") + "</section>")


def _crossover(res: dict) -> str:
    cross, study = res["crossover"], res["study"]
    need = {"integrand", "d", "sampler", "n_crossover"}
    if cross is None or cross.empty or not need <= set(cross.columns):
        return ""
    rows = []
    for integrand, d in rp.study_groups([cross], study):
        for _, r in rp.in_study_order(rp.in_group(cross, integrand, d), study).iterrows():
            n = _num(r.get("n_crossover"))
            if not math.isfinite(n) and not rp.plain_text(r.get("note")):
                continue
            text = rp.n_text(n) + (" *" if math.isfinite(n) and as_flag(
                r.get("extrapolated")) else "")
            rows.append(([_td(_e(integrand)), _num_td(d, d),
                          _td(_e(_cell_name(rp.cell_key(r), res["with_estimator"]))),
                          _num_td(r.get("baseline_slope"), rp.slope_text(r.get("baseline_slope"))),
                          _num_td(r.get("slope"), rp.slope_text(r.get("slope"))),
                          _num_td(n, text), _td(_e(rp.short_text(r.get("note"))))], ""))
    if not rows:
        return ""
    return ('<section id="crossover"><h2>Crossover with plain MC</h2><p>N where '
            "<code>random</code>'s RMSE crosses each other cell's (* from the fitted power "
            "laws, beyond the measured N).</p>"
            + _table("crossover-table", ["integrand", "d", "cell", "MC slope", "slope",
                                         "N crossover", "note"], rows, numeric={1, 3, 4, 5})
            + "</section>")


def _plots(res: dict) -> str:
    out, study = res["out"], res["study"]
    groups = rp.study_groups([res["slopes"], res["summary"]], study)
    parts = []
    for integrand, d in groups:
        stem = f"{rp.safe_name(integrand)}_d{rp.safe_name(d)}"
        figs = []
        for kind, what in (("convergence", "RMSE vs N"), ("work_precision", "RMSE vs seconds"),
                           ("chains", "IAT vs acceptance rate")):
            p = out / "plots" / f"{kind}_{stem}.png"
            if p.is_file():
                figs.append(_image(p, f"{integrand}, d = {d}: {what}"))
        if figs:
            parts.append(f'<section class="group" id="{_anchor(integrand, d)}">'
                         f"<h3>{_e(integrand)}, d = {_e(d)}</h3>"
                         f'<div class="figs">{"".join(figs)}</div></section>')
    if not parts:
        return ""
    nav = " · ".join(f'<a href="#{_anchor(i, d)}">{_e(i)}, d = {_e(d)}</a>'
                     for i, d in groups)
    return (f'<section id="plots"><h2>Plots</h2><p class="nav">{nav}</p>'
            + "".join(parts) + "</section>")


def _metadata(res: dict) -> str:
    run, study = res["run"], res["study"]
    facts = [("study", study.name or res["out"].name),
             ("status", rp.plain_text(run.get("status")) or "unknown (no run.json)"),
             ("mcqcl", rp.plain_text(run.get("mcqcl_version"))),
             ("kernels", rp.plain_text(run.get("kernels_version"))),
             ("seed", rp.plain_text(run.get("seed", study.data.get("seed")))),
             ("start", rp.plain_text(run.get("start"))), ("end", rp.plain_text(run.get("end"))),
             ("seconds", rp.number_text(run.get("seconds"))
              if run.get("seconds") is not None else ""),
             ("cells", rp.plain_text(run.get("cells"))),
             ("resumed", "yes" if run.get("resumed") else ""),
             ("python", rp.plain_text(run.get("python"))),
             ("platform", rp.plain_text(run.get("platform")))]
    devices = run.get("devices") or ([run["device"]] if run.get("device") else [])
    for i, dev in enumerate(devices[:8]):
        if isinstance(dev, dict):
            text = ", ".join(x for x in [rp.plain_text(dev.get("device")),
                                         rp.plain_text(dev.get("platform_version")
                                                       or dev.get("platform")),
                                         f"{dev['compute_units']} compute units"
                                         if dev.get("compute_units") else ""] if x)
        else:
            text = rp.plain_text(dev)
        facts.append((f"device {i}" if len(devices) > 1 else "device", text))
    executor = run.get("executor")
    if isinstance(executor, dict) and executor.get("type") not in (None, "local"):
        facts.append(("executor", f"{executor.get('type')} "
                                  f"{rp.plain_text(executor.get('address'))}".strip()))
    items = "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in facts if v)
    return f'<section id="run"><h2>Run</h2><dl class="meta">{items}</dl></section>'


_CSS = """
:root{--fg:#1d2330;--muted:#5b6475;--line:#d9dee7;--pass:#1a7f37;--fail:#c62828;
--passbg:#e6f4ea;--failbg:#fdecea;--warn:#8a5a00;--head:#f3f5f9}
*{box-sizing:border-box}
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;color:var(--fg);
margin:0 auto;max-width:1400px;padding:16px 24px 48px}
h1{font-size:24px;margin:8px 0 4px}h2{font-size:19px;margin:28px 0 8px;
border-bottom:1px solid var(--line);padding-bottom:4px}h3{font-size:16px;margin:18px 0 6px}
p{margin:6px 0}a{color:#0b57d0;text-decoration:none}a:hover{text-decoration:underline}
code{background:var(--head);padding:0 3px;border-radius:3px}
nav.toc{color:var(--muted);margin:4px 0 10px}nav.toc a{margin-right:12px}
.verdict{font-size:17px;padding:10px 14px;border-radius:6px;margin:10px 0}
.verdict.pass{background:var(--passbg);color:var(--pass);border:1px solid #b7dfc2}
.verdict.fail{background:var(--failbg);color:var(--fail);border:1px solid #f3b8b3}
.verdict.none{background:var(--head);color:var(--muted)}
ul.failing{margin:8px 0 12px;padding-left:22px}ul.failing>li{margin:6px 0}
ul.failing ul{margin:2px 0;padding-left:18px;color:var(--muted)}
.tools{margin:6px 0;display:flex;gap:10px;align-items:center;flex-wrap:wrap}
.tools input[type=search]{padding:4px 8px;border:1px solid var(--line);border-radius:4px;
min-width:260px;font:inherit}.count{color:var(--muted)}
.scroll{overflow-x:auto;max-width:100%}
table.data{border-collapse:collapse;font-size:13px;min-width:60%}
table.data th,table.data td{border:1px solid var(--line);padding:3px 7px;vertical-align:top;
text-align:left}
table.data th{background:var(--head);cursor:pointer;user-select:none;white-space:nowrap;
position:sticky;top:0}
table.data th.num,table.data td.num{text-align:right;white-space:nowrap}
table.data th[aria-sort=ascending]::after{content:" \\25B2";font-size:10px}
table.data th[aria-sort=descending]::after{content:" \\25BC";font-size:10px}
table.data tbody tr:nth-child(even){background:#fafbfd}
table.data tr.fail td{background:var(--failbg)}
table.data tr.best td{font-weight:600}
table.data td.nowrap{white-space:nowrap}
table.data td.theory{min-width:15ch}table.data td.note{min-width:24ch}
table.data td.status{min-width:13ch}
.badge{display:inline-block;padding:0 6px;border-radius:3px;font-weight:600;font-size:12px}
.badge.pass{background:var(--passbg);color:var(--pass)}
.badge.fail{background:var(--failbg);color:var(--fail)}
.status.warn{color:var(--warn);font-weight:600}
.figs{display:flex;flex-wrap:wrap;gap:12px}
figure{margin:0;flex:1 1 560px;max-width:700px}
figure img{width:100%;height:auto;border:1px solid var(--line);border-radius:4px}
figcaption{color:var(--muted);font-size:12px}
section.group{scroll-margin-top:8px}section.group:target h3{background:#fff6d6}
dl.meta{display:grid;grid-template-columns:max-content 1fr;gap:2px 14px;margin:6px 0}
dl.meta dt{color:var(--muted)}dl.meta dd{margin:0;word-break:break-word}
.desc{color:var(--muted);max-width:100ch}
"""

_JS = """
(function(){
  function key(td){
    var s = td.getAttribute('data-sort');
    if (s === null) s = td.textContent.trim();
    var x = parseFloat(s);
    return (s !== '' && isFinite(x) && String(x) !== 'NaN' && /^[-+0-9.eE]+$/.test(s))
      ? {n: x} : {t: s.toLowerCase()};
  }
  function cmp(a, b){
    var ea = a.n === undefined && a.t === '', eb = b.n === undefined && b.t === '';
    if (ea || eb) return ea - eb;                       /* blanks last */
    if (a.n !== undefined && b.n !== undefined) return a.n - b.n;
    if (a.n !== undefined) return -1;
    if (b.n !== undefined) return 1;
    return a.t < b.t ? -1 : a.t > b.t ? 1 : 0;
  }
  function sortBy(table, col, th){
    var dir = th.getAttribute('aria-sort') === 'ascending' ? -1 : 1;
    table.querySelectorAll('th').forEach(function(h){ h.removeAttribute('aria-sort'); });
    th.setAttribute('aria-sort', dir > 0 ? 'ascending' : 'descending');
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.forEach(function(r, i){ r._i = i; });
    rows.sort(function(a, b){
      return dir * cmp(key(a.cells[col]), key(b.cells[col])) || a._i - b._i;
    });
    rows.forEach(function(r){ body.appendChild(r); });
  }
  function refilter(id){
    var table = document.getElementById(id);
    var box = document.querySelector('input[data-filter="' + id + '"]');
    var only = document.querySelector('input[data-only="' + id + '"]');
    var words = (box ? box.value : '').toLowerCase().split(/\\s+/).filter(Boolean);
    var shown = 0, rows = table.tBodies[0].rows;
    for (var i = 0; i < rows.length; i++){
      var text = rows[i].textContent.toLowerCase();
      var ok = words.every(function(w){ return text.indexOf(w) >= 0; });
      if (ok && only && only.checked)
        ok = /\\b(fail|flagged)\\b/.test(rows[i].className);
      rows[i].hidden = !ok;
      shown += ok;
    }
    var count = document.getElementById(id + '-count');
    if (count) count.textContent = shown === rows.length ? rows.length + ' rows'
                                   : shown + ' of ' + rows.length + ' rows';
  }
  document.querySelectorAll('table.data').forEach(function(table){
    table.querySelectorAll('thead th').forEach(function(th, col){
      th.addEventListener('click', function(){ sortBy(table, col, th); });
    });
  });
  document.querySelectorAll('input[data-filter]').forEach(function(box){
    box.addEventListener('input', function(){ refilter(box.getAttribute('data-filter')); });
  });
  document.querySelectorAll('input[data-only]').forEach(function(box){
    box.addEventListener('change', function(){ refilter(box.getAttribute('data-only')); });
  });
})();
"""


def build_html_report(out) -> str:
    """The text of ``<out>/report.html`` (see the module docstring)."""
    res = rp.read_results(out)
    study, run = res["study"], res["run"]
    vs = verdicts(res["checks"]) if res["checks"] is not None else []
    name = study.name or res["out"].name
    sections = [_verdict(res, vs), _slopes(res), _accuracy(res), _variance(res),
                _quality(res), _crossover(res), _plots(res), _metadata(res)]
    toc_names = {"verdict": "Verdict", "slopes": "Slopes", "accuracy": "Accuracy vs time",
                 "variance": "Variance", "quality": "Quality", "crossover": "Crossover",
                 "plots": "Plots", "run": "Run"}
    toc = " ".join(f'<a href="#{k}">{v}</a>' for k, v in toc_names.items()
                   if any(s.startswith(f'<section id="{k}"') for s in sections))
    status = rp.plain_text(run.get("status")) or "unknown"
    warn = ("" if status == "complete" else
            f'<p class="verdict none">The run\'s status is <code>{_e(status)}</code>: the '
            "tables may be incomplete.</p>")
    desc = (f'<p class="desc">{_e(study.description.strip())}</p>'
            if study.description else "")
    meta = json.dumps({"study": name, "status": status,
                       "expectations": len(vs), "holding": sum(v["passed"] for v in vs)}).replace("</", "<\\/")
    return ("<!DOCTYPE html>\n"
            f'<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>mcqcl report: {_e(name)}</title>"
            f'<script type="application/json" id="mcqcl-summary">{meta}</script>'
            f"<style>{_CSS}</style></head><body>"
            f"<h1>Report: {_e(name)}</h1>{desc}"
            f'<nav class="toc">{toc}</nav>{warn}'
            + "".join(s for s in sections if s)
            + f"<script>{_JS}</script></body></html>\n")


def write_html_report(out) -> Path:
    """Write ``<out>/report.html`` atomically; returns its path."""
    out = Path(out)
    path = out / HTML_NAME
    atomic_write_text(path, build_html_report(out))
    return path


def write_reports(out) -> None:
    """report.md and report.html of a finished run in ``out``, each on its own: a
    failure here must not cost the results, so it is a warning on stderr."""
    import sys

    out = Path(out)
    for name, write in (("report.md", rp.write_report), ("report.html", write_html_report)):
        try:
            write(out)
        except Exception as exc:
            print(f"mcqcl: warning: {out / name} not written: {exc!r}", file=sys.stderr)


__all__ = ["HTML_NAME", "build_html_report", "write_html_report", "write_reports"]
