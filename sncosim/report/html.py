"""The HTML report of a results folder: self-contained files (inline CSS, SVG and JS, no CDN).

    DIR/report.html                  Table I, fallback causes (Fig. 6), stress per adversary kind
                                     (issue #13; with adversary columns), checkpoints (Fig. 3),
                                     per-scenario and per-scene tables
    DIR/report/scenes/<cell>.html    a page per cell with an event and per cell of a few sampled
                                     scenes (others on demand: `sncosim report DIR --scene ID`):
                                     bird's-eye view with a step scrubber, timeline of speed,
                                     fallback decisions and events, the command that reproduces it

This module only renders: the numbers come from :mod:`sncosim.report.tables` (pandas) and
everything is read from the results folder only, through :mod:`sncosim.report.scene_data`
(results.parquet, manifest.json, maps/, traces/, plans/), so a moved or copied folder re-reports
without a rerun. Figures carry ``data-*`` attributes with the exact numbers (tests compare them
with results.parquet).
"""

from __future__ import annotations

import functools
import html
import json
import math
import os
from collections.abc import Iterable
from pathlib import Path

import pandas as pd

from sncosim.files import atomic_write_text
from sncosim.metrics.distance import METERS_PER_MILE
from sncosim.metrics.registry import EVENT_NAMES
from sncosim.planners.registry import FALLBACK_SUFFIX
from sncosim.report import plots, stress
from sncosim.report.fallback_causes import SECTIONS as CAUSE_SECTIONS
from sncosim.report.fallback_causes import fallback_cause_tables
from sncosim.report.formatting import fmt, pct, pct_interval, pval
from sncosim.report.plots import _num
from sncosim.report.reproduce import reproduce_command
from sncosim.report.scene_data import MapIndex, index_map, inside, read_manifest, read_map, read_results, scene_data
from sncosim.report.tables import (
    EVENT_TITLES,
    REFERENCE_PLANNER,
    checkpoint_table,
    failed_cells,
    fallback_causes,
    fallback_rows,
    fallback_table,
    page_cells,
    pair_comparison,
    pairwise_comparisons,
    planner_order,
    rate_of,
    scenario_table,
    table_one,
)

TEMPLATES = Path(__file__).resolve().parent / "templates"
SCENES_DIR = "report/scenes"  # scene pages, relative to the results folder
SAMPLE_SCENES = 5  # scenes without an event whose cells get a page anyway (tables.page_cells)


def esc(v) -> str:
    return html.escape(str(v), quote=True)


@functools.cache
def _template(name: str) -> str:
    return (TEMPLATES / name).read_text()


# ------------------------------------------------------------------ Table I


