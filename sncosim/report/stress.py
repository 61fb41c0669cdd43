"""The stress report's tables (issue #13), per adversary kind, as pandas: for each base planner X
and X+fallback the scenes, miles, event counts and rates per 1,000 miles with exact intervals,
the rate ratio of X+fallback vs X with its exact interval, how many scenes' adversaries acted,
the fallback's failed-check counts, the collision rate against intensity (the sweep) and the
worst scene X+fallback still has.

Input: a results frame (docs/results.md) with the ``adversaries`` column (``kind@intensity``
labels joined by ';'). A scene with several adversaries counts once under each of its kinds;
scenes without one are the kind ``NO_ADVERSARY`` (the unprovoked baseline). Only ok cells count.
Nothing here renders (:mod:`sncosim.report.html` does).
"""

from __future__ import annotations

import math

import pandas as pd

from sncosim.metrics.rates import compare_rates, event_rates
from sncosim.report.tables import _fallback_of, ok_rows, planner_order

NO_ADVERSARY = "(none)"  # the kind of the scenes without an adversary
STRESS_EVENTS = ("collision", "collision_at_fault", "close_call", "passiveness")  # the columns of the section
# How bad a remaining X+fallback scene is, worst first: the events in this order (then the earliest).
WORST_ORDER = ("collision_at_fault", "collision", "close_call", "passiveness", "discomfort_braking", "off_route")
SUMMARY_COLUMNS = ["kind", "planner", "base", "scenes", "acted", "miles",
                   *(f"{e}{s}" for e in STRESS_EVENTS for s in ("", "_rate", "_ci_low", "_ci_high"))]


def has_adversaries(df: pd.DataFrame) -> bool:
    """Whether ``df`` has the adversary columns and at least one scene with an adversary."""
    return "adversaries" in df and bool(df["adversaries"].fillna("").astype(str).str.len().gt(0).any())


def parse_label(label: str) -> tuple[str, float]:
    """``'cut_in@0.5'`` -> ('cut_in', 0.5); a label without '@' has intensity NaN."""
    kind, _, intensity = label.strip().partition("@")
    try:
        return kind, float(intensity) if intensity else math.nan
    except ValueError:
        return kind, math.nan


def stress_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The ok cells, one row per (cell, adversary) with columns ``kind`` and ``intensity`` added
    (kind NO_ADVERSARY, intensity 0 for a scene without one); ``acted`` = adversary_acted as bool."""
    ok = ok_rows(df)
    if ok.empty or "adversaries" not in ok:
        return ok.assign(kind=pd.Series(dtype=str), intensity=pd.Series(dtype=float), acted=pd.Series(dtype=bool))
    labels = ok["adversaries"].fillna("").astype(str).map(lambda s: [x for x in s.split(";") if x.strip()] or [""])
    long = ok.assign(_label=labels).explode("_label")
    parsed = long["_label"].map(lambda s: parse_label(s) if s else (NO_ADVERSARY, 0.0))
    acted = long["adversary_acted"] if "adversary_acted" in long else pd.Series(False, index=long.index)
    return long.drop(columns="_label").assign(
        kind=[k for k, _ in parsed], intensity=[i for _, i in parsed],
        acted=acted.astype("boolean").fillna(False).astype(bool)).reset_index(drop=True)


def kind_order(kinds) -> list[str]:
    """Kinds in name order, the baseline without adversary last."""
    kinds = set(kinds)
    return sorted(kinds - {NO_ADVERSARY}) + ([NO_ADVERSARY] if NO_ADVERSARY in kinds else [])


def stress_pairs(planners) -> list[tuple[str, str]]:
    """(X, X+fallback) pairs among ``planners`` (the plain fallback only, not ablations)."""
    planners = set(planners)
    return [(p, f"{p}+fallback") for p in sorted(planners) if _fallback_of(p) is None and f"{p}+fallback" in planners]


def _events(rows: pd.DataFrame) -> list[str]:
    return [e for e in STRESS_EVENTS if e in rows]


def kind_rates(rows: pd.DataFrame) -> pd.DataFrame:
    """:func:`sncosim.metrics.rates.event_rates` of :func:`stress_rows` by (kind, planner) for STRESS_EVENTS."""
    return event_rates(rows, by=("kind", "planner"), events=_events(rows))


def kind_summary(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per (kind, planner) of the planners in a :func:`stress_pairs` pair (kind_order,
    then planner_order): ``base`` (X), ``scenes``, ``acted`` (scenes whose adversary acted),
    ``miles``, and per event its count, ``_rate`` and exact 95 % ``_ci_low`` / ``_ci_high``
    per 1,000 miles (SUMMARY_COLUMNS)."""
    pairs = stress_pairs(rows["planner"].unique()) if len(rows) else []
    planners = [p for ab in pairs for p in ab]
    if not planners:
        return pd.DataFrame(columns=SUMMARY_COLUMNS)
    rows = rows[rows["planner"].isin(planners)]
    rates = kind_rates(rows).set_index(["kind", "planner", "event"])
    acted = rows.groupby(["kind", "planner"])["acted"].sum()
    out = []
    for k in kind_order(rows["kind"].unique()):
        for p in planner_order(rows.loc[rows["kind"] == k, "planner"].unique()):
            first = rates.loc[(k, p, _events(rows)[0])]
            rec = {"kind": k, "planner": p, "base": _fallback_of(p) or p, "scenes": int(first["episodes"]),
                   "acted": int(acted.get((k, p), 0)), "miles": float(first["miles"])}
            for e in STRESS_EVENTS:
                r = rates.loc[(k, p, e)] if (k, p, e) in rates.index else None
                rec[e] = int(r["count"]) if r is not None else 0
                for col in ("rate", "ci_low", "ci_high"):
                    rec[f"{e}_{col}"] = float(r[col]) if r is not None else math.nan
            out.append(rec)
    return pd.DataFrame(out, columns=SUMMARY_COLUMNS)


