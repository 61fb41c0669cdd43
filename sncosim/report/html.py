"""The HTML report of a results folder: self-contained files (inline CSS, SVG and JS, no CDN).

    DIR/report.html                  Table I, fallback causes (Fig. 6), checkpoints (Fig. 3),
                                     per-scenario and per-scene tables
    DIR/report/scenes/<cell>.html    one page per cell: bird's-eye view with a step scrubber,
                                     timeline of speed, fallback decisions and events,
                                     the command that reproduces the scene

Everything is read from the results folder only (results.parquet, manifest.json, maps/, traces/,
plans/), so a moved or copied folder re-reports without a rerun. Figures carry ``data-*``
attributes with the exact numbers (tests compare them with results.parquet).
"""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim.metrics.rates import change_rate, event_rates
from sncosim.metrics.registry import EVENT_NAMES
from sncosim.report import plots
from sncosim.report.plots import _num

TEMPLATES = Path(__file__).resolve().parent / "templates"
EVENT_TITLES = {
    "collision": "Collisions",
    "close_call": "Close calls",
    "discomfort_braking": "Discomfort braking",
    "passiveness": "Passiveness",
    "off_route": "Deviation from route",
}
FALLBACK_SUFFIX = "+fallback"
REFERENCE_PLANNER = "expert"
MAP_MARGIN_M = 60.0  # m of road kept around a scene's ego path on its page


def esc(v) -> str:
    return html.escape(str(v), quote=True)


def _template(name: str) -> str:
    return (TEMPLATES / name).read_text()


def _fmt(v: float, digits: int = 1) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:,.{digits}f}"


def _pct(v: float, digits: int = 1) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:+.{digits}f}%"