def table_one_html(df: pd.DataFrame) -> str:
    rates, pairs = table_one(df)
    if rates.empty:
        return "<p class='warn'>No successful cells: nothing to tabulate.</p>"
    failed = failed_cells(df)
    head = "".join(f"<th>{EVENT_TITLES[e]}</th>" for e in EVENT_NAMES)
    body = []
    for p in planner_order(rates["planner"].unique()):
        first = rate_of(rates, p, EVENT_NAMES[0])
        label = esc(p) + (" <span class='muted'>(expert reference)</span>" if p == REFERENCE_PLANNER else "")
        tds = []
        for e in EVENT_NAMES:
            r = rate_of(rates, p, e)
            tds.append(
                f"<td class='num' data-planner='{esc(p)}' data-event='{e}' data-rate='{_num(r['rate'])}' "
                f"data-count='{int(r['count'])}' data-miles='{_num(r['miles'])}' data-ci-low='{_num(r['ci_low'])}' "
                f"data-ci-high='{_num(r['ci_high'])}'><b class='rate'>{fmt(r['rate'])}</b>"
                f"<div class='ci'>[{fmt(r['ci_low'])}, {fmt(r['ci_high'])}]</div>"
                f"<div class='cnt'>{int(r['count'])} in {r['miles']:.2f} mi</div></td>"
            )
        nfail = failed.get(p, 0)
        fail = f" <span class='bad'>+{nfail} failed</span>" if nfail else ""
        body.append(f"<tr><th class='rowh'>{label}</th><td class='num' data-planner-miles='{esc(p)}' "
                    f"data-miles='{_num(first['miles'])}'>{first['miles']:.2f}<div class='cnt'>"
                    f"{int(first['episodes'])} scenes{fail}</div></td>{''.join(tds)}</tr>")
        for a, b in pairs:
            if p != b:
                continue
            cmp = pair_comparison(rates, a, b)
            tds = "".join(change_cell(cmp.loc[e], e, a, b) for e in EVENT_NAMES)
            body.append(f"<tr class='changerow'><th class='rowh'><i>Change rate</i> <span class='muted'>"
                        f"{esc(b)} vs {esc(a)}</span></th><td></td>{tds}</tr>")
    return (
        "<table class='tableone' id='table-one'><thead><tr><th rowspan='2'>Planner</th><th rowspan='2'>Miles</th>"
        f"<th colspan='{len(EVENT_NAMES)}'># events per 1k miles <span class='muted'>[95% CI]</span></th></tr>"
        f"<tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
        "<p class='note'>Rates count each scene at most once per event (the paper's binary events) over the miles "
        "the ego drove in the successful scenes of that planner; CIs are exact Poisson (Garwood) 95% intervals. "
        "The change rate is (with − without) / without; – where the rate without the fallback is 0. Below it: "
        "its exact 95% interval and the two-sided p-value of equal rates (the count with the fallback is binomial "
        "given both counts and the miles driven); <span class='ns-mark'>n.s.</span> marks a change that is not "
        "significant at 5%.</p>"
    )


def change_cell(c: pd.Series, event: str, base: str, other: str) -> str:
    """One change-rate cell of ``other`` vs ``base``: the change, its interval, the p-value, and
    n.s. when not significant at 5 % (a compare_rates row)."""
    sig = bool(c["significant"])
    attrs = (f"data-change-base='{esc(base)}' data-change-other='{esc(other)}' data-event='{event}' "
             f"data-change='{_num(c['change'])}' data-p-value='{_num(c['p_value'])}' "
             f"data-significant='{str(sig).lower()}'")
    if c["count_base"] + c["count_other"] == 0:
        return f"<td class='num change' {attrs}>–<div class='cnt'>no events</div></td>"
    p = pval(c["p_value"])
    cls = "ns" if not sig else ("good" if c["change"] < 0 else ("bad" if c["change"] > 0 else ""))
    mark = "" if sig else " <span class='ns-mark' title='not significant at 5%'>n.s.</span>"
    return (f"<td class='num change {cls}' {attrs} data-change-low='{_num(c['change_low'])}' "
            f"data-change-high='{_num(c['change_high'])}'>{pct(c['change'])}"
            f"<div class='ci'>{pct_interval(c['change_low'], c['change_high'])}</div>"
            f"<div class='cnt'>p {'' if p.startswith('<') else '= '}{p}{mark}</div></td>")


def comparisons_html(df: pd.DataFrame) -> str:
    """Every pair of planners: change rate of the later (in Table I order) vs the earlier, per
    event, with interval and p-value (the same test as Table I's change rows)."""
    rates, _ = table_one(df)
    if rates.empty or rates["planner"].nunique() < 2:
        return ""
    cmp = pairwise_comparisons(rates)
    head = "".join(f"<th>{EVENT_TITLES[e]}</th>" for e in EVENT_NAMES)
    body = []
    for (a, b), g in cmp.groupby(["base", "other"], sort=False):
        g = g.set_index("event")
        body.append(f"<tr data-pair='{esc(b)} vs {esc(a)}'><th class='rowh'>{esc(b)} <span class='muted'>vs</span> "
                    f"{esc(a)}</th>" + "".join(change_cell(g.loc[e], e, a, b) for e in EVENT_NAMES) + "</tr>")
    return ("<table class='small' id='pairs'><thead><tr><th>Planner vs base</th>" + head + "</tr></thead><tbody>"
            + "".join(body) + "</tbody></table><p class='note'>Change rate (planner − base) / base of the events "
            "per 1,000 miles; interval, p-value and n.s. as in Table I. With many pairs some p-values fall below "
            "5% by chance (no multiple-comparison correction).</p>")


