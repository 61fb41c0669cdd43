"""Cause-resolved fallback tables (the paper's Fig. 6 analogue, per scenario): which check fired,
which candidate family won, and whether the intervention was needed.

Pure pandas over a results folder: the per-step decisions come from the ego rows of each
fallback cell's trace (``decision``, ``failed_checks``, ``candidate`` columns, written by
sncosim.runner.cell.trace_frame). "Needed" is judged per scene against the base planner's run of
the same scene (the closed loops diverge after the first intervention, so a step-level
counterfactual does not exist in the results): an intervention in a scene whose unprotected base
run had an at-fault collision (``collision_at_fault``) or any collision is counted as *needed*.
Ablated variants (``ml+fallback[no-legality]``) are shown beside their base in planner_order.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from sncosim.report.tables import _fallback_of, fallback_rows, planner_order

DECISION_COLUMNS = ("step", "time", "decision", "failed_checks", "candidate")
EVENT_WINDOW_S = 2.0  # s of decisions before a discomfort-braking / passiveness event that explain it
ON_FALLBACK = ("fallback", "emergency")  # decision labels where the proposal was replaced
NEED_EVENTS = ("collision_at_fault", "collision")  # base-run events that make an intervention needed


def read_decisions(root: Path, fb: pd.DataFrame) -> pd.DataFrame:
    """One row per ego step of every fallback cell of ``fb`` (rows of :func:`fallback_rows`) with a
    trace: cell, scenario, scene_id, planner, step, time (s), decision, failed_checks (str, comma
    separated), candidate (the winning family, '' when the proposal ran)."""
    from sncosim.report.scene_data import inside

    frames = []
    for row in fb.itertuples(index=False):
        trace = getattr(row, "trace", None)
        if not isinstance(trace, str) or not trace:
            continue
        path = inside(root, trace)
        if not path.is_file():
            continue
        ego = pd.read_parquet(path, columns=["kind", *DECISION_COLUMNS], filters=[("kind", "==", "ego")])
        ego = ego.drop(columns="kind").assign(cell=row.cell, scenario=row.scenario, scene_id=row.scene_id,
                                              planner=row.planner)
        frames.append(ego)
    cols = ["cell", "scenario", "scene_id", "planner", *DECISION_COLUMNS]
    if not frames:
        return pd.DataFrame(columns=cols)
    out = pd.concat(frames, ignore_index=True)[cols]
    for c in ("decision", "failed_checks", "candidate"):
        out[c] = out[c].fillna("").astype(str)
    return out


def _causes_long(dec: pd.DataFrame) -> pd.DataFrame:
    """(cell, scenario, scene_id, planner, step, time, cause) for every failed check of every step."""
    d = dec[dec["failed_checks"] != ""]
    long = d.assign(cause=d["failed_checks"].str.split(",")).explode("cause")
    return long[["cell", "scenario", "scene_id", "planner", "step", "time", "cause"]]


def _ordered(table: pd.DataFrame) -> pd.DataFrame:
    order = {p: i for i, p in enumerate(planner_order(table["planner"].unique()))} if len(table) else {}
    return table.assign(_o=table["planner"].map(order)).sort_values(
        ["scenario", "_o", *[c for c in table.columns if c not in ("scenario", "planner", "_o")][:1]],
        kind="stable").drop(columns="_o").reset_index(drop=True)


def cause_table(dec: pd.DataFrame) -> pd.DataFrame:
    """Per scenario, planner and cause: ``steps`` failing it, ``share`` of all failed checks of that
    scenario and planner, and ``scenes`` in which it fired at least once."""
    long = _causes_long(dec)
    if long.empty:
        return pd.DataFrame(columns=["scenario", "planner", "cause", "steps", "share", "scenes"])
    t = long.groupby(["scenario", "planner", "cause"]).agg(steps=("step", "size"), scenes=("scene_id", "nunique"))
    t = t.reset_index()
    t["share"] = t["steps"] / t.groupby(["scenario", "planner"])["steps"].transform("sum")
    t = t.sort_values(["scenario", "planner", "steps", "cause"], ascending=[True, True, False, True])
    return _ordered(t[["scenario", "planner", "cause", "steps", "share", "scenes"]])


def family_table(dec: pd.DataFrame) -> pd.DataFrame:
    """Per scenario, planner and executed plan: ``steps`` won by each candidate family (label
    'fallback' or 'emergency'), and ``share`` of that planner's steps on the fallback."""
    d = dec[dec["decision"].isin(ON_FALLBACK)]
    if d.empty:
        return pd.DataFrame(columns=["scenario", "planner", "decision", "family", "steps", "share"])
    t = d.groupby(["scenario", "planner", "decision", "candidate"]).size().rename("steps").reset_index()
    t = t.rename(columns={"candidate": "family"})
    t["share"] = t["steps"] / t.groupby(["scenario", "planner"])["steps"].transform("sum")
    t = t.sort_values(["scenario", "planner", "steps"], ascending=[True, True, False])
    return _ordered(t[["scenario", "planner", "decision", "family", "steps", "share"]])