def ok_rows(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"] if len(df) else df


# ------------------------------------------------------------------ Table I


def planner_order(planners) -> list[str]:
    """X, X+fallback pairs first (in name order), then the rest, the expert reference last."""
    planners = sorted(set(planners))
    out = []
    for p in planners:
        if p.endswith(FALLBACK_SUFFIX) or p == REFERENCE_PLANNER:
            continue
        out.append(p)
        if p + FALLBACK_SUFFIX in planners:
            out.append(p + FALLBACK_SUFFIX)
    out += [p for p in planners if p.endswith(FALLBACK_SUFFIX) and p not in out]
    if REFERENCE_PLANNER in planners:
        out.append(REFERENCE_PLANNER)
    return out


def table_one(df: pd.DataFrame) -> tuple[pd.DataFrame, list[tuple[str, str]]]:
    """Rates of the successful cells by planner (event_rates rows) and the (X, X+fallback) pairs."""
    ok = ok_rows(df)
    if ok.empty:
        return pd.DataFrame(columns=["planner", "event", "count", "miles", "episodes", "rate", "ci_low", "ci_high"]), []
    rates = event_rates(ok, by=("planner",))
    present = set(ok["planner"])
    pairs = [(p, p + FALLBACK_SUFFIX) for p in sorted(present) if p + FALLBACK_SUFFIX in present]
    return rates, pairs


def _rate(rates: pd.DataFrame, planner: str, event: str) -> pd.Series:
    return rates[(rates["planner"] == planner) & (rates["event"] == event)].iloc[0]


def table_one_text(df: pd.DataFrame) -> str:
    """Table I as plain text (events per 1,000 miles, change rate of X+fallback vs X)."""
    rates, pairs = table_one(df)
    if rates.empty:
        return "Table I: no successful cells"
    planners = planner_order(rates["planner"].unique())
    w = 21
    lines = ["Table I - events per 1,000 miles (count)",
             f"{'planner':<22}{'scenes':>7}{'miles':>8}" + "".join(f"{EVENT_TITLES[e]:>{w}}" for e in EVENT_NAMES)]

    def row(p):
        first = _rate(rates, p, EVENT_NAMES[0])
        cells = "".join(f"{_fmt(_rate(rates, p, e)['rate']):>{w - 6}} ({int(_rate(rates, p, e)['count']):>3})"
                        for e in EVENT_NAMES)
        label = p + (" (reference)" if p == REFERENCE_PLANNER else "")
        return f"{label:<22}{int(first['episodes']):>7}{first['miles']:>8.2f}" + cells

    for p in planners:
        lines.append(row(p))
        for a, b in pairs:
            if p == b:
                ch = "".join(f"{_pct(change_rate(_rate(rates, a, e)['rate'], _rate(rates, b, e)['rate'])):>{w}}"
                             for e in EVENT_NAMES)
                lines.append(f"{'  change rate':<22}{'':>7}{'':>8}" + ch)
    return "\n".join(lines)


def table_one_html(df: pd.DataFrame) -> str:
    rates, pairs = table_one(df)
    if rates.empty:
        return "<p class='warn'>No successful cells: nothing to tabulate.</p>"
    failed = df[df["status"] != "ok"].groupby("planner").size().to_dict() if len(df) else {}
    head = "".join(f"<th>{EVENT_TITLES[e]}</th>" for e in EVENT_NAMES)
    body = []
    for p in planner_order(rates["planner"].unique()):
        first = _rate(rates, p, EVENT_NAMES[0])
        label = esc(p) + (" <span class='muted'>(expert reference)</span>" if p == REFERENCE_PLANNER else "")
        tds = []
        for e in EVENT_NAMES:
            r = _rate(rates, p, e)
            tds.append(
                f"<td class='num' data-planner='{esc(p)}' data-event='{e}' data-rate='{_num(r['rate'])}' "
                f"data-count='{int(r['count'])}' data-miles='{_num(r['miles'])}' data-ci-low='{_num(r['ci_low'])}' "
                f"data-ci-high='{_num(r['ci_high'])}'><b class='rate'>{_fmt(r['rate'])}</b>"
                f"<div class='ci'>[{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}]</div>"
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
            tds = []
            for e in EVENT_NAMES:
                c = change_rate(_rate(rates, a, e)["rate"], _rate(rates, b, e)["rate"])
                cls = "" if math.isnan(c) else ("good" if c < 0 else ("bad" if c > 0 else ""))
                tds.append(f"<td class='num change {cls}' data-change-base='{esc(a)}' data-event='{e}' "
                           f"data-change='{_num(c)}'>{_pct(c)}</td>")
            body.append(f"<tr class='changerow'><th class='rowh'><i>Change rate</i> <span class='muted'>"
                        f"{esc(b)} vs {esc(a)}</span></th><td></td>{''.join(tds)}</tr>")
    return (
        "<table class='tableone' id='table-one'><thead><tr><th rowspan='2'>Planner</th><th rowspan='2'>Miles</th>"
        f"<th colspan='{len(EVENT_NAMES)}'># events per 1k miles <span class='muted'>[95% CI]</span></th></tr>"
        f"<tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
        "<p class='note'>Rates count each scene at most once per event (the paper's binary events) over the miles "
        "the ego drove in the successful scenes of that planner; CIs are exact Poisson (Garwood) 95% intervals. "
        "The change rate is (with − without) / without; – where the rate without the fallback is 0.</p>"
    )


# ------------------------------------------------------------------ Fig. 6: fallback causes


def fallback_section(df: pd.DataFrame) -> str:
    ok = ok_rows(df)
    if ok.empty or "fallback_fraction" not in ok:
        return ""
    fb = ok[pd.to_numeric(ok["fallback_fraction"], errors="coerce").notna()]
    if fb.empty:
        return "<p class='muted'>No planner with a fallback layer in these results.</p>"
    cause_cols = sorted(c for c in fb.columns if c.startswith("cause_"))
    parts = []
    rows = []
    for p in planner_order(fb["planner"].unique()):
        g = fb[fb["planner"] == p]
        dur = pd.to_numeric(g["duration_s"], errors="coerce").fillna(0.0)
        frac = pd.to_numeric(g["fallback_fraction"], errors="coerce").fillna(0.0)
        share = float((frac * dur).sum() / dur.sum()) if dur.sum() > 0 else math.nan
        scenes_on = int((frac > 0).sum())
        rows.append(f"<tr><th class='rowh'>{esc(p)}</th><td class='num' data-fallback-share='{esc(p)}' "
                    f"data-value='{_num(share)}'>{_fmt(100 * share)}%</td><td class='num'>{scenes_on} / {len(g)}</td>"
                    f"<td class='num'>{_fmt(float(dur.sum()), 0)} s</td></tr>")
        counts = {c[len("cause_"):]: int(pd.to_numeric(g[c], errors="coerce").fillna(0).sum()) for c in cause_cols}
        counts = {k: v for k, v in counts.items() if v > 0}
        total = sum(counts.values())
        if total:
            items = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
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


# ------------------------------------------------------------------ Fig. 3: checkpoints

SIZE_KEYS = ("train_hours", "data_hours", "dataset_hours", "hours", "train_samples", "n_samples", "samples",
             "train_scenes", "dataset_size", "training_set_size")


def _model_size(info: dict) -> tuple[float | None, str]:
    for src in ("card", "meta"):
        d = info.get(src) or {}
        for k in SIZE_KEYS:
            v = d.get(k)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v), k
    return None, ""


def _ade(info: dict) -> dict[str, float]:
    out = {}
    for src in ("meta", "card"):
        d = info.get(src) or {}
        for k, v in d.items():
            if re.match(r"^(val_|test_)?ade", str(k), re.I) and isinstance(v, (int, float)) and not isinstance(v, bool):
                out[str(k)] = float(v)
    return out


def checkpoint_section(df: pd.DataFrame, manifest: dict) -> str:
    ok = ok_rows(df)
    models = [m for m in sorted(set(df["model"])) if m] if len(df) else []
    if len(set(df["model"])) < 2 if len(df) else True:
        return ""
    info = manifest.get("models", {})
    sizes = {m: _model_size(info.get(m, {})) for m in models}
    all_sized = all(s is not None for s, _ in sizes.values())
    order = sorted(models, key=lambda m: (sizes[m][0] if all_sized else 0, m))
    if "" in set(df["model"]):
        order = ["", *order]
    xs = {m: (sizes[m][0] if all_sized and m else float(i)) for i, m in enumerate(order)}
    unit = next((k for _, k in sizes.values() if k), "") if all_sized else "checkpoint"
    labels = {m: (m or "default") for m in order}
    base_planners = sorted({p for p in ok["planner"] if not p.endswith(FALLBACK_SUFFIX)
                            and ok.loc[ok["planner"] == p, "model"].nunique() > 1})
    if not base_planners:
        return ""
    rates = event_rates(ok, by=("planner", "model"))
    figs = []
    for e in EVENT_NAMES:
        series = []
        for bp in base_planners:
            for p, dash in ((bp, True), (bp + FALLBACK_SUFFIX, False)):
                r = rates[(rates["planner"] == p) & (rates["event"] == e)]
                pts = [(xs[m], float(r[r["model"] == m]["rate"].iloc[0])) for m in order if (r["model"] == m).any()]
                if pts:
                    series.append((p + (" (w/o fallback)" if dash else ""), pts, dash))
        figs.append(f"<div class='figure' data-fig3='{e}'><h4>{EVENT_TITLES[e]} per 1k miles</h4>"
                    + plots.lines(series, xlabel=unit.replace("_", " "),
                                  xticks=[(xs[m], labels[m] if not all_sized else _fmt(xs[m], 0)) for m in order])
                    + "</div>")
    ade_rows = []
    for m in order:
        a = _ade(info.get(m, {}))
        if a:
            ade_rows.append((m, a))
    if ade_rows:
        keys = sorted({k for _, a in ade_rows for k in a})
        ade = ("<h3>Open-loop ADE (from the checkpoints' metadata)</h3><table class='small'><thead><tr><th>Checkpoint"
               "</th><th>Training set</th>" + "".join(f"<th>{esc(k)} [m]</th>" for k in keys) + "</tr></thead><tbody>"
               + "".join(f"<tr><td>{esc(labels[m])}</td><td class='num'>{_fmt(sizes[m][0] or math.nan, 0)}</td>"
                         + "".join(f"<td class='num'>{_fmt(a.get(k, math.nan), 2)}</td>" for k in keys) + "</tr>"
                         for m, a in ade_rows) + "</tbody></table>")
    else:
        ade = "<p class='muted'>No ADE in the checkpoints' metadata or model cards: ADE table skipped.</p>"
    note = "" if all_sized else ("<p class='muted'>Training-set size not found in the checkpoints' metadata: "
                                 "checkpoints are shown in name order.</p>")
    return note + "<div class='figs'>" + "".join(figs) + "</div>" + ade


# ------------------------------------------------------------------ per scenario / per scene


def reproduce_command(row, manifest: dict, out_hint: str = "out/rerun") -> str:
    """`sncosim run <scenario> --planner P --scene K` when the scene is one of the scenario file's
    own (run_scene >= 0, or no run_scene column), else the matrix (or demo) restricted to the cell."""
    m = manifest.get("matrix", {})
    run_scene = row.get("run_scene", None)
    run_scene = int(row["scene"]) if run_scene is None or pd.isna(run_scene) else int(run_scene)
    if run_scene < 0:
        if m.get("file") and m.get("file") != "demo":
            return f"sncosim matrix {m['file']} --cell {row['cell']} --out {out_hint}"
        seeds = m.get("as_written", {}).get("seeds")
        seeds = f" --seeds {' '.join(map(str, seeds))}" if seeds else ""
        return f"sncosim demo{seeds} --cell {row['cell']} --out {out_hint}"
    files = m.get("scenario_files", {})
    scenario_file = files.get(row["scenario"], f"scenarios/{row['scenario']}.toml")
    model = f" --model {row['model']}" if row.get("model") else ""
    return f"sncosim run {scenario_file} --planner {row['planner']}{model} --scene {run_scene} --out {out_hint}"


def scenario_section(df: pd.DataFrame) -> str:
    rows = []
    for (sc, p), g in df.groupby(["scenario", "planner"], sort=True):
        okg = ok_rows(g)
        fb = pd.to_numeric(okg["fallback_fraction"], errors="coerce")
        cells = "".join(f"<td class='num'>{int(okg[e].fillna(False).astype(bool).sum())}</td>" for e in EVENT_NAMES)
        err = len(g) - len(okg)
        rows.append(f"<tr><td><a href='#scn-{esc(sc)}'>{esc(sc)}</a></td><td>{esc(p)}</td><td class='num'>{len(okg)}"
                    f"{f' <span class=bad>+{err} err</span>' if err else ''}</td>"
                    f"<td class='num'>{okg['miles'].sum():.2f}</td>{cells}"
                    f"<td class='num'>{_fmt(100 * fb.mean()) + '%' if fb.notna().any() else '–'}</td></tr>")
    head = "".join(f"<th>{EVENT_TITLES[e]}</th>" for e in EVENT_NAMES)
    return ("<table class='small sortable'><thead><tr><th>Scenario</th><th>Planner</th><th>Scenes</th><th>Miles</th>"
            f"{head}<th>Mean fallback share</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
            "<p class='note'>Event columns count scenes in which the event happened.</p>")


def scenes_section(df: pd.DataFrame, manifest: dict, pages: dict[str, str]) -> str:
    parts = []
    for sc, g in df.groupby("scenario", sort=True):
        rows = []
        for _, r in g.iterrows():
            if r["status"] == "ok":
                ev = " ".join(f"<span class='ev ev-{e}' title='{esc(r.get(e + '_detail', ''))}'>"
                              f"{EVENT_TITLES[e]}</span>" for e in EVENT_NAMES if bool(r[e]) is True)
                status = "ok"
            else:
                ev = f"<span class='bad'>{esc(r['error'])}</span>"
                status = "<span class='bad'>error</span>"
            link = f"<a href='{esc(pages[r['cell']])}'>view</a>" if r["cell"] in pages else ""
            fb = r.get("fallback_fraction")
            fbs = "–" if fb is None or pd.isna(fb) else f"{100 * float(fb):.1f}%"
            miles_ = "–" if pd.isna(r["miles"]) else f"{float(r['miles']) * 1609.344:.0f} m"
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
            f"<th>Fallback</th><th></th><th>Reproduce</th></tr></thead><tbody>{''.join(rows)}</tbody></table>"
        )
    return "".join(parts)