# ------------------------------------------------------------------ Fig. 6: fallback causes


def fallback_section(df: pd.DataFrame) -> str:
    fb = fallback_rows(df)
    if fb is None:
        return ""
    if fb.empty:
        return "<p class='muted'>No planner with a fallback layer in these results.</p>"
    parts = []
    rows = []
    for t in fallback_table(fb).itertuples(index=False):
        p = t.planner
        rows.append(f"<tr><th class='rowh'>{esc(p)}</th><td class='num' data-fallback-share='{esc(p)}' "
                    f"data-value='{_num(t.share)}'>{fmt(100 * t.share)}%</td><td class='num'>{t.scenes_on} / "
                    f"{t.scenes}</td><td class='num'>{fmt(t.driving_s, 0)} s</td></tr>")
        items = fallback_causes(fb, p)
        total = sum(v for _, v in items)
        if total:
            parts.append(
                f"<div class='figure' data-causes='{esc(p)}'><h4>{esc(p)}: {total} failed checks</h4>"
                + plots.hbar([(k, v / total) for k, v in items], value_fmt=lambda v: f"{100 * v:.1f}%",
                             counts=[v for _, v in items])
                + "</div>"
            )
        else:
            parts.append(f"<div class='figure'><h4>{esc(p)}</h4>"
                         "<p class='muted'>the fallback never triggered</p></div>")
    table = ("<table class='small'><thead><tr><th>Planner</th><th>Driving time on fallback</th>"
             f"<th>Scenes with a fallback</th><th>Driving time</th></tr></thead><tbody>{''.join(rows)}</tbody></table>")
    return (table + "<p class='note'>Share of failed checks by cause, counted per 0.1 s step (one step can fail "
            "several checks), as in the paper's Fig. 6.</p><div class='figs'>" + "".join(parts) + "</div>")


def fallback_causes_section(root: Path, df: pd.DataFrame) -> str:
    """The cause-resolved tables of :mod:`sncosim.report.fallback_causes` ('' without fallback cells)."""
    tables = fallback_cause_tables(root, df)
    if tables is None:
        return ""
    parts = [f"<h3>{esc(title)}</h3>" + tables[key].to_html(index=False, border=0, classes="small",
                                                              float_format=lambda v: f"{v:.3f}")
             for key, title in CAUSE_SECTIONS if len(tables[key])]
    return "".join(parts)


# ------------------------------------------------------------------ Fig. 3: checkpoints

def checkpoint_section(df: pd.DataFrame, manifest: dict) -> str:
    ck = checkpoint_table(df, manifest)
    if ck is None:
        return ""
    figs = []
    for e in EVENT_NAMES:
        series = []
        for bp in ck.base_planners:
            for p, dash in ((bp, True), (bp + FALLBACK_SUFFIX, False)):
                pts = ck.series(e, p)
                if pts:
                    series.append((p + (" (w/o fallback)" if dash else ""), pts, dash))
        xticks = [(ck.x[m], ck.labels[m] if not ck.all_sized else fmt(ck.x[m], 0)) for m in ck.order]
        figs.append(f"<div class='figure' data-fig3='{e}'><h4>{EVENT_TITLES[e]} per 1k miles</h4>"
                    + plots.lines(series, xlabel=ck.unit.replace("_", " "), xticks=xticks)
                    + "</div>")
    if ck.ade:
        keys = sorted({k for _, a in ck.ade for k in a})
        ade = ("<h3>Open-loop ADE (from the checkpoints' metadata)</h3><table class='small'><thead><tr><th>Checkpoint"
               "</th><th>Training set</th>" + "".join(f"<th>{esc(k)} [m]</th>" for k in keys) + "</tr></thead><tbody>"
               + "".join(f"<tr><td>{esc(ck.labels[m])}</td><td class='num'>{fmt(ck.sizes.get(m) or math.nan, 0)}</td>"
                         + "".join(f"<td class='num'>{fmt(a.get(k, math.nan), 2)}</td>" for k in keys) + "</tr>"
                         for m, a in ck.ade) + "</tbody></table>")
    else:
        ade = "<p class='muted'>No ADE in the checkpoints' metadata or model cards: ADE table skipped.</p>"
    note = "" if ck.all_sized else ("<p class='muted'>Training-set size not found in the checkpoints' metadata: "
                                    "checkpoints are shown in name order.</p>")
    return note + "<div class='figs'>" + "".join(figs) + "</div>" + ade


