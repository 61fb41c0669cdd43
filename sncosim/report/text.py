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