def kind_comparisons(rows: pd.DataFrame) -> pd.DataFrame:
    """X+fallback vs X per kind and event: :func:`sncosim.metrics.rates.compare_rates` rows
    (ratio of the rates with its exact interval and p-value) with a ``kind`` column first."""
    frames = []
    rates = kind_rates(rows) if len(rows) else pd.DataFrame()
    for k in kind_order(rows["kind"].unique()) if len(rows) else []:
        rk = rates[rates["kind"] == k]
        for a, b in stress_pairs(rk["planner"].unique()):
            frames.append(compare_rates(rk, a, b).assign(kind=k))
    if not frames:
        return pd.DataFrame()
    out = pd.concat(frames, ignore_index=True)
    return out[["kind", *[c for c in out.columns if c != "kind"]]]


def kind_causes(rows: pd.DataFrame) -> pd.DataFrame:
    """Failed-check steps of the fallback planners per kind: one row per (kind, planner), a
    column per check (the ``cause_<check>`` columns, prefix dropped; all-zero checks dropped)."""
    cause_cols = sorted(c for c in rows.columns if c.startswith("cause_"))
    fb = rows[rows["planner"].map(_fallback_of).notna()] if len(rows) else rows
    if fb.empty or not cause_cols:
        return pd.DataFrame(columns=["kind", "planner"])
    t = fb[["kind", "planner", *cause_cols]].copy()
    t[cause_cols] = t[cause_cols].apply(pd.to_numeric, errors="coerce").fillna(0).astype(int)
    t = t.groupby(["kind", "planner"], sort=False)[cause_cols].sum().reset_index()
    t = t.rename(columns={c: c[len("cause_"):] for c in cause_cols})
    keep = [c[len("cause_"):] for c in cause_cols if t[c[len("cause_"):]].sum() > 0]
    order = {k: i for i, k in enumerate(kind_order(t["kind"].unique()))}
    porder = {p: i for i, p in enumerate(planner_order(t["planner"].unique()))}
    t = t.sort_values(["kind", "planner"], key=lambda s: s.map(order if s.name == "kind" else porder))
    return t[["kind", "planner", *keep]].reset_index(drop=True)


def sweep(rows: pd.DataFrame, event: str = "collision") -> pd.DataFrame:
    """``event`` rate per 1,000 miles against intensity: event_rates by (kind, planner, intensity)
    of the adversary scenes (kind NO_ADVERSARY left out), sorted by intensity."""
    adv = rows[rows["kind"] != NO_ADVERSARY] if len(rows) else rows
    if adv.empty or event not in adv:
        return pd.DataFrame(columns=["kind", "planner", "intensity", "event", "count", "miles", "episodes", "rate",
                                     "ci_low", "ci_high"])
    return event_rates(adv, by=("kind", "planner", "intensity"), events=[event]).sort_values(
        ["kind", "planner", "intensity"]).reset_index(drop=True)


def _first_time(r: pd.Series) -> float:
    times = [float(r.get(f"{e}_time", math.nan)) for e in WORST_ORDER if bool(r.get(e, False))]
    times = [t for t in times if not math.isnan(t)]
    return min(times) if times else math.inf


def worst_remaining(rows: pd.DataFrame) -> pd.DataFrame:
    """Per kind and plain X+fallback planner, the worst cell: the one whose events rank highest in
    WORST_ORDER (then the earliest event, then the cell id); columns kind, planner, cell,
    scene_id, event (the worst event; '' with cell '' when that planner had none in this kind),
    detail, time (s)."""
    cols = ["kind", "planner", "cell", "scene_id", "event", "detail", "time"]
    fb = rows[rows["planner"].astype(str).str.endswith("+fallback")] if len(rows) else rows
    out = []
    for k in kind_order(fb["kind"].unique()) if len(fb) else []:
        for p in planner_order(fb.loc[fb["kind"] == k, "planner"].unique()):
            g = fb[(fb["kind"] == k) & (fb["planner"] == p)]
            events = [e for e in WORST_ORDER if e in g]
            flags = g[events].astype("boolean").fillna(False).astype(bool)
            hit = flags.any(axis=1)
            if not hit.any():
                out.append({"kind": k, "planner": p, "cell": "", "scene_id": "", "event": "", "detail": "",
                            "time": math.nan})
                continue
            g = g[hit]
            key = pd.DataFrame({f"_{e}": ~flags.loc[hit, e] for e in events})  # False (an event) sorts first
            key["_t"] = g.apply(_first_time, axis=1)
            key["_cell"] = g["cell"].astype(str) if "cell" in g else ""
            top = g.loc[key.sort_values(list(key.columns)).index[0]]
            ev = next(e for e in events if bool(top[e]))
            out.append({"kind": k, "planner": p, "cell": str(top.get("cell", "")), "scene_id": str(top["scene_id"]),
                        "event": ev, "detail": str(top.get(f"{ev}_detail", "") or ""),
                        "time": float(top.get(f"{ev}_time", math.nan))})
    return pd.DataFrame(out, columns=cols)