# ------------------------------------------------------------------ stress: per adversary kind (issue #13)

STRESS_TITLES = {**EVENT_TITLES, "collision_at_fault": "Collisions at fault"}


def stress_section(df: pd.DataFrame, pages: dict[str, str]) -> str:
    """Per adversary kind: events per 1k miles of X and X+fallback with the rate ratio, the
    fallback's failed checks, the collision-rate sweep against intensity and the worst remaining
    X+fallback scene (:mod:`sncosim.report.stress`); '' without adversary columns."""
    if not stress.has_adversaries(df):
        return ""
    rows = stress.stress_rows(df)
    summ = stress.kind_summary(rows)
    if summ.empty:
        return "<p class='muted'>No planner with its +fallback variant in the adversary scenes.</p>"
    cmp = stress.kind_comparisons(rows)
    cmp = cmp.set_index(["kind", "base", "event"]) if len(cmp) else cmp
    events = stress.STRESS_EVENTS
    head = "".join(f"<th>{STRESS_TITLES[e]}</th>" for e in events)
    body = []
    for k, g in summ.groupby("kind", sort=False):
        for i, t in enumerate(g.to_dict("records")):
            tds = "".join(
                f"<td class='num' data-stress-kind='{esc(k)}' data-planner='{esc(t['planner'])}' data-event='{e}' "
                f"data-count='{t[e]}' data-rate='{_num(t[e + '_rate'])}' data-ci-low='{_num(t[e + '_ci_low'])}' "
                f"data-ci-high='{_num(t[e + '_ci_high'])}'><b class='rate'>{fmt(t[e + '_rate'], 0)}</b>"
                f"<div class='ci'>[{fmt(t[e + '_ci_low'], 0)}, {fmt(t[e + '_ci_high'], 0)}]</div>"
                f"<div class='cnt'>{t[e]}</div></td>" for e in events)
            head_k = esc(k) if i == 0 else ""
            body.append(f"<tr><th class='rowh'>{head_k}</th><td>{esc(t['planner'])}</td><td class='num'>{t['scenes']}"
                        f"</td><td class='num' data-stress-acted='{esc(k)}|{esc(t['planner'])}' "
                        f"data-value='{t['acted']}'>{t['acted']}</td>"
                        f"<td class='num'>{t['miles']:.2f}</td>{tds}</tr>")
            if t["planner"] != t["base"] + FALLBACK_SUFFIX or not len(cmp):
                continue
            cells = []
            for e in events:
                c = cmp.loc[(k, t["base"], e)] if (k, t["base"], e) in cmp.index else None
                if c is None or c["count_base"] + c["count_other"] == 0:
                    cells.append("<td class='num'>–</td>")
                    continue
                cells.append(f"<td class='num' data-ratio-kind='{esc(k)}' data-ratio-base='{esc(t['base'])}' "
                             f"data-event='{e}' data-ratio='{_num(c['ratio'])}' "
                             f"data-ratio-low='{_num(c['ratio_low'])}' "
                             f"data-ratio-high='{_num(c['ratio_high'])}'>×{fmt(c['ratio'], 2)}<div class='ci'>"
                             f"[{fmt(c['ratio_low'], 2)}, {fmt(c['ratio_high'], 2)}]</div><div class='cnt'>p "
                             f"{pval(c['p_value'])}</div></td>")
            body.append(f"<tr class='changerow'><th class='rowh'></th><td colspan='4'><i>rate ratio</i> <span "
                        f"class='muted'>{esc(t['planner'])} / {esc(t['base'])}</span></td>{''.join(cells)}</tr>")
    table = ("<table class='small' id='stress-table'><thead><tr><th>Adversary</th><th>Planner</th><th>Scenes</th>"
             f"<th>Acted</th><th>Miles</th>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
             "<p class='note'>Events per 1,000 miles [exact Poisson 95% CI] and the number of scenes with the event; "
             "a scene with several adversaries counts under each, <i>(none)</i> is the scenes without one. Acted: "
             "scenes in which the adversary actually misbehaved (its log). Rate ratio: with / without the fallback, "
             "exact conditional 95% interval and two-sided p-value (as Table I).</p>")
    causes = stress.kind_causes(rows)
    causes_html = ("<h3>Failed fallback checks per adversary (steps; one step can fail several)</h3>"
                   + causes.to_html(index=False, border=0, classes="small")) if len(causes) else ""
    sw = stress.sweep(rows)
    figs = []
    for k, g in sw.groupby("kind", sort=True):
        series = []
        for base, fb in stress.stress_pairs(g["planner"].unique()):
            for p, dash in ((base, True), (fb, False)):
                h = g[g["planner"] == p]
                series.append((p + (" (w/o fallback)" if dash else ""),
                               [(float(x), float(y)) for x, y in zip(h["intensity"], h["rate"])], dash))
        xs = sorted(set(g["intensity"].astype(float)))
        pts = " ".join(f"{p}@{x:g}={_num(y)}" for p, h in g.groupby("planner")
                       for x, y in zip(h["intensity"], h["rate"]))
        figs.append(f"<div class='figure' data-sweep='{esc(k)}' data-points='{esc(pts)}'><h4>{esc(k)}: collisions "
                    "per 1k miles vs intensity</h4>" + plots.lines(series, xlabel="intensity",
                                                                    xticks=[(x, f"{x:g}") for x in xs]) + "</div>")
    one = "" if sw["intensity"].nunique() > 1 else " (one intensity in these results: points only)"
    sweep_html = (f"<h3>Sweep: collision rate against intensity{one}</h3><div class='figs'>" + "".join(figs)
                  + "</div>") if figs else ""
    worst = stress.worst_remaining(rows)
    items = []
    for w in worst.to_dict("records"):
        if not w["cell"]:
            items.append(f"<li>{esc(w['kind'])} · {esc(w['planner'])}: <span class='muted'>no event</span></li>")
            continue
        what = f"{esc(STRESS_TITLES.get(w['event'], w['event']))} <span class='muted'>{esc(w['detail'])}</span>"
        link = (f"<a data-worst='{esc(w['kind'])}|{esc(w['planner'])}' href='{esc(pages[w['cell']])}'>"
                f"{esc(w['scene_id'])}</a>" if w["cell"] in pages else
                f"{esc(w['scene_id'])} <code class='cmd'>sncosim report DIR --scene {esc(w['cell'])}</code>")
        items.append(f"<li>{esc(w['kind'])} · {esc(w['planner'])}: {link} — {what}</li>")
    worst_html = ("<h3>Worst remaining scene with the fallback, per adversary</h3><ul>" + "".join(items) + "</ul>"
                  ) if items else ""
    return table + causes_html + sweep_html + worst_html


