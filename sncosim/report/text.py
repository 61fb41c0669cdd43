"""Table I as plain text (for the terminal after a matrix run)."""

from __future__ import annotations

import pandas as pd

from sncosim.metrics.registry import EVENT_NAMES
from sncosim.report.formatting import NOT_SIGNIFICANT, fmt, pct, pct_interval, pval
from sncosim.report.tables import EVENT_TITLES, REFERENCE_PLANNER, pair_comparison, planner_order, rate_of, table_one

COLUMN_WIDTH = 21  # characters per event column


def change_cells(cmp: pd.DataFrame, width: int = COLUMN_WIDTH) -> tuple[str, str]:
    """The two text lines of a change rate: 'change p=P [ns]' and its 95 % interval, per event."""
    top, low = [], []
    for e in EVENT_NAMES:
        c = cmp.loc[e]
        if c["count_base"] + c["count_other"] == 0:  # nothing to compare
            top.append(f"{'–':>{width}}")
            low.append(f"{'no events':>{width}}")
            continue
        mark = "" if bool(c["significant"]) else f" {NOT_SIGNIFICANT}"
        p = pval(c["p_value"])
        top.append(f"{pct(c['change']) + ' p' + ('' if p.startswith('<') else '=') + p + mark:>{width}}")
        low.append(f"{pct_interval(c['change_low'], c['change_high']):>{width}}")
    return "".join(top), "".join(low)


def table_one_text(df: pd.DataFrame) -> str:
    """Table I as plain text (events per 1,000 miles, change rate of X+fallback vs X with its exact
    95 % interval and p-value; 'ns' marks a change not significant at 5 %)."""
    rates, pairs = table_one(df)
    if rates.empty:
        return "Table I: no successful cells"
    w = COLUMN_WIDTH
    lines = ["Table I - events per 1,000 miles (count)",
             f"{'planner':<22}{'scenes':>7}{'miles':>8}" + "".join(f"{EVENT_TITLES[e]:>{w}}" for e in EVENT_NAMES)]
    for p in planner_order(rates["planner"].unique()):
        first = rate_of(rates, p, EVENT_NAMES[0])
        cells = "".join(f"{fmt(rate_of(rates, p, e)['rate']):>{w - 6}} ({int(rate_of(rates, p, e)['count']):>3})"
                        for e in EVENT_NAMES)
        label = p + (" (reference)" if p == REFERENCE_PLANNER else "")
        lines.append(f"{label:<22}{int(first['episodes']):>7}{first['miles']:>8.2f}" + cells)
        for base, with_fallback in pairs:
            if p == with_fallback:
                top, low = change_cells(pair_comparison(rates, base, with_fallback))
                lines.append(f"{'  change rate':<22}{'':>7}{'':>8}" + top)
                lines.append(f"{'    95% interval':<22}{'':>7}{'':>8}" + low)
    if pairs:
        lines.append(f"change rate: (with - without) / without; p: exact two-sided test of equal rates (binomial "
                     f"on the two counts given the miles); {NOT_SIGNIFICANT}: not significant at 5%")
    return "\n".join(lines)


def fallback_causes_text(root, df: pd.DataFrame) -> str:
    """Which candidate family won and where the comfort events came from, per fallback planner
    (:mod:`sncosim.report.fallback_causes`); '' without fallback cells."""
    from sncosim.report.fallback_causes import fallback_cause_tables, summary_lines

    tables = fallback_cause_tables(root, df)
    return "\n".join(["Fallback causes", *summary_lines(tables)]) if tables else ""


def stress_text(df: pd.DataFrame) -> str:
    """Per adversary kind, collisions of X and X+fallback (count / scenes, rate per 1,000 miles)
    and the rate ratio with its exact 95 % interval (:mod:`sncosim.report.stress`); '' without
    adversary columns."""
    from sncosim.report import stress

    if not len(df) or not stress.has_adversaries(df):
        return ""
    rows = stress.stress_rows(df)
    summ = stress.kind_summary(rows)
    if summ.empty:
        return ""
    cmp = stress.kind_comparisons(rows)
    cmp = cmp[cmp["event"] == "collision"].set_index(["kind", "base"]) if len(cmp) else cmp
    lines = ["Stress - collisions per adversary (count/scenes, per 1,000 miles; ratio with / without fallback)"]
    for k, g in summ.groupby("kind", sort=False):
        parts = [f"{t.planner} {t.collision}/{t.scenes} ({fmt(t.collision_rate, 0)})" for t in g.itertuples()]
        for base in dict.fromkeys(g["base"]):
            if (k, base) in cmp.index and cmp.loc[(k, base), "count_base"] + cmp.loc[(k, base), "count_other"]:
                c = cmp.loc[(k, base)]
                parts.append(f"{base}: x{fmt(c['ratio'], 2)} [{fmt(c['ratio_low'], 2)}, {fmt(c['ratio_high'], 2)}]")
        lines.append(f"  {k:<24}" + "; ".join(parts))
    return "\n".join(lines)