# ------------------------------------------------------------------ scene pages


def _clip_map(mp: dict | None, xs: np.ndarray, ys: np.ndarray) -> dict:
    if not mp or not len(xs):
        return {"lanes": [], "crosswalks": [], "junctions": []}
    x0, x1 = float(np.nanmin(xs)) - MAP_MARGIN_M, float(np.nanmax(xs)) + MAP_MARGIN_M
    y0, y1 = float(np.nanmin(ys)) - MAP_MARGIN_M, float(np.nanmax(ys)) + MAP_MARGIN_M

    def inside(pts) -> bool:
        a = np.asarray(pts, dtype=float)
        return bool(((a[:, 0] >= x0) & (a[:, 0] <= x1) & (a[:, 1] >= y0) & (a[:, 1] <= y1)).any())

    def flip(pts):
        return [[p[0], -p[1]] for p in pts]

    return {
        "lanes": [{"w": ln["w"], "car": ln["car"], "pts": flip(ln["pts"])} for ln in mp.get("lanes", [])
                  if len(ln["pts"]) >= 2 and inside(ln["pts"])],
        "crosswalks": [flip(c["pts"]) for c in mp.get("crosswalks", []) if len(c["pts"]) >= 3 and inside(c["pts"])],
        "junctions": [flip(j["pts"]) for j in mp.get("junctions", []) if inside(j["pts"])],
        "bbox": [x0, -y1, x1 - x0, y1 - y0],
    }