# ------------------------------------------------------------------ per scenario / per scene


def scenario_section(df: pd.DataFrame) -> str:
    rows = []
    for t in scenario_table(df).to_dict("records"):
        sc, err = t["scenario"], t["errors"]
        cells = "".join(f"<td class='num'>{t[e]}</td>" for e in EVENT_NAMES)
        fb = t["fallback_mean"]
        rows.append(f"<tr><td><a href='#scn-{esc(sc)}'>{esc(sc)}</a></td><td>{esc(t['planner'])}</td>"
                    f"<td class='num'>{t['scenes']}{f' <span class=bad>+{err} err</span>' if err else ''}</td>"
                    f"<td class='num'>{t['miles']:.2f}</td>{cells}"
                    f"<td class='num'>{'–' if math.isnan(fb) else fmt(100 * fb) + '%'}</td></tr>")
    head = "".join(f"<th>{EVENT_TITLES[e]}</th>" for e in EVENT_NAMES)
    return ("<table class='small sortable'><thead><tr><th>Scenario</th><th>Planner</th><th>Scenes</th><th>Miles</th>"
            f"{head}<th>Mean fallback share</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
            "<p class='note'>Event columns count scenes in which the event happened.</p>")


def _true(v) -> bool:
    """An event value (bool, nullable boolean, NaN) as a plain bool; missing counts as False."""
    return v is not None and v is not pd.NA and not (isinstance(v, float) and math.isnan(v)) and bool(v)