def _base_events(df: pd.DataFrame) -> pd.DataFrame:
    """(scene_id, base planner) -> whether the base run of that scene had each NEED_EVENTS event."""
    ok = df[df["status"] == "ok"]
    cols = [e for e in NEED_EVENTS if e in ok]
    base = ok[ok["planner"].map(_fallback_of).isna()]
    out = base[["scene_id", "planner", *cols]].rename(columns={"planner": "base"})
    # an event that could not be computed (NaN, e.g. no reference) did not happen
    out = out.assign(**{c: out[c].astype("boolean").fillna(False).astype(bool) for c in cols})
    return out.drop_duplicates(["scene_id", "base"])


def needed_table(df: pd.DataFrame, dec: pd.DataFrame) -> pd.DataFrame:
    """Per scenario, planner and cause: ``scenes`` where the cause fired, ``needed`` of those scenes
    where the base planner's run of the same scene had an at-fault collision, ``needed_any`` where
    it had any collision, and ``no_base`` scenes without a base run."""
    cols = ["scenario", "planner", "cause", "scenes", "needed", "needed_any", "no_base"]
    long = _causes_long(dec)
    if long.empty:
        return pd.DataFrame(columns=cols)
    fired = long.drop_duplicates(["scenario", "scene_id", "planner", "cause"])
    fired = fired.assign(base=fired["planner"].map(_fallback_of))
    merged = fired.merge(_base_events(df), on=["scene_id", "base"], how="left", indicator=True)
    for e in NEED_EVENTS:
        merged[e] = merged[e].fillna(False).astype(bool) if e in merged else False
    merged["no_base"] = merged["_merge"] == "left_only"
    t = merged.groupby(["scenario", "planner", "cause"]).agg(
        scenes=("scene_id", "size"), needed=("collision_at_fault", "sum"), needed_any=("collision", "sum"),
        no_base=("no_base", "sum")).reset_index()
    t = t.sort_values(["scenario", "planner", "scenes", "cause"], ascending=[True, True, False, True])
    return _ordered(t[cols].astype({"needed": int, "needed_any": int, "no_base": int}))