KIND_CODES = {"car": 0, "truck": 1, "bus": 2, "cyclist": 3, "pedestrian": 4}


def scene_data(root: Path, row, mp: dict | None) -> dict | None:
    """The JSON a scene page draws (y negated for SVG), or None without a trace."""
    trace = root / str(row["trace"]) if row.get("trace") else None
    if trace is None or not trace.is_file():
        return None
    t = pd.read_parquet(trace)
    ego = t[t["kind"] == "ego"].sort_values("step")
    agents = t[t["kind"] != "ego"]
    steps = ego["step"].to_numpy()
    r2 = lambda a: np.round(np.asarray(a, dtype=float), 2)  # noqa: E731
    ego_arr = np.column_stack([r2(ego["x"]), -r2(ego["y"]), np.round(-ego["heading"].to_numpy(float), 3),
                               r2(ego["length"]), r2(ego["width"]), r2(ego["speed"])])
    decisions = ego["decision"].fillna("").astype(str).tolist() if "decision" in ego else [""] * len(ego)
    failed = ego["failed_checks"].fillna("").astype(str).tolist() if "failed_checks" in ego else [""] * len(ego)
    signals = [None] * len(ego)
    if "signal" in ego:
        cols = ego[["signal", "stop_x0", "stop_y0", "stop_x1", "stop_y1"]].to_numpy(object)
        signals = [[str(r[0]), *np.round([r[1], -r[2], r[3], -r[4]], 2).tolist()] if r[0] else None for r in cols]
    ids = sorted(agents["id"].astype(str).unique())
    id_index = {a: i for i, a in enumerate(ids)}
    kinds = {}
    per_step: dict[int, list] = {int(s): [] for s in steps}
    if len(agents):
        arr = np.column_stack([agents["step"].to_numpy(int), agents["id"].astype(str).map(id_index).to_numpy(int),
                               r2(agents["x"]), -r2(agents["y"]), np.round(-agents["heading"].to_numpy(float), 3),
                               r2(agents["length"]), r2(agents["width"])])
        for i, k in zip(agents["id"].astype(str), agents["kind"].astype(str)):
            kinds.setdefault(i, KIND_CODES.get(k, 0))
        for rec in arr.tolist():
            per_step.setdefault(int(rec[0]), []).append([int(rec[1]), *rec[2:]])
    plans: dict[int, dict] = {}
    ppath = root / str(row["plans"]) if row.get("plans") else None
    if ppath is not None and ppath.is_file():
        p = pd.read_parquet(ppath).sort_values(["step", "which", "k"])
        for (s, which), g in p.groupby(["step", "which"], sort=True):
            plans.setdefault(int(s), {})[str(which)] = np.column_stack([r2(g["x"]), -r2(g["y"])]).tolist()
    events = []
    for e in EVENT_NAMES:
        if bool(row.get(e)) is True:
            tm = row.get(e + "_time")
            events.append({"name": EVENT_TITLES[e], "key": e,
                           "time": None if tm is None or pd.isna(tm) else float(tm),
                           "detail": str(row.get(e + "_detail", ""))})
    return {
        "times": np.round(ego["time"].to_numpy(float), 2).tolist(),
        "ego": ego_arr.tolist(),
        "decision": decisions,
        "failed": failed,
        "signal": signals,
        "agents": [per_step.get(int(s), []) for s in steps],
        "agent_kind": [kinds.get(a, 0) for a in ids],
        "agent_ids": ids,
        "plans": {str(k): v for k, v in plans.items()},
        "events": events,
        "map": _clip_map(mp, ego["x"].to_numpy(float), ego["y"].to_numpy(float)),
    }