def scenes_section(df: pd.DataFrame, manifest: dict, pages: dict[str, str]) -> str:
    """One table per scenario, a row per cell: events, driven distance, the link to its page (or
    the command that writes it on demand) and the command that reruns it."""
    parts = []
    on_demand = False
    for sc, g in df.groupby("scenario", sort=True):
        rows = []
        for r in g.to_dict("records"):
            if r["status"] == "ok":
                ev = " ".join(f"<span class='ev ev-{e}' title='{esc(r.get(e + '_detail', ''))}'>"
                              f"{EVENT_TITLES[e]}</span>" for e in EVENT_NAMES if _true(r.get(e)))
                status = "ok"
            else:
                ev = f"<span class='bad'>{esc(r['error'])}</span>"
                status = "<span class='bad'>error</span>"
            if r["cell"] in pages:
                link = f"<a href='{esc(pages[r['cell']])}'>view</a>"
            elif r["status"] == "ok" and r.get("trace"):
                link = f"<code class='cmd' title='writes this page'>--scene {esc(r['cell'])}</code>"
                on_demand = True
            else:
                link = ""
            fb = r.get("fallback_fraction")
            fbs = "–" if fb is None or pd.isna(fb) else f"{100 * float(fb):.1f}%"
            miles_ = "–" if pd.isna(r["miles"]) else f"{float(r['miles']) * METERS_PER_MILE:.0f} m"
            rc = "–" if pd.isna(r["route_completion"]) else f"{100 * float(r['route_completion']):.0f}%"
            rows.append(
                f"<tr data-cell='{esc(r['cell'])}'><td>{esc(r['scene_id'])}</td><td class='num'>{int(r['seed'])}</td>"
                f"<td>{esc(r['planner'])}</td><td>{esc(r['model'] or '')}</td><td>{status}</td><td>{ev}</td>"
                f"<td class='num'>{miles_}</td><td class='num'>{rc}</td><td class='num'>{fbs}</td><td>{link}</td>"
                f"<td><code class='cmd'>{esc(reproduce_command(r, manifest))}</code></td></tr>"
            )
        parts.append(
            f"<h3 id='scn-{esc(sc)}'>{esc(sc)}</h3><table class='small scenes'><thead><tr><th>Scene</th><th>Seed</th>"
            "<th>Planner</th><th>Model</th><th>Status</th><th>Events</th><th>Driven</th><th>Route</th>"
            f"<th>Fallback</th><th>Page</th><th>Reproduce</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
        )
    note = ("<p class='note'>Scene pages are written for every cell with an event and for every cell of a few "
            "sampled scenes; for any other, <code class='cmd'>sncosim report DIR --scene ID</code> (DIR: this "
            "folder; ID: the cell id in the Page column, or a scene id such as <code>grid/003</code> for all its "
            "planners) writes the page and links it here.</p>") if on_demand else ""
    return note + "".join(parts)


# ------------------------------------------------------------------ scene pages