def event_attribution(df: pd.DataFrame, dec: pd.DataFrame, events=("discomfort_braking", "passiveness"),
                      window_s: float = EVENT_WINDOW_S) -> pd.DataFrame:
    """For every ``events`` event of a fallback cell: the decisions in the ``window_s`` s up to the
    event's first time: ``on_fallback`` steps of them, the most frequent failed ``causes`` and winning
    ``families`` (name:steps), and ``base_had_it`` (the base run of the scene had the same event)."""
    cols = ["scenario", "scene_id", "planner", "event", "time", "on_fallback", "window_steps", "causes",
            "families", "base_had_it"]
    fb = fallback_rows(df)
    if fb is None or fb.empty or dec.empty:
        return pd.DataFrame(columns=cols)
    ok = df[df["status"] == "ok"]
    base = ok[ok["planner"].map(_fallback_of).isna()]
    rows = []
    by_cell = dict(tuple(dec.groupby("cell")))
    for e in events:
        if e not in fb or f"{e}_time" not in fb:
            continue
        for r in fb[fb[e].astype(bool)].itertuples(index=False):
            t_e = float(getattr(r, f"{e}_time"))
            steps = by_cell.get(r.cell)
            if steps is None:
                continue
            w = steps[(steps["time"] <= t_e + 1e-6) & (steps["time"] >= t_e - window_s)]
            on = w[w["decision"].isin(ON_FALLBACK)]
            causes = _causes_long(w)["cause"].value_counts()
            fams = on["candidate"].value_counts()
            b = base[(base["scene_id"] == r.scene_id) & (base["planner"] == _fallback_of(r.planner))]
            rows.append({
                "scenario": r.scenario, "scene_id": r.scene_id, "planner": r.planner, "event": e, "time": t_e,
                "on_fallback": len(on), "window_steps": len(w),
                "causes": " ".join(f"{k}:{v}" for k, v in causes.head(4).items()),
                "families": " ".join(f"{k}:{v}" for k, v in fams.items()),
                "base_had_it": bool(b[e].astype(bool).any()) if len(b) and e in b else None,
            })
    return pd.DataFrame(rows, columns=cols)


def event_summary(attr: pd.DataFrame) -> pd.DataFrame:
    """Per planner and event of :func:`event_attribution`: ``events``, ``after_fallback`` (some
    decision in the window replaced the proposal) and ``base_had_it`` (inherited from the base)."""
    cols = ["planner", "event", "events", "after_fallback", "base_had_it"]
    if attr.empty:
        return pd.DataFrame(columns=cols)
    t = attr.assign(after=attr["on_fallback"] > 0, inherited=attr["base_had_it"].fillna(False).astype(bool))
    t = t.groupby(["planner", "event"]).agg(events=("scene_id", "size"), after_fallback=("after", "sum"),
                                            base_had_it=("inherited", "sum")).reset_index()
    return t[cols]


def fallback_cause_tables(root: str | Path, df: pd.DataFrame) -> dict[str, pd.DataFrame] | None:
    """All the tables of this module for a results folder (None without fallback cells)."""
    fb = fallback_rows(df)
    if fb is None or fb.empty:
        return None
    dec = read_decisions(Path(root), fb)
    attr = event_attribution(df, dec)
    return {"causes": cause_table(dec), "families": family_table(dec), "needed": needed_table(df, dec),
            "events": attr, "event_summary": event_summary(attr)}


# (table key, title) of the report section, in order
SECTIONS = (
    ("needed", "Which check fired, per scenario, and whether it was needed (scenes; needed: the base's run of the "
               "scene had an at-fault collision)"),
    ("families", "Which candidate family won (steps on the fallback)"),
    ("event_summary", "Discomfort braking and passiveness events of the fallback planners: after a fallback "
                      "decision (within 2 s) and inherited from the base"),
    ("causes", "Failed checks per scenario (steps; one step can fail several)"),
)


def summary_lines(tables: dict[str, pd.DataFrame]) -> list[str]:
    """Plain-text summary per planner: family wins and the event attribution (for the terminal)."""
    lines = []
    fam = tables["families"]
    if len(fam):
        wins = fam.groupby(["planner", "decision", "family"])["steps"].sum().reset_index()
        for p in planner_order(wins["planner"].unique()):
            g = wins[wins["planner"] == p]
            lines.append(f"{p}: wins " + ", ".join(f"{r.family}{'(emergency)' if r.decision == 'emergency' else ''} "
                                                  f"{int(r.steps)}" for r in g.itertuples(index=False)))
    for r in tables["event_summary"].itertuples(index=False):
        lines.append(f"{r.planner}: {r.event} {int(r.events)} scenes, {int(r.after_fallback)} after a fallback "
                     f"decision, {int(r.base_had_it)} also in the base's run")
    return lines