def scene_page(root: Path, row, manifest: dict, mp: dict | None) -> str | None:
    data = scene_data(root, row, mp)
    if data is None:
        return None
    title = f"{row['scene_id']} · {row['planner']}" + (f" · {row['model']}" if row.get("model") else "")
    info = [("Scenario", row["scenario"]), ("Scene", int(row["scene"])), ("Seed", int(row["seed"])),
            ("Planner", row["planner"]), ("Model", row.get("model") or "default"), ("End", row.get("end_reason", "")),
            ("Driven", f"{float(row['miles']) * 1609.344:.0f} m"),
            ("Route completion", f"{100 * float(row['route_completion']):.0f}%"),
            ("Fallback share", "–" if pd.isna(row.get("fallback_fraction")) else
             f"{100 * float(row['fallback_fraction']):.1f}%"), ("Cell", row["cell"])]
    events = "".join(
        f"<li class='{'ev-' + e if bool(row.get(e)) is True else ''}'><b>{EVENT_TITLES[e]}</b>: "
        + ("no" if bool(row.get(e)) is not True else f"at t = {_fmt(float(row.get(e + '_time')), 1)} s")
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


def write_report(root: str | Path) -> Path:
    """Write DIR/report.html and DIR/report/scenes/*.html from the folder's files; return the path."""
    root = Path(root)
    results = root / "results.parquet"
    if not results.is_file():
        raise FileNotFoundError(f"{results}: no results.parquet (not a results folder?)")
    df = pd.read_parquet(results)
    manifest_path = root / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {}
    if "cell" not in df:
        df["cell"] = [f"row{i}" for i in range(len(df))]
    scenes_dir = root / "report" / "scenes"
    scenes_dir.mkdir(parents=True, exist_ok=True)
    maps: dict[str, dict | None] = {}
    pages: dict[str, str] = {}
    for _, r in df.iterrows():
        if r["status"] != "ok":
            continue
        sc = r["scenario"]
        if sc not in maps:
            mp = root / "maps" / f"{''.join(c if c.isalnum() or c in '-_+.' else '_' for c in sc)}.json"
            maps[sc] = json.loads(mp.read_text()) if mp.is_file() else None
        page = scene_page(root, r, manifest, maps[sc])
        if page is None:
            continue
        name = f"{r['cell']}.html"
        tmp = scenes_dir / (name + ".tmp")
        tmp.write_text(page)
        tmp.replace(scenes_dir / name)
        pages[r["cell"]] = f"report/scenes/{name}"
    name = manifest.get("matrix", {}).get("name", root.name)
    desc = manifest.get("matrix", {}).get("as_written", {}).get("description", "")
    fig3 = checkpoint_section(df, manifest) if len(df) else ""
    body = [
        f"<h1>sncosim report: {esc(name)}</h1>",
        f"<p class='muted'>{esc(desc)}</p>" if desc else "",
        _meta_section(df, manifest),
        "<h2 id='table-i'>Table I — events per 1,000 miles</h2>", table_one_html(df),
        "<h2 id='fallback'>Fallback triggers (Fig. 6) and time on fallback</h2>", fallback_section(df),
        ("<h2 id='checkpoints'>Events vs training-set size (Fig. 3)</h2>" + fig3) if fig3 else "",
        "<h2 id='scenarios'>Per scenario</h2>", scenario_section(df) if len(df) else "",
        "<h2 id='scenes'>Per scene</h2>", scenes_section(df, manifest, pages) if len(df) else "",
    ]
    doc = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>sncosim report: " + esc(name)
           + "</title><style>" + _template("report.css") + "</style></head><body>" + "".join(body)
           + "</body></html>")
    out = root / "report.html"
    tmp = root / "report.html.tmp"
    tmp.write_text(doc)
    tmp.replace(out)
    return out