def scene_page(root: Path, row, manifest: dict, mp: dict | MapIndex | None) -> str | None:
    data = scene_data(root, row, mp)
    if data is None:
        return None
    title = f"{row['scene_id']} · {row['planner']}" + (f" · {row['model']}" if row.get("model") else "")
    info = [("Scenario", row["scenario"]), ("Scene", int(row["scene"])), ("Seed", int(row["seed"])),
            ("Planner", row["planner"]), ("Model", row.get("model") or "default"), ("End", row.get("end_reason", "")),
            ("Driven", f"{float(row['miles']) * METERS_PER_MILE:.0f} m"),
            ("Route completion", f"{100 * float(row['route_completion']):.0f}%"),
            ("Fallback share", "–" if pd.isna(row.get("fallback_fraction")) else
             f"{100 * float(row['fallback_fraction']):.1f}%"), ("Cell", row["cell"])]
    events = "".join(
        f"<li class='{'ev-' + e if _true(row.get(e)) else ''}'><b>{EVENT_TITLES[e]}</b>: "
        + ("no" if not _true(row.get(e)) else f"at t = {fmt(float(row.get(e + '_time')), 1)} s")
        + f" <span class='muted'>{esc(row.get(e + '_detail', ''))}</span></li>"
        for e in EVENT_NAMES
    )
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>" + esc(title) + "</title><style>"
        + _template("report.css") + "</style></head><body class='scene'>"
        + "<p><a href='../../report.html'>← report</a></p><h1>" + esc(title) + "</h1>"
        + "<div class='cols'><div><table class='kv'>"
        + "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in info)
        + "</table><h3>Events</h3><ul class='events'>" + events + "</ul>"
        + "<h3>Reproduce</h3><pre class='cmd' id='reproduce'>" + esc(reproduce_command(row, manifest)) + "</pre>"
        + "</div><div><div id='viewer'><svg id='bev' xmlns='http://www.w3.org/2000/svg' width='760' height='560'>"
        + "</svg><div class='controls'><button id='play' type='button'>▶ play</button>"
        + "<input id='scrub' type='range' min='0' max='0' value='0'><span id='clock'></span></div>"
        + "<div id='status' class='muted'></div>"
        + "<svg id='timeline' xmlns='http://www.w3.org/2000/svg' width='760' height='150'></svg>"
        + "<div class='legend'><span class='lg ego'></span>ego <span class='lg agent'></span>vehicle "
        + "<span class='lg ped'></span>pedestrian / cyclist <span class='lg exe'></span>executed plan "
        + "<span class='lg prop'></span>planner proposal <span class='lg fb'></span>on fallback</div>"
        + "</div></div></div><script>const SCENE=" + payload + ";</script><script>" + _template("scene.js")
        + "</script></body></html>"
    )


# ------------------------------------------------------------------ the report


def _meta_section(df: pd.DataFrame, manifest: dict) -> str:
    env = manifest.get("environment", {})
    m = manifest.get("matrix", {})
    git = env.get("git") or {}
    ex = manifest.get("executor", {})
    n_ok = int((df["status"] == "ok").sum()) if len(df) else 0
    n_err = len(df) - n_ok
    items = [
        ("Matrix", f"{m.get('name', '?')}" + (f" ({m['file']})" if m.get("file") else "")),
        ("Cells", f"{n_ok} ok, {n_err} failed, of {manifest.get('cells', len(df))}"
         + (f" — status: {manifest.get('status')}" if manifest.get("status") else "")),
        ("Started / finished", f"{manifest.get('started', '?')} / {manifest.get('finished') or '–'}"),
        ("Versions", f"sncosim {env.get('sncosim', '?')}, SUMO {env.get('sumo', '?')}, torch {env.get('torch', '?')}, "
                     f"Python {env.get('python', '?')}"),
        ("Commit", (git.get("commit", "")[:12] + (" (with local changes)" if git.get("dirty") else "")) or "–"),
        ("Executor", f"{ex.get('name', '?')} × {ex.get('workers', '?')} workers"),
    ]
    return "<table class='kv'>" + "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in items) + "</table>"


def select_cells(df: pd.DataFrame, ids: Iterable[str]) -> list[str]:
    """Cell ids that ``ids`` name: a scene id (``<scenario>/<idx:03d>``: every planner and model of
    that scene) or the start of a cell id (as ``sncosim matrix --cell``), in results order;
    KeyError naming the ids that match nothing."""
    cells = df["cell"].astype(str)
    chosen: set[str] = set()
    unknown = []
    for ident in ids:
        hit = cells[(df["scene_id"].astype(str) == ident) | cells.str.startswith(ident)]
        if ident == "" or hit.empty:
            unknown.append(ident)
        chosen.update(hit)
    if unknown:
        raise KeyError(f"no cell or scene matches {', '.join(map(repr, unknown))} (ids are in results.parquet)")
    return [c for c in cells if c in chosen]


def write_scene_pages(root: Path, df: pd.DataFrame, manifest: dict, cells: Iterable[str]) -> dict[str, str]:
    """Write report/scenes/<cell>.html for the ok ``cells`` of ``df`` that have a trace (reading
    only their traces and the maps of their scenarios); return {cell: page path relative to root}."""
    want = set(cells)
    rows = df[df["cell"].isin(want) & (df["status"] == "ok")]
    inside(root, SCENES_DIR)  # refuses a scenes folder that links out of the results folder
    maps: dict[str, MapIndex | None] = {}
    written: dict[str, str] = {}
    for r in rows.to_dict("records"):
        sc = r["scenario"]
        if sc not in maps:
            maps[sc] = index_map(read_map(root, sc))  # prepared once per scenario
        page = scene_page(root, r, manifest, maps[sc])
        if page is None:
            continue
        rel = f"{SCENES_DIR}/{r['cell']}.html"
        # read_results refused cell ids that are no plain file names
        atomic_write_text(inside(root, rel), page)
        written[r["cell"]] = rel
    return written


def existing_pages(root: Path, df: pd.DataFrame) -> dict[str, str]:
    """{cell: page path} of the cells of ``df`` whose page is on disk (one directory listing)."""
    folder = inside(root, SCENES_DIR)
    if not folder.is_dir():
        return {}
    names = {e.name for e in os.scandir(folder) if e.name.endswith(".html")}
    return {c: f"{SCENES_DIR}/{c}.html" for c in df["cell"].astype(str) if f"{c}.html" in names}


def write_report(root: str | Path, scenes: Iterable[str] | None = None, sample_scenes: int = SAMPLE_SCENES,
                 all_pages: bool = False) -> Path:
    """Write DIR/report.html and scene pages from the folder's files; return report.html's path.

    Scene pages: by default those of :func:`sncosim.report.tables.page_cells` (every cell with an
    event, and every cell of ``sample_scenes`` sampled scenes); ``all_pages``: every ok cell;
    ``scenes`` (ids as :func:`select_cells`): only those, on demand. report.html links every page
    on disk, so pages written earlier on demand stay linked. Time is linear in the number of cells;
    only the traces of the pages written are read.
    """
    root = Path(root)
    df = read_results(root)
    manifest = read_manifest(root)
    if "cell" not in df:
        df["cell"] = [f"row{i}" for i in range(len(df))]
    if scenes is not None:
        todo = select_cells(df, scenes)
    elif all_pages:
        todo = list(df["cell"].astype(str))
    else:
        todo = page_cells(df, sample_scenes)
    write_scene_pages(root, df, manifest, todo)
    pages = existing_pages(root, df)
    name = manifest.get("matrix", {}).get("name", root.name)
    desc = manifest.get("matrix", {}).get("as_written", {}).get("description", "")
    fig3 = checkpoint_section(df, manifest) if len(df) else ""
    pairs_html = comparisons_html(df) if len(df) else ""
    stress_html = stress_section(df, pages) if len(df) else ""
    body = [
        f"<h1>sncosim report: {esc(name)}</h1>",
        f"<p class='muted'>{esc(desc)}</p>" if desc else "",
        _meta_section(df, manifest),
        "<h2 id='table-i'>Table I — events per 1,000 miles</h2>", table_one_html(df),
        ("<h2 id='pairs-h'>Change rates between any two planners</h2>" + pairs_html) if pairs_html else "",
        "<h2 id='fallback'>Fallback triggers (Fig. 6) and time on fallback</h2>", fallback_section(df),
        fallback_causes_section(root, df) if len(df) else "",
        ("<h2 id='stress'>Stress: per adversary</h2>" + stress_html) if stress_html else "",
        ("<h2 id='checkpoints'>Events vs training-set size (Fig. 3)</h2>" + fig3) if fig3 else "",
        "<h2 id='scenarios'>Per scenario</h2>", scenario_section(df) if len(df) else "",
        "<h2 id='scenes'>Per scene</h2>", scenes_section(df, manifest, pages) if len(df) else "",
    ]
    doc = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>sncosim report: " + esc(name)
           + "</title><style>" + _template("report.css") + "</style></head><body>" + "".join(body)
           + "</body></html>")
    return atomic_write_text(inside(root, "report.html"), doc)
